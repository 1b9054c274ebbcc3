// Symmetric linear algebra (Jacobi eigen-decomposition, PSD square root) and the Fréchet
// distance between two Gaussians of evaluation.md §4.1 (FGD on latents computed elsewhere,
// fgd.hpp). Conventions in statistics.hpp.
// Thread safety: pure functions, callable concurrently.
#pragma once

#include <cstddef>
#include <vector>

#include "behave/core/metrics/statistics.hpp"

namespace behave::core::metrics {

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

}  // namespace behave::core::metrics
