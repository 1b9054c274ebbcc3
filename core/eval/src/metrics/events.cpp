// §4.6 blinks and §4.7 AU activation (events.hpp).
#include "behave/core/metrics/events.hpp"

#include "detail.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <iterator>
#include <string>
#include <vector>

namespace behave::core::metrics {

using namespace detail;

// ---- §4.6 Blinks -------------------------------------------------------------------------------------

namespace {

struct Run {
  std::size_t onset, length;
};

// Active runs of channel c (valid frames with value > threshold), broken by invalid frames.
std::vector<Run> active_runs(const Sequence& s, std::size_t c, double threshold) {
  std::vector<Run> runs;
  std::size_t t = 0;
  const std::size_t n = s.y.size();
  while (t < n) {
    if (s.is_valid(t) && s.y[t][c] > threshold) {
      const std::size_t b = t;
      while (t < n && s.is_valid(t) && s.y[t][c] > threshold) ++t;
      runs.push_back({b, t - b});
    } else {
      ++t;
    }
  }
  return runs;
}

}  // namespace

BlinkReport blink_stats(const std::vector<Sequence>& seqs, double threshold, int min_frames) {
  check_sequences(seqs, "blink_stats");
  if (!std::isfinite(threshold)) fail("blink_stats: threshold is not finite");
  if (min_frames < 1) fail("blink_stats: min_frames = " + std::to_string(min_frames) + ", must be >= 1");
  const std::size_t nv = count_valid(seqs);
  if (nv == 0) fail("blink_stats: the set has no valid frame");
  BlinkReport rep;
  for (BlinkStats* st : {&rep.all, &rep.min_duration}) {
    const std::size_t min_len = st == &rep.all ? 1 : static_cast<std::size_t>(min_frames);
    for (const Sequence& s : seqs) {
      std::vector<std::size_t> invalid_before(s.y.size() + 1, 0);  // invalid frames in [0, t)
      for (std::size_t t = 0; t < s.y.size(); ++t) invalid_before[t + 1] = invalid_before[t] + !s.is_valid(t);
      bool have_prev = false;
      std::size_t prev_onset = 0;
      for (const Run& r : active_runs(s, kAu45, threshold)) {
        if (r.length < min_len) continue;
        st->durations_s.push_back(static_cast<double>(r.length) / kFps);
        if (have_prev && invalid_before[r.onset] == invalid_before[prev_onset])
          st->intervals_s.push_back(static_cast<double>(r.onset - prev_onset) / kFps);
        have_prev = true;
        prev_onset = r.onset;
      }
    }
    st->count = st->durations_s.size();
    st->valid_minutes = static_cast<double>(nv) / kFps / 60.0;
    st->rate_per_min = static_cast<double>(st->count) / st->valid_minutes;
    st->durations = summarise(st->durations_s);
    st->intervals = summarise(st->intervals_s);
  }
  return rep;
}

double wasserstein1(const std::vector<double>& a_in, const std::vector<double>& b_in) {
  if (a_in.empty() || b_in.empty())
    fail(std::string("wasserstein1: sample ") + (a_in.empty() ? "a" : "b") + " is empty");
  check_finite_vector(a_in, "wasserstein1", "a");
  check_finite_vector(b_in, "wasserstein1", "b");
  std::vector<double> a = a_in, b = b_in, all;
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  all.reserve(a.size() + b.size());
  std::merge(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(all));
  // scipy: Σ |F_a(x_i) − F_b(x_i)|·(x_{i+1} − x_i), F the right-continuous empirical CDFs.
  double w = 0;
  std::size_t ia = 0, ib = 0;
  for (std::size_t i = 0; i + 1 < all.size(); ++i) {
    while (ia < a.size() && a[ia] <= all[i]) ++ia;
    while (ib < b.size() && b[ib] <= all[i]) ++ib;
    const double fa = static_cast<double>(ia) / static_cast<double>(a.size());
    const double fb = static_cast<double>(ib) / static_cast<double>(b.size());
    w += std::abs(fa - fb) * (all[i + 1] - all[i]);
  }
  return w;
}

// ---- §4.7 AU activation -------------------------------------------------------------------------------

AuStats au_activation(const std::vector<Sequence>& seqs, double threshold) {
  check_sequences(seqs, "au_activation");
  if (!std::isfinite(threshold)) fail("au_activation: threshold is not finite");
  const std::size_t nv = count_valid(seqs);
  if (nv == 0) fail("au_activation: the set has no valid frame");
  AuStats out;
  out.n_frames = nv;
  out.cooccurrence.assign(kNumAu * kNumAu, 0.0);
  std::array<double, kNumAu> active{}, active_sum{}, sum{};
  out.n_events.fill(0);
  std::array<bool, kNumAu> on{};
  for (const Sequence& s : seqs) {
    for (std::size_t k = 0; k < kNumAu; ++k) out.n_events[k] += active_runs(s, kAu01 + k, threshold).size();
    for (std::size_t t = 0; t < s.y.size(); ++t) {
      if (!s.is_valid(t)) continue;
      for (std::size_t k = 0; k < kNumAu; ++k) {
        const double v = s.y[t][kAu01 + k];
        on[k] = v > threshold;
        sum[k] += v;
        if (on[k]) {
          active[k] += 1;
          active_sum[k] += v;
        }
      }
      for (std::size_t i = 0; i < kNumAu; ++i)
        if (on[i])
          for (std::size_t j = 0; j < kNumAu; ++j)
            if (on[j]) out.cooccurrence[i * kNumAu + j] += 1;
    }
  }
  const double n = static_cast<double>(nv);
  for (double& c : out.cooccurrence) c /= n;
  for (std::size_t k = 0; k < kNumAu; ++k) {
    out.activation_rate[k] = active[k] / n;
    out.mean_event_s[k] = out.n_events[k] ? active[k] / static_cast<double>(out.n_events[k]) / kFps : kNaN;
    out.mean_active_intensity[k] = active[k] > 0 ? active_sum[k] / active[k] : kNaN;
    out.mean[k] = sum[k] / n;
  }
  std::array<double, kNumAu> ss{};
  for (const Sequence& s : seqs)
    for (std::size_t t = 0; t < s.y.size(); ++t)
      if (s.is_valid(t))
        for (std::size_t k = 0; k < kNumAu; ++k) {
          const double dv = s.y[t][kAu01 + k] - out.mean[k];
          ss[k] += dv * dv;
        }
  for (std::size_t k = 0; k < kNumAu; ++k) out.std[k] = std::sqrt(ss[k] / n);
  return out;
}

double frobenius(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) fail("frobenius: sizes differ (" + sz(a.size()) + " vs " + sz(b.size()) + ")");
  check_finite_vector(a, "frobenius", "a");
  check_finite_vector(b, "frobenius", "b");
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += (a[i] - b[i]) * (a[i] - b[i]);
  return std::sqrt(s);
}

}  // namespace behave::core::metrics
