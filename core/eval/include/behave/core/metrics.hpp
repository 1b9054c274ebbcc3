// Objective metrics of generated facial behaviour (evaluation.md §3–§4): KDE log-likelihood
// with cross-validated bandwidth, 2-component PCA, Fréchet distance (FGD on latents computed
// elsewhere), acceleration and jerk, velocity-histogram Hellinger distance, beat alignment,
// per-channel CCC/RMSE/Pearson, blink and AU-activation statistics, diversity; plus the small
// statistics helpers the report uses. Pure math: no I/O, no LibTorch, double precision inside.
//
// Conventions shared by every function:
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
#include <optional>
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

// ---- §3.1 KDE log-likelihood ---------------------------------------------------------------

// A Gaussian KDE with isotropic bandwidth h fitted on `fit` scores each row x of `score`:
//   log p(x) = logsumexp_i(−‖x − g_i‖² / (2h²)) − log n − (d/2)·log(2πh²),
// the logsumexp taken around its largest term, so a point 40 h away from every fit row still
// gets a finite value (terms below e^-50 of the largest are dropped: under rounding for n <= 10^6).
// Rows are pointers to d floats (raw or normalised). Exact, O(n·m·d), single-threaded: roughly
// 3–8 s for 20k × 20k rows at d = 28 on the dev machine; subsample() bounds it.
struct KdeScore {
  double mean;  // mean of log p over the score rows
  double std;   // population std of log p
  double h;
  std::size_t n_fit, n_score;
};
KdeScore kde_score(const std::vector<const float*>& fit, const std::vector<const float*>& score, int d, double h);
std::vector<double> kde_log_densities(const std::vector<const float*>& fit, const std::vector<const float*>& score,
                                      int d, double h);  // log p per score row

// Bandwidth by k-fold cross-validation (k = folds.size() >= 2, every fold non-empty): for each h
// of the grid, fit on all folds but one, score the held-out one, and average the k held-out
// *mean* log-likelihoods (sklearn's GridSearchCV averages per-fold *sums*; the two agree when
// folds are equal in size). The best h maximises it; ties go to the first grid value.
struct KdeBandwidth {
  double h;
  std::vector<double> grid;
  std::vector<double> mean_loglik;  // per grid value
};
inline const std::vector<double> kKdeGrid = {0.01, 0.0316, 0.1, 0.316, 1.0};
KdeBandwidth kde_select_bandwidth(const std::vector<std::vector<const float*>>& folds, int d,
                                  const std::vector<double>& grid = kKdeGrid);

// Assigns files (given by frame count, in order) to k contiguous folds balanced by frame count:
// boundary j sits at the file boundary nearest to j/k of the frames (earlier one on ties), moved
// as little as needed so every fold has at least one file. Returns the file indices per fold.
// Throws if there are fewer files than folds, k < 2 or no frames at all.
std::vector<std::vector<int>> folds_by_file(const std::vector<std::size_t>& file_sizes, int k = 3);

// ---- §3.2 PCA projection --------------------------------------------------------------------

// Both sets are standardised with the real rows' mean and population std (a channel with std 0
// keeps scale 1), a PCA is fitted on the standardised real rows (population covariance), and both
// sets are projected on the top two components. Each component's sign makes its largest-|.|
// entry positive (the first such entry on ties), so the plot never flips between runs.
// shift = ‖μ_g − μ_r‖ / √trΣ_r and spread = √(trΣ_g / trΣ_r), in the PC plane.
struct Pca2 {
  std::vector<double> mean, scale;                // standardisation, d each
  std::array<std::vector<double>, 2> components;  // unit vectors, d each
  std::array<double, 2> explained_ratio;          // of the total standardised real variance
  std::vector<std::array<double, 2>> real_proj, gen_proj;
  double shift, spread;
};
Pca2 pca2(const std::vector<const float*>& real, const std::vector<const float*>& gen, int d);

// ---- Linear algebra (symmetric) ---------------------------------------------------------------

// Eigen-decomposition of a symmetric n×n matrix (row-major) by cyclic Jacobi rotations, accurate
// to a few ulps of ‖A‖. values are descending; eigenvector k is vectors[k·n .. k·n + n) (unit
// length, sign: largest-|.| component positive). Throws if the matrix is not finite or not
// symmetric (|a_ij − a_ji| > 1e-9·max|a|).
struct SymmetricEigen {
  int n;
  std::vector<double> values;
  std::vector<double> vectors;
};
SymmetricEigen symmetric_eigen(const std::vector<double>& a, int n);
// Principal square root of a symmetric positive semi-definite matrix: V·diag(√λ)·Vᵀ. Eigenvalues
// in [−1e-9·λmax, 0) are rounding noise and count as 0; a more negative one throws.
std::vector<double> sqrtm_psd(const std::vector<double>& a, int n);

// ---- §4.1 Fréchet distance --------------------------------------------------------------------

// Mean and *sample* covariance (divides by n − 1, like numpy.cov used by the GENEA FGD code) of
// rows of `dim` floats; needs n >= 2.
struct MeanCov {
  int dim;
  std::size_t n;
  std::vector<double> mean;  // dim
  std::vector<double> cov;   // dim × dim, row-major
};
MeanCov mean_cov(const std::vector<const float*>& rows, int dim);
// ‖μ1 − μ2‖² + Tr(Σ1 + Σ2 − 2(Σ1Σ2)^{1/2}), with Tr((Σ1Σ2)^{1/2}) = Tr((√Σ1·Σ2·√Σ1)^{1/2}), the
// trace of the square root of a symmetric PSD matrix, taken as the sum of the singular values of
// √Σ2·√Σ1: only symmetric decompositions, no complex sqrtm, and identical rank-deficient
// covariances still give 0 to rounding. Both covariances must be symmetric PSD; tiny negative
// eigenvalues are clipped as in sqrtm_psd, and a result in [−1e-10·(‖Δμ‖² + trΣ1 + trΣ2), 0) is
// rounding and returned as 0 (more negative throws std::runtime_error).
double frechet_distance(const std::vector<double>& mu1, const std::vector<double>& cov1, const std::vector<double>& mu2,
                        const std::vector<double>& cov2, int dim);
double frechet_distance(const MeanCov& a, const MeanCov& b);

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

// ---- §4.5 CCC, RMSE, Pearson ----------------------------------------------------------------------

// On two equally long samples (throws "…: lengths differ (a vs b)"). Population moments.
// CCC = 2·s_xy / (s_x² + s_y² + (μ_x − μ_y)²). Conventions for constant data: if both samples are
// the same constant, CCC = 1 (perfect agreement; the formula is 0/0); if one is constant, s_xy = 0
// and CCC = 0 exactly (the mean-pose condition). Pearson r is NaN when either sample is constant.
double rmse(const std::vector<double>& x, const std::vector<double>& y);
double ccc(const std::vector<double>& x, const std::vector<double>& y);
double pearson(const std::vector<double>& x, const std::vector<double>& y);

struct ChannelAgreement {
  ChannelValues rmse, ccc, pearson;  // raw units for rmse; NaN for every channel when n = 0
  std::size_t n = 0;                 // paired frames (both valid); the same for every channel
};
// Exact pooling: per-channel co-moments merged with Chan et al.'s parallel formulas, so pooling
// files gives the result of one concatenated file (up to rounding) and a constant stays exactly
// constant. add() pairs frame t of gen with frame t of real, cropped to the shorter length,
// keeping frames valid in both.
class AgreementAccumulator {
 public:
  void add(const Sequence& gen, const Sequence& real);
  void merge(const AgreementAccumulator& other);
  ChannelAgreement result() const;
  std::size_t n() const { return n_; }

 private:
  std::size_t n_ = 0;
  ChannelValues mean_g_{}, mean_r_{}, m2_g_{}, m2_r_{}, c_gr_{}, sse_{};
};
ChannelAgreement agreement(const Sequence& gen, const Sequence& real);

// Pooled over all pairs, plus the per-file mean ± population std of each per-file value (files
// with no paired frame, and NaN values such as a constant file's Pearson r, are left out of that
// channel's figure; files_used says how many remained).
struct AgreementOverFiles {
  ChannelAgreement pooled;
  ChannelValues ccc_mean, ccc_std, rmse_mean, rmse_std, pearson_mean, pearson_std;
  std::array<std::size_t, kNumOutputs> ccc_files, rmse_files, pearson_files;
  std::vector<ChannelAgreement> per_file;
};
struct SequencePair {
  const Sequence* gen;
  const Sequence* real;
};
AgreementOverFiles agreement_over_files(const std::vector<SequencePair>& pairs);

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
