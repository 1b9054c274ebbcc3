// Subsampling and the statistics helpers (statistics.hpp).
#include "behave/core/metrics/statistics.hpp"

#include "behave/core/rng.hpp"
#include "detail.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

namespace behave::core::metrics {

using namespace detail;

// ---- Subsampling ----------------------------------------------------------------------------

std::vector<std::size_t> subsample(std::size_t n, std::size_t max, std::uint64_t seed) {
  if (max == 0) fail("subsample: max is 0");
  std::vector<std::size_t> idx(n);
  std::iota(idx.begin(), idx.end(), std::size_t{0});
  if (n <= max) return idx;
  Rng rng(seed);
  for (std::size_t i = 0; i < max; ++i) std::swap(idx[i], idx[i + rng.below(n - i)]);
  idx.resize(max);
  std::sort(idx.begin(), idx.end());
  return idx;
}

// ---- Small statistics helpers ---------------------------------------------------------------

double mean(const std::vector<double>& x) {
  if (x.empty()) fail("mean: sample is empty");
  double s = 0;
  for (double v : x) s += v;
  return s / static_cast<double>(x.size());
}

namespace {
double sum_sq_dev(const std::vector<double>& x) {
  const double m = mean(x);
  double s = 0;
  for (double v : x) s += (v - m) * (v - m);
  return s;
}
}  // namespace

double variance_population(const std::vector<double>& x) {
  if (x.empty()) fail("variance_population: sample is empty");
  return sum_sq_dev(x) / static_cast<double>(x.size());
}

double variance_sample(const std::vector<double>& x) {
  if (x.size() < 2) fail("variance_sample: needs at least 2 values, got " + sz(x.size()));
  return sum_sq_dev(x) / static_cast<double>(x.size() - 1);
}

double std_population(const std::vector<double>& x) { return std::sqrt(variance_population(x)); }
double std_sample(const std::vector<double>& x) { return std::sqrt(variance_sample(x)); }

double percentile_sorted(const std::vector<double>& x, double q) {
  if (x.empty()) fail("percentile: sample is empty");
  if (!(q >= 0 && q <= 100)) fail("percentile: q = " + num(q) + ", must be in [0, 100]");
  const double pos = q / 100.0 * static_cast<double>(x.size() - 1);
  const double lo = std::floor(pos);
  const std::size_t i = static_cast<std::size_t>(lo);
  if (i + 1 >= x.size()) return x.back();
  const double t = pos - lo, a = x[i], b = x[i + 1];
  // numpy's _lerp: a + (b − a)·t, computed from the upper end when t >= 0.5 (exact at t = 1).
  const double diff = b - a;
  return t >= 0.5 ? b - diff * (1.0 - t) : a + diff * t;
}

double percentile(std::vector<double> x, double q) {
  check_finite_vector(x, "percentile", "x");
  std::sort(x.begin(), x.end());
  return percentile_sorted(x, q);
}

Summary summarise(const std::vector<double>& x) {
  Summary s;
  if (x.empty()) return s;
  std::vector<double> v = x;
  check_finite_vector(v, "summarise", "x");
  std::sort(v.begin(), v.end());
  s.n = v.size();
  s.mean = mean(v);
  s.median = percentile_sorted(v, 50);
  s.p5 = percentile_sorted(v, 5);
  s.p95 = percentile_sorted(v, 95);
  return s;
}

ChannelRange group_channels(Group g) {
  switch (g) {
    case Group::gaze:
      return {0, kNumGaze};
    case Group::head:
      return {kNumGaze, kNumGaze + kNumHead};
    case Group::au:
      return {kNumGaze + kNumHead, kNumOutputs};
  }
  fail("group_channels: unknown group");
}

double group_mean(const ChannelValues& v, Group g) {
  const ChannelRange r = group_channels(g);
  double s = 0;
  for (std::size_t c = r.begin; c < r.end; ++c) s += v[c];
  return s / static_cast<double>(r.end - r.begin);
}

void check_sequences(const std::vector<Sequence>& seqs, const char* who) {
  for (std::size_t i = 0; i < seqs.size(); ++i) check_sequence(seqs[i], i, who);
}

std::vector<const float*> valid_rows(const std::vector<Sequence>& seqs) {
  check_sequences(seqs, "valid_rows");
  std::vector<const float*> rows;
  for (const Sequence& s : seqs)
    for (std::size_t t = 0; t < s.y.size(); ++t)
      if (s.is_valid(t)) rows.push_back(s.y[t].data());
  return rows;
}

std::size_t count_valid(const std::vector<Sequence>& seqs) {
  std::size_t n = 0;
  for (const Sequence& s : seqs)
    for (std::size_t t = 0; t < s.y.size(); ++t) n += s.is_valid(t);
  return n;
}

ChannelValues channel_mean(const std::vector<Sequence>& seqs) {
  check_sequences(seqs, "channel_mean");
  const std::size_t n = count_valid(seqs);
  if (n == 0) fail("channel_mean: the set has no valid frame");
  ChannelValues m{};
  for (const Sequence& s : seqs)
    for (std::size_t t = 0; t < s.y.size(); ++t)
      if (s.is_valid(t))
        for (std::size_t c = 0; c < kNumOutputs; ++c) m[c] += s.y[t][c];
  for (double& v : m) v /= static_cast<double>(n);
  return m;
}

ChannelValues channel_std(const std::vector<Sequence>& seqs) {
  const ChannelValues m = channel_mean(seqs);  // validates
  const std::size_t n = count_valid(seqs);
  ChannelValues ss{};
  for (const Sequence& s : seqs)
    for (std::size_t t = 0; t < s.y.size(); ++t)
      if (s.is_valid(t))
        for (std::size_t c = 0; c < kNumOutputs; ++c) ss[c] += (s.y[t][c] - m[c]) * (s.y[t][c] - m[c]);
  for (double& v : ss) v = std::sqrt(v / static_cast<double>(n));
  return ss;
}

}  // namespace behave::core::metrics
