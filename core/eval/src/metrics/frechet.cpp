// Symmetric linear algebra and the Fréchet distance (frechet.hpp); this file adds only the
// numerical choices behind them.
#include "behave/core/metrics/frechet.hpp"

#include "detail.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numeric>
#include <stdexcept>
#include <string>
#include <vector>

namespace behave::core::metrics {

using namespace detail;

// ---- Linear algebra ---------------------------------------------------------------------------------

SymmetricEigen symmetric_eigen(const std::vector<double>& a_in, int n) {
  const char* who = "symmetric_eigen";
  check_dim(n, who, "n");
  const std::size_t N = static_cast<std::size_t>(n);
  if (a_in.size() != N * N)
    fail(std::string(who) + ": matrix has " + sz(a_in.size()) + " entries, expected " + sz(N * N));
  check_finite_vector(a_in, who, "a");
  double amax = 0;
  for (double v : a_in) amax = std::max(amax, std::abs(v));
  for (std::size_t i = 0; i < N; ++i)
    for (std::size_t j = i + 1; j < N; ++j)
      if (std::abs(a_in[i * N + j] - a_in[j * N + i]) > 1e-9 * amax)
        fail(std::string(who) + ": matrix is not symmetric (a[" + sz(i) + "][" + sz(j) + "] = " + num(a_in[i * N + j]) +
             ", a[" + sz(j) + "][" + sz(i) + "] = " + num(a_in[j * N + i]) + ")");
  // Work on the exactly symmetric average; rotations keep it symmetric.
  std::vector<double> a(N * N), v(N * N, 0.0);
  for (std::size_t i = 0; i < N; ++i)
    for (std::size_t j = 0; j < N; ++j) a[i * N + j] = 0.5 * (a_in[i * N + j] + a_in[j * N + i]);
  for (std::size_t i = 0; i < N; ++i) v[i * N + i] = 1.0;

  double frob2 = 0;
  for (double x : a) frob2 += x * x;
  bool converged = false;
  for (int sweep = 0; sweep < 100; ++sweep) {
    double off = 0;
    for (std::size_t p = 0; p < N; ++p)
      for (std::size_t q = p + 1; q < N; ++q) off += a[p * N + q] * a[p * N + q];
    // Off-diagonal mass below (1e-17)²·‖A‖²: the eigenvalues are exact to rounding.
    if (off <= 1e-34 * frob2) {
      converged = true;
      break;
    }
    for (std::size_t p = 0; p < N; ++p) {
      for (std::size_t q = p + 1; q < N; ++q) {
        const double apq = a[p * N + q];
        if (apq == 0) continue;
        // Rotation J (c, s) zeroing a_pq in Jᵀ·A·J (Rutishauser's stable form, smaller angle).
        const double theta = (a[q * N + q] - a[p * N + p]) / (2.0 * apq);
        const double t = std::abs(theta) > 1e150
                             ? 0.5 / theta
                             : (theta >= 0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1.0));
        const double c = 1.0 / std::sqrt(t * t + 1.0), s = t * c;
        for (std::size_t k = 0; k < N; ++k) {  // columns p, q
          const double akp = a[k * N + p], akq = a[k * N + q];
          a[k * N + p] = c * akp - s * akq;
          a[k * N + q] = s * akp + c * akq;
        }
        for (std::size_t k = 0; k < N; ++k) {  // rows p, q
          const double apk = a[p * N + k], aqk = a[q * N + k];
          a[p * N + k] = c * apk - s * aqk;
          a[q * N + k] = s * apk + c * aqk;
        }
        a[p * N + q] = a[q * N + p] = 0.0;
        for (std::size_t k = 0; k < N; ++k) {
          const double vkp = v[k * N + p], vkq = v[k * N + q];
          v[k * N + p] = c * vkp - s * vkq;
          v[k * N + q] = s * vkp + c * vkq;
        }
      }
    }
  }
  if (!converged) throw std::runtime_error("symmetric_eigen: Jacobi did not converge in 100 sweeps");

  std::vector<std::size_t> order(N);
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t x, std::size_t y) { return a[x * N + x] > a[y * N + y]; });
  SymmetricEigen out{n, std::vector<double>(N), std::vector<double>(N * N)};
  for (std::size_t k = 0; k < N; ++k) {
    const std::size_t col = order[k];
    out.values[k] = a[col * N + col];
    std::size_t big = 0;
    for (std::size_t i = 1; i < N; ++i)
      if (std::abs(v[i * N + col]) > std::abs(v[big * N + col])) big = i;
    const double sign = v[big * N + col] < 0 ? -1.0 : 1.0;
    for (std::size_t i = 0; i < N; ++i) out.vectors[k * N + i] = sign * v[i * N + col];
  }
  return out;
}

namespace {

// Eigenvalues of a PSD matrix with rounding noise removed: values in [−1e-9·λmax, 0) become 0,
// more negative ones mean the matrix is not PSD.
void clip_psd(std::vector<double>& values, const char* who, const char* what) {
  double vmax = 0;
  for (double v : values) vmax = std::max(vmax, std::abs(v));
  for (double& v : values) {
    if (v < -1e-9 * vmax)
      fail(std::string(who) + ": " + what + " is not positive semi-definite (eigenvalue " + num(v) + ")");
    v = std::max(v, 0.0);
  }
}

std::vector<double> matmul(const std::vector<double>& a, const std::vector<double>& b, std::size_t n) {
  std::vector<double> c(n * n, 0.0);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t k = 0; k < n; ++k) {
      const double aik = a[i * n + k];
      for (std::size_t j = 0; j < n; ++j) c[i * n + j] += aik * b[k * n + j];
    }
  return c;
}

// Singular values of a square n×n matrix (row-major) by one-sided Jacobi (Hestenes 1958):
// rotate column pairs until all are orthogonal; the column norms are then the singular values,
// each accurate to rounding of ‖B‖ in absolute terms.
std::vector<double> singular_values(const std::vector<double>& b, std::size_t n) {
  std::vector<double> u(n * n);  // column-major copy: column j is u[j·n .. j·n + n)
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = 0; j < n; ++j) u[j * n + i] = b[i * n + j];
  bool converged = false;
  for (int sweep = 0; sweep < 100 && !converged; ++sweep) {
    converged = true;
    for (std::size_t p = 0; p < n; ++p)
      for (std::size_t q = p + 1; q < n; ++q) {
        double* up = u.data() + p * n;
        double* uq = u.data() + q * n;
        double alpha = 0, beta = 0, gamma = 0;
        for (std::size_t k = 0; k < n; ++k) {
          alpha += up[k] * up[k];
          beta += uq[k] * uq[k];
          gamma += up[k] * uq[k];
        }
        if (gamma == 0 || std::abs(gamma) <= 1e-15 * std::sqrt(alpha * beta)) continue;
        converged = false;
        const double zeta = (beta - alpha) / (2.0 * gamma);
        const double t = std::abs(zeta) > 1e150
                             ? 0.5 / zeta
                             : (zeta >= 0 ? 1.0 : -1.0) / (std::abs(zeta) + std::sqrt(1.0 + zeta * zeta));
        const double c = 1.0 / std::sqrt(1.0 + t * t), s = c * t;
        for (std::size_t k = 0; k < n; ++k) {
          const double a = up[k], bb = uq[k];
          up[k] = c * a - s * bb;
          uq[k] = s * a + c * bb;
        }
      }
  }
  if (!converged) throw std::runtime_error("singular_values: one-sided Jacobi did not converge in 100 sweeps");
  std::vector<double> sv(n);
  for (std::size_t j = 0; j < n; ++j) {
    double ss = 0;
    for (std::size_t k = 0; k < n; ++k) ss += u[j * n + k] * u[j * n + k];
    sv[j] = std::sqrt(ss);
  }
  return sv;
}

std::vector<double> sqrtm_psd_named(const std::vector<double>& a, int n, const char* who, const char* what) {
  SymmetricEigen e = symmetric_eigen(a, n);
  clip_psd(e.values, who, what);
  const std::size_t N = static_cast<std::size_t>(n);
  std::vector<double> r(N * N, 0.0);
  for (std::size_t k = 0; k < N; ++k) {
    const double s = std::sqrt(e.values[k]);
    if (s == 0) continue;
    const double* vk = e.vectors.data() + k * N;
    for (std::size_t i = 0; i < N; ++i)
      for (std::size_t j = i; j < N; ++j) r[i * N + j] += s * vk[i] * vk[j];
  }
  for (std::size_t i = 0; i < N; ++i)  // mirror: exactly symmetric
    for (std::size_t j = 0; j < i; ++j) r[i * N + j] = r[j * N + i];
  return r;
}

}  // namespace

std::vector<double> sqrtm_psd(const std::vector<double>& a, int n) {
  return sqrtm_psd_named(a, n, "sqrtm_psd", "matrix");
}

// ---- §4.1 Fréchet distance --------------------------------------------------------------------------

MeanCov mean_cov(const std::vector<const float*>& rows, int dim) {
  const char* who = "mean_cov";
  check_dim(dim, who, "dim");
  if (rows.size() < 2) fail("mean_cov: needs at least 2 rows, got " + sz(rows.size()));
  check_rows(rows, dim, who, "input");
  const std::size_t D = static_cast<std::size_t>(dim), n = rows.size();
  MeanCov mc{dim, n, std::vector<double>(D, 0.0), std::vector<double>(D * D, 0.0)};
  for (const float* r : rows)
    for (std::size_t k = 0; k < D; ++k) mc.mean[k] += r[k];
  for (double& m : mc.mean) m /= static_cast<double>(n);
  std::vector<double> z(D);
  for (const float* r : rows) {
    for (std::size_t k = 0; k < D; ++k) z[k] = r[k] - mc.mean[k];
    for (std::size_t a = 0; a < D; ++a)
      for (std::size_t b = a; b < D; ++b) mc.cov[a * D + b] += z[a] * z[b];
  }
  for (std::size_t a = 0; a < D; ++a)
    for (std::size_t b = a; b < D; ++b)
      mc.cov[b * D + a] = mc.cov[a * D + b] = mc.cov[a * D + b] / static_cast<double>(n - 1);
  return mc;
}

double frechet_distance(const std::vector<double>& mu1, const std::vector<double>& cov1, const std::vector<double>& mu2,
                        const std::vector<double>& cov2, int dim) {
  const char* who = "frechet_distance";
  check_dim(dim, who, "dim");
  const std::size_t D = static_cast<std::size_t>(dim);
  if (mu1.size() != D) fail("frechet_distance: mu1 has " + sz(mu1.size()) + " entries for dim " + sz(D));
  if (mu2.size() != D) fail("frechet_distance: mu2 has " + sz(mu2.size()) + " entries for dim " + sz(D));
  if (cov1.size() != D * D) fail("frechet_distance: cov1 has " + sz(cov1.size()) + " entries, expected " + sz(D * D));
  if (cov2.size() != D * D) fail("frechet_distance: cov2 has " + sz(cov2.size()) + " entries, expected " + sz(D * D));
  check_finite_vector(mu1, who, "mu1");
  check_finite_vector(mu2, who, "mu2");
  // Tr((Σ1Σ2)^{1/2}) = Tr((√Σ1·Σ2·√Σ1)^{1/2}) = Σ singular values of B = √Σ2·√Σ1, since
  // √Σ1·Σ2·√Σ1 = BᵀB. Taking B's singular values directly (one-sided Jacobi) instead of the square
  // roots of BᵀB's eigenvalues keeps near-zero ones at rounding level ε·‖B‖; the square root of an
  // eigenvalue at rounding level would be √ε·‖B‖ (~1e-8), which rank-deficient covariances
  // (fewer windows than latent dimensions) turn into a visibly non-zero FGD of identical sets.
  const std::vector<double> s1 = sqrtm_psd_named(cov1, dim, who, "cov1");
  const std::vector<double> s2 = sqrtm_psd_named(cov2, dim, who, "cov2");
  double tr_sqrt = 0;
  for (double sv : singular_values(matmul(s2, s1, D), D)) tr_sqrt += sv;
  double dmu2 = 0, tr1 = 0, tr2 = 0;
  for (std::size_t k = 0; k < D; ++k) {
    dmu2 += (mu1[k] - mu2[k]) * (mu1[k] - mu2[k]);
    tr1 += cov1[k * D + k];
    tr2 += cov2[k * D + k];
  }
  const double fd = dmu2 + tr1 + tr2 - 2.0 * tr_sqrt;
  if (fd < 0) {
    // Mathematically >= 0; a slightly negative value is cancellation between the traces.
    if (fd >= -1e-10 * (dmu2 + tr1 + tr2)) return 0.0;
    throw std::runtime_error("frechet_distance: negative result " + num(fd) + " (numerical failure)");
  }
  return fd;
}

double frechet_distance(const MeanCov& a, const MeanCov& b) {
  if (a.dim != b.dim)
    fail("frechet_distance: dimensions differ (" + std::to_string(a.dim) + " vs " + std::to_string(b.dim) + ")");
  return frechet_distance(a.mean, a.cov, b.mean, b.cov, a.dim);
}

}  // namespace behave::core::metrics
