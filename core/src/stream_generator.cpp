#include "behave/core/stream_generator.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace behave::core {

StreamGenerator::StreamGenerator(const Model& model, const StitchOptions& o)
    : model_(&model), T_(model.window_frames()), H_(o.hop_frames), L_(o.lookahead_frames) {
  check_stitch_options(o, T_);
  weight_.assign(static_cast<std::size_t>(T_), 1.0);
  if (o.weights == StitchOptions::Weights::hann)  // the same weights as generate_sequence
    for (int p = 0; p < T_; ++p) weight_[std::size_t(p)] = 0.5 - 0.5 * std::cos(2 * M_PI * (p + 1) / (T_ + 1));
  const auto& sf = model.manifest().feature_extractor.silence_features;
  for (int c = 0; c < 27; ++c) silence_[std::size_t(c)] = static_cast<float>(sf[std::size_t(c)]);
  raw_.resize(static_cast<std::size_t>(T_) * 27);
}

void StreamGenerator::push(const std::array<float, 27>& f) {
  if (finished_) throw std::logic_error("StreamGenerator::push after finish()");
  history_.push_back(f);
  ++pushed_;
}

void StreamGenerator::finish() { finished_ = true; }

std::uint64_t StreamGenerator::last_window() const {
  // j*(N − 1) = min{j : e_j ≥ N − 1 + L}
  const std::int64_t need = static_cast<std::int64_t>(pushed_) - 1 + L_ - (H_ - 1);
  return need <= 0 ? 0 : static_cast<std::uint64_t>((need + H_ - 1) / H_);
}

bool StreamGenerator::next_window(std::vector<float>& x, std::uint64_t& j) {
  const std::int64_t e = end_of(next_window_);
  if (!finished_) {
    if (e >= static_cast<std::int64_t>(pushed_)) return false;
  } else if (pushed_ == 0 || next_window_ > last_window()) {
    return false;
  }
  for (int p = 0; p < T_; ++p) {
    const std::int64_t t = e - (T_ - 1) + p;
    const bool have = t >= 0 && t < static_cast<std::int64_t>(pushed_);
    const auto& f = have ? history_[static_cast<std::size_t>(t - static_cast<std::int64_t>(history_base_))] : silence_;
    std::copy(f.begin(), f.end(), raw_.begin() + std::ptrdiff_t(p) * 27);
  }
  x.resize(static_cast<std::size_t>(T_) * 27);
  model_->normalise_inputs(raw_.data(), T_, x.data());
  j = next_window_++;
  // Frames no later window reads: before the next window's first frame.
  const std::int64_t keep_from = end_of(next_window_) - (T_ - 1);
  while (!history_.empty() && static_cast<std::int64_t>(history_base_) < keep_from) {
    history_.pop_front();
    ++history_base_;
  }
  return true;
}

void StreamGenerator::accept(std::uint64_t j, const float* y, std::vector<std::pair<std::uint64_t, BehaviourVec>>& out) {
  if (j != next_accept_ || j >= next_window_)
    throw std::logic_error("StreamGenerator::accept: window " + std::to_string(j) + " out of order (expected " +
                           std::to_string(next_accept_) + ")");
  ++next_accept_;
  const std::int64_t e = end_of(j);
  const std::int64_t n_known = static_cast<std::int64_t>(pushed_);
  for (int p = 0; p < T_; ++p) {
    const std::int64_t t = e - (T_ - 1) + p;
    if (t < static_cast<std::int64_t>(emitted_) || t >= n_known) continue;
    // Window j contributes to t iff t ≤ e_j ≤ e_{j*(t)}, i.e. e_j < t + L + H.
    if (e < t || e >= t + L_ + H_) continue;
    const std::size_t k = static_cast<std::size_t>(t - static_cast<std::int64_t>(emitted_));
    while (acc_.size() <= k) acc_.push_back({std::array<double, 28>{}, 0.0});
    const double w = weight_[std::size_t(p)];
    for (int c = 0; c < 28; ++c) acc_[k].first[std::size_t(c)] += w * y[std::size_t(c) * T_ + std::size_t(p)];
    acc_[k].second += w;
  }
  // Frame t is final once window j*(t) ran: e_j ≥ t + L, i.e. t ≤ e_j − L.
  const auto& outs = model_->manifest().outputs;
  while (static_cast<std::int64_t>(emitted_) <= e - L_ && emitted_ < pushed_ && !acc_.empty()) {
    const auto& [a, w] = acc_.front();
    BehaviourVec v{};
    for (int c = 0; c < 28; ++c) {
      const double yn = a[std::size_t(c)] / w;
      v[std::size_t(c)] = static_cast<float>(outs[std::size_t(c)].min + yn * (outs[std::size_t(c)].max - outs[std::size_t(c)].min));
    }
    out.emplace_back(emitted_, v);
    acc_.pop_front();
    ++emitted_;
  }
}

}  // namespace behave::core
