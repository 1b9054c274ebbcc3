#include "voice.hpp"

#include <algorithm>
#include <cmath>

namespace behave::features::detail {

namespace {

constexpr int kRate = 16000;
constexpr int kHop = 160;
constexpr int kFrame60 = 960;
constexpr float kMinShimmerF0 = 40.0f;  // Hz, see ShimmerReader::process

// Σ_{i<n} a[i]·b[i]: eight float partial sums (vectorisable with plain SSE2), combined in
// double. The rounding differs from a sequential double sum by ~1e-7 relative, far below
// anything that moves the correlation peak choice or the 0.5 threshold on the reference data.
inline double dot(const float* a, const float* b, int n) {
  float s[8] = {0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f};
  int i = 0;
  for (; i + 8 <= n; i += 8)
    for (int k = 0; k < 8; ++k) s[k] += a[i + k] * b[i + k];
  double r = 0.0;
  for (; i < n; ++i) r += static_cast<double>(a[i]) * b[i];
  return r + ((static_cast<double>(s[0]) + s[1]) + (static_cast<double>(s[2]) + s[3])) +
         ((static_cast<double>(s[4]) + s[5]) + (static_cast<double>(s[6]) + s[7]));
}

// max − min of x[b, e); 0 if the range is empty.
inline float peak_to_peak(const float* x, std::int64_t b, std::int64_t e) {
  if (e <= b) return 0.0f;
  float lo = x[b], hi = x[b];
  for (std::int64_t i = b + 1; i < e; ++i) {
    lo = std::min(lo, x[i]);
    hi = std::max(hi, x[i]);
  }
  return hi - lo;
}

// Vertex value of the parabola through (−1, ym), (0, y0), (1, yp).
inline double parabola_peak(double ym, double y0, double yp) {
  const double den = ym - 2.0 * y0 + yp;
  if (den == 0.0) return y0;
  const double d = yp - ym;
  return y0 - d * d / (8.0 * den);
}

}  // namespace

std::int64_t ShimmerReader::min_sample_needed() const {
  // §4.2: the next read starts at lastIdx unless the reader re-synchronises to startV.
  const std::int64_t start_v = kHop * next_n_;
  return start_v - last_mis_ == last_idx_ ? last_idx_ : start_v;
}

float ShimmerReader::process(std::int64_t n, float f0_hz, const float* buf,
                             std::int64_t buf_begin, std::int64_t buf_len) {
  if (n != next_n_) return 0.0f;
  // F0 below kMinShimmerF0 never comes from the pitch tracker (its range is 55–1000 Hz); it is
  // treated as unvoiced so that the read range stays bounded (two periods ≤ 960 samples).
  const bool voiced = std::isfinite(f0_hz) && f0_hz >= kMinShimmerF0;
  const std::int64_t start_v = kHop * n;
  const std::int64_t to_read0 = kHop + last_mis_;
  std::int64_t to_read = to_read0;
  std::int64_t t0 = 0, tmin = 0, tmax = 0;
  if (voiced) {
    // §4.2: period search range ±10 % around Tf = 16000/F0, at least two periods read.
    const double tf = static_cast<double>(kRate) / f0_hz;
    // Defensive lower bounds for F0 far above the pitch range (≥ 1 sample per period, at
    // least two lags): they never bind for F0 ≤ 1000 Hz.
    t0 = std::max<std::int64_t>(1, std::llround(tf));
    tmin = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::floor(0.9 * tf)));
    tmax = std::max<std::int64_t>(tmin + 1, static_cast<std::int64_t>(std::ceil(1.1 * tf)));
    to_read = std::max(to_read0, 2 * tmax + 2);
  }
  to_read = std::min(to_read, last_mis_ + kFrame60);
  std::int64_t idx = last_idx_;
  if (start_v - last_mis_ != idx) {
    idx = start_v;
    to_read = std::min<std::int64_t>(to_read, kFrame60);
  }
  if (!voiced) {
    // §4.2: unvoiced frames skip the new audio (without reading it) and clear the state.
    next_n_ = n + 1;
    last_idx_ = idx + to_read0;
    last_mis_ = 0;
    last_shimmer_ = 0.0f;
    return 0.0f;
  }
  if (buf == nullptr || idx < buf_begin || idx + to_read > buf_begin + buf_len) return 0.0f;
  next_n_ = n + 1;

  const float* m = buf + (idx - buf_begin);
  const std::int64_t len = to_read;
  const int nlag = static_cast<int>(tmax - tmin + 1);
  if (nlag > kMaxLags) return 0.0f;  // unreachable for F0 ≥ kMinShimmerF0 (see voice.hpp)
  double* cc = cc_.data();

  std::int64_t s = 0, last_period = 0;
  int n_per = 0;
  double amp_sum = 0.0, amp_diff = 0.0;
  while (s < len - 2 * tmax - 1) {
    // §4.2 step 1: Pearson correlation of m[s, s+L) with m[s+L, s+2L), L = Tmin…Tmax. The
    // window sums move incrementally with L; a zero variance gives 0.
    const float* x = m + s;
    double sa = 0.0, saa = 0.0, sb = 0.0, sbb = 0.0;
    for (std::int64_t i = 0; i < tmin; ++i) {
      const double a = x[i], b = x[tmin + i];
      sa += a;
      saa += a * a;
      sb += b;
      sbb += b * b;
    }
    for (std::int64_t lag = tmin; lag <= tmax; ++lag) {
      if (lag > tmin) {
        const double moved = x[lag - 1];  // leaves the second window, joins the first
        const double in1 = x[2 * lag - 2], in2 = x[2 * lag - 1];
        sa += moved;
        saa += moved * moved;
        sb += in1 + in2 - moved;
        sbb += in1 * in1 + in2 * in2 - moved * moved;
      }
      const int l = static_cast<int>(lag);
      const double inv = 1.0 / static_cast<double>(l);
      const double cov = dot(x, x + l, l) - sa * sb * inv;
      const double va = saa - sa * sa * inv, vb = sbb - sb * sb * inv;
      const double den = va * vb;
      cc[lag - tmin] = den > 0.0 ? cov / std::sqrt(den) : 0.0;
    }
    // Step 2: the highest strict local maximum at offsets 1 … Tmax−Tmin−2 (the last interior
    // offset is not searched, as in openSMILE); the first one wins ties.
    int best = -1;
    for (int o = 1; o <= nlag - 3; ++o) {
      if (cc[o] > cc[o - 1] && cc[o] > cc[o + 1] && (best < 0 || cc[o] > cc[best])) best = o;
    }
    if (best < 0) {
      s += t0;
    } else {
      // Step 3: peak-to-peak amplitudes of the two periods, both ends excluded.
      const std::int64_t pp = tmin + best;
      const float a0 = peak_to_peak(m, s + 1, s + pp - 1);
      const float a1 = peak_to_peak(m, s + pp + 1, s + 2 * pp - 1);
      if (parabola_peak(cc[best - 1], cc[best], cc[best + 1]) > 0.5) {
        ++n_per;
        amp_sum += 0.5 * (static_cast<double>(a0) + a1);
        amp_diff += std::fabs(static_cast<double>(a0) - a1);
      }
      s += pp;
    }
    // Step 4: the next frame resumes at the last period start inside the new audio.
    if (s < to_read0 - 1) last_period = s;
  }
  last_mis_ = to_read0 - last_period;
  last_idx_ = idx + last_period;
  // Output: shimmer capped at 1 (6.0206 dB); without a period the previous value is held.
  if (n_per > 0) last_shimmer_ = amp_sum > 0.0 ? static_cast<float>(std::min(amp_diff / amp_sum, 1.0)) : 0.0f;
  return 20.0f * std::log10(1.0f + last_shimmer_);
}

HarmonicLevels harmonics(float f0_hz, const float* mag, float f3_hz) {
  HarmonicLevels out;
  if (!(f0_hz > 0.0f) || !std::isfinite(f0_hz) || mag == nullptr) return out;  // §4.6: unvoiced → 0
  constexpr int kBins = 513;
  constexpr double kDf = 15.625;
  constexpr int kPartials = 100;
  const double f0 = f0_hz;

  // §4.6 bin(f, s): the first bin ≥ s whose frequency exceeds f, or its left neighbour if that
  // is closer to f.
  auto bin = [](double f, int s) {
    if (!(f < kBins * kDf)) return kBins;  // no bin at or above f: the partial is absent
    // Direct index (truncation = floor for f ≥ 0), then exact correction of any rounding.
    int k = std::max(s, static_cast<int>(f * (1.0 / kDf)) + 1);
    while (k > s && (k - 1) * kDf > f) --k;
    while (static_cast<double>(k) * kDf <= f) ++k;
    if (k > 0 && std::fabs((k - 1) * kDf - f) < std::fabs(k * kDf - f)) --k;
    return k;
  };
  auto is_peak = [mag](int k) { return k >= 1 && k < kBins - 1 && mag[k] > mag[k - 1] && mag[k] > mag[k + 1]; };

  // Vertex magnitude of the parabola through bins b−1, b, b+1 (§4.6 step 3). openSMILE fits
  // it with the abscissae in Hz; the vertex is the same, computed here in double in closed
  // form for equally spaced points (b is a strict maximum, so the curvature is negative).
  auto vertex = [mag](int b, double& fhat) {
    const double y1 = mag[b - 1], y2 = mag[b], y3 = mag[b + 1];
    const double curv = y1 - 2.0 * y2 + y3, slope = y3 - y1;
    fhat = (b - 0.5 * slope / curv) * kDf;
    return y2 - slope * slope / (8.0 * curv);
  };

  // H1-A3 looks only at partials with f̂ in [0.8·F3, 1.2·F3]. A partial's peak lies within its
  // search range [bin((i+½)·F0), bin((i+1½)·F0)], so f̂_i ≤ (i+1½)·F0 + 2 bins and
  // f̂_i ≥ (lo_i − 1) bins: partials far below the window need no peak search (only the bin
  // chain `last`, and the same-bin test of the partial after them), and the loop ends above it.
  const double f3 = f3_hz > 0.0f && std::isfinite(f3_hz) ? f3_hz : 0.0;
  const double f3_lo = 0.8 * f3, f3_hi = 1.2 * f3;

  const int first = bin(0.5 * f0, 1);
  int last = first;
  int prev_peak = -1;
  double raw0 = 0.0;  // raw magnitude A_{b0} of partial 0's bin
  int b1 = -1, b2 = -1;  // peak bins of partials 1 and 2 (−1: none)
  bool same1 = false, same2 = false;
  int best_b = -1;  // bin of h*: the largest raw magnitude with f̂ in the window
  bool best_is_0 = false;
  double best_raw = 0.0;
  for (int i = 0; i < kPartials; ++i) {
    if (i > 2 && f3 <= 0.0) break;
    const int c = bin((i + 1) * f0, last);
    if (c >= kBins) break;  // this and every later partial is absent
    if (i > 2 && (i + 2.5) * f0 + 2.0 * kDf < f3_lo) {
      last = c;
      prev_peak = -1;  // neither this partial nor the next can reach the window
      continue;
    }
    const int lo = bin((i + 0.5) * f0, last);
    if (i > 2 && (lo - 2) * kDf > f3_hi) break;
    last = c;
    // If c is not a strict local maximum, search outwards, one bin right then one bin left,
    // within [lo, hi].
    int b = -1;
    if (is_peak(c)) {
      b = c;
    } else {
      const int hi = bin((i + 1.5) * f0, c);
      for (int d = 1; c + d <= hi || c - d >= lo; ++d) {
        if (c + d <= hi && is_peak(c + d)) { b = c + d; break; }
        if (c - d >= lo && is_peak(c - d)) { b = c - d; break; }
      }
    }
    const bool found = b >= first && b < kBins - 1;
    // Same bin as the previous partial: sentinel level −201, magnitudes 0.
    const bool same = found && i > 0 && b == prev_peak;
    prev_peak = b;
    const double raw = found && !same ? mag[b] : 0.0;
    if (i == 0) raw0 = raw;
    if (i == 1) { b1 = found ? b : -1; same1 = same; }
    if (i == 2) { b2 = found ? b : -1; same2 = same; }
    if (f3 > 0.0 && raw > best_raw) {  // strict: the first of equal magnitudes wins
      double fhat;
      vertex(b, fhat);
      if (fhat >= f3_lo && fhat <= f3_hi) {
        best_b = b;
        best_is_0 = i == 0;
        best_raw = raw;
      }
    }
  }

  // Levels relative to the RAW magnitude of partial 0's bin: −200 for a missing partial (and
  // as floor), −201 for a partial on its predecessor's bin; partial 0 itself is 0 dB. A frame
  // without a peak for partial 0 (raw0 = 0, never seen on the reference data) gives −200.
  auto level = [&](int b, bool same) {
    if (same) return -201.0;
    if (b < 0 || !(raw0 > 0.0)) return -200.0;
    double fhat;
    const double hat = vertex(b, fhat);
    if (!(hat > 0.0)) return -200.0;
    return std::max(-200.0, 20.0 * std::log10(hat / raw0));
  };
  auto clip = [](double v) { return static_cast<float>(std::clamp(v, -201.0, 201.0)); };
  const double l1 = level(b1, same1);
  const double l2 = level(b2, same2);
  // No partial in the window (including F3 = 0): L_h* counts as 201.
  const double lh = best_b < 0 ? 201.0 : (best_is_0 ? 0.0 : level(best_b, false));
  out.h1h2 = clip(l1 - l2);
  out.h1a3 = clip(l1 - lh);
  return out;
}

}  // namespace behave::features::detail
