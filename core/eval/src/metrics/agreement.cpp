// §4.5 CCC, RMSE and Pearson (agreement.hpp).
#include "behave/core/metrics/agreement.hpp"

#include "detail.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

namespace behave::core::metrics {

using namespace detail;

namespace {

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

}  // namespace behave::core::metrics
