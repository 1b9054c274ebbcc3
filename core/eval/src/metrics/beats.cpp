// §4.4 beat alignment (beats.hpp): scipy's peak rules, beat extraction and the alignment score.
#include "behave/core/metrics/beats.hpp"

#include "detail.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

namespace behave::core::metrics {

using namespace detail;

// ---- §4.4 Beat alignment -----------------------------------------------------------------------

std::vector<double> peak_prominences(const std::vector<double>& x, const std::vector<int>& peaks) {
  std::vector<double> out(peaks.size());
  const int n = static_cast<int>(x.size());
  for (std::size_t p = 0; p < peaks.size(); ++p) {
    const int pk = peaks[p];
    if (pk < 0 || pk >= n)
      fail("peak_prominences: peak " + std::to_string(pk) + " outside [0, " + std::to_string(n) + ")");
    double left_min = x[pk], right_min = x[pk];
    for (int i = pk; i >= 0 && x[i] <= x[pk]; --i) left_min = std::min(left_min, x[i]);
    for (int i = pk; i < n && x[i] <= x[pk]; ++i) right_min = std::min(right_min, x[i]);
    out[p] = x[pk] - std::max(left_min, right_min);
  }
  return out;
}

std::vector<int> find_peaks(const std::vector<double>& x, double min_prominence, int min_distance_frames) {
  if (min_distance_frames < 1)
    fail("find_peaks: min_distance_frames = " + std::to_string(min_distance_frames) + ", must be >= 1");
  if (!(min_prominence >= 0 && std::isfinite(min_prominence)))
    fail("find_peaks: min_prominence = " + num(min_prominence) + ", must be finite and >= 0");
  check_finite_vector(x, "find_peaks", "x");
  // scipy's _local_maxima_1d.
  std::vector<int> peaks;
  const int n = static_cast<int>(x.size());
  for (int i = 1; i < n - 1; ++i) {
    if (x[i - 1] < x[i]) {
      int ahead = i + 1;
      while (ahead < n - 1 && x[ahead] == x[i]) ++ahead;
      if (x[ahead] < x[i]) {
        peaks.push_back((i + ahead - 1) / 2);
        i = ahead;
      }
    }
  }
  // scipy's _select_by_peak_distance: highest first (stable argsort, walked from the end).
  std::vector<std::size_t> order(peaks.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return x[peaks[a]] < x[peaks[b]]; });
  std::vector<char> keep(peaks.size(), 1);
  for (std::size_t r = order.size(); r-- > 0;) {
    const std::size_t j = order[r];
    if (!keep[j]) continue;
    for (std::size_t k = j; k-- > 0 && peaks[j] - peaks[k] < min_distance_frames;) keep[k] = 0;
    for (std::size_t k = j + 1; k < peaks.size() && peaks[k] - peaks[j] < min_distance_frames; ++k) keep[k] = 0;
  }
  std::vector<int> kept;
  for (std::size_t i = 0; i < peaks.size(); ++i)
    if (keep[i]) kept.push_back(peaks[i]);
  const std::vector<double> prom = peak_prominences(x, kept);
  std::vector<int> out;
  for (std::size_t i = 0; i < kept.size(); ++i)
    if (prom[i] >= min_prominence) out.push_back(kept[i]);
  return out;
}

std::vector<double> loudness_beats(const std::vector<float>& loudness, double rel_prominence, int min_distance_frames) {
  if (loudness.empty()) fail("loudness_beats: loudness is empty");
  if (!(rel_prominence >= 0 && std::isfinite(rel_prominence)))
    fail("loudness_beats: rel_prominence = " + num(rel_prominence) + ", must be finite and >= 0");
  std::vector<double> x(loudness.begin(), loudness.end());
  check_finite_vector(x, "loudness_beats", "loudness");
  const std::vector<int> pk = find_peaks(x, rel_prominence * std_population(x), min_distance_frames);
  std::vector<double> t;
  for (int i : pk) t.push_back(i / kFps);
  return t;
}

std::vector<double> motion_beats_head(const Sequence& seq, int half_window) {
  if (half_window < 1) fail("motion_beats_head: half_window = " + std::to_string(half_window) + ", must be >= 1");
  check_sequence(seq, 0, "motion_beats_head");
  const ChannelRange hr = group_channels(Group::head);
  std::vector<double> beats;
  const std::size_t hw = static_cast<std::size_t>(half_window);
  for (const auto& [b, e] : valid_runs(seq)) {
    if (e - b < 3) continue;
    // omega[i] is the speed at frame b + 1 + i.
    std::vector<double> omega;
    for (std::size_t t = b + 1; t + 1 < e; ++t) {
      double ss = 0;
      for (std::size_t c = hr.begin; c < hr.end; ++c) {
        const double dv = static_cast<double>(seq.y[t + 1][c]) - seq.y[t - 1][c];
        ss += dv * dv;
      }
      omega.push_back(std::sqrt(ss) * kFps / 2.0);
    }
    for (std::size_t i = hw; i + hw < omega.size(); ++i) {
      bool is_min = true;
      for (std::size_t u = i - hw; u <= i + hw && is_min; ++u)
        if (u != i && !(omega[i] < omega[u])) is_min = false;
      if (is_min) beats.push_back(static_cast<double>(b + 1 + i) / kFps);
    }
  }
  return beats;
}

std::vector<double> eyebrow_beats(const Sequence& seq, double min_prominence, int min_distance_frames) {
  check_sequence(seq, 0, "eyebrow_beats");
  std::vector<double> beats;
  for (const auto& [b, e] : valid_runs(seq)) {
    std::vector<double> x;
    for (std::size_t t = b; t < e; ++t) x.push_back(static_cast<double>(seq.y[t][kAu01]) + seq.y[t][kAu02]);
    for (int i : find_peaks(x, min_prominence, min_distance_frames)) beats.push_back(static_cast<double>(b + i) / kFps);
  }
  return beats;
}

namespace {

// Σ over `from` of exp(−min_to (t − t')² / (2σ²)); `to` non-empty.
double alignment_sum(const std::vector<double>& from, std::vector<double> to, double sigma) {
  std::sort(to.begin(), to.end());
  double s = 0;
  for (double t : from) {
    const auto it = std::lower_bound(to.begin(), to.end(), t);
    double dmin = std::numeric_limits<double>::infinity();
    if (it != to.end()) dmin = *it - t;
    if (it != to.begin()) dmin = std::min(dmin, t - *(it - 1));
    s += std::exp(-dmin * dmin / (2.0 * sigma * sigma));
  }
  return s;
}

void check_beats(const std::vector<double>& motion_s, const std::vector<double>& audio_s, double sigma,
                 const char* who) {
  if (!(sigma > 0 && std::isfinite(sigma)))
    fail(std::string(who) + ": sigma = " + num(sigma) + ", must be finite and > 0");
  check_finite_vector(motion_s, who, "motion_s");
  check_finite_vector(audio_s, who, "audio_s");
}

}  // namespace

BeatAlignment beat_alignment(const std::vector<double>& motion_s, const std::vector<double>& audio_s, double sigma) {
  check_beats(motion_s, audio_s, sigma, "beat_alignment");
  BeatAlignment out;
  out.n_motion = motion_s.size();
  out.n_audio = audio_s.size();
  if (motion_s.empty() || audio_s.empty()) return out;
  out.over_motion = alignment_sum(motion_s, audio_s, sigma) / static_cast<double>(motion_s.size());
  out.over_audio = alignment_sum(audio_s, motion_s, sigma) / static_cast<double>(audio_s.size());
  return out;
}

PooledBeatAlignment beat_alignment_pooled(const std::vector<BeatFile>& files, double sigma) {
  PooledBeatAlignment out;
  double sm = 0, sa = 0;
  for (const BeatFile& f : files) {
    check_beats(f.motion_s, f.audio_s, sigma, "beat_alignment_pooled");
    if (f.motion_s.empty() || f.audio_s.empty()) {
      ++out.files_skipped;
      continue;
    }
    ++out.files_used;
    sm += alignment_sum(f.motion_s, f.audio_s, sigma);
    sa += alignment_sum(f.audio_s, f.motion_s, sigma);
    out.pooled.n_motion += f.motion_s.size();
    out.pooled.n_audio += f.audio_s.size();
  }
  if (out.files_used) {
    out.pooled.over_motion = sm / static_cast<double>(out.pooled.n_motion);
    out.pooled.over_audio = sa / static_cast<double>(out.pooled.n_audio);
  }
  return out;
}

}  // namespace behave::core::metrics
