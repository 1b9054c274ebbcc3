#include "spectral20.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace behave::features::detail {

namespace {

constexpr double kBinHz = 31.25;    // 20 ms branch: 257 bins of a 512-point FFT at 16 kHz (§3)
constexpr double kLoHz = 20.0;      // filterbank range (§4.3 step 2)
constexpr double kHiHz = 8000.0;
constexpr float kBandFloor = 9.3e-10f;     // cPlp floor (§4.3 step 3)
constexpr float kCompression = 0.33f;      // cPlp compression (§4.3 step 3)
constexpr float kHtkScale2 = 32767.0f * 32767.0f;  // htkcompatible=1 energy scale (§4.4)

double mel(double f) { return 1127.0 * std::log(1.0 + f / 700.0); }
double mel_inv(double m) { return 700.0 * (std::exp(m / 1127.0) - 1.0); }

// Equal-loudness weighting E(f) (§4.3 step 3), evaluated in double.
double equal_loudness(double f) {
  const double w = 2.0 * M_PI * f;
  const double w2 = w * w;
  const double w4 = w2 * w2;
  const double w7 = w4 * w2 * w;
  const double a = w2 + 6.3e6;
  return 1e32 * (w2 + 56.8e6) * w4 / (a * a * (w2 + 0.38e9) * (w7 + 1.7e31));
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// MelFeatures

MelFeatures::MelFeatures() {
  // 28 mel points equally spaced from mel(20 Hz) to mel(8000 Hz); band b is a unit triangle in
  // the mel domain over [m_b, m_{b+2}] with its peak at m_{b+1} (§4.3 step 2, htkcompatible=0).
  std::array<double, kBands + 2> m{};
  const double mlo = mel(kLoHz), mhi = mel(kHiHz);
  for (int j = 0; j < kBands + 2; ++j) m[j] = mlo + j * (mhi - mlo) / (kBands + 1);

  // Bins ≤ round(20/31.25) = 1 and ≥ round(8000/31.25) = 256 are excluded (§4.3 step 2).
  const int klo = static_cast<int>(std::lround(kLoHz / kBinHz)) + 1;   // 2
  const int khi = static_cast<int>(std::lround(kHiHz / kBinHz)) - 1;   // 255

  for (int b = 0; b < kBands; ++b) {
    off_[b] = static_cast<int>(w_.size());
    k0_[b] = -1;
    for (int k = klo; k <= khi; ++k) {
      const double mk = mel(kBinHz * k);
      double wt = 0.0;
      if (mk > m[b] && mk <= m[b + 1])
        wt = (mk - m[b]) / (m[b + 1] - m[b]);
      else if (mk > m[b + 1] && mk < m[b + 2])
        wt = (m[b + 2] - mk) / (m[b + 2] - m[b + 1]);
      if (wt <= 0.0) {
        if (k0_[b] >= 0) break;  // past the triangle
        continue;
      }
      if (k0_[b] < 0) k0_[b] = k;
      w_.push_back(static_cast<float>(wt));
    }
    if (k0_[b] < 0) k0_[b] = klo;  // empty band (does not happen for this geometry)
    equal_loudness_[b] = static_cast<float>(equal_loudness(mel_inv(m[b + 1])));
  }
  off_[kBands] = static_cast<int>(w_.size());

  // HTK DCT-II with √(2/26) normalisation and lifter 1 + (22/2)·sin(πi/22) (§4.4).
  for (int i = 1; i <= 4; ++i) {
    const double lifter = 1.0 + 11.0 * std::sin(M_PI * i / 22.0);
    for (int b = 0; b < kBands; ++b)
      dct_[i - 1][b] = static_cast<float>(lifter * std::sqrt(2.0 / kBands) *
                                          std::cos(M_PI * i * (b + 0.5) / kBands));
  }
}

void MelFeatures::band_energies(const float* mag, std::array<float, kBands>& B) const {
  for (int b = 0; b < kBands; ++b) {
    const float* w = w_.data() + off_[b];
    const int n = off_[b + 1] - off_[b];
    const float* a = mag + k0_[b];
    float s = 0.0f;
    for (int j = 0; j < n; ++j) s += w[j] * (a[j] * a[j]);  // power spectrum P_k = A_k² (§4.3 step 1)
    B[b] = s;
  }
}

float MelFeatures::loudness_from_bands(const std::array<float, kBands>& B) const {
  // §4.3 steps 3–4: floor, equal loudness, cube-root-like compression, then the *mean*.
  float s = 0.0f;
  for (int b = 0; b < kBands; ++b)
    s += std::pow(std::max(B[b], kBandFloor) * equal_loudness_[b], kCompression);
  return s / static_cast<float>(kBands);
}

std::array<float, 4> MelFeatures::mfcc_from_bands(const std::array<float, kBands>& B) const {
  // §4.4: htkcompatible=1 scales the band energies by 32767²; the log floor is 1.0, so in
  // digital silence every log is exactly 0 and so is every coefficient.
  std::array<float, kBands> lg;
  for (int b = 0; b < kBands; ++b) lg[b] = std::log(std::max(B[b] * kHtkScale2, 1.0f));
  std::array<float, 4> c{};
  for (int i = 0; i < 4; ++i) {
    float s = 0.0f;
    for (int b = 0; b < kBands; ++b) s += lg[b] * dct_[i][b];
    c[i] = s;
  }
  return c;
}

float MelFeatures::loudness(const float* mag) const {
  std::array<float, kBands> B;
  band_energies(mag, B);
  return loudness_from_bands(B);
}

std::array<float, 4> MelFeatures::mfcc(const float* mag) const {
  std::array<float, kBands> B;
  band_energies(mag, B);
  return mfcc_from_bands(B);
}

void MelFeatures::compute(const float* mag, float& loud, std::array<float, 4>& mf) const {
  std::array<float, kBands> B;
  band_energies(mag, B);
  loud = loudness_from_bands(B);
  mf = mfcc_from_bands(B);
}

// ---------------------------------------------------------------------------------------------
// FormantF3

namespace {
constexpr int kResampN = 352;       // 11 kHz resynthesis period: 512·11000/16000 (§4.5 step 1)
constexpr double kResampHz = 11000.0;
constexpr int kBlock = 20;          // resynthesis register block (5 × 4 lanes); divides 220

using V4 = float __attribute__((vector_size(16)));  // GCC/Clang vector extension
inline V4 load4(const float* p) {
  V4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
constexpr double kFminHz = 50.0, kFmaxHz = 5450.0;  // formant frequency filter (§4.5 step 3)

constexpr int kP = FormantF3::kOrder;
using Hess = std::array<std::array<double, kP>, kP>;

// Diagonal similarity scaling by powers of 2 (Parlett–Reinsch balancing): improves the accuracy
// of the companion-matrix eigenvalues, keeps the Hessenberg form and is exact in binary.
void balance(Hess& A) {
  constexpr double radix = 2.0, sqrdx = radix * radix;
  for (int sweep = 0; sweep < 32; ++sweep) {
    bool done = true;
    for (int i = 0; i < kP; ++i) {
      double c = 0.0, r = 0.0;
      for (int j = 0; j < kP; ++j)
        if (j != i) {
          c += std::fabs(A[j][i]);
          r += std::fabs(A[i][j]);
        }
      if (c == 0.0 || r == 0.0) continue;
      const double s = c + r;
      double g = r / radix, f = 1.0;
      while (c < g) { f *= radix; c *= sqrdx; }
      g = r * radix;
      while (c > g) { f /= radix; c /= sqrdx; }
      if ((c + r) / f < 0.95 * s) {
        done = false;
        const double ginv = 1.0 / f;
        for (int j = 0; j < kP; ++j) A[i][j] *= ginv;
        for (int j = 0; j < kP; ++j) A[j][i] *= f;
      }
    }
    if (done) break;
  }
}

// Eigenvalues of an upper Hessenberg matrix by the Francis double-shift QR iteration with
// deflation (EISPACK hqr). Destroys A. Returns false if an eigenvalue needs > 60 iterations.
bool hessenberg_eigenvalues(Hess& A, std::array<double, kP>& wr, std::array<double, kP>& wi) {
  double anorm = 0.0;
  for (int i = 0; i < kP; ++i)
    for (int j = std::max(i - 1, 0); j < kP; ++j) anorm += std::fabs(A[i][j]);
  if (anorm == 0.0) {  // zero matrix: every eigenvalue is 0
    wr.fill(0.0);
    wi.fill(0.0);
    return true;
  }
  int nn = kP - 1;
  double t = 0.0;
  while (nn >= 0) {
    int its = 0, l;
    do {
      for (l = nn; l >= 1; --l) {  // look for a negligible subdiagonal element
        double s = std::fabs(A[l - 1][l - 1]) + std::fabs(A[l][l]);
        if (s == 0.0) s = anorm;
        if (std::fabs(A[l][l - 1]) + s == s) {
          A[l][l - 1] = 0.0;
          break;
        }
      }
      double x = A[nn][nn];
      if (l == nn) {  // one root
        wr[nn] = x + t;
        wi[nn] = 0.0;
        --nn;
        its = 0;
        continue;
      }
      double y = A[nn - 1][nn - 1];
      double w = A[nn][nn - 1] * A[nn - 1][nn];
      if (l == nn - 1) {  // two roots
        const double p = 0.5 * (y - x), q = p * p + w, z = std::sqrt(std::fabs(q));
        x += t;
        if (q >= 0.0) {
          const double zz = p + std::copysign(z, p);
          wr[nn - 1] = wr[nn] = x + zz;
          if (zz != 0.0) wr[nn] = x - w / zz;
          wi[nn - 1] = wi[nn] = 0.0;
        } else {
          wr[nn - 1] = wr[nn] = x + p;
          wi[nn - 1] = -z;
          wi[nn] = z;
        }
        nn -= 2;
        its = 0;
        continue;
      }
      if (its == 60) return false;
      if (its == 10 || its == 20 || its == 40) {  // exceptional shift
        t += x;
        for (int i = 0; i <= nn; ++i) A[i][i] -= x;
        const double s = std::fabs(A[nn][nn - 1]) + std::fabs(A[nn - 1][nn - 2]);
        y = x = 0.75 * s;
        w = -0.4375 * s * s;
      }
      ++its;
      int m;
      double p = 0.0, q = 0.0, r = 0.0, z = 0.0;
      for (m = nn - 2; m >= l; --m) {  // look for two consecutive small subdiagonal elements
        z = A[m][m];
        r = x - z;
        const double s0 = y - z;
        p = (r * s0 - w) / A[m + 1][m] + A[m][m + 1];
        q = A[m + 1][m + 1] - z - r - s0;
        r = A[m + 2][m + 1];
        const double s = std::fabs(p) + std::fabs(q) + std::fabs(r);
        p /= s;
        q /= s;
        r /= s;
        if (m == l) break;
        const double u = std::fabs(A[m][m - 1]) * (std::fabs(q) + std::fabs(r));
        const double v = std::fabs(p) * (std::fabs(A[m - 1][m - 1]) + std::fabs(z) + std::fabs(A[m + 1][m + 1]));
        if (u + v == v) break;
      }
      for (int i = m + 2; i <= nn; ++i) {
        A[i][i - 2] = 0.0;
        if (i != m + 2) A[i][i - 3] = 0.0;
      }
      for (int k = m; k <= nn - 1; ++k) {  // double-shift QR step on rows l…nn, columns m…nn
        if (k != m) {
          p = A[k][k - 1];
          q = A[k + 1][k - 1];
          r = (k != nn - 1) ? A[k + 2][k - 1] : 0.0;
          x = std::fabs(p) + std::fabs(q) + std::fabs(r);
          if (x != 0.0) {
            p /= x;
            q /= x;
            r /= x;
          }
        }
        const double s = std::copysign(std::sqrt(p * p + q * q + r * r), p);
        if (s == 0.0) continue;
        if (k == m) {
          if (l != m) A[k][k - 1] = -A[k][k - 1];
        } else {
          A[k][k - 1] = -s * x;
        }
        p += s;
        x = p / s;
        y = q / s;
        z = r / s;
        q /= p;
        r /= p;
        for (int j = k; j <= nn; ++j) {
          double pp = A[k][j] + q * A[k + 1][j];
          if (k != nn - 1) {
            pp += r * A[k + 2][j];
            A[k + 2][j] -= pp * z;
          }
          A[k + 1][j] -= pp * y;
          A[k][j] -= pp * x;
        }
        const int mmin = nn < k + 3 ? nn : k + 3;
        for (int i = l; i <= mmin; ++i) {
          double pp = x * A[i][k] + y * A[i][k + 1];
          if (k != nn - 1) {
            pp += z * A[i][k + 2];
            A[i][k + 2] -= pp * r;
          }
          A[i][k + 1] -= pp * q;
          A[i][k] -= pp;
        }
      }
    } while (l < nn - 1);
  }
  return true;
}

// Minimal complex arithmetic for the root finder: std::complex division and abs go through
// NaN-safe library calls (__divdc3, hypot) that cost more than the whole Horner loop.
struct Cplx {
  double re, im;
};
inline Cplx operator+(Cplx a, Cplx b) { return {a.re + b.re, a.im + b.im}; }
inline Cplx operator-(Cplx a, Cplx b) { return {a.re - b.re, a.im - b.im}; }
inline Cplx operator*(Cplx a, Cplx b) { return {a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re}; }
inline Cplx operator*(Cplx a, double s) { return {a.re * s, a.im * s}; }
inline double norm1(Cplx a) { return std::fabs(a.re) + std::fabs(a.im); }
inline double norm2(Cplx a) { return a.re * a.re + a.im * a.im; }
inline Cplx inverse(Cplx a) {
  const double n = norm2(a);
  return {a.re / n, -a.im / n};
}
inline Cplx principal_sqrt(Cplx z) {
  const double m = std::sqrt(norm2(z));
  if (m == 0.0) return {0.0, 0.0};
  const double t = std::sqrt(0.5 * (m + std::fabs(z.re)));
  if (z.re >= 0.0) return {t, z.im / (2.0 * t)};
  return {std::fabs(z.im) / (2.0 * t), std::copysign(t, z.im)};
}

// One root of the real polynomial a[0] + a[1]·x + … + a[m]·x^m by Laguerre's method from x
// (cubic convergence, nearly global for polynomials). The stop test compares |p(x)| with a
// running bound of its rounding error; fractional steps every 10 iterations break limit cycles.
bool laguerre(const double* a, int m, Cplx& x) {
  static constexpr double kFrac[9] = {0.0, 0.5, 0.25, 0.75, 0.13, 0.38, 0.62, 0.88, 1.0};
  for (int iter = 1; iter <= 80; ++iter) {
    Cplx b{a[m], 0.0}, d{0.0, 0.0}, f{0.0, 0.0};  // p, p′ and p″/2 by Horner
    double err = std::fabs(a[m]);
    const double abx = norm1(x);
    for (int j = m - 1; j >= 0; --j) {
      f = x * f + d;
      d = x * d + b;
      b = x * b;
      b.re += a[j];
      err = norm1(b) + abx * err;
    }
    if (norm1(b) <= 1.1e-16 * err) return true;  // |p(x)| at rounding level: x is a root
    const Cplx binv = inverse(b);
    const Cplx g = d * binv, g2 = g * g, h = g2 - f * binv * 2.0;
    const Cplx sq = principal_sqrt((h * static_cast<double>(m) - g2) * static_cast<double>(m - 1));
    const Cplx gp = g + sq, gm = g - sq;
    const double np = norm2(gp), nm = norm2(gm);
    Cplx dx;
    if (std::max(np, nm) > 0.0)
      dx = inverse(np < nm ? gm : gp) * static_cast<double>(m);
    else
      dx = Cplx{std::cos(iter), std::sin(iter)} * (1.0 + abx);
    const Cplx x1 = x - dx;
    if (norm1(dx) <= 1e-15 * abx || (x1.re == x.re && x1.im == x.im)) {
      x = x1;
      return true;
    }
    x = (iter % 10) ? x1 : x - dx * kFrac[std::min(iter / 10, 8)];
  }
  return false;
}

// Roots of the monic real polynomial c[0]·z^n + … + c[n] (c[0] = 1, n = kP): Laguerre from
// z = 0 (smallest remaining root first, so that deflation is stable), deflating a real root or a
// conjugate pair at a time; the upper-half-plane roots get one Newton step on the full
// polynomial. ~3× cheaper than the QR iteration. Returns false (the caller falls back to
// hessenberg_eigenvalues) if Laguerre does not converge or the product of the factors does not
// reproduce c.
bool laguerre_roots(const std::array<double, kP + 1>& c, std::array<double, kP>& wr, std::array<double, kP>& wi) {
  std::array<double, kP + 1> a{};  // ascending order: a[j] multiplies z^j
  for (int j = 0; j <= kP; ++j) a[j] = c[kP - j];
  int m = kP, nr = 0;
  while (m >= 1) {
    if (m == 1) {
      wr[nr] = -a[0] / a[1];
      wi[nr++] = 0.0;
      break;
    }
    if (m == 2) {  // z² − u z − v
      const double u = -a[1] / a[2], v = -a[0] / a[2], disc = u * u + 4.0 * v;
      if (disc < 0.0) {
        wr[nr] = wr[nr + 1] = 0.5 * u;
        wi[nr] = 0.5 * std::sqrt(-disc);
        wi[nr + 1] = -wi[nr];
      } else {  // two real roots, without cancellation
        const double t = 0.5 * (u + std::copysign(std::sqrt(disc), u));
        wr[nr] = t;
        wr[nr + 1] = t != 0.0 ? -v / t : 0.0;
        wi[nr] = wi[nr + 1] = 0.0;
      }
      nr += 2;
      break;
    }
    Cplx x{0.0, 0.0};
    if (!laguerre(a.data(), m, x)) return false;
    if (std::fabs(x.im) <= 2e-12 * std::fabs(x.re) || x.im == 0.0) {  // real root r: divide by z − r
      const double r = x.re;
      double carry = a[m];
      for (int j = m - 1; j >= 0; --j) {
        const double t = a[j];
        a[j] = carry;
        carry = t + r * carry;
      }
      wr[nr] = r;
      wi[nr++] = 0.0;
      m -= 1;
    } else {  // conjugate pair: divide by z² − u z − v with u = 2 Re x, v = −|x|²
      const double u = 2.0 * x.re, v = -norm2(x);
      std::array<double, kP + 1> q{};  // quotient, ascending, degree m − 2
      double b2 = a[m], b1 = a[m - 1] + u * b2;
      q[m - 2] = b2;
      q[m - 3] = b1;
      for (int j = m - 2; j >= 2; --j) {
        const double b0 = a[j] + u * b1 + v * b2;
        q[j - 2] = b0;
        b2 = b1;
        b1 = b0;
      }
      for (int j = 0; j <= m - 2; ++j) a[j] = q[j];
      wr[nr] = wr[nr + 1] = x.re;
      wi[nr] = std::fabs(x.im);
      wi[nr + 1] = -std::fabs(x.im);
      nr += 2;
      m -= 2;
    }
  }
  if (nr != kP) return false;

  for (int i = 0; i < kP; ++i) {  // Newton polish on the full polynomial (removes deflation error)
    if (wi[i] <= 0.0) continue;
    const Cplx z{wr[i], wi[i]};
    Cplx p{c[0], 0.0}, dp{0.0, 0.0};
    for (int k = 1; k <= kP; ++k) {
      dp = dp * z + p;
      p = p * z;
      p.re += c[k];
    }
    if (norm2(dp) == 0.0) continue;
    const Cplx zn = z - p * inverse(dp);
    wr[i] = zn.re;
    wi[i] = zn.im;
  }

  // Safety net: the product of the factors must reproduce the polynomial (backward error).
  std::array<double, kP + 1> prod{};
  prod[0] = 1.0;
  int deg = 0;
  for (int i = 0; i < kP; ++i) {
    if (wi[i] < 0.0) continue;  // the conjugate enters with its partner
    if (wi[i] == 0.0) {         // z − r
      prod[deg + 1] = 0.0;
      for (int k = deg + 1; k >= 1; --k) prod[k] -= wr[i] * prod[k - 1];
      deg += 1;
    } else {  // z² − 2 Re z·z + |z|²
      const double u = 2.0 * wr[i], v = -(wr[i] * wr[i] + wi[i] * wi[i]);
      prod[deg + 1] = prod[deg + 2] = 0.0;
      for (int k = deg + 2; k >= 2; --k) prod[k] += -u * prod[k - 1] - v * prod[k - 2];
      prod[1] -= u * prod[0];
      deg += 2;
    }
  }
  if (deg != kP) return false;
  double scale = 0.0, diff = 0.0;
  for (int k = 0; k <= kP; ++k) {
    scale = std::max(scale, std::fabs(c[k]));
    diff = std::max(diff, std::fabs(prod[k] - c[k]));
  }
  return diff <= 1e-9 * scale;
}

}  // namespace

const FormantF3::Tables& FormantF3::tables() {
  static const Tables t = [] {
    Tables r;
    r.cos.resize(static_cast<size_t>(kResynthBins - 1) * kResynthLen);
    r.sin.resize(r.cos.size());
    for (int k = 1; k < kResynthBins; ++k)
      for (int i = 0; i < kResynthLen; ++i) {
        const int ph = (k * i) % kResampN;  // exact phase reduction before the trig call
        const double a = 2.0 * M_PI * ph / kResampN;
        const size_t at = (static_cast<size_t>(i / kBlock) * (kResynthBins - 1) + (k - 1)) * kBlock + i % kBlock;
        r.cos[at] = static_cast<float>(std::cos(a));
        r.sin[at] = static_cast<float>(std::sin(a));
      }
    return r;
  }();
  return t;
}

FormantF3::FormantF3() : t_(tables()) {}

float FormantF3::operator()(const std::complex<float>* X) {
  constexpr int N = kResynthLen, P = kOrder;

  // §4.5 step 1: band-limited resynthesis at 11 kHz from bins 0…109 of the complex spectrum,
  // float32, k ascending. The phases matter: with the symmetric zero padding of §3 the first
  // ~66 samples are nearly zero. (The 1/256 scale does not change the LPC but is kept.)
  // Blocked over i so that 20 accumulators stay in registers (5 vectors of 4) while k runs;
  // each y_i still sums its terms in ascending k, exactly as the scalar formula. The tables
  // are laid out [block][k][lane].
  alignas(16) float ysum[N];
  const float x0 = X[0].real();
  for (int b = 0; b < N / kBlock; ++b) {
    V4 a0 = {x0, x0, x0, x0}, a1 = a0, a2 = a0, a3 = a0, a4 = a0;
    const float* c = t_.cos.data() + static_cast<size_t>(b) * (kResynthBins - 1) * kBlock;
    const float* s = t_.sin.data() + static_cast<size_t>(b) * (kResynthBins - 1) * kBlock;
    for (int k = 1; k < kResynthBins; ++k, c += kBlock, s += kBlock) {
      const float re = X[k].real(), im = X[k].imag();
      const V4 vr = {re, re, re, re}, vi = {im, im, im, im};
      a0 += vr * load4(c) - vi * load4(s);
      a1 += vr * load4(c + 4) - vi * load4(s + 4);
      a2 += vr * load4(c + 8) - vi * load4(s + 8);
      a3 += vr * load4(c + 12) - vi * load4(s + 12);
      a4 += vr * load4(c + 16) - vi * load4(s + 16);
    }
    float* o = ysum + b * kBlock;
    std::memcpy(o, &a0, sizeof(V4));
    std::memcpy(o + 4, &a1, sizeof(V4));
    std::memcpy(o + 8, &a2, sizeof(V4));
    std::memcpy(o + 12, &a3, sizeof(V4));
    std::memcpy(o + 16, &a4, sizeof(V4));
  }
  // y is stored time-reversed and followed by zeros (y_rev_[219 − i] = y_i, y_rev_[220…] = 0),
  // so that the lags m…m+3 of sample i are contiguous: y_{i−m} = y_rev_[219 − i + m].
  float* yr = y_rev_.data();
  for (int i = 0; i < N; ++i) yr[N - 1 - i] = ysum[i] * (1.0f / 256.0f);

  // §4.5 step 2: autocorrelation (no window) and Levinson–Durbin, both in float32.
  // r_m = Σ_{i=m…219} y_i·y_{i−m}: each lag is one vector lane summed in ascending i, so the
  // result is that of the scalar loop; the padded zeros (i < m) add exact +0 terms.
  V4 r0 = {0.0f, 0.0f, 0.0f, 0.0f}, r1 = r0, r2 = r0;
  for (int i = 0; i < N; ++i) {
    const float yi = yr[N - 1 - i];
    const V4 vy = {yi, yi, yi, yi};
    const float* w = yr + (N - 1 - i);
    r0 += vy * load4(w);
    r1 += vy * load4(w + 4);
    r2 += vy * load4(w + 8);
  }
  std::array<float, P + 1> r{};
  std::memcpy(r.data(), &r0, sizeof(V4));
  std::memcpy(r.data() + 4, &r1, sizeof(V4));
  std::memcpy(r.data() + 8, &r2, sizeof(V4));
  if (!(r[0] > 0.0f) || !std::isfinite(r[0])) return 0.0f;  // silence: no formants

  std::array<float, P + 1> a{}, tmp{};  // A(z) = 1 + Σ a_k z^−k; a[0] unused
  float err = r[0];
  for (int i = 1; i <= P; ++i) {
    float acc = r[i];
    for (int j = 1; j < i; ++j) acc += a[j] * r[i - j];
    const float kr = -acc / err;
    if (!std::isfinite(kr)) break;  // degenerate recursion: keep the lower-order model
    for (int j = 1; j < i; ++j) tmp[j] = a[j] + kr * a[i - j];
    for (int j = 1; j < i; ++j) a[j] = tmp[j];
    a[i] = kr;
    err *= 1.0f - kr * kr;
    if (!(err > 0.0f)) break;  // singular autocorrelation: the model is already exact
  }

  // §4.5 step 3 quirk: openSMILE roots the sign-flipped polynomial z¹¹ − Σ a_k z^(11−k), i.e.
  // the coefficients [1, −a₁, …, −a₁₁], not A(z). Reproduced on purpose: the textbook polynomial
  // moves F3 by ~200–260 Hz and changes H1-A3 on ~30 % of voiced frames. Roots in double.
  std::array<double, P + 1> poly{};
  poly[0] = 1.0;
  for (int k = 1; k <= P; ++k) {
    poly[k] = -static_cast<double>(a[k]);
    if (!std::isfinite(poly[k])) return 0.0f;
  }
  std::array<double, P> zr{}, zi{};
  if (!laguerre_roots(poly, zr, zi)) {
    // Fallback: eigenvalues of the balanced companion matrix (first row −poly[1…11] = a_k,
    // ones on the subdiagonal).
    Hess C{};
    for (int k = 0; k < P; ++k) C[0][k] = -poly[k + 1];
    for (int k = 1; k < P; ++k) C[k][k - 1] = 1.0;
    balance(C);
    if (!hessenberg_eigenvalues(C, zr, zi)) return 0.0f;  // no convergence (not seen in practice)
  }

  // §4.5 step 3: roots with |z| > 1 are reflected to 1/z̄, which keeps arg z and so only changes
  // the bandwidth (not needed here). Keep Im z ≥ 0, f = |arg z|·11000/(2π) in [50, 5450] Hz,
  // sorted ascending; F3 is the third. Real roots give 0 or 5500 Hz and never pass the filter.
  std::array<double, P> f{};
  int nf = 0;
  for (int k = 0; k < P; ++k) {
    if (zi[k] < 0.0) continue;
    const double fk = std::abs(std::atan2(zi[k], zr[k])) * kResampHz / (2.0 * M_PI);
    if (fk >= kFminHz && fk <= kFmaxHz) f[nf++] = fk;
  }
  if (nf < 3) return 0.0f;
  std::sort(f.begin(), f.begin() + nf);
  return static_cast<float>(f[2]);
}

}  // namespace behave::features::detail
