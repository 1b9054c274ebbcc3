// Event statistics of evaluation.md §4.6–§4.7: blinks (AU45 runs: rate, durations, intervals,
// Wasserstein-1 between samples) and AU activation (rates, events, intensities, co-occurrence
// and its Frobenius distance). Conventions in statistics.hpp.
// Thread safety: pure functions, callable concurrently.
#pragma once

#include <array>
#include <cstddef>
#include <vector>

#include "behave/core/metrics/statistics.hpp"

namespace behave::core::metrics {

// ---- §4.6 Blinks ------------------------------------------------------------------------------------

// A blink is a maximal run of valid frames with AU45_r > threshold (an invalid frame ends a run;
// runs touching the start or end of a file count, as in behaviour-statistics.md). Durations are run
// length / fps; intervals are onset-to-onset times between successive blinks of one file, kept
// only when every frame between the two onsets is valid (a gap could hide a blink).
struct BlinkStats {
  std::size_t count = 0;
  double valid_minutes = 0;
  double rate_per_min = 0;
  std::vector<double> durations_s, intervals_s;  // the samples, for wasserstein1
  Summary durations, intervals;
};
struct BlinkReport {
  BlinkStats all;
  BlinkStats min_duration;  // only runs of at least min_frames (0.1 s = 3 frames), intervals recomputed
};
// Throws if the set has no valid frame.
BlinkReport blink_stats(const std::vector<Sequence>& seqs, double threshold = 1.0, int min_frames = 3);

// Wasserstein-1 distance between the empirical distributions of two 1-D samples, exactly
// ∫|F_a − F_b| (scipy.stats.wasserstein_distance). Throws on an empty sample or NaN.
double wasserstein1(const std::vector<double>& a, const std::vector<double>& b);

// ---- §4.7 AU activation ------------------------------------------------------------------------------

// Per AU (17, in channel order from AU01_r), over valid frames: active = AU_r > threshold.
// Events are maximal active runs (broken by invalid frames). cooccurrence is 17×17 row-major,
// C_ij = fraction of valid frames with AU i and AU j both active (C_ii = activation rate).
struct AuStats {
  std::size_t n_frames = 0;
  std::array<double, kNumAu> activation_rate, mean_event_s, mean_active_intensity, mean, std;
  std::array<std::size_t, kNumAu> n_events;
  std::vector<double> cooccurrence;
};
// mean_event_s and mean_active_intensity are NaN for an AU never active; std is population.
// Throws if the set has no valid frame.
AuStats au_activation(const std::vector<Sequence>& seqs, double threshold = 1.0);
// ‖A − B‖_F of two equally sized matrices (flat).
double frobenius(const std::vector<double>& a, const std::vector<double>& b);

}  // namespace behave::core::metrics
