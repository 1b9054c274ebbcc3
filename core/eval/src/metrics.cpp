// Objective metrics of generated behaviour (evaluation.md §3–§4). See metrics.hpp for the
// definitions; this file adds only the numerical choices behind them.
#include "behave/core/metrics.hpp"

#include "behave/core/rng.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <stdexcept>
#include <string>
#include <utility>

namespace behave::core::metrics {

// The frame rate as a double, for the time arithmetic below (core::kFps is the integer 30).
constexpr double kFps = core::kFps;

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kRadToDeg = 180.0 / kPi;
constexpr std::size_t kAu01 = kNumGaze + kNumHead;  // first AU channel (11)
constexpr std::size_t kAu02 = kAu01 + 1;
constexpr std::size_t kAu45 = kNumOutputs - 1;  // last channel (27)

[[noreturn]] void fail(const std::string& msg) { throw std::invalid_argument(msg); }

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

std::string sz(std::size_t v) { return std::to_string(v); }

const char* nonfinite_word(double v) { return std::isnan(v) ? "NaN" : "infinite"; }

void check_sequence(const Sequence& s, std::size_t index, const char* who) {
  if (!s.valid.empty() && s.valid.size() != s.y.size())
    fail(std::string(who) + ": sequence " + sz(index) + " has " + sz(s.valid.size()) + " validity flags for " +
         sz(s.y.size()) + " frames");
  for (std::size_t t = 0; t < s.y.size(); ++t) {
    if (!s.is_valid(t)) continue;
    for (std::size_t c = 0; c < kNumOutputs; ++c)
      if (!std::isfinite(s.y[t][c]))
        fail(std::string(who) + ": sequence " + sz(index) + " frame " + sz(t) + " channel " + sz(c) + " (" +
             std::string(output_channels()[c].name) + ") is " + nonfinite_word(s.y[t][c]));
  }
}

void check_rows(const std::vector<const float*>& rows, int d, const char* who, const char* what) {
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (rows[i] == nullptr) fail(std::string(who) + ": " + what + " row " + sz(i) + " is null");
    for (int k = 0; k < d; ++k)
      if (!std::isfinite(rows[i][k]))
        fail(std::string(who) + ": " + what + " row " + sz(i) + " is " + nonfinite_word(rows[i][k]) + " at dimension " +
             std::to_string(k));
  }
}

void check_dim(int d, const char* who, const char* name = "d") {
  if (d < 1) fail(std::string(who) + ": " + name + " = " + std::to_string(d) + ", must be >= 1");
}

void check_finite_vector(const std::vector<double>& x, const char* who, const char* what) {
  for (std::size_t i = 0; i < x.size(); ++i)
    if (!std::isfinite(x[i])) fail(std::string(who) + ": " + what + "[" + sz(i) + "] is " + nonfinite_word(x[i]));
}

// Maximal runs [begin, end) of valid frames.
std::vector<std::pair<std::size_t, std::size_t>> valid_runs(const Sequence& s) {
  std::vector<std::pair<std::size_t, std::size_t>> runs;
  std::size_t t = 0;
  const std::size_t n = s.y.size();
  while (t < n) {
    while (t < n && !s.is_valid(t)) ++t;
    const std::size_t b = t;
    while (t < n && s.is_valid(t)) ++t;
    if (t > b) runs.emplace_back(b, t);
  }
  return runs;
}

double channel_factor(std::size_t c, bool head_in_degrees) {
  return head_in_degrees && c >= kNumGaze && c < kNumGaze + kNumHead ? kRadToDeg : 1.0;
}

// One channel's paired moments (Welford / Chan et al. 1979): exact pooling, and a constant input
// keeps an exactly constant mean, so its co-moment is exactly 0.
struct Moments {
  std::size_t n = 0;
  double mx = 0, my = 0, m2x = 0, m2y = 0, cxy = 0, sse = 0;
  void add(double x, double y) {
    ++n;
    const double dx = x - mx, dy = y - my;
    mx += dx / static_cast<double>(n);
    my += dy / static_cast<double>(n);
    m2x += dx * (x - mx);
    m2y += dy * (y - my);
    cxy += dx * (y - my);
    sse += (x - y) * (x - y);
  }
  double rmse() const { return n ? std::sqrt(sse / static_cast<double>(n)) : kNaN; }
  double pearson() const {
    if (!n || m2x <= 0 || m2y <= 0) return kNaN;
    return cxy / std::sqrt(m2x * m2y);
  }
  double ccc() const {
    if (!n) return kNaN;
    const double nn = static_cast<double>(n);
    const double denom = m2x / nn + m2y / nn + (mx - my) * (mx - my);
    if (denom == 0) return 1.0;  // both the same constant: perfect agreement (documented)
    return 2.0 * (cxy / nn) / denom;
  }
};

Moments moments_of(const std::vector<double>& x, const std::vector<double>& y, const char* who) {
  if (x.size() != y.size()) fail(std::string(who) + ": lengths differ (" + sz(x.size()) + " vs " + sz(y.size()) + ")");
  if (x.empty()) fail(std::string(who) + ": samples are empty");
  check_finite_vector(x, who, "x");
  check_finite_vector(y, who, "y");
  Moments m;
  for (std::size_t i = 0; i < x.size(); ++i) m.add(x[i], y[i]);
  return m;
}

}  // namespace

// ---- Random numbers ------------------------------------------------------------------------

std::vector<std::size_t> subsample(std::size_t n, std::size_t max, std::uint64_t seed) {
  if (max == 0) fail("subsample: max is 0");
  std::vector<std::size_t> idx(n);
  std::iota(idx.begin(), idx.end(), std::size_t{0});
  if (n <= max) return idx;
  Rng rng(seed);
  for (std::size_t i = 0; i < max; ++i) std::swap(idx[i], idx[i + rng.below(n - i)]);
  idx.resize(max);
  std::sort(idx.begin(), idx.end());
  return idx;
}

// ---- Small statistics helpers ---------------------------------------------------------------

double mean(const std::vector<double>& x) {
  if (x.empty()) fail("mean: sample is empty");
  double s = 0;
  for (double v : x) s += v;
  return s / static_cast<double>(x.size());
}

namespace {
double sum_sq_dev(const std::vector<double>& x) {
  const double m = mean(x);
  double s = 0;
  for (double v : x) s += (v - m) * (v - m);
  return s;
}
}  // namespace

double variance_population(const std::vector<double>& x) {
  if (x.empty()) fail("variance_population: sample is empty");
  return sum_sq_dev(x) / static_cast<double>(x.size());
}

double variance_sample(const std::vector<double>& x) {
  if (x.size() < 2) fail("variance_sample: needs at least 2 values, got " + sz(x.size()));
  return sum_sq_dev(x) / static_cast<double>(x.size() - 1);
}

double std_population(const std::vector<double>& x) { return std::sqrt(variance_population(x)); }
double std_sample(const std::vector<double>& x) { return std::sqrt(variance_sample(x)); }

double percentile_sorted(const std::vector<double>& x, double q) {
  if (x.empty()) fail("percentile: sample is empty");
  if (!(q >= 0 && q <= 100)) fail("percentile: q = " + num(q) + ", must be in [0, 100]");
  const double pos = q / 100.0 * static_cast<double>(x.size() - 1);
  const double lo = std::floor(pos);
  const std::size_t i = static_cast<std::size_t>(lo);
  if (i + 1 >= x.size()) return x.back();
  const double t = pos - lo, a = x[i], b = x[i + 1];
  // numpy's _lerp: a + (b − a)·t, computed from the upper end when t >= 0.5 (exact at t = 1).
  const double diff = b - a;
  return t >= 0.5 ? b - diff * (1.0 - t) : a + diff * t;
}

double percentile(std::vector<double> x, double q) {
  check_finite_vector(x, "percentile", "x");
  std::sort(x.begin(), x.end());
  return percentile_sorted(x, q);
}

Summary summarise(const std::vector<double>& x) {
  Summary s;
  if (x.empty()) return s;
  std::vector<double> v = x;
  check_finite_vector(v, "summarise", "x");
  std::sort(v.begin(), v.end());
  s.n = v.size();
  s.mean = mean(v);
  s.median = percentile_sorted(v, 50);
  s.p5 = percentile_sorted(v, 5);
  s.p95 = percentile_sorted(v, 95);
  return s;
}

ChannelRange group_channels(Group g) {
  switch (g) {
    case Group::gaze:
      return {0, kNumGaze};
    case Group::head:
      return {kNumGaze, kNumGaze + kNumHead};
    case Group::au:
      return {kNumGaze + kNumHead, kNumOutputs};
  }
  fail("group_channels: unknown group");
}

double group_mean(const ChannelValues& v, Group g) {
  const ChannelRange r = group_channels(g);
  double s = 0;
  for (std::size_t c = r.begin; c < r.end; ++c) s += v[c];
  return s / static_cast<double>(r.end - r.begin);
}

void check_sequences(const std::vector<Sequence>& seqs, const char* who) {
  for (std::size_t i = 0; i < seqs.size(); ++i) check_sequence(seqs[i], i, who);
}

std::vector<const float*> valid_rows(const std::vector<Sequence>& seqs) {
  check_sequences(seqs, "valid_rows");
  std::vector<const float*> rows;
  for (const Sequence& s : seqs)
    for (std::size_t t = 0; t < s.y.size(); ++t)
      if (s.is_valid(t)) rows.push_back(s.y[t].data());
  return rows;
}

std::size_t count_valid(const std::vector<Sequence>& seqs) {
  std::size_t n = 0;
  for (const Sequence& s : seqs)
    for (std::size_t t = 0; t < s.y.size(); ++t) n += s.is_valid(t);
  return n;
}

ChannelValues channel_mean(const std::vector<Sequence>& seqs) {
  check_sequences(seqs, "channel_mean");
  const std::size_t n = count_valid(seqs);
  if (n == 0) fail("channel_mean: the set has no valid frame");
  ChannelValues m{};
  for (const Sequence& s : seqs)
    for (std::size_t t = 0; t < s.y.size(); ++t)
      if (s.is_valid(t))
        for (std::size_t c = 0; c < kNumOutputs; ++c) m[c] += s.y[t][c];
  for (double& v : m) v /= static_cast<double>(n);
  return m;
}

ChannelValues channel_std(const std::vector<Sequence>& seqs) {
  const ChannelValues m = channel_mean(seqs);  // validates
  const std::size_t n = count_valid(seqs);
  ChannelValues ss{};
  for (const Sequence& s : seqs)
    for (std::size_t t = 0; t < s.y.size(); ++t)
      if (s.is_valid(t))
        for (std::size_t c = 0; c < kNumOutputs; ++c) ss[c] += (s.y[t][c] - m[c]) * (s.y[t][c] - m[c]);
  for (double& v : ss) v = std::sqrt(v / static_cast<double>(n));
  return ss;
}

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

// ---- §4.2 Acceleration and jerk ---------------------------------------------------------------------

Dynamics acceleration_jerk(const std::vector<Sequence>& seqs, bool head_in_degrees) {
  check_sequences(seqs, "acceleration_jerk");
  if (count_valid(seqs) == 0) fail("acceleration_jerk: the set has no valid frame");
  ChannelValues sa{}, sj{};
  Dynamics out;
  const double fps2 = kFps * kFps, fps3 = fps2 * kFps;
  for (const Sequence& s : seqs) {
    for (const auto& [b, e] : valid_runs(s)) {
      for (std::size_t t = b + 1; t + 1 < e; ++t) {
        ++out.n_acc;
        for (std::size_t c = 0; c < kNumOutputs; ++c) {
          const double a = (static_cast<double>(s.y[t + 1][c]) - 2.0 * s.y[t][c] + s.y[t - 1][c]) * fps2;
          sa[c] += std::abs(a) * channel_factor(c, head_in_degrees);
        }
        if (t + 2 < e) {
          ++out.n_jerk;
          for (std::size_t c = 0; c < kNumOutputs; ++c) {
            const double j =
                (static_cast<double>(s.y[t + 2][c]) - 3.0 * s.y[t + 1][c] + 3.0 * s.y[t][c] - s.y[t - 1][c]) * fps3;
            sj[c] += std::abs(j) * channel_factor(c, head_in_degrees);
          }
        }
      }
    }
  }
  for (std::size_t c = 0; c < kNumOutputs; ++c) {
    out.mean_abs_acc[c] = out.n_acc ? sa[c] / static_cast<double>(out.n_acc) : kNaN;
    out.mean_abs_jerk[c] = out.n_jerk ? sj[c] / static_cast<double>(out.n_jerk) : kNaN;
  }
  for (Group g : {Group::gaze, Group::head, Group::au}) {
    out.group_acc[static_cast<std::size_t>(g)] = group_mean(out.mean_abs_acc, g);
    out.group_jerk[static_cast<std::size_t>(g)] = group_mean(out.mean_abs_jerk, g);
  }
  return out;
}

// ---- §4.3 Velocity histograms --------------------------------------------------------------------

std::vector<double> kinematic_magnitudes(const std::vector<Sequence>& seqs, Group group, Kinematic kind,
                                         bool head_in_degrees) {
  check_sequences(seqs, "kinematic_magnitudes");
  const ChannelRange r = group_channels(group);
  std::vector<double> out;
  for (const Sequence& s : seqs) {
    for (const auto& [b, e] : valid_runs(s)) {
      if (kind == Kinematic::speed) {
        for (std::size_t t = b; t + 1 < e; ++t) {
          double ss = 0;
          for (std::size_t c = r.begin; c < r.end; ++c) {
            const double dv = (static_cast<double>(s.y[t + 1][c]) - s.y[t][c]) * channel_factor(c, head_in_degrees);
            ss += dv * dv;
          }
          out.push_back(std::sqrt(ss) * kFps);
        }
      } else {
        for (std::size_t t = b + 1; t + 1 < e; ++t) {
          double ss = 0;
          for (std::size_t c = r.begin; c < r.end; ++c) {
            const double dv = (static_cast<double>(s.y[t + 1][c]) - 2.0 * s.y[t][c] + s.y[t - 1][c]) *
                              channel_factor(c, head_in_degrees);
            ss += dv * dv;
          }
          out.push_back(std::sqrt(ss) * kFps * kFps);
        }
      }
    }
  }
  return out;
}

HistogramPair velocity_histograms(const std::vector<Sequence>& gen, const std::vector<Sequence>& real, Group group,
                                  int bins, Kinematic kind, bool head_in_degrees) {
  if (bins < 1) fail("velocity_histograms: bins = " + std::to_string(bins) + ", must be >= 1");
  check_sequences(gen, "velocity_histograms (generated)");
  check_sequences(real, "velocity_histograms (real)");
  const std::vector<double> g = kinematic_magnitudes(gen, group, kind, head_in_degrees);
  const std::vector<double> r = kinematic_magnitudes(real, group, kind, head_in_degrees);
  if (g.empty()) fail("velocity_histograms: generated set has no sample (no two consecutive valid frames)");
  if (r.empty()) fail("velocity_histograms: real set has no sample (no two consecutive valid frames)");
  const double top = percentile(r, 99.5);
  if (!(top > 0)) fail("velocity_histograms: the 99.5th percentile of the real magnitudes is 0, no bin scale");
  const std::size_t B = static_cast<std::size_t>(bins);
  HistogramPair out;
  out.edges.resize(B + 1);
  for (std::size_t k = 0; k <= B; ++k) out.edges[k] = top * static_cast<double>(k) / static_cast<double>(B);
  out.edges[B] = top;
  auto fill = [&](const std::vector<double>& v, std::vector<double>& h) {
    h.assign(B + 1, 0.0);
    for (double x : v) {
      std::size_t i;
      if (x > top) {
        i = B;
      } else {
        // numpy.histogram: index from the scaled value, then corrected against the edges.
        i = std::min(static_cast<std::size_t>(x / top * static_cast<double>(B)), B - 1);
        if (i > 0 && x < out.edges[i]) --i;
        if (i + 1 < B && x >= out.edges[i + 1]) ++i;
      }
      h[i] += 1.0;
    }
    for (double& c : h) c /= static_cast<double>(v.size());
  };
  fill(g, out.gen);
  fill(r, out.real);
  out.n_gen = g.size();
  out.n_real = r.size();
  out.hellinger = hellinger(out.gen, out.real);
  return out;
}

double hellinger(const std::vector<double>& p, const std::vector<double>& q) {
  if (p.size() != q.size()) fail("hellinger: sizes differ (" + sz(p.size()) + " vs " + sz(q.size()) + ")");
  if (p.empty()) fail("hellinger: distributions are empty");
  double sp = 0, sq = 0, ss = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (!(p[i] >= 0 && std::isfinite(p[i])))
      fail("hellinger: p[" + sz(i) + "] = " + num(p[i]) + ", must be finite and >= 0");
    if (!(q[i] >= 0 && std::isfinite(q[i])))
      fail("hellinger: q[" + sz(i) + "] = " + num(q[i]) + ", must be finite and >= 0");
    sp += p[i];
    sq += q[i];
    const double dlt = std::sqrt(p[i]) - std::sqrt(q[i]);
    ss += dlt * dlt;
  }
  if (std::abs(sp - 1) > 1e-6) fail("hellinger: p sums to " + num(sp) + ", not 1");
  if (std::abs(sq - 1) > 1e-6) fail("hellinger: q sums to " + num(sq) + ", not 1");
  return std::sqrt(ss) / std::sqrt(2.0);
}

// ---- §4.4 Beat alignment -----------------------------------------------------------------------

std::vector<double> peak_prominences(const std::vector<double>& x, const std::vector<int>& peaks) {
  std::vector<double> out(peaks.size());
  const int n = static_cast<int>(x.size());
  for (std::size_t p = 0; p < peaks.size(); ++p) {
    const int pk = peaks[p];
    if (pk < 0 || pk >= n)
      fail("peak_prominences: peak " + std::to_string(pk) + " outside [0, " + std::to_string(n) + ")");
    double left_min = x[pk], right_min = x[pk];
    for (int i = pk; i >= 0 && x[i] <= x[pk]; --i) left_min = std::min(left_min, x[i]);
    for (int i = pk; i < n && x[i] <= x[pk]; ++i) right_min = std::min(right_min, x[i]);
    out[p] = x[pk] - std::max(left_min, right_min);
  }
  return out;
}

std::vector<int> find_peaks(const std::vector<double>& x, double min_prominence, int min_distance_frames) {
  if (min_distance_frames < 1)
    fail("find_peaks: min_distance_frames = " + std::to_string(min_distance_frames) + ", must be >= 1");
  if (!(min_prominence >= 0 && std::isfinite(min_prominence)))
    fail("find_peaks: min_prominence = " + num(min_prominence) + ", must be finite and >= 0");
  check_finite_vector(x, "find_peaks", "x");
  // scipy's _local_maxima_1d.
  std::vector<int> peaks;
  const int n = static_cast<int>(x.size());
  for (int i = 1; i < n - 1; ++i) {
    if (x[i - 1] < x[i]) {
      int ahead = i + 1;
      while (ahead < n - 1 && x[ahead] == x[i]) ++ahead;
      if (x[ahead] < x[i]) {
        peaks.push_back((i + ahead - 1) / 2);
        i = ahead;
      }
    }
  }
  // scipy's _select_by_peak_distance: highest first (stable argsort, walked from the end).
  std::vector<std::size_t> order(peaks.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return x[peaks[a]] < x[peaks[b]]; });
  std::vector<char> keep(peaks.size(), 1);
  for (std::size_t r = order.size(); r-- > 0;) {
    const std::size_t j = order[r];
    if (!keep[j]) continue;
    for (std::size_t k = j; k-- > 0 && peaks[j] - peaks[k] < min_distance_frames;) keep[k] = 0;
    for (std::size_t k = j + 1; k < peaks.size() && peaks[k] - peaks[j] < min_distance_frames; ++k) keep[k] = 0;
  }
  std::vector<int> kept;
  for (std::size_t i = 0; i < peaks.size(); ++i)
    if (keep[i]) kept.push_back(peaks[i]);
  const std::vector<double> prom = peak_prominences(x, kept);
  std::vector<int> out;
  for (std::size_t i = 0; i < kept.size(); ++i)
    if (prom[i] >= min_prominence) out.push_back(kept[i]);
  return out;
}

std::vector<double> loudness_beats(const std::vector<float>& loudness, double rel_prominence, int min_distance_frames) {
  if (loudness.empty()) fail("loudness_beats: loudness is empty");
  if (!(rel_prominence >= 0 && std::isfinite(rel_prominence)))
    fail("loudness_beats: rel_prominence = " + num(rel_prominence) + ", must be finite and >= 0");
  std::vector<double> x(loudness.begin(), loudness.end());
  check_finite_vector(x, "loudness_beats", "loudness");
  const std::vector<int> pk = find_peaks(x, rel_prominence * std_population(x), min_distance_frames);
  std::vector<double> t;
  for (int i : pk) t.push_back(i / kFps);
  return t;
}

std::vector<double> motion_beats_head(const Sequence& seq, int half_window) {
  if (half_window < 1) fail("motion_beats_head: half_window = " + std::to_string(half_window) + ", must be >= 1");
  check_sequence(seq, 0, "motion_beats_head");
  const ChannelRange hr = group_channels(Group::head);
  std::vector<double> beats;
  const std::size_t hw = static_cast<std::size_t>(half_window);
  for (const auto& [b, e] : valid_runs(seq)) {
    if (e - b < 3) continue;
    // omega[i] is the speed at frame b + 1 + i.
    std::vector<double> omega;
    for (std::size_t t = b + 1; t + 1 < e; ++t) {
      double ss = 0;
      for (std::size_t c = hr.begin; c < hr.end; ++c) {
        const double dv = static_cast<double>(seq.y[t + 1][c]) - seq.y[t - 1][c];
        ss += dv * dv;
      }
      omega.push_back(std::sqrt(ss) * kFps / 2.0);
    }
    for (std::size_t i = hw; i + hw < omega.size(); ++i) {
      bool is_min = true;
      for (std::size_t u = i - hw; u <= i + hw && is_min; ++u)
        if (u != i && !(omega[i] < omega[u])) is_min = false;
      if (is_min) beats.push_back(static_cast<double>(b + 1 + i) / kFps);
    }
  }
  return beats;
}

std::vector<double> eyebrow_beats(const Sequence& seq, double min_prominence, int min_distance_frames) {
  check_sequence(seq, 0, "eyebrow_beats");
  std::vector<double> beats;
  for (const auto& [b, e] : valid_runs(seq)) {
    std::vector<double> x;
    for (std::size_t t = b; t < e; ++t) x.push_back(static_cast<double>(seq.y[t][kAu01]) + seq.y[t][kAu02]);
    for (int i : find_peaks(x, min_prominence, min_distance_frames)) beats.push_back(static_cast<double>(b + i) / kFps);
  }
  return beats;
}

namespace {

// Σ over `from` of exp(−min_to (t − t')² / (2σ²)); `to` non-empty.
double alignment_sum(const std::vector<double>& from, std::vector<double> to, double sigma) {
  std::sort(to.begin(), to.end());
  double s = 0;
  for (double t : from) {
    const auto it = std::lower_bound(to.begin(), to.end(), t);
    double dmin = std::numeric_limits<double>::infinity();
    if (it != to.end()) dmin = *it - t;
    if (it != to.begin()) dmin = std::min(dmin, t - *(it - 1));
    s += std::exp(-dmin * dmin / (2.0 * sigma * sigma));
  }
  return s;
}

void check_beats(const std::vector<double>& motion_s, const std::vector<double>& audio_s, double sigma,
                 const char* who) {
  if (!(sigma > 0 && std::isfinite(sigma)))
    fail(std::string(who) + ": sigma = " + num(sigma) + ", must be finite and > 0");
  check_finite_vector(motion_s, who, "motion_s");
  check_finite_vector(audio_s, who, "audio_s");
}

}  // namespace

BeatAlignment beat_alignment(const std::vector<double>& motion_s, const std::vector<double>& audio_s, double sigma) {
  check_beats(motion_s, audio_s, sigma, "beat_alignment");
  BeatAlignment out;
  out.n_motion = motion_s.size();
  out.n_audio = audio_s.size();
  if (motion_s.empty() || audio_s.empty()) return out;
  out.over_motion = alignment_sum(motion_s, audio_s, sigma) / static_cast<double>(motion_s.size());
  out.over_audio = alignment_sum(audio_s, motion_s, sigma) / static_cast<double>(audio_s.size());
  return out;
}

PooledBeatAlignment beat_alignment_pooled(const std::vector<BeatFile>& files, double sigma) {
  PooledBeatAlignment out;
  double sm = 0, sa = 0;
  for (const BeatFile& f : files) {
    check_beats(f.motion_s, f.audio_s, sigma, "beat_alignment_pooled");
    if (f.motion_s.empty() || f.audio_s.empty()) {
      ++out.files_skipped;
      continue;
    }
    ++out.files_used;
    sm += alignment_sum(f.motion_s, f.audio_s, sigma);
    sa += alignment_sum(f.audio_s, f.motion_s, sigma);
    out.pooled.n_motion += f.motion_s.size();
    out.pooled.n_audio += f.audio_s.size();
  }
  if (out.files_used) {
    out.pooled.over_motion = sm / static_cast<double>(out.pooled.n_motion);
    out.pooled.over_audio = sa / static_cast<double>(out.pooled.n_audio);
  }
  return out;
}

// ---- §4.5 CCC, RMSE, Pearson -----------------------------------------------------------------------

double rmse(const std::vector<double>& x, const std::vector<double>& y) { return moments_of(x, y, "rmse").rmse(); }
double ccc(const std::vector<double>& x, const std::vector<double>& y) { return moments_of(x, y, "ccc").ccc(); }
double pearson(const std::vector<double>& x, const std::vector<double>& y) {
  return moments_of(x, y, "pearson").pearson();
}

void AgreementAccumulator::add(const Sequence& gen, const Sequence& real) {
  check_sequence(gen, 0, "agreement (generated)");
  check_sequence(real, 0, "agreement (real)");
  const std::size_t len = std::min(gen.y.size(), real.y.size());
  for (std::size_t t = 0; t < len; ++t) {
    if (!gen.is_valid(t) || !real.is_valid(t)) continue;
    ++n_;
    const double nn = static_cast<double>(n_);
    for (std::size_t c = 0; c < kNumOutputs; ++c) {
      const double g = gen.y[t][c], r = real.y[t][c];
      const double dg = g - mean_g_[c], dr = r - mean_r_[c];
      mean_g_[c] += dg / nn;
      mean_r_[c] += dr / nn;
      m2_g_[c] += dg * (g - mean_g_[c]);
      m2_r_[c] += dr * (r - mean_r_[c]);
      c_gr_[c] += dg * (r - mean_r_[c]);
      sse_[c] += (g - r) * (g - r);
    }
  }
}

void AgreementAccumulator::merge(const AgreementAccumulator& o) {
  if (o.n_ == 0) return;
  if (n_ == 0) {
    *this = o;
    return;
  }
  const double na = static_cast<double>(n_), nb = static_cast<double>(o.n_), n = na + nb;
  for (std::size_t c = 0; c < kNumOutputs; ++c) {
    const double dg = o.mean_g_[c] - mean_g_[c], dr = o.mean_r_[c] - mean_r_[c];
    mean_g_[c] += dg * nb / n;
    mean_r_[c] += dr * nb / n;
    m2_g_[c] += o.m2_g_[c] + dg * dg * na * nb / n;
    m2_r_[c] += o.m2_r_[c] + dr * dr * na * nb / n;
    c_gr_[c] += o.c_gr_[c] + dg * dr * na * nb / n;
    sse_[c] += o.sse_[c];
  }
  n_ += o.n_;
}

ChannelAgreement AgreementAccumulator::result() const {
  ChannelAgreement out;
  out.n = n_;
  for (std::size_t c = 0; c < kNumOutputs; ++c) {
    Moments m;
    m.n = n_;
    m.mx = mean_g_[c];
    m.my = mean_r_[c];
    m.m2x = m2_g_[c];
    m.m2y = m2_r_[c];
    m.cxy = c_gr_[c];
    m.sse = sse_[c];
    out.rmse[c] = m.rmse();
    out.ccc[c] = m.ccc();
    out.pearson[c] = m.pearson();
  }
  return out;
}

ChannelAgreement agreement(const Sequence& gen, const Sequence& real) {
  AgreementAccumulator acc;
  acc.add(gen, real);
  return acc.result();
}

AgreementOverFiles agreement_over_files(const std::vector<SequencePair>& pairs) {
  if (pairs.empty()) fail("agreement_over_files: no pairs");
  AgreementOverFiles out;
  AgreementAccumulator total;
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    if (!pairs[i].gen || !pairs[i].real) fail("agreement_over_files: pair " + sz(i) + " has a null sequence");
    AgreementAccumulator one;
    one.add(*pairs[i].gen, *pairs[i].real);
    out.per_file.push_back(one.result());
    total.merge(one);
  }
  out.pooled = total.result();
  auto across = [&](ChannelValues ChannelAgreement::*field, ChannelValues& mu, ChannelValues& sd,
                    std::array<std::size_t, kNumOutputs>& count) {
    for (std::size_t c = 0; c < kNumOutputs; ++c) {
      std::vector<double> v;
      for (const ChannelAgreement& f : out.per_file)
        if (f.n > 0 && std::isfinite((f.*field)[c])) v.push_back((f.*field)[c]);
      count[c] = v.size();
      mu[c] = v.empty() ? kNaN : mean(v);
      sd[c] = v.empty() ? kNaN : std_population(v);
    }
  };
  across(&ChannelAgreement::ccc, out.ccc_mean, out.ccc_std, out.ccc_files);
  across(&ChannelAgreement::rmse, out.rmse_mean, out.rmse_std, out.rmse_files);
  across(&ChannelAgreement::pearson, out.pearson_mean, out.pearson_std, out.pearson_files);
  return out;
}

// ---- §4.6 Blinks -------------------------------------------------------------------------------------

namespace {

struct Run {
  std::size_t onset, length;
};

// Active runs of channel c (valid frames with value > threshold), broken by invalid frames.
std::vector<Run> active_runs(const Sequence& s, std::size_t c, double threshold) {
  std::vector<Run> runs;
  std::size_t t = 0;
  const std::size_t n = s.y.size();
  while (t < n) {
    if (s.is_valid(t) && s.y[t][c] > threshold) {
      const std::size_t b = t;
      while (t < n && s.is_valid(t) && s.y[t][c] > threshold) ++t;
      runs.push_back({b, t - b});
    } else {
      ++t;
    }
  }
  return runs;
}

}  // namespace

BlinkReport blink_stats(const std::vector<Sequence>& seqs, double threshold, int min_frames) {
  check_sequences(seqs, "blink_stats");
  if (!std::isfinite(threshold)) fail("blink_stats: threshold is not finite");
  if (min_frames < 1) fail("blink_stats: min_frames = " + std::to_string(min_frames) + ", must be >= 1");
  const std::size_t nv = count_valid(seqs);
  if (nv == 0) fail("blink_stats: the set has no valid frame");
  BlinkReport rep;
  for (BlinkStats* st : {&rep.all, &rep.min_duration}) {
    const std::size_t min_len = st == &rep.all ? 1 : static_cast<std::size_t>(min_frames);
    for (const Sequence& s : seqs) {
      std::vector<std::size_t> invalid_before(s.y.size() + 1, 0);  // invalid frames in [0, t)
      for (std::size_t t = 0; t < s.y.size(); ++t) invalid_before[t + 1] = invalid_before[t] + !s.is_valid(t);
      bool have_prev = false;
      std::size_t prev_onset = 0;
      for (const Run& r : active_runs(s, kAu45, threshold)) {
        if (r.length < min_len) continue;
        st->durations_s.push_back(static_cast<double>(r.length) / kFps);
        if (have_prev && invalid_before[r.onset] == invalid_before[prev_onset])
          st->intervals_s.push_back(static_cast<double>(r.onset - prev_onset) / kFps);
        have_prev = true;
        prev_onset = r.onset;
      }
    }
    st->count = st->durations_s.size();
    st->valid_minutes = static_cast<double>(nv) / kFps / 60.0;
    st->rate_per_min = static_cast<double>(st->count) / st->valid_minutes;
    st->durations = summarise(st->durations_s);
    st->intervals = summarise(st->intervals_s);
  }
  return rep;
}

double wasserstein1(const std::vector<double>& a_in, const std::vector<double>& b_in) {
  if (a_in.empty() || b_in.empty())
    fail(std::string("wasserstein1: sample ") + (a_in.empty() ? "a" : "b") + " is empty");
  check_finite_vector(a_in, "wasserstein1", "a");
  check_finite_vector(b_in, "wasserstein1", "b");
  std::vector<double> a = a_in, b = b_in, all;
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  all.reserve(a.size() + b.size());
  std::merge(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(all));
  // scipy: Σ |F_a(x_i) − F_b(x_i)|·(x_{i+1} − x_i), F the right-continuous empirical CDFs.
  double w = 0;
  std::size_t ia = 0, ib = 0;
  for (std::size_t i = 0; i + 1 < all.size(); ++i) {
    while (ia < a.size() && a[ia] <= all[i]) ++ia;
    while (ib < b.size() && b[ib] <= all[i]) ++ib;
    const double fa = static_cast<double>(ia) / static_cast<double>(a.size());
    const double fb = static_cast<double>(ib) / static_cast<double>(b.size());
    w += std::abs(fa - fb) * (all[i + 1] - all[i]);
  }
  return w;
}

// ---- §4.7 AU activation -------------------------------------------------------------------------------

AuStats au_activation(const std::vector<Sequence>& seqs, double threshold) {
  check_sequences(seqs, "au_activation");
  if (!std::isfinite(threshold)) fail("au_activation: threshold is not finite");
  const std::size_t nv = count_valid(seqs);
  if (nv == 0) fail("au_activation: the set has no valid frame");
  AuStats out;
  out.n_frames = nv;
  out.cooccurrence.assign(kNumAu * kNumAu, 0.0);
  std::array<double, kNumAu> active{}, active_sum{}, sum{};
  out.n_events.fill(0);
  std::array<bool, kNumAu> on{};
  for (const Sequence& s : seqs) {
    for (std::size_t k = 0; k < kNumAu; ++k) out.n_events[k] += active_runs(s, kAu01 + k, threshold).size();
    for (std::size_t t = 0; t < s.y.size(); ++t) {
      if (!s.is_valid(t)) continue;
      for (std::size_t k = 0; k < kNumAu; ++k) {
        const double v = s.y[t][kAu01 + k];
        on[k] = v > threshold;
        sum[k] += v;
        if (on[k]) {
          active[k] += 1;
          active_sum[k] += v;
        }
      }
      for (std::size_t i = 0; i < kNumAu; ++i)
        if (on[i])
          for (std::size_t j = 0; j < kNumAu; ++j)
            if (on[j]) out.cooccurrence[i * kNumAu + j] += 1;
    }
  }
  const double n = static_cast<double>(nv);
  for (double& c : out.cooccurrence) c /= n;
  for (std::size_t k = 0; k < kNumAu; ++k) {
    out.activation_rate[k] = active[k] / n;
    out.mean_event_s[k] = out.n_events[k] ? active[k] / static_cast<double>(out.n_events[k]) / kFps : kNaN;
    out.mean_active_intensity[k] = active[k] > 0 ? active_sum[k] / active[k] : kNaN;
    out.mean[k] = sum[k] / n;
  }
  std::array<double, kNumAu> ss{};
  for (const Sequence& s : seqs)
    for (std::size_t t = 0; t < s.y.size(); ++t)
      if (s.is_valid(t))
        for (std::size_t k = 0; k < kNumAu; ++k) {
          const double dv = s.y[t][kAu01 + k] - out.mean[k];
          ss[k] += dv * dv;
        }
  for (std::size_t k = 0; k < kNumAu; ++k) out.std[k] = std::sqrt(ss[k] / n);
  return out;
}

double frobenius(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) fail("frobenius: sizes differ (" + sz(a.size()) + " vs " + sz(b.size()) + ")");
  check_finite_vector(a, "frobenius", "a");
  check_finite_vector(b, "frobenius", "b");
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += (a[i] - b[i]) * (a[i] - b[i]);
  return std::sqrt(s);
}

// ---- §4.8 Diversity -------------------------------------------------------------------------------------

Sequence normalise(const Sequence& seq, const ChannelValues& mins, const ChannelValues& maxs) {
  check_sequence(seq, 0, "normalise");
  for (std::size_t c = 0; c < kNumOutputs; ++c) {
    if (!std::isfinite(mins[c]) || !std::isfinite(maxs[c]))
      fail("normalise: bound of channel " + sz(c) + " (" + std::string(output_channels()[c].name) + ") is not finite");
    if (mins[c] > maxs[c])
      fail("normalise: channel " + sz(c) + " (" + std::string(output_channels()[c].name) + ") has min " + num(mins[c]) +
           " > max " + num(maxs[c]));
  }
  Sequence out = seq;
  for (std::size_t t = 0; t < seq.y.size(); ++t) {
    if (!seq.is_valid(t)) continue;
    for (std::size_t c = 0; c < kNumOutputs; ++c) {
      const double range = maxs[c] - mins[c];
      out.y[t][c] = static_cast<float>((seq.y[t][c] - mins[c]) / (range > 0 ? range : 1.0));
    }
  }
  return out;
}

std::vector<Window> extract_windows(const Sequence& seq, int length, int hop) {
  if (length < 1) fail("extract_windows: length = " + std::to_string(length) + ", must be >= 1");
  if (hop < 1) fail("extract_windows: hop = " + std::to_string(hop) + ", must be >= 1");
  check_sequence(seq, 0, "extract_windows");
  const std::size_t L = static_cast<std::size_t>(length), H = static_cast<std::size_t>(hop);
  std::vector<std::size_t> invalid_before(seq.y.size() + 1, 0);
  for (std::size_t t = 0; t < seq.y.size(); ++t) invalid_before[t + 1] = invalid_before[t] + !seq.is_valid(t);
  std::vector<Window> out;
  for (std::size_t s = 0; s + L <= seq.y.size(); s += H)
    if (invalid_before[s + L] == invalid_before[s])
      out.emplace_back(seq.y.begin() + static_cast<std::ptrdiff_t>(s),
                       seq.y.begin() + static_cast<std::ptrdiff_t>(s + L));
  return out;
}

double window_l1(const Window& a, const Window& b) {
  if (a.size() != b.size()) fail("window_l1: window lengths differ (" + sz(a.size()) + " vs " + sz(b.size()) + ")");
  if (a.empty()) fail("window_l1: windows are empty");
  double s = 0;
  for (std::size_t t = 0; t < a.size(); ++t)
    for (std::size_t c = 0; c < kNumOutputs; ++c) s += std::abs(static_cast<double>(a[t][c]) - b[t][c]);
  if (!std::isfinite(s)) fail("window_l1: a window holds a non-finite value");
  return s / static_cast<double>(a.size() * kNumOutputs);
}

double diversity_across(const std::vector<std::vector<Window>>& windows_per_input, std::size_t pairs,
                        std::uint64_t seed) {
  if (pairs == 0) fail("diversity_across: pairs is 0");
  std::vector<const std::vector<Window>*> inputs;
  for (const auto& w : windows_per_input)
    if (!w.empty()) inputs.push_back(&w);
  if (inputs.size() < 2) fail("diversity_across: needs windows from at least 2 inputs, got " + sz(inputs.size()));
  Rng rng(seed);
  double s = 0;
  for (std::size_t p = 0; p < pairs; ++p) {
    const std::size_t i = rng.below(inputs.size());
    std::size_t j = rng.below(inputs.size() - 1);
    if (j >= i) ++j;
    const Window& wa = (*inputs[i])[rng.below(inputs[i]->size())];
    const Window& wb = (*inputs[j])[rng.below(inputs[j]->size())];
    s += window_l1(wa, wb);
  }
  return s / static_cast<double>(pairs);
}

double diversity_within(const std::vector<Sequence>& samples) {
  if (samples.size() < 2) fail("diversity_within: needs at least 2 samples, got " + sz(samples.size()));
  check_sequences(samples, "diversity_within");
  for (std::size_t k = 1; k < samples.size(); ++k)
    if (samples[k].y.size() != samples[0].y.size())
      fail("diversity_within: sample lengths differ (" + sz(samples[0].y.size()) + " vs " + sz(samples[k].y.size()) +
           " for sample " + sz(k) + ")");
  double total = 0;
  std::size_t npairs = 0;
  for (std::size_t a = 0; a < samples.size(); ++a)
    for (std::size_t b = a + 1; b < samples.size(); ++b) {
      double s = 0;
      std::size_t nf = 0;
      for (std::size_t t = 0; t < samples[a].y.size(); ++t) {
        if (!samples[a].is_valid(t) || !samples[b].is_valid(t)) continue;
        ++nf;
        for (std::size_t c = 0; c < kNumOutputs; ++c)
          s += std::abs(static_cast<double>(samples[a].y[t][c]) - samples[b].y[t][c]);
      }
      if (nf == 0) fail("diversity_within: samples " + sz(a) + " and " + sz(b) + " share no valid frame");
      total += s / static_cast<double>(nf * kNumOutputs);
      ++npairs;
    }
  return total / static_cast<double>(npairs);
}

double l1div(const std::vector<Sequence>& seqs) {
  check_sequences(seqs, "l1div");
  if (count_valid(seqs) == 0) fail("l1div: the set has no valid frame");
  const ChannelValues m = channel_mean(seqs);
  double s = 0;
  std::size_t n = 0;
  for (const Sequence& q : seqs)
    for (std::size_t t = 0; t < q.y.size(); ++t) {
      if (!q.is_valid(t)) continue;
      ++n;
      double row = 0;
      for (std::size_t c = 0; c < kNumOutputs; ++c) row += std::abs(q.y[t][c] - m[c]);
      s += row / static_cast<double>(kNumOutputs);
    }
  return s / static_cast<double>(n);
}

}  // namespace behave::core::metrics
