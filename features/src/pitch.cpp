#include "pitch.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace behave::features::detail {

namespace {

constexpr int kN = ShsPitch::kPoints;  // 513
constexpr int kPad = ShsPitch::kPad;   // 520
constexpr double kBinHz = 15.625;      // 16000 / 1024
constexpr double kFminHz = 25.0;       // octave scale 25–8000 Hz (§4.1 step 1)
constexpr double kFmaxHz = 8000.0;
constexpr int kHarmonics = 15;         // §4.1 step 2
constexpr double kCompression = 0.85;
constexpr float kMinF0 = 55.0f, kMaxF0 = 1000.0f;

// The spline's tridiagonal sweeps are first-order linear recurrences; they run as kSegs
// independent segments of kSegLen (instruction-level parallelism) and are then corrected with
// the tabulated homogeneous solutions. Same result as one sweep up to double rounding.
constexpr int kSegs = 8;
constexpr int kSegLen = 64;  // kSegs·kSegLen = 512 = kN − 1
static_assert(kSegs * kSegLen == kN - 1);

// Viterbi weights (§4.1 step 3), including the quirk wTvvd = wTvv = 10 (the weight setter
// copies wTvv into wTvvd; the configured 5 is never used).
constexpr double kVoicingThr = 0.7;
constexpr double kWLocal = 2.0, kWTvv = 10.0, kWTvvd = 10.0, kWTvuv = 10.0, kWThr = 4.0,
                 kWRange = 1.0;
constexpr double kCostUU = 1.0;      // quirk: the U→U test never fires, default cost 1.0
constexpr double kCostEmpty = 999.0;

// Constant tables of step 1 (spline, axis, weighting) and step 2 (harmonic offsets, gains).
struct Tables {
  // Spline knots u_k = log2(15.625·k), u_0 = 2u_1 − u_2 (§4.1 step 1.3); natural cubic spline
  // (y2_0 = y2_512 = 0) with the classic tridiagonal sweep
  //   sig_i = (u_i − u_{i−1})/(u_{i+1} − u_{i−1}), p_i = sig_i·g_{i−1} + 2, g_i = (sig_i − 1)/p_i,
  //   w_i = (6·Δslope_i/(u_{i+1} − u_{i−1}) − sig_i·w_{i−1})/p_i,  y2_k = g_k·y2_{k+1} + w_k,
  // in which only Δslope_i depends on the data.
  std::array<double, kPad> inv_du{};  // 1/(u_{k+1} − u_k), k < 512
  std::array<double, kPad> fw_a{};    // 6/((u_{i+1} − u_{i−1})·p_i), 0 < i < 512
  std::array<double, kPad> fw_b{};    // sig_i/p_i
  std::array<double, kPad> fw_h{};    // Π (−fw_b) from the start of i's segment to i
  std::array<double, kPad> bw_g{};    // g_k
  std::array<double, kPad> bw_h{};    // Π g from k to the end of k's segment
  // Evaluation at v_j: s(v_j) = a·b[lo] + b·b[lo+1] + c·y2[lo] + d·y2[lo+1], then the
  // auditory weighting (§4.1 step 1.4).
  struct Eval {
    double a, b, c, d, weight;
    int lo;
  };
  std::array<Eval, kN> ev{};
  std::array<double, kPad> v{};  // log2 axis v_j = log2 25 + j·(log2 8000 − log2 25)/512
  std::array<int, kHarmonics> offset{};    // d_h = ⌊ppo·log2 h⌋
  std::array<float, kHarmonics> gain{};    // 0.85^(h−1)
  std::array<int, kHarmonics> shs_len{};   // 513 − d_h rounded up to a multiple of 8

  Tables() {
    std::array<double, kN> u{};
    for (int k = 1; k < kN; ++k) u[k] = std::log2(kBinHz * k);
    u[0] = 2.0 * u[1] - u[2];
    for (int k = 0; k + 1 < kN; ++k) inv_du[k] = 1.0 / (u[k + 1] - u[k]);

    for (int i = 1; i + 1 < kN; ++i) {
      const double sig = (u[i] - u[i - 1]) / (u[i + 1] - u[i - 1]);
      const double p = sig * bw_g[i - 1] + 2.0;
      bw_g[i] = (sig - 1.0) / p;
      fw_a[i] = 6.0 / ((u[i + 1] - u[i - 1]) * p);
      fw_b[i] = sig / p;
    }
    for (int s = 0; s < kSegs; ++s) {
      double h = 1.0;
      for (int i = 1 + s * kSegLen; i < 1 + (s + 1) * kSegLen; ++i) fw_h[i] = h *= -fw_b[i];
      h = 1.0;
      for (int k = (s + 1) * kSegLen - 1; k >= s * kSegLen; --k) bw_h[k] = h *= bw_g[k];
    }

    // Points per octave: openSMILE divides 513 (not 512) by log2(fmax/fmin).
    const double lo = std::log2(kFminHz), hi = std::log2(kFmaxHz);
    const double ppo = kN / (hi - lo);
    for (int j = 0; j < kN; ++j) {
      const double x = lo + j * (hi - lo) / (kN - 1);
      v[j] = x;
      int klo = 0, khi = kN - 1;  // bisection as in the classic splint
      while (khi - klo > 1) {
        const int k = (khi + klo) >> 1;
        if (u[k] > x) khi = k; else klo = k;
      }
      const double h = u[khi] - u[klo];
      const double a = (u[khi] - x) / h, b = (x - u[klo]) / h;
      // Weighting ½ + atan(3·(j+1−c)/ppo)/π with c = ppo·log2(65/50) − 1.
      const double c = ppo * std::log2(65.0 / 50.0) - 1.0;
      ev[j] = Eval{a, b, (a * a * a - a) * (h * h) / 6.0, (b * b * b - b) * (h * h) / 6.0,
                   0.5 + std::atan(3.0 * (j + 1 - c) / ppo) / std::numbers::pi, klo};
    }

    double g = 1.0;
    for (int h = 1; h <= kHarmonics; ++h, g *= kCompression) {
      offset[h - 1] = static_cast<int>(std::floor(ppo * std::log2(h)));
      gain[h - 1] = static_cast<float>(g);
      shs_len[h - 1] = std::min(kPad, (kN - offset[h - 1] + 7) / 8 * 8);
    }
  }
};

const Tables& tables() {
  static const Tables t;
  return t;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// ShsPitch

ShsPitch::ShsPitch() {
  static_assert(kTail >= 240, "the zero tail must cover the largest harmonic offset d_15");
  (void)tables();  // build the shared tables now, not on the first frame
}

void ShsPitch::log_spectrum(const float* mag) {
  const Tables& t = tables();

  // 1.1 Peak enhancement (§4.1 step 1.1). Local maxima of the raw spectrum: bin 0 if A_0 > A_1,
  // k = 1…511 if A_k > A_{k−1} and A_k ≥ A_{k+1}, bin 512 if A_512 > A_511. Between consecutive
  // maxima p < q the bins p+3 … q−3 are zeroed, i.e. every bin strictly between the first and
  // the last maximum with no maximum within ±2. Quirk: with exactly one maximum, bins 3… are
  // zeroed wherever that maximum is.
  a_[0] = 0.0f;
  std::copy(mag, mag + kN, a_.begin() + 1);
  m_[2] = a_[1] > a_[2];
  for (int k = 1; k < kN - 1; ++k) m_[k + 2] = int{a_[k + 1] > a_[k]} & int{a_[k + 1] >= a_[k + 2]};
  m_[kN + 1] = a_[kN] > a_[kN - 1];
  int first = 0, last = kN - 1;
  while (first < kN && !m_[first + 2]) ++first;
  while (last > first && !m_[last + 2]) --last;
  if (first < kN && first == last) {
    std::fill(a_.begin() + 1 + 3, a_.begin() + 1 + kN, 0.0f);
  } else if (first < last) {
    for (int k = first + 3; k <= last - 3; ++k) {
      const int near = m_[k] | m_[k + 1] | m_[k + 2] | m_[k + 3] | m_[k + 4];
      a_[k + 1] = near ? a_[k + 1] : 0.0f;
    }
  }

  // 1.2 Smoothing (1 2 1)/4 of the enhanced values, a_{−1} = 0 (a_[0]); A_512 is unchanged.
  for (int k = 0; k < kN - 1; ++k) b_[k] = (a_[k] + 2.0f * a_[k + 1] + a_[k + 2]) / 4.0f;
  b_[kN - 1] = a_[kN];

  // 1.3 Natural cubic spline through (u_k, b_k) in double. Forward sweep, segment-parallel:
  // y2_ first holds the slopes; w_ holds fw_a·Δslope, then the particular solutions, then the
  // corrected values.
  for (int k = 0; k < kPad; ++k) bd_[k] = b_[k];
  for (int k = 0; k < kPad - 1; ++k) y2_[k] = (bd_[k + 1] - bd_[k]) * t.inv_du[k];
  w_[0] = 0.0;
  for (int i = 1; i < kPad - 1; ++i) w_[i] = t.fw_a[i] * (y2_[i] - y2_[i - 1]);
  {
    std::array<double, kSegs> prev{};
    for (int n = 0; n < kSegLen; ++n)
      for (int s = 0; s < kSegs; ++s) {
        const int i = 1 + s * kSegLen + n;
        prev[s] = w_[i] - t.fw_b[i] * prev[s];
        w_[i] = prev[s];
      }
    double carry = 0.0;  // true w at the end of the previous segment (w_0 = 0)
    for (int s = 1; s < kSegs; ++s) {
      const int end_prev = s * kSegLen;
      carry = w_[end_prev] + t.fw_h[end_prev] * carry;
      prev[s] = carry;
    }
    for (int s = 1; s < kSegs; ++s)
      for (int i = 1 + s * kSegLen; i < 1 + (s + 1) * kSegLen; ++i) w_[i] += t.fw_h[i] * prev[s];
  }
  // Back substitution, segment-parallel; y2_512 = 0 (natural end).
  {
    std::array<double, kSegs> next{};
    for (int n = 0; n < kSegLen; ++n)
      for (int s = 0; s < kSegs; ++s) {
        const int k = (s + 1) * kSegLen - 1 - n;
        next[s] = t.bw_g[k] * next[s] + w_[k];
        y2_[k] = next[s];
      }
    y2_[kN - 1] = 0.0;
    double carry = 0.0;  // true y2 at the start of the following segment
    for (int s = kSegs - 2; s >= 0; --s) {
      const int start_next = (s + 1) * kSegLen;
      carry = y2_[start_next] + t.bw_h[start_next] * carry;
      next[s] = carry;
    }
    for (int s = 0; s < kSegs - 1; ++s)
      for (int k = s * kSegLen; k < (s + 1) * kSegLen; ++k) y2_[k] += t.bw_h[k] * next[s];
  }

  // 1.4 Evaluation at v_j (float result) and auditory weighting where the value is positive.
  for (int j = 0; j < kN; ++j) {
    const Tables::Eval& e = t.ev[j];
    const int l = e.lo;
    const float s = static_cast<float>(e.a * bd_[l] + e.b * bd_[l + 1] + e.c * y2_[l] +
                                       e.d * y2_[l + 1]);
    y_[j] = s > 0.0f ? static_cast<float>(s * e.weight) : 0.0f;
  }
}

PitchCandidates ShsPitch::shs() {
  const Tables& t = tables();

  // 2.1 Summation (float): S_j = (1/15)·Σ_h 0.85^(h−1)·y_{j+d_h}, harmonics added in order;
  // the zero tail of y_ stands for the omitted terms past j = 512. S_j ≥ 0 since y_j ≥ 0.
  for (int j = 0; j < kPad; ++j) s_[j] = y_[j];
  for (int h = 1; h < kHarmonics; ++h) {
    const float g = t.gain[h];
    const int d = t.offset[h];
    const int len = t.shs_len[h];  // y_ is 0 from j + d = 513 on; adding g·0 changes nothing
    for (int j = 0; j < len; ++j) s_[j] += g * y_[j + d];
  }
  std::array<float, 8> acc{};
  for (int j = 0; j < kPad; j += 8)
    for (int l = 0; l < 8; ++l) {
      s_[j + l] = std::max(s_[j + l] / static_cast<float>(kHarmonics), 0.0f);
      acc[l] += s_[j + l];  // s_ is 0 past j = 512
    }
  double sum = 0.0;
  for (float x : acc) sum += x;
  const double mean = sum / kN;

  // 2.2 Candidates: the 6 largest strict local maxima, descending; ties keep the earlier peak.
  // The maxima are first listed without branches (their pattern is unpredictable).
  for (int j = 1; j < kPad - 1; ++j) pk_[j] = int{s_[j] > s_[j - 1]} & int{s_[j] > s_[j + 1]};
  int npk = 0;
  for (int j = 1; j < kN - 1; ++j) {
    const int is_peak = pk_[j];
    pk_[npk] = j;  // npk ≤ j − 1: overwrites only flags already read
    npk += is_peak;
  }
  std::array<int, kPitchCandidates> idx{};
  int n = 0;
  for (int q = 0; q < npk; ++q) {
    const int j = pk_[q];
    const float sj = s_[j];
    if (n == kPitchCandidates && !(sj > s_[idx[n - 1]])) continue;
    int pos = n < kPitchCandidates ? n++ : n - 1;
    while (pos > 0 && sj > s_[idx[pos - 1]]) {
      idx[pos] = idx[pos - 1];
      --pos;
    }
    idx[pos] = j;
  }

  // 2.3 Parabola through the three points (abscissae v) → vertex (v*, S*), F = 2^v*,
  // voicing p = 1 − mean(S)/S*; 2.4 range filter [55, 1000] Hz, survivors moved up,
  // the best-scoring one swapped to the front. The vertex is computed in double: the
  // absolute-abscissa fit cancels badly in float (tested: gross errors against the reference).
  // Whether the best one is swapped or rotated to the front never changed an output on the
  // reference files (the case occurs ~40 times).
  PitchCandidates out;
  int m = 0;
  for (int c = 0; c < n; ++c) {
    const int j = idx[c];
    const double x1 = t.v[j - 1], x2 = t.v[j], x3 = t.v[j + 1];
    const double y1 = s_[j - 1], y2 = s_[j], y3 = s_[j + 1];
    const double den = (x1 - x2) * (x1 - x3) * (x2 - x3);
    const double qa = (x3 * (y2 - y1) + x2 * (y1 - y3) + x1 * (y3 - y2)) / den;
    const double qb = (x3 * x3 * (y1 - y2) + x2 * x2 * (y3 - y1) + x1 * x1 * (y2 - y3)) / den;
    const double qc =
        (x2 * x3 * (x2 - x3) * y1 + x3 * x1 * (x3 - x1) * y2 + x1 * x2 * (x1 - x2) * y3) / den;
    double xv = x2, yv = y2;
    if (qa != 0.0) {
      xv = -qb / (2.0 * qa);
      yv = qc - qb * qb / (4.0 * qa);
    }
    const float f = static_cast<float>(std::exp2(xv));
    const float p = (yv > mean && yv > 0.0) ? static_cast<float>(1.0 - mean / yv) : 0.0f;
    if (f < kMinF0 || f > kMaxF0) continue;
    out.f[m] = f;
    out.p[m] = p;
    ++m;
  }
  int best = 0;
  for (int c = 1; c < m; ++c)
    if (out.p[c] > out.p[best]) best = c;
  if (best != 0) {
    std::swap(out.f[0], out.f[best]);
    std::swap(out.p[0], out.p[best]);
  }
  return out;
}

PitchCandidates ShsPitch::operator()(const float* mag) {
  log_spectrum(mag);
  return shs();
}

// ---------------------------------------------------------------------------------------------
// PitchViterbi

PitchViterbi::PitchViterbi(int buffer_len)
    : buffer_len_(std::max(buffer_len, 1)),
      cap_(2 * static_cast<std::int64_t>(buffer_len_) + 2),
      ring_(static_cast<std::size_t>(cap_)) {}

void PitchViterbi::grow() {
  std::vector<Frame> bigger(static_cast<std::size_t>(2 * cap_));
  for (std::int64_t t = popped_; t < pushed_; ++t)
    bigger[static_cast<std::size_t>(t % (2 * cap_))] = at(t);
  ring_.swap(bigger);
  cap_ *= 2;
}

int PitchViterbi::best_state() const {
  int b = 0;
  for (int i = 1; i < kStates; ++i)
    if (cost_[i] < cost_[b]) b = i;
  return b;
}

// Decide frames [first, t] along the path that is in `state` at frame t.
void PitchViterbi::decide_from(std::int64_t t, int state, std::int64_t first) {
  for (;; --t) {
    Frame& fr = at(t);
    fr.f0 = state < kU ? fr.f[state] : 0.0f;
    if (t == first) break;
    state = fr.back[state];
  }
}

void PitchViterbi::push(const PitchCandidates& c) {
  if (pushed_ - popped_ >= cap_) grow();
  const std::int64_t t = pushed_++;
  Frame& fr = at(t);
  fr.f = c.f;

  // Local costs (§4.1 step 3): 2·(−ln p′ + 4·[p′ < 0.7]) + g(f) with p′ = clamp(p, 0.01, 1);
  // U costs 8 if any slot has p ≥ 0.7, else 0.
  std::array<double, kStates> local{};
  bool any_voiced = false;
  for (int i = 0; i < kPitchCandidates; ++i) {
    const double p = std::clamp(static_cast<double>(c.p[i]), 0.01, 1.0);
    const double f = c.f[i];
    double g;
    if (f <= 0.0) g = 2.0;
    else if (f < 100.0) g = 1.0 - f / 100.0;
    else if (f < 350.0) g = 0.0;
    else if (f < 600.0) g = (f - 350.0) / 250.0;
    else g = 1.2;
    local[i] = kWLocal * (-std::log(p) + kWThr * (p < kVoicingThr ? 1.0 : 0.0)) + kWRange * g;
    if (c.p[i] >= kVoicingThr) any_voiced = true;
  }
  local[kU] = any_voiced ? kWLocal * kWThr : 0.0;

  if (t == 0) {
    cost_ = local;  // the first frame has local costs only
    fr.back.fill(0);
  } else {
    const Frame& pf = at(t - 1);
    std::array<double, kStates> next{};
    // Current state i outer, previous state j inner: this order drives the global lastChange
    // (quirk, §4.1 step 3), which every evaluated transition overwrites.
    for (int i = 0; i < kStates; ++i) {
      double best = 0.0;
      int arg = 0;
      for (int j = 0; j < kStates; ++j) {
        double tc;
        if (i < kU && j < kU) {
          // Voiced → voiced: 999 with an empty slot (lastChange untouched), else the
          // log-frequency change plus its change against the global lastChange (wTvvd = 10).
          const float fi = c.f[i], fj = pf.f[j];
          if (fi == 0.0f || fj == 0.0f) {
            tc = kCostEmpty;
          } else {
            const double r = std::log(static_cast<double>(fi) / fj);
            tc = kWTvv * std::fabs(r) + kWTvvd * std::fabs(r - last_change_);
            last_change_ = r;
          }
        } else if (i < kU || j < kU) {
          tc = kWTvuv;  // voiced ↔ unvoiced
          last_change_ = 0.0;
        } else {
          tc = kCostUU;  // quirk: 1.0, not wTuu = 0 (§4.1 step 3)
        }
        const double d = tc + cost_[j];
        if (j == 0 || d < best) {  // strict <: the first minimum wins
          best = d;
          arg = j;
        }
      }
      next[i] = best + local[i];
      fr.back[i] = static_cast<std::int8_t>(arg);
    }
    cost_ = next;
  }

  // Decide every frame up to the latest one where the paths of all current states agree.
  std::array<int, kStates> cur;
  for (int i = 0; i < kStates; ++i) cur[i] = i;
  for (std::int64_t tau = t; tau > decided_; --tau) {
    const Frame& f = at(tau);
    bool same = true;
    for (int i = 0; i < kStates; ++i) {
      cur[i] = f.back[cur[i]];
      same = same && cur[i] == cur[0];
    }
    if (same) {
      decide_from(tau - 1, cur[0], decided_);
      decided_ = tau;
      break;
    }
  }
  // Forced decision of the oldest frame when the buffer is full.
  if (pushed_ - decided_ >= buffer_len_) {
    int s = best_state();
    for (std::int64_t tau = t; tau > decided_; --tau) s = at(tau).back[s];
    decide_from(decided_, s, decided_);
    ++decided_;
  }
}

void PitchViterbi::flush() {
  if (pushed_ == decided_) return;
  decide_from(pushed_ - 1, best_state(), decided_);
  decided_ = pushed_;
}

bool PitchViterbi::pop(float& f0_hz) {
  if (popped_ >= decided_) return false;
  f0_hz = at(popped_).f0;
  ++popped_;
  return true;
}

int PitchViterbi::undecided() const { return static_cast<int>(pushed_ - decided_); }

}  // namespace behave::features::detail
