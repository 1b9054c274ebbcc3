// Behaviour sources: what turns a stream's speech features into raw behaviour frames. The AED,
// ED and CGAN bundles (infer/, ModelSource) and the rule-based teacher (rules/, RulesSource) are
// interchangeable behind this interface, so one stream path (stream.hpp) serves them all, live
// and offline, with the same stitcher and the same smoothers.
//
// A BehaviourSource is immutable and shared by every stream; open() gives each stream its own
// SourceStream. Windowed sources (the networks) hand out 120-frame windows that the caller runs
// through run_windows(), batching the windows of many streams in one call (model.md §10); frame
// sources (the rules) compute as frames arrive.
//
// Windows (model.md §10): window j ends at frame e_j = hop·j + hop − 1 and covers the T frames
// before it; frames before the stream's start and after its end are the source's silence
// features. With look-ahead L, frame t is final once window j*(t) = min{j : e_j ≥ t + L} ran; its
// value is the weighted mean, in normalised units, of the predictions of the windows with
// t ≤ e_j ≤ e_{j*(t)} (frame t at position t − e_j + T − 1 of window j), mapped back to OpenFace
// units by the source's normaliser.
//
// Thread safety: a BehaviourSource is immutable; run_windows() may be called from several threads
// at once. A SourceStream belongs to one stream and one thread at a time.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "behave/core/behaviour.hpp"

namespace behave::core {

// Min-max scaling of the 27 inputs and 28 outputs (model.md §1): x' = (x − min)/(max − min),
// y = min + y'·(max − min); a channel with max == min has scale 1 (x' = x − min, y = min + y').
struct Normaliser {
  std::array<float, kNumInputs> in_min{}, in_scale{};     // in_scale = 1/(max − min), or 1
  std::array<float, kNumOutputs> out_min{}, out_scale{};  // out_scale = max − min, or 1
  std::array<std::array<double, 2>, kNumOutputs> out_range{};  // (min, max) as given
  FeatureVec silence{};  // raw features of digital silence: the padding before and after a stream

  // From (min, max) pairs; throws std::invalid_argument on a non-finite value or max < min.
  static Normaliser from_ranges(const std::array<std::array<double, 2>, kNumInputs>& inputs,
                                const std::array<std::array<double, 2>, kNumOutputs>& outputs, const FeatureVec& silence);
  // Raw frames, frame-major (frames × 27), to the normalised channel-major layout (27 × frames).
  void normalise(const float* raw_frames, int frames, float* out_channel_major) const;
  // One normalised output value of channel c to OpenFace units.
  float denormalise(int c, double y) const { return static_cast<float>(out_min[std::size_t(c)] + y * out_scale[std::size_t(c)]); }
};

// One stream's part of a behaviour source.
class SourceStream {
 public:
  virtual ~SourceStream() = default;
  // The next raw feature frame (finite: the extractor's output). Not after finish().
  virtual void push(const FeatureVec& f) = 0;
  // End of the features: the source completes its look-ahead with silence.
  virtual void finish() = 0;
  // Windowed sources: if a window is due and not yet handed out, appends its normalised input
  // (27 × T, channel-major) to `x`, sets `j` and returns true. Frame sources return false.
  virtual bool next_window(std::vector<float>& x, std::uint64_t& j);
  // The normalised prediction (28 × T, channel-major) for window j, in the order handed out.
  // Throws std::logic_error for a window out of order (or from a frame source).
  virtual void accept(std::uint64_t j, const float* y);
  // Appends the raw behaviour frames that became final since the last call, in order (one per
  // pushed feature frame in all), and returns how many.
  virtual std::size_t pull(std::vector<BehaviourVec>& out) = 0;
  // Finished, every window accepted and every frame pulled.
  virtual bool done() const = 0;
  // Windows handed out and not yet accepted.
  virtual std::uint64_t windows_in_flight() const { return 0; }
};

class BehaviourSource {
 public:
  virtual ~BehaviourSource() = default;
  // Short id for logs and hello messages (≤ 64 characters), e.g. "aed-w32@cabe19ac" or "rules".
  virtual std::string name() const = 0;
  virtual std::unique_ptr<SourceStream> open() const = 0;
  // Frames a source waits for after a frame before that frame is final: the model look-ahead L
  // of windowed sources, the rules' look-ahead (model.md §10, protocols.md §1.3).
  virtual int lookahead_frames() const = 0;
  // Windowed sources: window length T and hop (0 for frame sources).
  virtual int window_frames() const { return 0; }
  virtual int hop_frames() const { return 0; }
  // Runs `batch` windows of any streams at once: x is batch × 27 × T, y batch × 28 × T, both
  // normalised; window_index (batch values) seeds stochastic inference per window.
  virtual void run_windows(const float* x, int batch, float* y, const std::uint64_t* window_index) const;
  // Whether the stream's blink rule (model.md §9.2) turns this source's AU45 into blinks: true for
  // the networks, whose AU45 is a regression output; false for sources that shape blinks already.
  virtual bool needs_blink_rule() const { return true; }
  // The AU45 training range (the blink rule's midrange threshold), OpenFace units.
  virtual std::array<double, 2> au45_range() const { return {0.0, 5.0}; }
};

// Runs the windows that `s` (a SourceStream, or a core::Stream) has due through `source`, at
// most `batch` at a time, until none is due; calls after_batch(n) after each batch of n windows
// and returns how many windows ran. What an offline caller does; the daemon batches the windows
// of many streams itself.
template <class S, class AfterBatch>
std::size_t run_due_windows(S& s, const BehaviourSource& source, int batch, AfterBatch&& after_batch) {
  const auto T = static_cast<std::size_t>(source.window_frames());
  std::vector<float> x, y;
  std::vector<std::uint64_t> idx;
  std::size_t total = 0;
  for (;;) {
    x.clear();
    idx.clear();
    std::uint64_t j = 0;
    while (static_cast<int>(idx.size()) < batch && s.next_window(x, j)) idx.push_back(j);
    if (idx.empty()) return total;
    y.resize(idx.size() * kNumOutputs * T);
    source.run_windows(x.data(), static_cast<int>(idx.size()), y.data(), idx.data());
    for (std::size_t b = 0; b < idx.size(); ++b) s.accept(idx[b], y.data() + b * kNumOutputs * T);
    total += idx.size();
    after_batch(idx.size());
  }
}
template <class S>
std::size_t run_due_windows(S& s, const BehaviourSource& source, int batch) {
  return run_due_windows(s, source, batch, [](std::size_t) {});
}

// A source that computes no behaviour: every frame is the neutral frame, at once. What a stream
// runs whose speech is only listened to (a conversation's partner, conversation.hpp): its
// features, and no face of its own.
class FeaturesOnlySource final : public BehaviourSource {
 public:
  std::string name() const override { return "features-only"; }
  std::unique_ptr<SourceStream> open() const override;
  int lookahead_frames() const override { return 0; }
  bool needs_blink_rule() const override { return false; }
};

// How overlapping windows are combined (model.md §10).
struct WindowOptions {
  int hop_frames = 9;        // 9 = 300 ms
  int lookahead_frames = 0;  // L: 0 … T − hop (111 at the defaults)
  enum class Weights { uniform, hann } weights = Weights::uniform;
  bool operator==(const WindowOptions&) const = default;
};

// How each window is run (model.md §7 item 4): deterministic eval mode, or diversity on request.
enum class Stochastic { none, dropout, noise };
struct InferenceOptions {
  Stochastic stochastic = Stochastic::none;
  std::uint64_t seed = 0;  // with stochastic modes, the RNG is reseeded with (seed, window index)
  bool operator==(const InferenceOptions&) const = default;
};
// The modes' names in the configuration and on the command line: "none", "dropout", "noise".
const std::vector<std::string>& stochastic_names();
Stochastic stochastic_from_name(const std::string& name);  // throws std::invalid_argument

// Throws std::invalid_argument naming the option and its range for options that a window of T
// frames cannot take.
void check_window_options(const WindowOptions& o, int window_frames);

// The names of the weights in the configuration and on the command line: "uniform", "hann".
const std::vector<std::string>& weights_names();
WindowOptions::Weights weights_from_name(const std::string& name);  // throws std::invalid_argument

// A source that runs a network on windows: the one stitcher of behave (model.md §10) is its
// SourceStream. Subclasses give the network (run_windows) and its normaliser.
class WindowedSource : public BehaviourSource {
 public:
  // Throws std::invalid_argument as check_window_options.
  WindowedSource(int window_frames, const WindowOptions& options, const Normaliser& normaliser);
  std::unique_ptr<SourceStream> open() const override;
  int lookahead_frames() const override { return options_.lookahead_frames; }
  int window_frames() const override { return window_frames_; }
  int hop_frames() const override { return options_.hop_frames; }
  std::array<double, 2> au45_range() const override;
  const Normaliser& normaliser() const { return normaliser_; }
  const WindowOptions& window_options() const { return options_; }

 private:
  int window_frames_;
  WindowOptions options_;
  Normaliser normaliser_;
};

}  // namespace behave::core
