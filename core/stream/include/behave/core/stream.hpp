// One stream's whole chain (design.md "Data flow"): audio at any rate → resampling to 16 kHz →
// the 27 features (features/) → the behaviour source (windows handed out for the caller to run,
// batched with other streams', or frame by frame) → the causal smoothers and the live blink rule
// (postprocess.hpp) → behaviour frames numbered from 0 on the 30 fps grid.
//
// The daemon runs one Stream per live stream; `behave generate` and `behave rules` run one over
// a whole file (run_offline). It is the same code, so for the same audio, source and options a
// stream gives exactly the frames of the offline tool, whatever the audio's chunking and however
// windows were batched (the networks give every window the same result in any batch).
//
// Length: a stream of n samples at rate r gives exactly floor(n·30/r) frames (protocols.md
// §1.3): at finish() the features' look-ahead is padded with silence and the frames of the padding
// are dropped.
//
// Thread safety: a Stream belongs to one thread at a time; its BehaviourSource is shared
// read-only and must outlive it.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "behave/core/behaviour.hpp"
#include "behave/core/behaviour_source.hpp"
#include "behave/core/postprocess.hpp"

namespace behave::features {
class Extractor;
class Resampler;
}  // namespace behave::features

namespace behave::core {

struct StreamOptions {
  // The live post-processing: the per-group causal filters and the blink rule of `smoothing`
  // (model.md §9.2, §9.3). Off: the source's raw frames (offline tools that post-process the whole
  // sequence afterwards, e.g. with the paper's Savitzky–Golay filters).
  bool causal_post = true;
  CausalSmoothing smoothing = CausalSmoothing::defaults();
  // Keep every feature frame given to the source for pull_features() (the conversation layer
  // reads the stream's voice from them).
  bool tap_features = false;
};

// Lowest and highest input rate a stream accepts, Hz.
inline constexpr std::uint32_t kMinSampleRateHz = 8000, kMaxSampleRateHz = 384000;

// The announced latency's parts (model.md §10, protocols.md §1.3), in seconds: how long after a
// frame's centre the frame can be final, in the worst case over a hop for typical speech.
struct StreamLatency {
  double source_s = 0;      // windowed: hop + look-ahead; frame sources: look-ahead + one frame
  double features_s = 0;    // the features' typical look-ahead (features.md §7)
  double smoother_s = 0;    // the causal smoothers' aligned delay
  std::string source_text;  // e.g. "hop 300 ms + model look-ahead 0 ms"
  double total_s() const { return source_s + features_s + smoother_s; }
  // e.g. "hop 300 ms + model look-ahead 0 ms + features 90 ms + smoother 100 ms"
  std::string describe() const;
};
StreamLatency stream_latency(const BehaviourSource& source, const StreamOptions& options);

class Stream {
 public:
  // Throws std::invalid_argument for a rate outside kMinSampleRateHz–kMaxSampleRateHz or options
  // the smoothers refuse.
  Stream(const BehaviourSource& source, const StreamOptions& options, std::uint32_t sample_rate_hz);
  ~Stream();
  Stream(const Stream&) = delete;
  Stream& operator=(const Stream&) = delete;

  // Mono samples at the stream's rate, full scale ±1, finite (non-finite input throws
  // std::invalid_argument naming the sample; the stream is unchanged). Not after finish().
  void push_audio(const float* samples, std::size_t n);
  // End of the audio. Idempotent.
  void finish();

  // Windowed sources: the next window due, appended to `x` (27 × T normalised), and its index.
  bool next_window(std::vector<float>& x, std::uint64_t& j);
  // The source's normalised prediction (28 × T) for window j, in the order handed out.
  void accept(std::uint64_t j, const float* y);
  // Appends the frames that became final since the last call (seq 0, 1, … in order); returns how
  // many. A non-finite source value is replaced by the previous frame's value (the neutral frame
  // at the start) and counted (protocols.md §1.3).
  std::size_t pull(std::vector<BehaviourFrame>& out);

  // With StreamOptions::tap_features: appends the feature frames given to the source since the
  // last call (frame k of the stream is feature frame k; floor(n·30/rate) in all) and returns how
  // many.
  std::size_t pull_features(std::vector<FeatureVec>& out);

  // Finished, and every frame pulled.
  bool done() const;
  std::uint32_t sample_rate_hz() const { return rate_; }
  std::uint64_t samples_pushed() const { return samples_; }
  std::uint64_t frames_pulled() const { return next_seq_; }
  std::uint64_t windows_in_flight() const { return source_->windows_in_flight(); }
  // Frames whose source output was not finite and was replaced.
  std::uint64_t frames_replaced() const { return replaced_; }

 private:
  void feed(const float* x16k, std::size_t n);
  void drain_features();
  void drain_source();

  const BehaviourSource& src_;
  std::uint32_t rate_;
  std::unique_ptr<features::Resampler> resampler_;
  std::unique_ptr<features::Extractor> extractor_;
  std::unique_ptr<SourceStream> source_;
  std::unique_ptr<CausalSmoother> smoother_;
  std::vector<float> resampled_;
  std::vector<BehaviourVec> raw_;
  std::vector<BehaviourFrame> ready_;
  bool tap_ = false;
  std::vector<FeatureVec> tapped_;
  std::uint64_t samples_ = 0, features_in_ = 0, feature_limit_ = ~std::uint64_t{0};
  std::uint64_t raw_frames_ = 0, next_seq_ = 0, replaced_ = 0;
  BehaviourVec last_raw_{};
  bool finished_ = false, flushed_ = false;
};

// A whole recording through one Stream: pushes `samples` (at `sample_rate_hz`), finishes, runs the
// windows `batch` at a time, and returns every frame (floor(n·30/rate) of them). progress(f), if
// given, gets the fraction of windows done.
std::vector<BehaviourFrame> run_offline(const BehaviourSource& source, const StreamOptions& options,
                                        const std::vector<float>& samples, std::uint32_t sample_rate_hz, int batch = 16,
                                        const std::function<void(double)>& progress = {});

}  // namespace behave::core
