#include "behave/core/generate.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace behave::core {

void check_stitch_options(const StitchOptions& o, int T) {
  if (o.hop_frames < 1 || o.hop_frames > T)
    throw std::invalid_argument("hop_frames = " + std::to_string(o.hop_frames) + ": must be 1-" + std::to_string(T) +
                                " (the window)");
  const int max_l = T - o.hop_frames;
  if (o.lookahead_frames < 0 || o.lookahead_frames > max_l)
    throw std::invalid_argument("lookahead = " + std::to_string(o.lookahead_frames) + " frames: must be 0-" +
                                std::to_string(max_l) + " (window - hop)");
  if (o.batch < 1 || o.batch > 1024) throw std::invalid_argument("batch must be 1-1024");
}

std::vector<BehaviourVec> generate_sequence(const Model& model, const std::vector<std::array<float, 27>>& feats,
                                            const StitchOptions& o, const std::function<void(double)>& progress) {
  const int T = model.window_frames();
  check_stitch_options(o, T);
  const auto N = static_cast<std::int64_t>(feats.size());
  std::vector<BehaviourVec> out(static_cast<std::size_t>(N));
  if (N == 0) return out;
  const std::int64_t H = o.hop_frames, L = o.lookahead_frames;
  auto e = [&](std::int64_t j) { return H * j + H - 1; };
  // The last window: j*(N − 1) = min{j : e_j ≥ N − 1 + L}.
  const std::int64_t jmax = std::max<std::int64_t>(0, (N - 1 + L - (H - 1) + H - 1) / H);

  std::array<float, 27> silence{};
  const auto& sf = model.manifest().feature_extractor.silence_features;
  for (int c = 0; c < 27; ++c) silence[c] = static_cast<float>(sf[std::size_t(c)]);

  std::vector<double> acc(static_cast<std::size_t>(N) * 28, 0.0), wsum(static_cast<std::size_t>(N), 0.0);
  std::vector<double> weight(static_cast<std::size_t>(T), 1.0);
  if (o.weights == StitchOptions::Weights::hann)
    for (int p = 0; p < T; ++p) weight[std::size_t(p)] = 0.5 - 0.5 * std::cos(2 * M_PI * (p + 1) / (T + 1));

  std::vector<float> raw(static_cast<std::size_t>(T) * 27), xin, yout;
  std::vector<std::uint64_t> idx;
  for (std::int64_t j0 = 0; j0 <= jmax; j0 += o.batch) {
    const int nb = static_cast<int>(std::min<std::int64_t>(o.batch, jmax - j0 + 1));
    xin.assign(std::size_t(nb) * 27 * T, 0.0f);
    yout.assign(std::size_t(nb) * 28 * T, 0.0f);
    idx.resize(std::size_t(nb));
    for (int b = 0; b < nb; ++b) {
      const std::int64_t j = j0 + b;
      idx[std::size_t(b)] = static_cast<std::uint64_t>(j);
      for (int p = 0; p < T; ++p) {
        const std::int64_t t = e(j) - (T - 1) + p;
        const auto& f = (t >= 0 && t < N) ? feats[std::size_t(t)] : silence;
        std::copy(f.begin(), f.end(), raw.begin() + std::ptrdiff_t(p) * 27);
      }
      model.normalise_inputs(raw.data(), T, xin.data() + std::size_t(b) * 27 * T);
    }
    model.run_normalised(xin.data(), nb, T, yout.data(), o.inference, idx.data());
    for (int b = 0; b < nb; ++b) {
      const std::int64_t j = j0 + b;
      for (int p = 0; p < T; ++p) {
        const std::int64_t t = e(j) - (T - 1) + p;
        if (t < 0 || t >= N) continue;
        // Window j contributes to t iff t ≤ e_j ≤ e_{j*(t)}, i.e. e_j < t + L + H.
        if (e(j) < t || e(j) >= t + L + H) continue;
        const double w = weight[std::size_t(p)];
        for (int c = 0; c < 28; ++c)
          acc[std::size_t(t) * 28 + c] += w * yout[std::size_t(b) * 28 * T + std::size_t(c) * T + p];
        wsum[std::size_t(t)] += w;
      }
    }
    if (progress) progress(double(j0 + nb) / double(jmax + 1));
  }
  const auto& outs = model.manifest().outputs;
  for (std::int64_t t = 0; t < N; ++t)
    for (int c = 0; c < 28; ++c) {
      const double y = acc[std::size_t(t) * 28 + c] / wsum[std::size_t(t)];
      out[std::size_t(t)][c] = static_cast<float>(outs[std::size_t(c)].min + y * (outs[std::size_t(c)].max - outs[std::size_t(c)].min));
    }
  return out;
}

}  // namespace behave::core
