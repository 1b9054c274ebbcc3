// The shared vocabulary of the metrics (metrics.hpp): the frame and sequence types, seeded
// subsampling and the small statistics helpers the report uses (moments, numpy-linear
// percentiles, summaries, per-channel mean and std, channel groups).
//
// Conventions shared by every metric function (every header under behave/core/metrics/):
// - fps = 30 (kFps). Channels are in OpenFace order (channels.hpp): 0–7 gaze, 8–10 head, 11–27 AUs.
// - A Sequence is one file; `valid` is empty (all frames valid) or has one flag per frame
//   (non-zero = valid). Invalid frames are skipped and their values are never read, so they may
//   hold NaN. A NaN or infinite value in a *valid* frame is an error.
// - Bad input (empty sets, mismatched sizes, non-finite values, out-of-range parameters) throws
//   std::invalid_argument whose message starts with the function name and says which argument
//   is wrong. Nothing is silently clamped. A statistic that is legitimately empty for valid input
//   (no blinks, no motion beats, a constant channel's Pearson r) is NaN or std::nullopt with its
//   count 0, as documented per function.
// - Every random choice takes an explicit seed and uses core::Rng (rng.hpp), so results are the same
//   on every platform and standard library.
//
// Thread safety: every function is pure (no globals, no hidden state) and may be called
// concurrently from any number of threads.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "behave/core/channels.hpp"

namespace behave::core::metrics {

using Frame = std::array<float, kNumOutputs>;
using ChannelValues = std::array<double, kNumOutputs>;
using GroupValues = std::array<double, 3>;  // indexed by static_cast<std::size_t>(Group): gaze, head, au

struct Sequence {
  std::vector<Frame> y;
  std::vector<std::uint8_t> valid;  // empty = all valid, else y.size() flags
  bool is_valid(std::size_t t) const { return valid.empty() || valid[t] != 0; }
};

// ---- Subsampling ----------------------------------------------------------------------------

// `max` distinct indices of [0, n) drawn uniformly (partial Fisher–Yates with core::Rng(seed), rng.hpp),
// returned sorted; all of [0, n) when n <= max. Throws if max == 0.
std::vector<std::size_t> subsample(std::size_t n, std::size_t max, std::uint64_t seed);

// ---- Small statistics helpers ---------------------------------------------------------------

double mean(const std::vector<double>& x);                 // throws on empty
double variance_population(const std::vector<double>& x);  // divides by n; throws on empty
double variance_sample(const std::vector<double>& x);      // divides by n − 1; throws if n < 2
double std_population(const std::vector<double>& x);
double std_sample(const std::vector<double>& x);
// numpy.percentile(x, q) with the default method "linear" (same lerp formula, so bit-identical
// for the same doubles); q in [0, 100]. Throws on empty input, q out of range or NaN in x.
double percentile(std::vector<double> x, double q);
double percentile_sorted(const std::vector<double>& sorted, double q);  // x already ascending

// n, mean, median, p5, p95 (numpy-linear percentiles); all NaN with n = 0 for an empty sample.
inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
struct Summary {
  std::size_t n = 0;
  double mean = kNaN, median = kNaN, p5 = kNaN, p95 = kNaN;
};
Summary summarise(const std::vector<double>& x);

// The channel range [begin, end) of a group, and the mean of a per-channel array over it.
struct ChannelRange {
  std::size_t begin, end;
};
ChannelRange group_channels(Group g);
double group_mean(const ChannelValues& per_channel, Group g);  // NaN if any channel is NaN

// Checks the invariants above (valid size, finite valid frames); throws naming `who`, the
// sequence, frame and channel. Every function taking Sequences calls it.
void check_sequences(const std::vector<Sequence>& seqs, const char* who);
// Pointers to the valid frames of the sequences, in order (row length 28), for the row-based
// metrics (KDE, PCA, Fréchet). The pointers live as long as the sequences.
std::vector<const float*> valid_rows(const std::vector<Sequence>& seqs);
std::size_t count_valid(const std::vector<Sequence>& seqs);
// Per-channel mean and population std over all valid frames; throws if there is none.
ChannelValues channel_mean(const std::vector<Sequence>& seqs);
ChannelValues channel_std(const std::vector<Sequence>& seqs);

}  // namespace behave::core::metrics
