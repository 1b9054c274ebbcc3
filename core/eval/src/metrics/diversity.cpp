// §4.8 diversity and min-max normalisation (diversity.hpp).
#include "behave/core/metrics/diversity.hpp"

#include "behave/core/rng.hpp"
#include "detail.hpp"

#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

namespace behave::core::metrics {

using namespace detail;

// ---- §4.8 Diversity -------------------------------------------------------------------------------------

Sequence normalise(const Sequence& seq, const ChannelValues& mins, const ChannelValues& maxs) {
  check_sequence(seq, 0, "normalise");
  for (std::size_t c = 0; c < kNumOutputs; ++c) {
    if (!std::isfinite(mins[c]) || !std::isfinite(maxs[c]))
      fail("normalise: bound of channel " + sz(c) + " (" + std::string(output_channels()[c].name) + ") is not finite");
    if (mins[c] > maxs[c])
      fail("normalise: channel " + sz(c) + " (" + std::string(output_channels()[c].name) + ") has min " + num(mins[c]) +
           " > max " + num(maxs[c]));
  }
  Sequence out = seq;
  for (std::size_t t = 0; t < seq.y.size(); ++t) {
    if (!seq.is_valid(t)) continue;
    for (std::size_t c = 0; c < kNumOutputs; ++c) {
      const double range = maxs[c] - mins[c];
      out.y[t][c] = static_cast<float>((seq.y[t][c] - mins[c]) / (range > 0 ? range : 1.0));
    }
  }
  return out;
}

std::vector<Window> extract_windows(const Sequence& seq, int length, int hop) {
  if (length < 1) fail("extract_windows: length = " + std::to_string(length) + ", must be >= 1");
  if (hop < 1) fail("extract_windows: hop = " + std::to_string(hop) + ", must be >= 1");
  check_sequence(seq, 0, "extract_windows");
  const std::size_t L = static_cast<std::size_t>(length), H = static_cast<std::size_t>(hop);
  std::vector<std::size_t> invalid_before(seq.y.size() + 1, 0);
  for (std::size_t t = 0; t < seq.y.size(); ++t) invalid_before[t + 1] = invalid_before[t] + !seq.is_valid(t);
  std::vector<Window> out;
  for (std::size_t s = 0; s + L <= seq.y.size(); s += H)
    if (invalid_before[s + L] == invalid_before[s])
      out.emplace_back(seq.y.begin() + static_cast<std::ptrdiff_t>(s),
                       seq.y.begin() + static_cast<std::ptrdiff_t>(s + L));
  return out;
}

double window_l1(const Window& a, const Window& b) {
  if (a.size() != b.size()) fail("window_l1: window lengths differ (" + sz(a.size()) + " vs " + sz(b.size()) + ")");
  if (a.empty()) fail("window_l1: windows are empty");
  double s = 0;
  for (std::size_t t = 0; t < a.size(); ++t)
    for (std::size_t c = 0; c < kNumOutputs; ++c) s += std::abs(static_cast<double>(a[t][c]) - b[t][c]);
  if (!std::isfinite(s)) fail("window_l1: a window holds a non-finite value");
  return s / static_cast<double>(a.size() * kNumOutputs);
}

double diversity_across(const std::vector<std::vector<Window>>& windows_per_input, std::size_t pairs,
                        std::uint64_t seed) {
  if (pairs == 0) fail("diversity_across: pairs is 0");
  std::vector<const std::vector<Window>*> inputs;
  for (const auto& w : windows_per_input)
    if (!w.empty()) inputs.push_back(&w);
  if (inputs.size() < 2) fail("diversity_across: needs windows from at least 2 inputs, got " + sz(inputs.size()));
  Rng rng(seed);
  double s = 0;
  for (std::size_t p = 0; p < pairs; ++p) {
    const std::size_t i = rng.below(inputs.size());
    std::size_t j = rng.below(inputs.size() - 1);
    if (j >= i) ++j;
    const Window& wa = (*inputs[i])[rng.below(inputs[i]->size())];
    const Window& wb = (*inputs[j])[rng.below(inputs[j]->size())];
    s += window_l1(wa, wb);
  }
  return s / static_cast<double>(pairs);
}

double diversity_within(const std::vector<Sequence>& samples) {
  if (samples.size() < 2) fail("diversity_within: needs at least 2 samples, got " + sz(samples.size()));
  check_sequences(samples, "diversity_within");
  for (std::size_t k = 1; k < samples.size(); ++k)
    if (samples[k].y.size() != samples[0].y.size())
      fail("diversity_within: sample lengths differ (" + sz(samples[0].y.size()) + " vs " + sz(samples[k].y.size()) +
           " for sample " + sz(k) + ")");
  double total = 0;
  std::size_t npairs = 0;
  for (std::size_t a = 0; a < samples.size(); ++a)
    for (std::size_t b = a + 1; b < samples.size(); ++b) {
      double s = 0;
      std::size_t nf = 0;
      for (std::size_t t = 0; t < samples[a].y.size(); ++t) {
        if (!samples[a].is_valid(t) || !samples[b].is_valid(t)) continue;
        ++nf;
        for (std::size_t c = 0; c < kNumOutputs; ++c)
          s += std::abs(static_cast<double>(samples[a].y[t][c]) - samples[b].y[t][c]);
      }
      if (nf == 0) fail("diversity_within: samples " + sz(a) + " and " + sz(b) + " share no valid frame");
      total += s / static_cast<double>(nf * kNumOutputs);
      ++npairs;
    }
  return total / static_cast<double>(npairs);
}

double l1div(const std::vector<Sequence>& seqs) {
  check_sequences(seqs, "l1div");
  if (count_valid(seqs) == 0) fail("l1div: the set has no valid frame");
  const ChannelValues m = channel_mean(seqs);
  double s = 0;
  std::size_t n = 0;
  for (const Sequence& q : seqs)
    for (std::size_t t = 0; t < q.y.size(); ++t) {
      if (!q.is_valid(t)) continue;
      ++n;
      double row = 0;
      for (std::size_t c = 0; c < kNumOutputs; ++c) row += std::abs(q.y[t][c] - m[c]);
      s += row / static_cast<double>(kNumOutputs);
    }
  return s / static_cast<double>(n);
}

}  // namespace behave::core::metrics
