// §3.1 KDE and §3.2 PCA (kde_pca.hpp); this file adds only the numerical choices behind them.
#include "behave/core/metrics/kde_pca.hpp"

#include "behave/core/metrics/frechet.hpp"
#include "detail.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace behave::core::metrics {

using namespace detail;

// ---- §3.1 KDE ------------------------------------------------------------------------------------

namespace {

// Fit rows are stored in tiles of kTile rows, each tile transposed (dimension-major) so the
// distance loop runs over contiguous fit rows and vectorises without reassociating sums, and
// one tile (kTile·d doubles, ~115 kB at d = 28) stays in cache while every score row visits it.
// (Blocking several score rows per pass was tried and was no faster with g++ 12 at -O2/-O3.)
constexpr std::size_t kTile = 512;

// log p for every score row and every bandwidth at once: distances do not depend on h, so the
// bandwidth search pays for them once. Inputs are validated by the callers.
std::vector<std::vector<double>> kde_multi(const std::vector<const float*>& fit, const std::vector<const float*>& score,
                                           int d, const std::vector<double>& hs) {
  const std::size_t n = fit.size(), m = score.size(), dd = static_cast<std::size_t>(d);
  std::vector<double> tiles(n * dd);
  for (std::size_t t0 = 0; t0 < n; t0 += kTile) {
    const std::size_t len = std::min(kTile, n - t0);
    double* tile = tiles.data() + t0 * dd;
    for (std::size_t i = 0; i < len; ++i)
      for (std::size_t k = 0; k < dd; ++k) tile[k * len + i] = fit[t0 + i][k];
  }
  std::vector<double> xs(m * dd);
  for (std::size_t j = 0; j < m; ++j)
    for (std::size_t k = 0; k < dd; ++k) xs[j * dd + k] = score[j][k];

  const std::size_t nh = hs.size();
  std::vector<double> inv2h2(nh);
  for (std::size_t a = 0; a < nh; ++a) inv2h2[a] = 1.0 / (2.0 * hs[a] * hs[a]);
  // Running logsumexp per (h, score row): largest exponent so far and the sum of exp(e − max).
  std::vector<double> run_max(nh * m, -std::numeric_limits<double>::infinity()), run_sum(nh * m, 0.0);
  std::vector<double> dist(kTile);

  // Folds one tile's squared distances from score row j into its running logsumexp, per h.
  auto accumulate = [&](std::size_t j, const double* dj, std::size_t len) {
    const double dmin = *std::min_element(dj, dj + len);
    for (std::size_t a = 0; a < nh; ++a) {
      // The nearest fit row gives the largest term, exp(0) = 1, and the others are taken relative
      // to it, so nothing overflows and the sum is >= 1: no log(0) however far x is from the data.
      // Terms below e^-50 are skipped: even 10^6 of them change the sum by < 2e-16 (its rounding),
      // and at small h they are most of the work.
      const double c = inv2h2[a];
      double sum = 0;
      for (std::size_t i = 0; i < len; ++i) {
        const double e = (dj[i] - dmin) * c;
        if (e < 50.0) sum += std::exp(-e);
      }
      const double emax = -dmin * c;
      double& M = run_max[a * m + j];
      double& S = run_sum[a * m + j];
      if (emax > M) {
        S = S * std::exp(M - emax) + sum;
        M = emax;
      } else {
        S += sum * std::exp(emax - M);
      }
    }
  };

  for (std::size_t t0 = 0; t0 < n; t0 += kTile) {
    const std::size_t len = std::min(kTile, n - t0);
    const double* tile = tiles.data() + t0 * dd;
    for (std::size_t j = 0; j < m; ++j) {
      double* __restrict dj = dist.data();
      const double* x = xs.data() + j * dd;
      std::fill(dj, dj + len, 0.0);
      for (std::size_t k = 0; k < dd; ++k) {
        const double xk = x[k];
        const double* __restrict col = tile + k * len;
        for (std::size_t i = 0; i < len; ++i) {
          const double e = xk - col[i];
          dj[i] += e * e;
        }
      }
      accumulate(j, dj, len);
    }
  }
  std::vector<std::vector<double>> out(nh, std::vector<double>(m));
  const double logn = std::log(static_cast<double>(n));
  for (std::size_t a = 0; a < nh; ++a) {
    const double norm = logn + 0.5 * d * std::log(2.0 * kPi * hs[a] * hs[a]);
    for (std::size_t j = 0; j < m; ++j) out[a][j] = run_max[a * m + j] + std::log(run_sum[a * m + j]) - norm;
  }
  return out;
}

void check_bandwidth(double h, const char* who) {
  if (!(std::isfinite(h) && h > 0)) fail(std::string(who) + ": bandwidth h = " + num(h) + ", must be finite and > 0");
}

}  // namespace

std::vector<double> kde_log_densities(const std::vector<const float*>& fit, const std::vector<const float*>& score,
                                      int d, double h) {
  const char* who = "kde";
  check_dim(d, who);
  check_bandwidth(h, who);
  if (fit.empty()) fail("kde: fit set is empty");
  if (score.empty()) fail("kde: score set is empty");
  check_rows(fit, d, who, "fit");
  check_rows(score, d, who, "score");
  return std::move(kde_multi(fit, score, d, {h})[0]);
}

KdeScore kde_score(const std::vector<const float*>& fit, const std::vector<const float*>& score, int d, double h) {
  const std::vector<double> lp = kde_log_densities(fit, score, d, h);
  return {mean(lp), std_population(lp), h, fit.size(), score.size()};
}

KdeBandwidth kde_select_bandwidth(const std::vector<std::vector<const float*>>& folds, int d,
                                  const std::vector<double>& grid) {
  const char* who = "kde_select_bandwidth";
  check_dim(d, who);
  if (folds.size() < 2) fail(std::string(who) + ": needs at least 2 folds, got " + sz(folds.size()));
  if (grid.empty()) fail(std::string(who) + ": bandwidth grid is empty");
  for (double h : grid) check_bandwidth(h, who);
  for (std::size_t f = 0; f < folds.size(); ++f) {
    if (folds[f].empty()) fail(std::string(who) + ": fold " + sz(f) + " is empty");
    const std::string what = "fold " + sz(f);
    check_rows(folds[f], d, who, what.c_str());
  }
  KdeBandwidth out{grid.front(), grid, std::vector<double>(grid.size(), 0.0)};
  for (std::size_t f = 0; f < folds.size(); ++f) {
    std::vector<const float*> fit;
    for (std::size_t g = 0; g < folds.size(); ++g)
      if (g != f) fit.insert(fit.end(), folds[g].begin(), folds[g].end());
    const auto lp = kde_multi(fit, folds[f], d, grid);
    for (std::size_t a = 0; a < grid.size(); ++a) out.mean_loglik[a] += mean(lp[a]) / static_cast<double>(folds.size());
  }
  std::size_t best = 0;
  for (std::size_t a = 1; a < grid.size(); ++a)
    if (out.mean_loglik[a] > out.mean_loglik[best]) best = a;
  out.h = grid[best];
  return out;
}

std::vector<std::vector<int>> folds_by_file(const std::vector<std::size_t>& file_sizes, int k) {
  if (k < 2) fail("folds_by_file: k = " + std::to_string(k) + ", must be >= 2");
  const std::size_t n = file_sizes.size(), kk = static_cast<std::size_t>(k);
  if (n < kk) fail("folds_by_file: " + sz(n) + " files for " + std::to_string(k) + " folds");
  std::vector<double> cum(n + 1, 0.0);
  for (std::size_t i = 0; i < n; ++i) cum[i + 1] = cum[i] + static_cast<double>(file_sizes[i]);
  if (cum[n] == 0) fail("folds_by_file: the files have no frames");
  std::vector<std::size_t> b(kk + 1, 0);
  b[kk] = n;
  for (std::size_t j = 1; j < kk; ++j) {
    const double target = cum[n] * static_cast<double>(j) / static_cast<double>(kk);
    std::size_t best = 0;
    for (std::size_t i = 1; i <= n; ++i)
      if (std::abs(cum[i] - target) < std::abs(cum[best] - target)) best = i;
    b[j] = best;
  }
  // Every fold needs a file: push boundaries forward past empty folds, then back from the end.
  for (std::size_t j = 1; j < kk; ++j) b[j] = std::max(b[j], b[j - 1] + 1);
  for (std::size_t j = kk - 1; j >= 1; --j) b[j] = std::min(b[j], b[j + 1] - 1);
  std::vector<std::vector<int>> folds(kk);
  for (std::size_t j = 0; j < kk; ++j)
    for (std::size_t i = b[j]; i < b[j + 1]; ++i) folds[j].push_back(static_cast<int>(i));
  return folds;
}

// ---- §3.2 PCA ----------------------------------------------------------------------------------------

Pca2 pca2(const std::vector<const float*>& real, const std::vector<const float*>& gen, int d) {
  const char* who = "pca2";
  if (d < 2) fail("pca2: d = " + std::to_string(d) + ", must be >= 2");
  if (real.size() < 2) fail("pca2: real set needs at least 2 rows, got " + sz(real.size()));
  if (gen.empty()) fail("pca2: generated set is empty");
  check_rows(real, d, who, "real");
  check_rows(gen, d, who, "generated");
  const std::size_t D = static_cast<std::size_t>(d), nr = real.size();
  Pca2 out;
  out.mean.assign(D, 0.0);
  out.scale.assign(D, 0.0);
  for (const float* r : real)
    for (std::size_t k = 0; k < D; ++k) out.mean[k] += r[k];
  for (double& m : out.mean) m /= static_cast<double>(nr);
  for (const float* r : real)
    for (std::size_t k = 0; k < D; ++k) out.scale[k] += (r[k] - out.mean[k]) * (r[k] - out.mean[k]);
  for (double& s : out.scale) {
    s = std::sqrt(s / static_cast<double>(nr));
    if (s == 0) s = 1.0;  // a constant channel stays 0 after centring (sklearn StandardScaler does the same)
  }
  auto standardise = [&](const float* r, std::vector<double>& z) {
    for (std::size_t k = 0; k < D; ++k) z[k] = (r[k] - out.mean[k]) / out.scale[k];
  };
  std::vector<double> cov(D * D, 0.0), zmean(D, 0.0), z(D);
  std::vector<double> zs(nr * D);
  for (std::size_t i = 0; i < nr; ++i) {
    standardise(real[i], z);
    std::copy(z.begin(), z.end(), zs.begin() + static_cast<std::ptrdiff_t>(i * D));
    for (std::size_t k = 0; k < D; ++k) zmean[k] += z[k];
  }
  for (double& m : zmean) m /= static_cast<double>(nr);
  for (std::size_t i = 0; i < nr; ++i) {
    const double* zi = zs.data() + i * D;
    for (std::size_t a = 0; a < D; ++a)
      for (std::size_t b = a; b < D; ++b) cov[a * D + b] += (zi[a] - zmean[a]) * (zi[b] - zmean[b]);
  }
  for (std::size_t a = 0; a < D; ++a)
    for (std::size_t b = a; b < D; ++b) cov[b * D + a] = cov[a * D + b] = cov[a * D + b] / static_cast<double>(nr);
  double total = 0;
  for (std::size_t a = 0; a < D; ++a) total += cov[a * D + a];
  if (!(total > 0)) fail("pca2: real rows have zero variance");
  const SymmetricEigen e = symmetric_eigen(cov, d);
  for (int c = 0; c < 2; ++c) {
    out.components[c].assign(e.vectors.begin() + c * d, e.vectors.begin() + (c + 1) * d);
    out.explained_ratio[c] = std::max(e.values[c], 0.0) / total;
  }
  auto project = [&](const std::vector<const float*>& rows, std::vector<std::array<double, 2>>& proj) {
    proj.resize(rows.size());
    for (std::size_t i = 0; i < rows.size(); ++i) {
      standardise(rows[i], z);
      for (int c = 0; c < 2; ++c) {
        double p = 0;
        for (std::size_t k = 0; k < D; ++k) p += (z[k] - zmean[k]) * out.components[c][k];
        proj[i][c] = p;
      }
    }
  };
  project(real, out.real_proj);
  project(gen, out.gen_proj);
  auto plane_stats = [](const std::vector<std::array<double, 2>>& p, std::array<double, 2>& mu, double& tr) {
    mu = {0, 0};
    for (const auto& q : p) mu[0] += q[0], mu[1] += q[1];
    mu[0] /= static_cast<double>(p.size());
    mu[1] /= static_cast<double>(p.size());
    tr = 0;
    for (const auto& q : p) tr += (q[0] - mu[0]) * (q[0] - mu[0]) + (q[1] - mu[1]) * (q[1] - mu[1]);
    tr /= static_cast<double>(p.size());
  };
  std::array<double, 2> mr, mg;
  double tr_r, tr_g;
  plane_stats(out.real_proj, mr, tr_r);
  plane_stats(out.gen_proj, mg, tr_g);
  if (!(tr_r > 0)) fail("pca2: real rows have zero variance in the PC plane");
  out.shift = std::hypot(mg[0] - mr[0], mg[1] - mr[1]) / std::sqrt(tr_r);
  out.spread = std::sqrt(tr_g / tr_r);
  return out;
}

}  // namespace behave::core::metrics
