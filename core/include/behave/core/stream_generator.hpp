// The streaming form of generate_sequence (model.md §10), for the daemon: feature frames are
// pushed as the extractor emits them; every hop a window becomes ready and its normalised
// input is handed out; the caller runs the model (batching windows of several streams in one
// call) and gives the prediction back; frames whose last contributing window has run come
// out in order, in OpenFace units, before post-processing. On finish() the last windows are
// completed with the bundle's silence features and exactly the pushed frames come out, so a
// whole stream gives generate_sequence's values for the same options.
// Thread safety: one StreamGenerator belongs to one stream (one thread at a time); the Model
// is shared read-only.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <utility>
#include <vector>

#include "behave/core/generate.hpp"
#include "behave/core/model.hpp"

namespace behave::core {

class StreamGenerator {
 public:
  // Throws std::invalid_argument for options check_stitch_options refuses.
  StreamGenerator(const Model& model, const StitchOptions& options);

  // The next feature frame (raw, as the extractor emits it). Not after finish().
  void push(const std::array<float, 27>& features);
  // End of the stream: no more frames; the remaining windows are padded with silence.
  void finish();

  // If window j is ready (its last frame pushed, or padding after finish()) and has not been
  // handed out, fills x (27 × T, normalised, channel-major) and returns true.
  bool next_window(std::vector<float>& x, std::uint64_t& j);
  // The model's normalised output (28 × T, channel-major) for window j; windows are accepted
  // in the order they were handed out. Frames that are final are appended to `out` as
  // (frame index, raw values). Throws std::logic_error on a window out of order.
  void accept(std::uint64_t j, const float* y, std::vector<std::pair<std::uint64_t, BehaviourVec>>& out);

  std::uint64_t frames_pushed() const { return pushed_; }
  std::uint64_t frames_emitted() const { return emitted_; }
  // Finished and every pushed frame emitted.
  bool done() const { return finished_ && emitted_ == pushed_; }
  // Windows handed out but not yet accepted.
  std::uint64_t windows_in_flight() const { return next_window_ - next_accept_; }
  int window_frames() const { return T_; }
  int hop_frames() const { return H_; }
  int lookahead_frames() const { return L_; }

 private:
  std::int64_t end_of(std::uint64_t j) const { return static_cast<std::int64_t>(H_ * j + H_ - 1); }
  std::uint64_t last_window() const;  // j*(N − 1) once finished

  const Model* model_;
  int T_, H_, L_;
  std::vector<double> weight_;
  std::array<float, 27> silence_{};
  std::deque<std::array<float, 27>> history_;  // frames [history_base_, pushed_)
  std::uint64_t history_base_ = 0;
  std::uint64_t pushed_ = 0, emitted_ = 0;
  bool finished_ = false;
  std::uint64_t next_window_ = 0, next_accept_ = 0;
  std::deque<std::pair<std::array<double, 28>, double>> acc_;  // frames [emitted_, …)
  std::vector<float> raw_;
};

}  // namespace behave::core
