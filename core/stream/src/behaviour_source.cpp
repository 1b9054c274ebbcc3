// The windowed source's stitcher (model.md §10) and the normaliser: the only code in behave
// that builds windows from a stream's features and combines their predictions, live and offline.
#include "behave/core/behaviour_source.hpp"

#include <cmath>
#include <deque>
#include <stdexcept>
#include <string>

namespace behave::core {

Normaliser Normaliser::from_ranges(const std::array<std::array<double, 2>, kNumInputs>& inputs,
                                   const std::array<std::array<double, 2>, kNumOutputs>& outputs, const FeatureVec& silence) {
  auto check = [](const std::array<double, 2>& r, const char* what, int c) {
    if (!std::isfinite(r[0]) || !std::isfinite(r[1]) || r[1] < r[0])
      throw std::invalid_argument(std::string("normaliser: ") + what + "[" + std::to_string(c) + "] = [" +
                                  std::to_string(r[0]) + ", " + std::to_string(r[1]) + "]: must be finite with max >= min");
  };
  Normaliser n;
  for (int c = 0; c < kNumInputs; ++c) {
    const auto& r = inputs[std::size_t(c)];
    check(r, "inputs", c);
    n.in_min[std::size_t(c)] = static_cast<float>(r[0]);
    n.in_scale[std::size_t(c)] = static_cast<float>(r[1] > r[0] ? 1.0 / (r[1] - r[0]) : 1.0);
  }
  for (int c = 0; c < kNumOutputs; ++c) {
    const auto& r = outputs[std::size_t(c)];
    check(r, "outputs", c);
    n.out_min[std::size_t(c)] = static_cast<float>(r[0]);
    n.out_scale[std::size_t(c)] = static_cast<float>(r[1] > r[0] ? r[1] - r[0] : 1.0);
    n.out_range[std::size_t(c)] = r;
  }
  n.silence = silence;
  return n;
}

void Normaliser::normalise(const float* raw, int frames, float* out) const {
  for (int c = 0; c < kNumInputs; ++c)
    for (int t = 0; t < frames; ++t)
      out[c * frames + t] = (raw[t * kNumInputs + c] - in_min[std::size_t(c)]) * in_scale[std::size_t(c)];
}

bool SourceStream::next_window(std::vector<float>&, std::uint64_t&) { return false; }

void SourceStream::accept(std::uint64_t j, const float*) {
  throw std::logic_error("SourceStream::accept: window " + std::to_string(j) + " for a source without windows");
}

void BehaviourSource::run_windows(const float*, int, float*, const std::uint64_t*) const {
  throw std::logic_error("BehaviourSource::run_windows: " + name() + " has no windows");
}

const std::vector<std::string>& stochastic_names() {
  static const std::vector<std::string> names{"none", "dropout", "noise"};
  return names;
}

Stochastic stochastic_from_name(const std::string& name) {
  const auto& n = stochastic_names();
  for (std::size_t i = 0; i < n.size(); ++i)
    if (n[i] == name) return static_cast<Stochastic>(i);
  throw std::invalid_argument("stochastic \"" + name + "\": must be none, dropout or noise");
}

const std::vector<std::string>& weights_names() {
  static const std::vector<std::string> names{"uniform", "hann"};
  return names;
}

WindowOptions::Weights weights_from_name(const std::string& name) {
  const auto& n = weights_names();
  for (std::size_t i = 0; i < n.size(); ++i)
    if (n[i] == name) return static_cast<WindowOptions::Weights>(i);
  throw std::invalid_argument("weights \"" + name + "\": must be uniform or hann");
}

void check_window_options(const WindowOptions& o, int T) {
  if (o.hop_frames < 1 || o.hop_frames > T)
    throw std::invalid_argument("hop_frames = " + std::to_string(o.hop_frames) + ": must be 1-" + std::to_string(T) +
                                " (the window)");
  const int max_l = T - o.hop_frames;
  if (o.lookahead_frames < 0 || o.lookahead_frames > max_l)
    throw std::invalid_argument("lookahead = " + std::to_string(o.lookahead_frames) + " frames: must be 0-" +
                                std::to_string(max_l) + " (window - hop)");
}

namespace {

// One stream through a windowed source: features in, windows out, predictions in, frames out.
class Stitcher final : public SourceStream {
 public:
  Stitcher(int T, const WindowOptions& o, const Normaliser& n) : T_(T), H_(o.hop_frames), L_(o.lookahead_frames), norm_(n) {
    weight_.assign(static_cast<std::size_t>(T_), 1.0);
    if (o.weights == WindowOptions::Weights::hann)
      for (int p = 0; p < T_; ++p) weight_[std::size_t(p)] = 0.5 - 0.5 * std::cos(2 * M_PI * (p + 1) / (T_ + 1));
    raw_.resize(static_cast<std::size_t>(T_) * kNumInputs);
  }

  void push(const FeatureVec& f) override {
    if (finished_) throw std::logic_error("SourceStream::push after finish()");
    history_.push_back(f);
    ++pushed_;
  }

  void finish() override { finished_ = true; }

  bool next_window(std::vector<float>& x, std::uint64_t& j) override {
    const std::int64_t e = end_of(next_window_);
    if (!finished_) {
      if (e >= static_cast<std::int64_t>(pushed_)) return false;
    } else if (pushed_ == 0 || next_window_ > last_window()) {
      return false;
    }
    for (int p = 0; p < T_; ++p) {
      const std::int64_t t = e - (T_ - 1) + p;
      const bool have = t >= 0 && t < static_cast<std::int64_t>(pushed_);
      const auto& f = have ? history_[static_cast<std::size_t>(t - static_cast<std::int64_t>(history_base_))] : norm_.silence;
      std::copy(f.begin(), f.end(), raw_.begin() + std::ptrdiff_t(p) * kNumInputs);
    }
    const std::size_t at = x.size();
    x.resize(at + static_cast<std::size_t>(T_) * kNumInputs);
    norm_.normalise(raw_.data(), T_, x.data() + at);
    j = next_window_++;
    // Frames no later window reads: before the next window's first frame.
    const std::int64_t keep_from = end_of(next_window_) - (T_ - 1);
    while (!history_.empty() && static_cast<std::int64_t>(history_base_) < keep_from) {
      history_.pop_front();
      ++history_base_;
    }
    return true;
  }

  void accept(std::uint64_t j, const float* y) override {
    if (j != next_accept_ || j >= next_window_)
      throw std::logic_error("SourceStream::accept: window " + std::to_string(j) + " out of order (expected " +
                             std::to_string(next_accept_) + ")");
    ++next_accept_;
    const std::int64_t e = end_of(j);
    for (int p = 0; p < T_; ++p) {
      const std::int64_t t = e - (T_ - 1) + p;
      if (t < static_cast<std::int64_t>(final_) || t >= static_cast<std::int64_t>(pushed_)) continue;
      // Window j contributes to t iff t ≤ e_j ≤ e_{j*(t)}, i.e. e_j < t + L + H.
      if (e < t || e >= t + L_ + H_) continue;
      const std::size_t k = static_cast<std::size_t>(t - static_cast<std::int64_t>(final_));
      while (acc_.size() <= k) acc_.push_back({std::array<double, kNumOutputs>{}, 0.0});
      const double w = weight_[std::size_t(p)];
      for (int c = 0; c < kNumOutputs; ++c) acc_[k].first[std::size_t(c)] += w * y[std::size_t(c) * T_ + std::size_t(p)];
      acc_[k].second += w;
    }
    // Frame t is final once window j*(t) ran: e_j ≥ t + L, i.e. t ≤ e_j − L.
    while (static_cast<std::int64_t>(final_) <= e - L_ && final_ < pushed_ && !acc_.empty()) {
      const auto& [a, wsum] = acc_.front();
      BehaviourVec v{};
      for (int c = 0; c < kNumOutputs; ++c) v[std::size_t(c)] = norm_.denormalise(c, a[std::size_t(c)] / wsum);
      ready_.push_back(v);
      acc_.pop_front();
      ++final_;
    }
  }

  std::size_t pull(std::vector<BehaviourVec>& out) override {
    const std::size_t n = ready_.size();
    out.insert(out.end(), ready_.begin(), ready_.end());
    ready_.clear();
    pulled_ += n;
    return n;
  }

  bool done() const override { return finished_ && pulled_ == pushed_ && next_accept_ == next_window_; }
  std::uint64_t windows_in_flight() const override { return next_window_ - next_accept_; }

 private:
  std::int64_t end_of(std::uint64_t j) const { return static_cast<std::int64_t>(std::uint64_t(H_) * j + std::uint64_t(H_) - 1); }
  // j*(N − 1) = min{j : e_j ≥ N − 1 + L}, once finished.
  std::uint64_t last_window() const {
    const std::int64_t need = static_cast<std::int64_t>(pushed_) - 1 + L_ - (H_ - 1);
    return need <= 0 ? 0 : static_cast<std::uint64_t>((need + H_ - 1) / H_);
  }

  int T_, H_, L_;
  const Normaliser& norm_;
  std::vector<double> weight_;
  std::deque<FeatureVec> history_;  // frames [history_base_, pushed_)
  std::uint64_t history_base_ = 0, pushed_ = 0, final_ = 0, pulled_ = 0;
  bool finished_ = false;
  std::uint64_t next_window_ = 0, next_accept_ = 0;
  std::deque<std::pair<std::array<double, kNumOutputs>, double>> acc_;  // frames [final_, …)
  std::vector<BehaviourVec> ready_;
  std::vector<float> raw_;
};

}  // namespace

namespace {
class NeutralStream final : public SourceStream {
 public:
  void push(const FeatureVec&) override { ++pushed_; }
  void finish() override { finished_ = true; }
  std::size_t pull(std::vector<BehaviourVec>& out) override {
    const std::size_t n = pushed_ - pulled_;
    out.insert(out.end(), n, neutral_values());
    pulled_ = pushed_;
    return n;
  }
  bool done() const override { return finished_ && pulled_ == pushed_; }

 private:
  std::uint64_t pushed_ = 0, pulled_ = 0;
  bool finished_ = false;
};
}  // namespace

std::unique_ptr<SourceStream> FeaturesOnlySource::open() const { return std::make_unique<NeutralStream>(); }

WindowedSource::WindowedSource(int window_frames, const WindowOptions& options, const Normaliser& normaliser)
    : window_frames_(window_frames), options_(options), normaliser_(normaliser) {
  check_window_options(options_, window_frames_);
}

std::unique_ptr<SourceStream> WindowedSource::open() const {
  return std::make_unique<Stitcher>(window_frames_, options_, normaliser_);
}

std::array<double, 2> WindowedSource::au45_range() const { return normaliser_.out_range[kNumOutputs - 1]; }

}  // namespace behave::core
