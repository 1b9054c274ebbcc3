// §3.1 and §3.2 of evaluation.md: the Gaussian KDE log-likelihood with cross-validated
// bandwidth (and the file-balanced folds it uses), and the 2-component PCA projection with its
// shift and spread. Conventions in statistics.hpp.
// Thread safety: pure functions, callable concurrently.
#pragma once

#include <array>
#include <cstddef>
#include <vector>

#include "behave/core/metrics/statistics.hpp"

namespace behave::core::metrics {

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

}  // namespace behave::core::metrics
