// §4.2 acceleration and jerk, §4.3 velocity histograms (dynamics.hpp).
#include "behave/core/metrics/dynamics.hpp"

#include "detail.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

namespace behave::core::metrics {

using namespace detail;

namespace {

constexpr double kRadToDeg = 180.0 / kPi;

double channel_factor(std::size_t c, bool head_in_degrees) {
  return head_in_degrees && c >= kNumGaze && c < kNumGaze + kNumHead ? kRadToDeg : 1.0;
}

}  // namespace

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

}  // namespace behave::core::metrics
