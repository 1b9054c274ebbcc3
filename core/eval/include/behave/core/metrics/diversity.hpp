// Diversity of evaluation.md §4.8 and the normalisation it is measured in: the bundle's min-max
// scaling, fixed-length windows, the pairwise window distance across and within inputs, and
// L1div. Conventions in statistics.hpp.
// Thread safety: pure functions, callable concurrently.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "behave/core/metrics/statistics.hpp"

namespace behave::core::metrics {

// ---- §4.8 Diversity --------------------------------------------------------------------------------------

// The bundle's min-max scaling, y' = (y − min)/(max − min), with max == min giving scale 1 as in
// model.md §3 (y' = y − min). Invalid frames are copied unchanged. Throws if min > max or a bound
// is not finite.
Sequence normalise(const Sequence& seq, const ChannelValues& mins, const ChannelValues& maxs);

using Window = std::vector<Frame>;
// Windows of `length` frames starting at 0, hop, 2·hop, …, keeping those whose frames are all
// valid. length >= 1, hop >= 1.
std::vector<Window> extract_windows(const Sequence& seq, int length = 120, int hop = 30);
// Distance between two equally long windows: the mean absolute difference per element,
// Σ|a − b| / (length·28), so it reads in normalised units whatever the window length.
double window_l1(const Window& a, const Window& b);
// Mean window_l1 over `pairs` seeded random pairs of windows from two different inputs: input i
// uniform, input j ≠ i uniform, then one window of each uniform (inputs without windows are left
// out; at least two must remain).
double diversity_across(const std::vector<std::vector<Window>>& windows_per_input, std::size_t pairs,
                        std::uint64_t seed);
// Mean over the K(K−1)/2 pairs of K >= 2 samples generated for the same input (equal lengths) of
// the mean absolute difference per element over frames valid in both.
double diversity_within(const std::vector<Sequence>& samples);
// L1div = mean over valid frames of ‖y_t − ȳ‖₁ / 28, ȳ the per-channel mean over all valid frames
// of the set. Throws if the set has no valid frame.
double l1div(const std::vector<Sequence>& seqs);

}  // namespace behave::core::metrics
