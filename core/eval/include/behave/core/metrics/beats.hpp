// Beat alignment of evaluation.md §4.4: scipy-compatible peak finding, prosodic beats from
// loudness, head and eyebrow motion beats, and the alignment score in both directions, per file
// and pooled. Conventions in statistics.hpp.
// Thread safety: pure functions, callable concurrently.
#pragma once

#include <cstddef>
#include <optional>
#include <vector>

#include "behave/core/metrics/statistics.hpp"

namespace behave::core::metrics {

// ---- §4.4 Beat alignment ----------------------------------------------------------------------------

// scipy.signal.find_peaks(x, distance=min_distance_frames, prominence=min_prominence), with the
// same semantics: local maxima (a flat top counts once, at its middle, rounded down; the first
// and last samples never count); then the distance rule (peaks by decreasing height, ties by
// decreasing index as with a stable argsort, each removing the others closer than the distance);
// then the prominence rule on the survivors (prominence >= min_prominence, computed on the whole
// signal as scipy's peak_prominences with wlen = None). min_distance_frames >= 1 (1 = off),
// min_prominence >= 0. Returns ascending indices.
std::vector<int> find_peaks(const std::vector<double>& x, double min_prominence, int min_distance_frames);
std::vector<double> peak_prominences(const std::vector<double>& x, const std::vector<int>& peaks);

// Prosodic beats B_a (seconds): peaks of a loudness track (input feature 0, one value per frame
// at 30 fps) with prominence >= rel_prominence × the track's population std and at least
// min_distance_frames (default 6 = 0.2 s) apart. The relative default (0.5 std) makes the rule
// independent of the recording level; a constant track has no beats.
std::vector<double> loudness_beats(const std::vector<float>& loudness, double rel_prominence = 0.5,
                                   int min_distance_frames = 6);
// Head motion beats B_m (seconds): frames t where the head angular speed
// ω_t = ‖y[t+1] − y[t−1]‖·fps/2 (central difference over pose_Rx/Ry/Rz, so ω_t is centred on
// frame t) is strictly smaller than every ω within ±half_window frames (scipy argrelextrema with
// np.less, order = half_window), the whole window lying in one valid run. Strictness means a
// still head (constant pose) has no beats.
std::vector<double> motion_beats_head(const Sequence& seq, int half_window = 5);
// Eyebrow beats (seconds): find_peaks of AU01_r + AU02_r within each valid run, prominence >=
// min_prominence (absolute, AU intensity units; the AU scale is fixed, so a nearly flat output
// gets no spurious beats) and at least min_distance_frames apart.
std::vector<double> eyebrow_beats(const Sequence& seq, double min_prominence = 0.5, int min_distance_frames = 6);

// over_motion = (1/|B_m|)·Σ_m exp(−min_a (t_m − t_a)² / (2σ²)) and over_audio the same with the
// roles swapped. Both are std::nullopt when either set is empty (the nearest beat is undefined).
// Beat times need not be sorted. sigma in seconds (> 0).
struct BeatAlignment {
  std::optional<double> over_motion, over_audio;
  std::size_t n_motion = 0, n_audio = 0;
};
BeatAlignment beat_alignment(const std::vector<double>& motion_s, const std::vector<double>& audio_s,
                             double sigma = 0.1);
// Pooled over files (beats only match within their own file): sums of the per-beat scores over
// the files where both sets are non-empty, divided by their beat counts. n_motion and n_audio
// count the pooled beats; files_skipped the files left out.
struct PooledBeatAlignment {
  BeatAlignment pooled;
  std::size_t files_used = 0, files_skipped = 0;
};
struct BeatFile {
  std::vector<double> motion_s, audio_s;
};
PooledBeatAlignment beat_alignment_pooled(const std::vector<BeatFile>& files, double sigma = 0.1);

}  // namespace behave::core::metrics
