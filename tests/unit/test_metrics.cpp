// Objective metrics (evaluation.md §3–§4): every metric on inputs whose answer is known in
// closed form or worked out by hand (scipy/numpy results are quoted where they define the rule).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

#include "behave/core/metrics.hpp"
#include "behave/core/rng.hpp"

using namespace behave::core;
using namespace behave::core::metrics;

namespace {

constexpr double kPi = 3.14159265358979323846;

// Seeded standard normal draws, identical on every platform (core::Rng, rng.hpp).
struct Gauss {
  Rng rng;
  explicit Gauss(std::uint64_t seed) : rng(seed) {}
  double operator()() { return rng.normal(); }
};

std::vector<float> gaussian_rows(std::size_t n, int d, double sigma, std::uint64_t seed) {
  Gauss g(seed);
  std::vector<float> x(n * static_cast<std::size_t>(d));
  for (float& v : x) v = static_cast<float>(sigma * g());
  return x;
}

std::vector<const float*> row_ptrs(const std::vector<float>& flat, int d) {
  std::vector<const float*> r;
  for (std::size_t i = 0; i < flat.size(); i += static_cast<std::size_t>(d)) r.push_back(flat.data() + i);
  return r;
}

Sequence zeros(std::size_t n) {
  Sequence s;
  s.y.assign(n, Frame{});
  return s;
}

// Expects fn() to throw std::invalid_argument whose message contains `part`.
template <class F>
void expect_invalid(F fn, const std::string& part) {
  try {
    fn();
    ADD_FAILURE() << "no exception, expected one mentioning \"" << part << "\"";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << "message: " << e.what();
  }
}

}  // namespace

// ---- Helpers -------------------------------------------------------------------------------------

TEST(MetricsHelpers, SubsampleIsSeededSortedAndDistinct) {
  const auto a = subsample(1000, 50, 9), b = subsample(1000, 50, 9), c = subsample(1000, 50, 10);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  ASSERT_EQ(a.size(), 50u);
  for (std::size_t i = 1; i < a.size(); ++i) EXPECT_LT(a[i - 1], a[i]);
  EXPECT_LT(a.back(), 1000u);
  const auto all = subsample(5, 10, 1);
  EXPECT_EQ(all, (std::vector<std::size_t>{0, 1, 2, 3, 4}));
  expect_invalid([] { subsample(5, 0, 1); }, "subsample: max is 0");
}

TEST(MetricsHelpers, PercentileIsNumpyLinear) {
  // numpy 1.24: np.percentile([1,2,3,4,5,10], [0,5,50,95,100,99.5]) = 1, 1.25, 3.5, 8.75, 10, 9.874999999999998
  const std::vector<double> x = {10, 1, 5, 3, 2, 4};
  EXPECT_DOUBLE_EQ(percentile(x, 0), 1.0);
  EXPECT_DOUBLE_EQ(percentile(x, 5), 1.25);
  EXPECT_DOUBLE_EQ(percentile(x, 50), 3.5);
  EXPECT_DOUBLE_EQ(percentile(x, 95), 8.75);
  EXPECT_DOUBLE_EQ(percentile(x, 100), 10.0);
  EXPECT_DOUBLE_EQ(percentile(x, 99.5), 9.874999999999998);
  EXPECT_DOUBLE_EQ(percentile({7}, 30), 7.0);
  expect_invalid([] { percentile({}, 50); }, "percentile: sample is empty");
  expect_invalid([] { percentile({1, 2}, 101); }, "must be in [0, 100]");
  expect_invalid([] { percentile({1, NAN}, 50); }, "x[1] is NaN");
}

TEST(MetricsHelpers, MeanStdVariantsAndSummary) {
  const std::vector<double> x = {2, 4, 4, 4, 5, 5, 7, 9};
  EXPECT_DOUBLE_EQ(mean(x), 5.0);
  EXPECT_DOUBLE_EQ(variance_population(x), 4.0);
  EXPECT_DOUBLE_EQ(std_population(x), 2.0);
  EXPECT_DOUBLE_EQ(variance_sample(x), 32.0 / 7.0);
  EXPECT_DOUBLE_EQ(std_sample(x), std::sqrt(32.0 / 7.0));
  expect_invalid([] { variance_sample({1}); }, "needs at least 2 values");
  const Summary s = summarise(x);
  EXPECT_EQ(s.n, 8u);
  EXPECT_DOUBLE_EQ(s.median, 4.5);
  EXPECT_DOUBLE_EQ(s.p5, 2.0 + 0.35 * 2.0);  // pos 0.35 between 2 and 4
  const Summary e = summarise({});
  EXPECT_EQ(e.n, 0u);
  EXPECT_TRUE(std::isnan(e.mean) && std::isnan(e.median) && std::isnan(e.p5) && std::isnan(e.p95));
}

TEST(MetricsHelpers, GroupsChannelStatsAndSequenceChecks) {
  EXPECT_EQ(group_channels(Group::gaze).begin, 0u);
  EXPECT_EQ(group_channels(Group::gaze).end, 8u);
  EXPECT_EQ(group_channels(Group::head).begin, 8u);
  EXPECT_EQ(group_channels(Group::head).end, 11u);
  EXPECT_EQ(group_channels(Group::au).begin, 11u);
  EXPECT_EQ(group_channels(Group::au).end, 28u);
  ChannelValues v{};
  for (std::size_t c = 0; c < v.size(); ++c) v[c] = static_cast<double>(c);
  EXPECT_DOUBLE_EQ(group_mean(v, Group::head), 9.0);
  EXPECT_DOUBLE_EQ(group_mean(v, Group::au), 19.0);

  Sequence s = zeros(4);
  for (std::size_t t = 0; t < 4; ++t) s.y[t][3] = static_cast<float>(t);  // 0 1 2 3, frame 3 invalid
  s.valid = {1, 1, 1, 0};
  s.y[3][5] = NAN;  // invalid frames are never read
  const auto m = channel_mean({s}), sd = channel_std({s});
  EXPECT_DOUBLE_EQ(m[3], 1.0);
  EXPECT_DOUBLE_EQ(sd[3], std::sqrt(2.0 / 3.0));
  EXPECT_EQ(valid_rows({s}).size(), 3u);
  EXPECT_EQ(count_valid({s}), 3u);
  s.valid[3] = 1;
  expect_invalid([&] { channel_mean({s}); }, "channel_mean: sequence 0 frame 3 channel 5 (gaze_1_z) is NaN");
  s.valid = {1, 1};
  expect_invalid([&] { channel_mean({s}); }, "has 2 validity flags for 4 frames");
  expect_invalid([] { channel_mean({}); }, "no valid frame");
}

// ---- §3.1 KDE --------------------------------------------------------------------------------------

namespace {
// Mean over the score rows of log N(x; 0, (1 + h²) I): the KDE of N(0, I) data is in expectation
// exactly the data density convolved with the kernel.
double smoothed_gaussian_loglik(const std::vector<const float*>& rows, int d, double h) {
  const double v = 1.0 + h * h;
  double s = 0;
  for (const float* r : rows) {
    double q = 0;
    for (int k = 0; k < d; ++k) q += static_cast<double>(r[k]) * r[k];
    s += -0.5 * q / v - 0.5 * d * std::log(2.0 * kPi * v);
  }
  return s / static_cast<double>(rows.size());
}
}  // namespace

TEST(MetricsKde, GaussianSampleMatchesTheSmoothedDensity) {
  // n = 4000 fit draws of N(0, I_d), m = 500 fresh score draws. The KDE's expectation is
  // N(0, (1 + h²)I); what remains is the Monte-Carlo spread of the fit sample and the Jensen
  // bias of the log (−Var[p̂/p]/2, Var ≈ ∏_k (ratio per dim)/n, which grows exponentially with d).
  // Tolerances, with the deviations seen over three seeds in brackets:
  //   d = 2,  h = 0.5: 0.005 nats/dim (≤ 0.0031);  d = 28, h = 1.5: 0.002 nats/dim (≤ 0.0005);
  //   d = 28, h = 1 (the grid's top): 0.02 nats/dim (0.008–0.010, the Jensen bias at this n).
  // A wrong normalisation (log n, d/2·log 2πh²) or kernel width is off by whole nats per dim.
  struct Case {
    int d;
    double h, tol_per_dim;
  };
  for (const Case c : {Case{2, 0.5, 0.005}, Case{28, 1.5, 0.002}, Case{28, 1.0, 0.02}}) {
    const auto fit = gaussian_rows(4000, c.d, 1.0, 11), score = gaussian_rows(500, c.d, 1.0, 12);
    const auto f = row_ptrs(fit, c.d), s = row_ptrs(score, c.d);
    const KdeScore k = kde_score(f, s, c.d, c.h);
    EXPECT_EQ(k.n_fit, 4000u);
    EXPECT_EQ(k.n_score, 500u);
    EXPECT_EQ(k.h, c.h);
    EXPECT_NEAR(k.mean, smoothed_gaussian_loglik(s, c.d, c.h), c.tol_per_dim * c.d) << "d = " << c.d;
    EXPECT_GT(k.std, 0.0);
  }
}

TEST(MetricsKde, MatchesADirectSumAcrossTiles) {
  // 2500 fit rows span three internal tiles; the streamed logsumexp must equal a direct sum.
  const int d = 3;
  const auto fit = gaussian_rows(2500, d, 1.0, 5), score = gaussian_rows(20, d, 1.5, 6);
  const auto f = row_ptrs(fit, d), s = row_ptrs(score, d);
  const double h = 0.2;
  const auto lp = kde_log_densities(f, s, d, h);
  ASSERT_EQ(lp.size(), 20u);
  for (std::size_t j = 0; j < s.size(); ++j) {
    long double sum = 0;
    for (const float* g : f) {
      long double q = 0;
      for (int k = 0; k < d; ++k)
        q += (static_cast<long double>(s[j][k]) - g[k]) * (static_cast<long double>(s[j][k]) - g[k]);
      sum += std::exp(-q / (2.0L * h * h));
    }
    const double ref = static_cast<double>(std::log(sum) - std::log(2500.0L)) - 0.5 * d * std::log(2.0 * kPi * h * h);
    EXPECT_NEAR(lp[j], ref, 1e-9) << j;
  }
}

TEST(MetricsKde, ClosedFormSmallCasesAndFarAwayPoints) {
  // Fit {0, 2}, h = 1, x = 1: p = (N(1; 0, 1) + N(1; 2, 1)) / 2 = N(1; 0, 1).
  const float fit1[] = {0.f, 2.f}, x1[] = {1.f};
  EXPECT_NEAR(kde_log_densities({&fit1[0], &fit1[1]}, {&x1[0]}, 1, 1.0)[0], -0.5 - 0.5 * std::log(2 * kPi), 1e-12);
  // 40 bandwidths away from the only fit point: exp(−800) underflows a naive sum to log(0) = −inf.
  const float zero[] = {0.f}, far[] = {40.f};
  const double lp = kde_log_densities({zero}, {far}, 1, 1.0)[0];
  EXPECT_TRUE(std::isfinite(lp));
  EXPECT_NEAR(lp, -800.0 - 0.5 * std::log(2 * kPi), 1e-9);
  // Same at the smallest grid bandwidth with two fit points: the nearest one dominates.
  const float two[] = {0.f, 0.01f}, x2[] = {0.41f};
  const double lp2 = kde_log_densities({&two[0], &two[1]}, {x2}, 1, 0.01)[0];
  const double e_near = -std::pow((0.41 - 0.01) / 0.01, 2) / 2, e_far = -std::pow(0.41 / 0.01, 2) / 2;
  const double ref = e_near + std::log1p(std::exp(e_far - e_near)) - std::log(2.0) - 0.5 * std::log(2 * kPi * 1e-4);
  EXPECT_NEAR(lp2, ref, 1e-6 * std::abs(ref));  // inputs are floats: relative tolerance
}

TEST(MetricsKde, BandwidthSelectionPicksTheObviousGridValue) {
  // 1-D N(0, σ²), 3 folds of 200. The CV optimum is near Silverman's 1.06·σ·400^(−1/5) ≈ 0.32σ,
  // so σ = 3 picks 1 and σ = 0.03 picks 0.01 (the grid is log-spaced by √10).
  const int d = 1;
  for (const auto& [sigma, expected] : {std::pair{3.0, 1.0}, std::pair{1.0, 0.316}, std::pair{0.03, 0.01}}) {
    std::vector<std::vector<float>> data;
    std::vector<std::vector<const float*>> folds;
    for (int f = 0; f < 3; ++f) data.push_back(gaussian_rows(200, d, sigma, 100 + static_cast<std::uint64_t>(f)));
    for (const auto& x : data) folds.push_back(row_ptrs(x, d));
    const KdeBandwidth b = kde_select_bandwidth(folds, d);
    EXPECT_EQ(b.h, expected) << "sigma " << sigma;
    ASSERT_EQ(b.mean_loglik.size(), 5u);
    ASSERT_EQ(b.grid, kKdeGrid);
    // The table is the mean of the three held-out means.
    const std::size_t best = static_cast<std::size_t>(std::find(b.grid.begin(), b.grid.end(), b.h) - b.grid.begin());
    double manual = 0;
    for (int f = 0; f < 3; ++f) {
      std::vector<const float*> fit;
      for (int g = 0; g < 3; ++g)
        if (g != f) fit.insert(fit.end(), folds[g].begin(), folds[g].end());
      manual += kde_score(fit, folds[f], d, b.h).mean / 3.0;
    }
    EXPECT_NEAR(b.mean_loglik[best], manual, 1e-9);
  }
}

TEST(MetricsKde, FoldsByFileAreContiguousAndBalanced) {
  using F = std::vector<std::vector<int>>;
  EXPECT_EQ(folds_by_file({100, 100, 100}), (F{{0}, {1}, {2}}));
  EXPECT_EQ(folds_by_file({10, 10, 10, 10, 10, 10}), (F{{0, 1}, {2, 3}, {4, 5}}));
  // cum = 0 5 10 110 115 120, targets 40 and 80: nearest boundaries 10 (index 2) and 110 (index 3).
  EXPECT_EQ(folds_by_file({5, 5, 100, 5, 5}), (F{{0, 1}, {2}, {3, 4}}));
  // One huge file: both targets fall at its end; boundaries are pushed so no fold is empty.
  EXPECT_EQ(folds_by_file({1000, 1, 1}), (F{{0}, {1}, {2}}));
  EXPECT_EQ(folds_by_file({1, 1000, 1, 1}, 2), (F{{0, 1}, {2, 3}}));
  expect_invalid([] { folds_by_file({1, 2}, 3); }, "folds_by_file: 2 files for 3 folds");
  expect_invalid([] { folds_by_file({0, 0, 0}); }, "no frames");
}

TEST(MetricsKde, BadInputIsRejectedWithItsName) {
  const float a[] = {0.f, 1.f}, nan_row[] = {0.f, NAN};
  expect_invalid([&] { kde_score({}, {a}, 2, 0.1); }, "kde: fit set is empty");
  expect_invalid([&] { kde_score({a}, {}, 2, 0.1); }, "kde: score set is empty");
  expect_invalid([&] { kde_score({a, nan_row}, {a}, 2, 0.1); }, "kde: fit row 1 is NaN at dimension 1");
  expect_invalid([&] { kde_score({a}, {a}, 2, 0.0); }, "bandwidth h = 0");
  expect_invalid([&] { kde_score({a}, {a}, 0, 0.1); }, "d = 0");
  expect_invalid([&] { kde_select_bandwidth({{a}}, 2); }, "needs at least 2 folds");
  expect_invalid([&] { kde_select_bandwidth({{a}, {}}, 2); }, "fold 1 is empty");
  expect_invalid([&] { kde_select_bandwidth({{a}, {a}}, 2, {0.1, -1}); }, "bandwidth h = -1");
}

// ---- §3.2 PCA -----------------------------------------------------------------------------------------

namespace {
// The 8 sign patterns (s1, s2, s3) ∈ {±1}³ (uncorrelated, mean 0, variance 1), mapped to
// x0 = s1 + s2/2, x1 = s1 − s2/2, x2 = s3: var 1.25, 1.25, 1 and corr(x0, x1) = 0.75/1.25 = 0.6.
// The standardised covariance [[1, .6, 0], [.6, 1, 0], [0, 0, 1]] has eigenvalues 1.6, 1, 0.4
// with eigenvectors (1, 1, 0)/√2, (0, 0, 1), (1, −1, 0)/√2.
std::vector<float> correlated_cube(double scale, double offset0) {
  std::vector<float> x;
  for (int i = 0; i < 8; ++i) {
    const double s1 = i & 1 ? 1 : -1, s2 = i & 2 ? 1 : -1, s3 = i & 4 ? 1 : -1;
    x.push_back(static_cast<float>(scale * (s1 + s2 / 2) + offset0));
    x.push_back(static_cast<float>(scale * (s1 - s2 / 2) + offset0));
    x.push_back(static_cast<float>(scale * s3));
  }
  return x;
}
}  // namespace

TEST(MetricsPca, FirstComponentFollowsTheStretchAndRatiosAreExact) {
  const auto x = correlated_cube(1.0, 0.0);
  const auto r = row_ptrs(x, 3);
  const Pca2 p = pca2(r, r, 3);
  const double h = 1 / std::sqrt(2.0);
  EXPECT_NEAR(p.components[0][0], h, 1e-12);
  EXPECT_NEAR(p.components[0][1], h, 1e-12);
  EXPECT_NEAR(p.components[0][2], 0, 1e-12);
  EXPECT_NEAR(std::abs(p.components[1][2]), 1, 1e-12);
  EXPECT_GT(p.components[1][2], 0);  // sign rule: largest |component| positive
  EXPECT_NEAR(p.explained_ratio[0], 1.6 / 3, 1e-12);
  EXPECT_NEAR(p.explained_ratio[1], 1.0 / 3, 1e-12);
  EXPECT_NEAR(p.mean[0], 0, 1e-12);
  EXPECT_NEAR(p.scale[0], std::sqrt(1.25), 1e-7);
  ASSERT_EQ(p.real_proj.size(), 8u);
  // Pattern 3 (s1 = s2 = 1): z = (1.5, 0.5)/√1.25 → projection on (1, 1, 0)/√2 = 2/√1.25/√2.
  EXPECT_NEAR(p.real_proj[3][0], 2 / std::sqrt(1.25) / std::sqrt(2.0), 1e-6);
  // Identical sets: no shift, no shrinkage.
  EXPECT_NEAR(p.shift, 0, 1e-12);
  EXPECT_NEAR(p.spread, 1, 1e-12);
}

TEST(MetricsPca, ShrunkAndShiftedGeneratedSets) {
  const auto real = correlated_cube(1.0, 0.0), half = correlated_cube(0.5, 0.0), moved = correlated_cube(1.0, 0.25);
  const auto r = row_ptrs(real, 3);
  const Pca2 shrunk = pca2(r, row_ptrs(half, 3), 3);
  EXPECT_NEAR(shrunk.spread, 0.5, 1e-12);
  EXPECT_NEAR(shrunk.shift, 0, 1e-12);
  // +0.25 on x0 and x1: standardised (0.25, 0.25)/√1.25, i.e. 0.25·√2/√1.25 along PC1; trΣ_r = 2.6.
  const Pca2 shifted = pca2(r, row_ptrs(moved, 3), 3);
  EXPECT_NEAR(shifted.shift, 0.25 * std::sqrt(2.0) / std::sqrt(1.25) / std::sqrt(2.6), 1e-7);
  EXPECT_NEAR(shifted.spread, 1, 1e-7);
  // A constant channel keeps scale 1 and adds no variance.
  std::vector<float> with_const;
  for (std::size_t i = 0; i < real.size(); i += 3)
    with_const.insert(with_const.end(), {real[i], real[i + 1], real[i + 2], 3.f});
  const Pca2 pc = pca2(row_ptrs(with_const, 4), row_ptrs(with_const, 4), 4);
  EXPECT_EQ(pc.scale[3], 1.0);
  EXPECT_NEAR(pc.explained_ratio[0], 1.6 / 3, 1e-12);
  const float c[] = {1.f, 1.f};
  expect_invalid([&] { pca2({c, c}, {c}, 2); }, "pca2: real rows have zero variance");
  expect_invalid([&] { pca2({c}, {c}, 2); }, "real set needs at least 2 rows");
  expect_invalid([&] { pca2(r, {}, 3); }, "generated set is empty");
}

// ---- Linear algebra -------------------------------------------------------------------------------------

TEST(MetricsLinalg, JacobiOnAKnownThreeByThree) {
  // Tridiagonal (−1, 2, −1): eigenvalues 2 + √2, 2, 2 − √2 with eigenvectors (1, −√2, 1)/2,
  // (1, 0, −1)/√2, (1, √2, 1)/2; signs follow the largest-|component|-positive rule
  // (first entry on the tie of the middle vector).
  const std::vector<double> a = {2, -1, 0, -1, 2, -1, 0, -1, 2};
  const SymmetricEigen e = symmetric_eigen(a, 3);
  const double r2 = std::sqrt(2.0);
  EXPECT_NEAR(e.values[0], 2 + r2, 1e-14);
  EXPECT_NEAR(e.values[1], 2, 1e-14);
  EXPECT_NEAR(e.values[2], 2 - r2, 1e-14);
  const double expect[3][3] = {{-0.5, r2 / 2, -0.5}, {1 / r2, 0, -1 / r2}, {0.5, r2 / 2, 0.5}};
  for (int k = 0; k < 3; ++k)
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(e.vectors[k * 3 + i], expect[k][i], 1e-14) << k << "," << i;
  expect_invalid([] { symmetric_eigen({1, 2, 3, 4}, 2); }, "symmetric_eigen: matrix is not symmetric");
  expect_invalid([] { symmetric_eigen({1, 2, 3}, 2); }, "matrix has 3 entries, expected 4");
  expect_invalid([] { symmetric_eigen({1, NAN, NAN, 1}, 2); }, "a[1] is NaN");
}

TEST(MetricsLinalg, LargerMatricesReconstructAndSqrtSquaresBack) {
  const int n = 32;
  Gauss g(3);
  std::vector<double> b(n * n), a(n * n, 0.0);
  for (double& v : b) v = g();
  for (int i = 0; i < n; ++i)  // A = B·Bᵀ/n + 0.1 I: symmetric positive definite
    for (int j = 0; j < n; ++j) {
      double s = 0;
      for (int k = 0; k < n; ++k) s += b[i * n + k] * b[j * n + k];
      a[i * n + j] = s / n + (i == j ? 0.1 : 0.0);
    }
  const SymmetricEigen e = symmetric_eigen(a, n);
  for (int k = 1; k < n; ++k) EXPECT_GE(e.values[k - 1], e.values[k]);
  double err = 0, orth = 0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      double s = 0, o = 0;
      for (int k = 0; k < n; ++k) {
        s += e.vectors[k * n + i] * e.values[k] * e.vectors[k * n + j];
        o += e.vectors[i * n + k] * e.vectors[j * n + k];
      }
      err = std::max(err, std::abs(s - a[i * n + j]));
      orth = std::max(orth, std::abs(o - (i == j ? 1.0 : 0.0)));
    }
  EXPECT_LT(err, 1e-12);
  EXPECT_LT(orth, 1e-12);
  const auto s = sqrtm_psd(a, n);
  double sq = 0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      double v = 0;
      for (int k = 0; k < n; ++k) v += s[i * n + k] * s[k * n + j];
      sq = std::max(sq, std::abs(v - a[i * n + j]));
      EXPECT_EQ(s[i * n + j], s[j * n + i]);
    }
  EXPECT_LT(sq, 1e-12);
  expect_invalid(
      [] {
        sqrtm_psd({1, 0, 0, -1}, 2);
      },
      "sqrtm_psd: matrix is not positive semi-definite (eigenvalue -1)");
}

// ---- §4.1 Fréchet distance ---------------------------------------------------------------------------------

TEST(MetricsFrechet, IdenticalSetsGiveZero) {
  const auto x = gaussian_rows(500, 8, 2.0, 21);
  const MeanCov mc = mean_cov(row_ptrs(x, 8), 8);
  EXPECT_NEAR(frechet_distance(mc, mc), 0.0, 1e-9);
  // Fewer windows than dimensions (rank-deficient covariance): still 0.
  const auto few = gaussian_rows(5, 8, 1.0, 22);
  const MeanCov mf = mean_cov(row_ptrs(few, 8), 8);
  EXPECT_NEAR(frechet_distance(mf, mf), 0.0, 1e-9);
}

TEST(MetricsFrechet, DiagonalAndNonCommutingGaussiansMatchTheFormula) {
  // Diagonal: ‖Δμ‖² + Σ(√a − √b)² = 6 + (1 − 2)² + (2 − 1)² + (3 − 0.5)² = 14.25.
  const std::vector<double> m1 = {0, 0, 0}, m2 = {1, 2, -1};
  const std::vector<double> c1 = {1, 0, 0, 0, 4, 0, 0, 0, 9}, c2 = {4, 0, 0, 0, 1, 0, 0, 0, 0.25};
  EXPECT_NEAR(frechet_distance(m1, c1, m2, c2, 3), 14.25, 1e-12);
  // Singular covariances on orthogonal axes: Σ1Σ2 = 0, so FD = tr Σ1 + tr Σ2 = 2.
  EXPECT_NEAR(frechet_distance({0, 0}, {1, 0, 0, 0}, {0, 0}, {0, 0, 0, 1}, 2), 2.0, 1e-15);
  // 2 × 2, Σ1Σ2 ≠ Σ2Σ1: Tr((Σ1Σ2)^{1/2}) = √(tr(Σ1Σ2) + 2√det(Σ1Σ2)).
  const std::vector<double> a = {2, 1, 1, 3}, b = {1, -0.5, -0.5, 2}, z = {0, 0};
  const double tr_ab = 2 * 1 + 1 * -0.5 + 1 * -0.5 + 3 * 2, det_ab = (6 - 1) * (2 - 0.25);
  const double expected = (2 + 3) + (1 + 2) - 2 * std::sqrt(tr_ab + 2 * std::sqrt(det_ab));
  EXPECT_NEAR(frechet_distance(z, a, z, b, 2), expected, 1e-12);
  EXPECT_NEAR(frechet_distance(z, b, z, a, 2), expected, 1e-12);  // symmetric
}

TEST(MetricsFrechet, SampleCovarianceAndErrors) {
  // Rows (1, 2), (3, 4), (5, 0): mean (3, 2); deviations x (−2, 0, 2), y (0, 2, −2); n − 1 = 2.
  const float r[] = {1, 2, 3, 4, 5, 0};
  const MeanCov mc = mean_cov({r, r + 2, r + 4}, 2);
  EXPECT_DOUBLE_EQ(mc.mean[0], 3.0);
  EXPECT_DOUBLE_EQ(mc.mean[1], 2.0);
  EXPECT_DOUBLE_EQ(mc.cov[0], 4.0);
  EXPECT_DOUBLE_EQ(mc.cov[1], -2.0);
  EXPECT_DOUBLE_EQ(mc.cov[2], -2.0);
  EXPECT_DOUBLE_EQ(mc.cov[3], 4.0);
  EXPECT_EQ(mc.n, 3u);
  expect_invalid([&] { mean_cov({r}, 2); }, "mean_cov: needs at least 2 rows");
  const MeanCov one = mean_cov({r, r + 2}, 1);
  expect_invalid([&] { frechet_distance(mc, one); }, "frechet_distance: dimensions differ (2 vs 1)");
  expect_invalid(
      [] {
        frechet_distance({0, 0}, {1, 0, 0, -1}, {0, 0}, {1, 0, 0, 1}, 2);
      },
      "cov1 is not positive semi-definite");
  expect_invalid([] { frechet_distance({0}, {1, 0, 0, 1}, {0, 0}, {1, 0, 0, 1}, 2); }, "mu1 has 1 entries for dim 2");
}

// ---- §4.2 Acceleration and jerk ------------------------------------------------------------------------------

TEST(MetricsDynamics, QuadraticAndCubicGiveTheirDerivatives) {
  Sequence s = zeros(10);
  for (std::size_t t = 0; t < 10; ++t) {
    const float u = static_cast<float>(t);
    s.y[t][0] = u * u;           // gaze: a = 2·fps² = 1800 exactly, j = 0
    s.y[t][11] = u * u * u;      // AU01: a_t = 6t·fps², j = 6·fps³ = 162000
    s.y[t][8] = u * u / 1024.f;  // head, rad: a = 2/1024·fps² rad/s²
  }
  const Dynamics d = acceleration_jerk({s});
  EXPECT_EQ(d.n_acc, 8u);   // t = 1 … 8
  EXPECT_EQ(d.n_jerk, 7u);  // t = 1 … 7
  EXPECT_EQ(d.mean_abs_acc[0], 1800.0);
  EXPECT_EQ(d.mean_abs_jerk[0], 0.0);
  EXPECT_EQ(d.mean_abs_acc[11], 5400.0 * 4.5);  // mean of 6t·900 over t = 1 … 8
  EXPECT_EQ(d.mean_abs_jerk[11], 162000.0);
  EXPECT_NEAR(d.mean_abs_acc[8], 2.0 / 1024 * 900 * 180 / kPi, 1e-9);  // degrees
  EXPECT_NEAR(d.group_acc[static_cast<std::size_t>(Group::gaze)], 1800.0 / 8, 1e-12);
  EXPECT_NEAR(d.group_acc[static_cast<std::size_t>(Group::au)], 5400.0 * 4.5 / 17, 1e-9);
  EXPECT_NEAR(d.group_jerk[static_cast<std::size_t>(Group::au)], 162000.0 / 17, 1e-9);
  const Dynamics rad = acceleration_jerk({s}, false);
  EXPECT_NEAR(rad.mean_abs_acc[8], 2.0 / 1024 * 900, 1e-12);
}

TEST(MetricsDynamics, InvalidFramesBreakRunsAndShortSetsAreNaN) {
  Sequence s = zeros(10);
  for (std::size_t t = 0; t < 10; ++t) s.y[t][0] = static_cast<float>(t * t);
  s.valid.assign(10, 1);
  s.valid[5] = 0;
  s.y[5][0] = NAN;  // never read
  // Runs [0, 5) and [6, 10): accelerations 3 + 2, jerks 2 + 1; nothing straddles frame 5.
  const Dynamics d = acceleration_jerk({s, zeros(3)});
  EXPECT_EQ(d.n_acc, 5u + 1u);
  EXPECT_EQ(d.n_jerk, 3u);
  EXPECT_DOUBLE_EQ(d.mean_abs_acc[0], 1800.0 * 5 / 6);  // the constant sequence adds a zero
  const Dynamics shortset = acceleration_jerk({zeros(2)});
  EXPECT_EQ(shortset.n_acc, 0u);
  EXPECT_TRUE(std::isnan(shortset.mean_abs_acc[0]));
  EXPECT_TRUE(std::isnan(shortset.group_jerk[0]));
  expect_invalid([] { acceleration_jerk({}); }, "acceleration_jerk: the set has no valid frame");
}

// ---- §4.3 Velocity histograms and Hellinger --------------------------------------------------------------------

TEST(MetricsHellinger, KnownDistributions) {
  EXPECT_DOUBLE_EQ(hellinger({1, 0}, {0, 1}), 1.0);
  EXPECT_DOUBLE_EQ(hellinger({0.25, 0.75}, {0.25, 0.75}), 0.0);
  // √P = (0.6, 0.8), √Q = (0.8, 0.6): ‖·‖² = 0.08, H = √0.04 = 0.2.
  EXPECT_NEAR(hellinger({0.36, 0.64}, {0.64, 0.36}), 0.2, 1e-15);
  // (½, ½) vs (1, 0): H² = ((1 − √½)² + ½)/2 = 1 − √½.
  EXPECT_NEAR(hellinger({0.5, 0.5}, {1, 0}), std::sqrt(1 - std::sqrt(0.5)), 1e-15);
  expect_invalid([] { hellinger({1}, {0.5, 0.5}); }, "hellinger: sizes differ (1 vs 2)");
  expect_invalid([] { hellinger({0.5, 0.4}, {0.5, 0.5}); }, "p sums to 0.9");
  expect_invalid([] { hellinger({1.5, -0.5}, {0.5, 0.5}); }, "p[1] = -0.5");
}

namespace {
// AU01 (channel 11) moving by the given steps in units of 1/32 (exact floats): speed = step·30/32.
Sequence stepping(const std::vector<int>& steps, std::size_t n) {
  Sequence s = zeros(n);
  int acc = 0;
  for (std::size_t t = 1; t < n; ++t) {
    acc += steps[(t - 1) % steps.size()];
    s.y[t][11] = static_cast<float>(acc) / 32.f;
  }
  return s;
}
}  // namespace

TEST(MetricsHellinger, VelocityHistogramsOnCraftedSpeeds) {
  // Real speeds alternate 0.9375 and 1.875 (steps 1/32 and 2/32): p99.5 = 1.875, so with 3 bins
  // the edges are 0, 0.625, 1.25, 1.875 and real = (0, ½, ½ | overflow 0).
  const Sequence real = stepping({1, 2}, 201);
  const HistogramPair same = velocity_histograms({real}, {real}, Group::au, 3);
  EXPECT_EQ(same.hellinger, 0.0);
  ASSERT_EQ(same.edges.size(), 4u);
  EXPECT_EQ(same.edges.back(), 1.875);
  EXPECT_EQ(same.real, (std::vector<double>{0, 0.5, 0.5, 0}));
  EXPECT_EQ(same.n_real, 200u);
  // Generated at 0.9375 only: (0, 1, 0, 0) against (0, ½, ½, 0).
  const HistogramPair slow = velocity_histograms({stepping({1}, 101)}, {real}, Group::au, 3);
  EXPECT_EQ(slow.gen, (std::vector<double>{0, 1, 0, 0}));
  EXPECT_NEAR(slow.hellinger, std::sqrt(1 - std::sqrt(0.5)), 1e-15);
  // 3/32 per frame (2.8125 > p99.5): all in the overflow bin, disjoint from the real ones.
  const HistogramPair fast = velocity_histograms({stepping({3}, 101)}, {real}, Group::au, 3);
  EXPECT_EQ(fast.gen.back(), 1.0);
  EXPECT_DOUBLE_EQ(fast.hellinger, 1.0);
  // A still (mean-pose) output: everything in bin 0.
  EXPECT_DOUBLE_EQ(velocity_histograms({zeros(50)}, {real}, Group::au, 3).hellinger, 1.0);
  // Default 40 bins + overflow.
  EXPECT_EQ(velocity_histograms({real}, {real}, Group::au).gen.size(), 41u);
  // Acceleration magnitudes: the alternating steps give |±1/32|·900 everywhere.
  const auto acc = kinematic_magnitudes({real}, Group::au, Kinematic::acceleration);
  ASSERT_EQ(acc.size(), 199u);
  for (double a : acc) EXPECT_EQ(a, 900.0 / 32);
  EXPECT_EQ(velocity_histograms({real}, {real}, Group::au, 4, Kinematic::acceleration).hellinger, 0.0);
  expect_invalid([&] { velocity_histograms({real}, {zeros(50)}, Group::au); },
                 "99.5th percentile of the real magnitudes is 0");
  expect_invalid([&] { velocity_histograms({zeros(1)}, {real}, Group::au); }, "generated set has no sample");
  expect_invalid([&] { velocity_histograms({real}, {real}, Group::au, 0); }, "bins = 0");
}

TEST(MetricsHellinger, HeadSpeedIsInDegreesAndUsesValidPairsOnly) {
  Sequence s = zeros(4);
  s.y[1][8] = 0.5f;
  s.y[2][8] = 1.0f;
  s.y[3][8] = 1.5f;
  s.valid = {1, 1, 0, 1};
  const auto v = kinematic_magnitudes({s}, Group::head, Kinematic::speed);
  ASSERT_EQ(v.size(), 1u);  // only the pair (0, 1)
  EXPECT_NEAR(v[0], 0.5 * 30 * 180 / kPi, 1e-9);
  EXPECT_NEAR(kinematic_magnitudes({s}, Group::head, Kinematic::speed, false)[0], 15.0, 1e-12);
}

// ---- §4.4 Beat alignment ---------------------------------------------------------------------------------------

TEST(MetricsBeats, FindPeaksMatchesScipy) {
  // x:      0  1  0  3  0  2  2  0  5  4  4.5 0     (indices 0 … 11)
  // Local maxima: 1, 3, the plateau 5–6 (its middle, rounded down: 5), 8, 10.
  // Prominences (walk outwards until a higher sample, take the higher of the two minima):
  //   1 → 1 − max(0, 0) = 1;  3 → 3 − max(0, 0) = 3;  5 → 2 − max(0, 0) = 2;  8 → 5;
  //   10 → 4.5 − max(4, 0) = 0.5 (the left walk stops at the 5 at index 8; its minimum is 4).
  // distance = 3: by height 8 removes 10 (2 apart); 3 removes 1 and 5; result 3, 8.
  // scipy 1.10 agrees: find_peaks(x) → [1 3 5 8 10], prominence=1 → [1 3 5 8], prominence=2.5 →
  // [3 8], distance=3 → [3 8], distance=3 & prominence=4 → [8].
  const std::vector<double> x = {0, 1, 0, 3, 0, 2, 2, 0, 5, 4, 4.5, 0};
  EXPECT_EQ(find_peaks(x, 0, 1), (std::vector<int>{1, 3, 5, 8, 10}));
  EXPECT_EQ(peak_prominences(x, {1, 3, 5, 8, 10}), (std::vector<double>{1, 3, 2, 5, 0.5}));
  EXPECT_EQ(find_peaks(x, 1, 1), (std::vector<int>{1, 3, 5, 8}));
  EXPECT_EQ(find_peaks(x, 2.5, 1), (std::vector<int>{3, 8}));
  EXPECT_EQ(find_peaks(x, 0, 3), (std::vector<int>{3, 8}));
  EXPECT_EQ(find_peaks(x, 4, 3), (std::vector<int>{8}));
  // Equal heights: the later peak is processed first (scipy: [0,2,0,2,0] → [3], [0,2,0,2,0,2,0] → [1 5]).
  EXPECT_EQ(find_peaks({0, 2, 0, 2, 0}, 0, 3), (std::vector<int>{3}));
  EXPECT_EQ(find_peaks({0, 2, 0, 2, 0, 2, 0}, 0, 3), (std::vector<int>{1, 5}));
  // Flat top (middle rounded down) and edges (never peaks).
  EXPECT_EQ(find_peaks({0, 1, 1, 1, 1, 0}, 0, 1), (std::vector<int>{2}));
  EXPECT_TRUE(find_peaks({1, 1, 0}, 0, 1).empty());
  EXPECT_TRUE(find_peaks({0, 1, 1}, 0, 1).empty());
  EXPECT_TRUE(find_peaks({}, 0, 1).empty());
  expect_invalid([&] { find_peaks(x, 0, 0); }, "find_peaks: min_distance_frames = 0");
  expect_invalid([&] { find_peaks(x, -1, 1); }, "min_prominence = -1");
}

TEST(MetricsBeats, AlignmentOfCoincidentShiftedAndEmptySets) {
  const std::vector<double> audio = {0.5, 1.0, 2.0, 3.7};
  BeatAlignment same = beat_alignment(audio, audio);
  ASSERT_TRUE(same.over_motion && same.over_audio);
  EXPECT_DOUBLE_EQ(*same.over_motion, 1.0);
  EXPECT_DOUBLE_EQ(*same.over_audio, 1.0);
  std::vector<double> shifted = {3.8, 0.6, 1.1, 2.1};  // +σ, unsorted
  const BeatAlignment off = beat_alignment(shifted, audio, 0.1);
  EXPECT_NEAR(*off.over_motion, std::exp(-0.5), 1e-12);
  EXPECT_NEAR(*off.over_audio, std::exp(-0.5), 1e-12);
  // Asymmetric: motion {0, 1} vs audio {0}: over motion (1 + e^{−50})/2, over audio 1.
  const BeatAlignment asym = beat_alignment({0, 1}, {0});
  EXPECT_NEAR(*asym.over_motion, (1 + std::exp(-50.0)) / 2, 1e-15);
  EXPECT_DOUBLE_EQ(*asym.over_audio, 1.0);
  EXPECT_EQ(asym.n_motion, 2u);
  const BeatAlignment none = beat_alignment({}, audio);
  EXPECT_FALSE(none.over_motion.has_value());
  EXPECT_FALSE(none.over_audio.has_value());
  EXPECT_EQ(none.n_motion, 0u);
  EXPECT_EQ(none.n_audio, 4u);
  // Pooled: the file without motion beats is skipped; the others pool per beat.
  const PooledBeatAlignment p = beat_alignment_pooled({{audio, audio}, {{}, audio}, {{0, 1}, {0}}});
  EXPECT_EQ(p.files_used, 2u);
  EXPECT_EQ(p.files_skipped, 1u);
  EXPECT_EQ(p.pooled.n_motion, 6u);
  EXPECT_NEAR(*p.pooled.over_motion, (4 + 1 + std::exp(-50.0)) / 6, 1e-15);
  EXPECT_NEAR(*p.pooled.over_audio, 5.0 / 5, 1e-15);
  expect_invalid([&] { beat_alignment(audio, audio, 0); }, "beat_alignment: sigma = 0");
  expect_invalid([&] { beat_alignment({NAN}, audio); }, "motion_s[0] is NaN");
}

TEST(MetricsBeats, HeadEyebrowAndLoudnessBeats) {
  // pose_Rx = sin(2πt/40): central-difference speed ∝ |cos(2πt/40)|, zero at t = 10, 30, 50, 70, 90;
  // the ±5-frame window must fit inside speeds 1 … 98, so all five qualify.
  Sequence s = zeros(100);
  for (std::size_t t = 0; t < 100; ++t) s.y[t][8] = static_cast<float>(std::sin(2 * kPi * static_cast<double>(t) / 40));
  const auto mb = motion_beats_head(s);
  ASSERT_EQ(mb.size(), 5u);
  for (std::size_t i = 0; i < mb.size(); ++i) EXPECT_DOUBLE_EQ(mb[i], (10.0 + 20.0 * static_cast<double>(i)) / 30);
  s.valid.assign(100, 1);
  s.valid[33] = 0;  // within 5 frames of the beat at 30 (its window needs speeds 25 … 35)
  EXPECT_EQ(motion_beats_head(s).size(), 4u);
  EXPECT_TRUE(motion_beats_head(zeros(100)).empty());  // a still head has no beats (strict minima)

  Sequence brows = zeros(80);
  auto bump = [&](std::size_t c, float h) {
    brows.y[c - 1][11] = h / 2;
    brows.y[c][11] = h;
    brows.y[c + 1][11] = h / 2;
  };
  bump(20, 1.0f);
  bump(50, 1.2f);
  bump(65, 0.3f);          // prominence 0.3 + AU02 below: under the 0.5 default
  brows.y[20][12] = 1.0f;  // AU02 adds to the first bump: total 2.0
  const auto eb = eyebrow_beats(brows);
  ASSERT_EQ(eb.size(), 2u);
  EXPECT_DOUBLE_EQ(eb[0], 20.0 / 30);
  EXPECT_DOUBLE_EQ(eb[1], 50.0 / 30);

  // Loudness: peaks 1.0 at 10 and 0.8 at 13 (3 frames apart, < 6: the lower goes), 0.05 at 40
  // (prominence under 0.5 × std ≈ 0.1), 0.9 at 50.
  std::vector<float> loud(60, 0.f);
  loud[10] = 1.0f;
  loud[13] = 0.8f;
  loud[40] = 0.05f;
  loud[50] = 0.9f;
  const auto lb = loudness_beats(loud);
  EXPECT_EQ(lb, (std::vector<double>{10.0 / 30, 50.0 / 30}));
  EXPECT_TRUE(loudness_beats(std::vector<float>(30, 2.f)).empty());
  expect_invalid([] { loudness_beats({}); }, "loudness_beats: loudness is empty");
}

// ---- §4.5 CCC / RMSE / Pearson -----------------------------------------------------------------------------

namespace {
// Channel c cycles through `pattern`, the other channels stay 0.
Sequence cycling(std::size_t n, std::size_t c, const std::vector<float>& pattern, float scale = 1, float offset = 0) {
  Sequence s = zeros(n);
  for (std::size_t t = 0; t < n; ++t) s.y[t][c] = scale * pattern[t % pattern.size()] + offset;
  return s;
}
}  // namespace

TEST(MetricsAgreement, IdenticalOffsetAndScaledChannels) {
  const std::vector<float> p = {0, 1, 2, 3};  // mean 1.5, population variance 1.25
  const Sequence real = cycling(120, 13, p);
  const ChannelAgreement same = agreement(real, real);
  EXPECT_EQ(same.n, 120u);
  EXPECT_DOUBLE_EQ(same.ccc[13], 1.0);
  EXPECT_DOUBLE_EQ(same.rmse[13], 0.0);
  EXPECT_DOUBLE_EQ(same.pearson[13], 1.0);
  // Offset c = 0.5: RMSE = c, CCC = 2σ²/(2σ² + c²) = 2.5/2.75, Pearson 1.
  const ChannelAgreement off = agreement(cycling(120, 13, p, 1, 0.5f), real);
  EXPECT_DOUBLE_EQ(off.rmse[13], 0.5);
  EXPECT_NEAR(off.ccc[13], 2.5 / 2.75, 1e-12);
  EXPECT_NEAR(off.pearson[13], 1.0, 1e-12);
  // Scale s = 2 on zero-mean data: CCC = 2sσ²/(σ² + s²σ²) = 4/5, Pearson 1.
  const std::vector<float> z = {-1.5, -0.5, 0.5, 1.5};
  const ChannelAgreement sc = agreement(cycling(120, 2, z, 2), cycling(120, 2, z));
  EXPECT_NEAR(sc.ccc[2], 0.8, 1e-12);
  EXPECT_NEAR(sc.pearson[2], 1.0, 1e-12);
  EXPECT_NEAR(sc.rmse[2], std::sqrt(1.25), 1e-12);  // |2x − x| = |x|
}

TEST(MetricsAgreement, ConstantChannelsFollowTheDocumentedConventions) {
  const std::vector<float> p = {0, 1, 2, 3};
  // Mean pose: a constant equal to the real mean gives CCC = 0 exactly, Pearson NaN, RMSE = σ.
  const ChannelAgreement mp = agreement(cycling(120, 13, {1.5f}), cycling(120, 13, p));
  EXPECT_EQ(mp.ccc[13], 0.0);
  EXPECT_TRUE(std::isnan(mp.pearson[13]));
  EXPECT_DOUBLE_EQ(mp.rmse[13], std::sqrt(1.25));
  // Identical constants (every other channel here is 0 in both): CCC 1, Pearson NaN.
  EXPECT_EQ(mp.ccc[0], 1.0);
  EXPECT_TRUE(std::isnan(mp.pearson[0]));
  // Different constants: CCC 0.
  EXPECT_EQ(agreement(cycling(10, 0, {1.f}), cycling(10, 0, {2.f})).ccc[0], 0.0);
  // Vector API.
  EXPECT_DOUBLE_EQ(ccc({1, 2, 3}, {1, 2, 3}), 1.0);
  EXPECT_DOUBLE_EQ(rmse({1, 2, 3}, {2, 3, 4}), 1.0);
  EXPECT_TRUE(std::isnan(pearson({1, 1, 1}, {1, 2, 3})));
  expect_invalid([] { ccc(std::vector<double>(120, 0.0), std::vector<double>(119, 0.0)); },
                 "ccc: lengths differ (120 vs 119)");
  expect_invalid([] { rmse({}, {}); }, "rmse: samples are empty");
}

TEST(MetricsAgreement, CroppingValidityAndExactPooling) {
  Sequence gen = cycling(10, 5, {0, 1, 3}), real = cycling(12, 5, {1, 1, 2, 5});
  real.valid.assign(12, 1);
  real.valid[4] = 0;
  real.y[4][5] = NAN;                     // invalid: never read
  EXPECT_EQ(agreement(gen, real).n, 9u);  // cropped to 10, minus one invalid frame

  // Pooling two files equals one concatenated file.
  Gauss g(31);
  Sequence a = zeros(50), b = zeros(70), ra = zeros(50), rb = zeros(70), cat = zeros(0), rcat = zeros(0);
  for (Sequence* s : {&a, &b, &ra, &rb})
    for (Frame& f : s->y)
      for (float& v : f) v = static_cast<float>(3 + g());
  cat.y = a.y;
  cat.y.insert(cat.y.end(), b.y.begin(), b.y.end());
  rcat.y = ra.y;
  rcat.y.insert(rcat.y.end(), rb.y.begin(), rb.y.end());
  const AgreementOverFiles over = agreement_over_files({{&a, &ra}, {&b, &rb}});
  const ChannelAgreement whole = agreement(cat, rcat);
  EXPECT_EQ(over.pooled.n, 120u);
  for (std::size_t c = 0; c < kNumOutputs; ++c) {
    EXPECT_NEAR(over.pooled.ccc[c], whole.ccc[c], 1e-12);
    EXPECT_NEAR(over.pooled.rmse[c], whole.rmse[c], 1e-12);
    EXPECT_NEAR(over.pooled.pearson[c], whole.pearson[c], 1e-12);
  }
  // Per-file mean ± population std.
  const double c0 = over.per_file[0].ccc[7], c1 = over.per_file[1].ccc[7];
  EXPECT_NEAR(over.ccc_mean[7], (c0 + c1) / 2, 1e-15);
  EXPECT_NEAR(over.ccc_std[7], std::abs(c0 - c1) / 2, 1e-15);
  EXPECT_EQ(over.ccc_files[7], 2u);
  // Constant files give NaN Pearson and drop out of that figure only.
  const Sequence k = cycling(20, 7, {1.f});
  const AgreementOverFiles withk = agreement_over_files({{&a, &ra}, {&k, &ra}});
  EXPECT_EQ(withk.pearson_files[7], 1u);
  EXPECT_EQ(withk.ccc_files[7], 2u);
  expect_invalid([] { agreement_over_files({}); }, "agreement_over_files: no pairs");
}

// ---- §4.6 Blinks ------------------------------------------------------------------------------------------

namespace {
Sequence blinks(std::size_t n, const std::vector<std::pair<std::size_t, std::size_t>>& runs) {
  Sequence s = zeros(n);
  for (auto& f : s.y) f[27] = 0.3f;
  for (const auto& [onset, len] : runs)
    for (std::size_t t = onset; t < onset + len; ++t) s.y[t][27] = 2.5f;
  return s;
}
}  // namespace

TEST(MetricsBlinks, CraftedRunsGiveCountsRatesDurationsAndIntervals) {
  // 300 valid frames = 10 s = 1/6 min. Runs (onset, length): (10, 1), (40, 3), (100, 5), (200, 4).
  Sequence s = blinks(300, {{10, 1}, {40, 3}, {100, 5}, {200, 4}});
  s.y[250][27] = 1.0f;  // exactly the threshold: not a blink (AU45_r > 1.0 is strict)
  const BlinkReport r = blink_stats({s});
  EXPECT_EQ(r.all.count, 4u);
  EXPECT_DOUBLE_EQ(r.all.valid_minutes, 1.0 / 6);
  EXPECT_DOUBLE_EQ(r.all.rate_per_min, 24.0);
  // Durations 1, 3, 5, 4 frames: numpy mean 0.10833, median 0.11667, p5 0.04333, p95 0.16167.
  EXPECT_DOUBLE_EQ(r.all.durations.mean, 13.0 / 4 / 30);
  EXPECT_DOUBLE_EQ(r.all.durations.median, 3.5 / 30);
  EXPECT_NEAR(r.all.durations.p5, 1.3 / 30, 1e-15);
  EXPECT_NEAR(r.all.durations.p95, 4.85 / 30, 1e-15);
  EXPECT_EQ(r.all.intervals_s, (std::vector<double>{30.0 / 30, 60.0 / 30, 100.0 / 30}));
  // Runs of at least 3 frames (0.1 s): the flicker at 10 goes; intervals are recomputed.
  EXPECT_EQ(r.min_duration.count, 3u);
  EXPECT_DOUBLE_EQ(r.min_duration.rate_per_min, 18.0);
  EXPECT_EQ(r.min_duration.intervals_s, (std::vector<double>{60.0 / 30, 100.0 / 30}));
  EXPECT_DOUBLE_EQ(r.min_duration.durations.median, 4.0 / 30);
}

TEST(MetricsBlinks, InvalidFramesSplitRunsAndDropIntervalsAcrossGaps) {
  Sequence s = blinks(300, {{40, 5}, {100, 5}, {200, 4}});
  s.valid.assign(300, 1);
  s.valid[42] = 0;   // splits the run at 40 into (40, 2) and (43, 2)
  s.valid[150] = 0;  // a gap between the blinks at 100 and 200
  s.y[150][27] = NAN;
  const BlinkReport r = blink_stats({s});
  EXPECT_EQ(r.all.count, 4u);
  EXPECT_DOUBLE_EQ(r.all.valid_minutes, 298.0 / 30 / 60);
  // Onsets 40, 43, 100, 200: 40→43 spans the invalid 42, 100→200 spans 150; only 43→100 stays.
  EXPECT_EQ(r.all.intervals_s, (std::vector<double>{57.0 / 30}));
  EXPECT_EQ(r.min_duration.count, 2u);
  EXPECT_TRUE(r.min_duration.intervals_s.empty());
  EXPECT_EQ(r.min_duration.intervals.n, 0u);
  EXPECT_TRUE(std::isnan(r.min_duration.intervals.mean));
  // No blink at all: rate 0, empty summaries.
  const BlinkReport none = blink_stats({blinks(60, {})});
  EXPECT_EQ(none.all.count, 0u);
  EXPECT_EQ(none.all.rate_per_min, 0.0);
  EXPECT_TRUE(std::isnan(none.all.durations.median));
  expect_invalid([] { blink_stats({}); }, "blink_stats: the set has no valid frame");
}

TEST(MetricsBlinks, WassersteinOneDimensional) {
  // scipy.stats.wasserstein_distance: ([0,1,3], [2.5,3.5,5.5]) = 2.5, ([0,1], [0]) = 0.5,
  // ([0,1,2,7], [1,1,4]) = 1.3333333333333335.
  EXPECT_DOUBLE_EQ(wasserstein1({0, 1, 3}, {2.5, 3.5, 5.5}), 2.5);
  EXPECT_DOUBLE_EQ(wasserstein1({3, 0, 1}, {3, 1, 0}), 0.0);
  EXPECT_DOUBLE_EQ(wasserstein1({0, 1}, {0}), 0.5);
  EXPECT_DOUBLE_EQ(wasserstein1({0, 1, 2, 7}, {1, 1, 4}), 4.0 / 3);
  expect_invalid([] { wasserstein1({}, {1}); }, "wasserstein1: sample a is empty");
  expect_invalid([] { wasserstein1({1}, {2, NAN}); }, "b[1] is NaN");
}

// ---- §4.7 AU activation ---------------------------------------------------------------------------------

TEST(MetricsAu, ActivationRatesEventsIntensityAndCooccurrence) {
  // 50 frames. AU01 (ch 11) = 2 on frames 0–9 and 20–24, AU02 (ch 12) = 3 on frames 5–14.
  Sequence s = zeros(50);
  for (std::size_t t = 0; t < 10; ++t) s.y[t][11] = 2;
  for (std::size_t t = 20; t < 25; ++t) s.y[t][11] = 2;
  for (std::size_t t = 5; t < 15; ++t) s.y[t][12] = 3;
  s.y[30][13] = 1.0f;  // AU04 at the threshold: never active
  const AuStats a = au_activation({s});
  EXPECT_EQ(a.n_frames, 50u);
  EXPECT_DOUBLE_EQ(a.activation_rate[0], 0.3);
  EXPECT_EQ(a.n_events[0], 2u);
  EXPECT_DOUBLE_EQ(a.mean_event_s[0], 7.5 / 30);
  EXPECT_DOUBLE_EQ(a.mean_active_intensity[0], 2.0);
  EXPECT_DOUBLE_EQ(a.mean[0], 0.6);
  EXPECT_NEAR(a.std[0], std::sqrt(0.3 * 4 - 0.36), 1e-15);
  EXPECT_DOUBLE_EQ(a.activation_rate[1], 0.2);
  EXPECT_DOUBLE_EQ(a.mean_event_s[1], 10.0 / 30);
  EXPECT_EQ(a.activation_rate[2], 0.0);
  EXPECT_EQ(a.n_events[2], 0u);
  EXPECT_TRUE(std::isnan(a.mean_event_s[2]));
  EXPECT_TRUE(std::isnan(a.mean_active_intensity[2]));
  ASSERT_EQ(a.cooccurrence.size(), 17u * 17u);
  EXPECT_DOUBLE_EQ(a.cooccurrence[0 * 17 + 0], 0.3);
  EXPECT_DOUBLE_EQ(a.cooccurrence[1 * 17 + 1], 0.2);
  EXPECT_DOUBLE_EQ(a.cooccurrence[0 * 17 + 1], 0.1);  // frames 5–9
  EXPECT_DOUBLE_EQ(a.cooccurrence[1 * 17 + 0], 0.1);
  double rest = 0;
  for (double c : a.cooccurrence) rest += c;
  EXPECT_NEAR(rest, 0.3 + 0.2 + 0.2, 1e-15);
  // Without AU02 the matrix loses C_11 = 0.2 and C_01 = C_10 = 0.1: distance √0.06.
  Sequence no2 = s;
  for (auto& f : no2.y) f[12] = 0;
  EXPECT_NEAR(frobenius(a.cooccurrence, au_activation({no2}).cooccurrence), std::sqrt(0.06), 1e-15);
  EXPECT_EQ(frobenius(a.cooccurrence, a.cooccurrence), 0.0);
  expect_invalid([] { frobenius({1, 2}, {1}); }, "frobenius: sizes differ (2 vs 1)");
  expect_invalid([] { au_activation({}); }, "au_activation: the set has no valid frame");
}

// ---- §4.8 Diversity -------------------------------------------------------------------------------------

TEST(MetricsDiversity, WindowsDistancesAndL1div) {
  Sequence s = zeros(300);
  for (std::size_t t = 0; t < 300; ++t) s.y[t].fill(static_cast<float>(t % 2));  // 0, 1, 0, 1 …
  EXPECT_EQ(extract_windows(s).size(), 7u);                                      // starts 0, 30, …, 180
  s.valid.assign(300, 1);
  s.valid[130] = 0;  // kills the windows starting at 30, 60, 90, 120
  const auto w = extract_windows(s);
  ASSERT_EQ(w.size(), 3u);
  EXPECT_EQ(w[0].size(), 120u);
  EXPECT_EQ(window_l1(w[0], w[1]), 0.0);
  Window shifted = w[0];
  for (Frame& f : shifted)
    for (float& v : f) v += 0.25f;
  EXPECT_DOUBLE_EQ(window_l1(w[0], shifted), 0.25);
  // L1div of 0/1 frames around ȳ = 0.5: 0.5; of a constant set: 0.
  s.valid.clear();
  EXPECT_DOUBLE_EQ(l1div({s}), 0.5);
  EXPECT_EQ(l1div({zeros(10)}), 0.0);
  expect_invalid([&] { window_l1(w[0], Window(10)); }, "window_l1: window lengths differ (120 vs 10)");
  expect_invalid([] { extract_windows(zeros(10), 120, 0); }, "extract_windows: hop = 0");
}

TEST(MetricsDiversity, AcrossAndWithinInputs) {
  auto input = [](float offset) {
    Sequence q = zeros(240);
    for (Frame& f : q.y) f.fill(offset);
    return extract_windows(q);
  };
  // Two inputs 0.25 apart: every cross pair is at 0.25.
  EXPECT_DOUBLE_EQ(diversity_across({input(0), input(0.25f)}, 100, 1), 0.25);
  EXPECT_LE(diversity_across({input(0), input(0.25f), input(0.25f)}, 100, 1), 0.25);
  // Offsets 0, 0.25, 0.5: ordered pairs of different inputs have mean distance 1/3.
  const std::vector<std::vector<Window>> three = {input(0), input(0.25f), input(0.5f)};
  const double d = diversity_across(three, 20000, 7);
  EXPECT_NEAR(d, 1.0 / 3, 0.005);
  EXPECT_EQ(d, diversity_across(three, 20000, 7));  // seeded
  expect_invalid([&] { diversity_across({three[0], {}}, 10, 1); }, "needs windows from at least 2 inputs, got 1");
  // Within: samples at 0, 0.25, 0.5 → pairs 0.25, 0.5, 0.25 → 1/3.
  std::vector<Sequence> k;
  for (float o : {0.f, 0.25f, 0.5f}) {
    Sequence q = zeros(40);
    for (Frame& f : q.y) f.fill(o);
    k.push_back(q);
  }
  EXPECT_DOUBLE_EQ(diversity_within(k), 1.0 / 3);
  EXPECT_EQ(diversity_within({k[0], k[0]}), 0.0);
  expect_invalid([&] { diversity_within({k[0]}); }, "needs at least 2 samples");
  expect_invalid([&] { diversity_within({k[0], zeros(3)}); }, "sample lengths differ (40 vs 3");
}

TEST(MetricsDiversity, NormaliseIsTheBundleMinMaxScaling) {
  Sequence s = zeros(2);
  s.y[0][0] = 1;
  s.y[1][0] = 3;
  s.y[0][1] = 5;
  s.y[1][1] = 6;
  ChannelValues mins{}, maxs{};
  maxs.fill(1);
  mins[0] = 1;
  maxs[0] = 3;
  mins[1] = 2;
  maxs[1] = 2;  // max == min: scale 1, y − min (model.md)
  const Sequence n = normalise(s, mins, maxs);
  EXPECT_EQ(n.y[0][0], 0.f);
  EXPECT_EQ(n.y[1][0], 1.f);
  EXPECT_EQ(n.y[0][1], 3.f);
  EXPECT_EQ(n.y[1][1], 4.f);
  mins[2] = 2;
  maxs[2] = 1;
  expect_invalid([&] { normalise(s, mins, maxs); }, "normalise: channel 2 (gaze_0_z) has min 2 > max 1");
}
