// Motion dynamics of evaluation.md §4.2–§4.3: mean |acceleration| and |jerk| per channel and
// group, and the velocity-histogram Hellinger distance between a generated and a real set.
// Conventions in statistics.hpp.
// Thread safety: pure functions, callable concurrently.
#pragma once

#include <cstddef>
#include <vector>

#include "behave/core/metrics/statistics.hpp"

namespace behave::core::metrics {

// ---- §4.2 Acceleration and jerk ---------------------------------------------------------------

// Per channel, a_t = (y[t+1] − 2y[t] + y[t−1])·fps² and j_t = (y[t+2] − 3y[t+1] + 3y[t] − y[t−1])·fps³
// over every position whose frames all lie in one unbroken run of valid frames, pooled over the
// sequences: mean |a| and mean |j| per channel, and per group the mean over its channels. Head
// channels are converted from radians to degrees when head_in_degrees (the report's unit); other
// channels stay in raw units. A set with no acceleration (or jerk) sample gives NaN with count 0.
// Throws if the set has no valid frame.
struct Dynamics {
  ChannelValues mean_abs_acc, mean_abs_jerk;
  GroupValues group_acc, group_jerk;
  std::size_t n_acc = 0, n_jerk = 0;  // samples per channel (the same for every channel)
};
Dynamics acceleration_jerk(const std::vector<Sequence>& seqs, bool head_in_degrees = true);

// ---- §4.3 Velocity-histogram Hellinger distance --------------------------------------------------

enum class Kinematic {
  speed,        // ‖y[t+1] − y[t]‖·fps over the group's channels, both frames valid
  acceleration  // ‖y[t+1] − 2y[t] + y[t−1]‖·fps², all three frames valid
};
// The per-sample magnitudes of a set (head in degrees when head_in_degrees; irrelevant to the
// Hellinger distance, which is unit-free, but it sets the plotted bin edges).
std::vector<double> kinematic_magnitudes(const std::vector<Sequence>& seqs, Group group, Kinematic kind,
                                         bool head_in_degrees = true);

// Bins common to both sets: `bins` equal bins over [0, p99.5 of the REAL magnitudes] (numpy-style:
// the last regular bin includes its right edge) plus one overflow bin (> p99.5). gen and real are
// normalised to sum 1. Throws if either set has no sample or the real p99.5 is 0 (no scale).
struct HistogramPair {
  std::vector<double> edges;      // bins + 1 edges, 0 … p99.5; the overflow bin is (edges.back(), ∞)
  std::vector<double> gen, real;  // bins + 1 probabilities, the last is the overflow bin
  std::size_t n_gen, n_real;
  double hellinger;  // hellinger(gen, real)
};
HistogramPair velocity_histograms(const std::vector<Sequence>& gen, const std::vector<Sequence>& real, Group group,
                                  int bins = 40, Kinematic kind = Kinematic::speed, bool head_in_degrees = true);
// H(P, Q) = (1/√2)·‖√P − √Q‖₂ ∈ [0, 1]. P and Q must have the same size, entries >= 0 and each
// sum to 1 within 1e-6 (they are distributions; this function does not renormalise).
double hellinger(const std::vector<double>& p, const std::vector<double>& q);

}  // namespace behave::core::metrics
