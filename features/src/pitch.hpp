// F0 of the "60 ms" branch: log-frequency spectrum + sub-harmonic summation (features.md §4.1
// steps 1–2) and the streaming Viterbi smoother with openSMILE's quirks (step 3).
// Thread safety: ShsPitch is immutable after construction apart from its scratch buffers
// (one per thread; the constant tables are shared and built once, thread-safely); a
// PitchViterbi belongs to one stream.
// Allocation: none per frame. ShsPitch holds its scratch inline (~26 KB, no heap);
// PitchViterbi allocates its ring in the constructor, and again only if the caller lets
// decided frames pile up without popping them (see push()).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace behave::features::detail {

inline constexpr int kPitchCandidates = 6;

// Candidates of one frame after the range filter, best first; empty slots have f = 0, p = 0.
struct PitchCandidates {
  std::array<float, kPitchCandidates> f{};  // Hz
  std::array<float, kPitchCandidates> p{};  // voicing probability
};

class ShsPitch {
 public:
  ShsPitch();
  // mag: the 513 magnitudes A_k of the 60 ms branch (not normalised).
  PitchCandidates operator()(const float* mag);

  // Sizes of the scratch arrays (public only so that pitch.cpp's tables can use them).
  static constexpr int kPoints = 513;  // bins of the 60 ms spectrum = points of the log axis
  static constexpr int kPad = 520;     // kPoints rounded up to a multiple of 8 (vector loops)
  static constexpr int kTail = 248;    // zeros past the log axis, ≥ largest harmonic offset 240

 private:
  void log_spectrum(const float* mag);  // step 1: mag → y_
  PitchCandidates shs();                // step 2: y_ → candidates

  // Scratch only; the spline, axis and weight tables are shared constants (pitch.cpp).
  std::array<float, kPad> a_{};           // a_[k+1] = A_k, peak-enhanced in place; a_[0] = 0
  std::array<std::int32_t, kPad> m_{};    // m_[k+2] = 1 if A_k is a local maximum, else 0
  std::array<float, kPad> b_{};           // smoothed spectrum
  std::array<double, kPad> bd_{};         // the same in double (spline input)
  std::array<double, kPad> w_{};          // spline forward sweep
  std::array<double, kPad> y2_{};         // spline second derivatives
  std::array<float, kPad + kTail> y_{};   // log-frequency spectrum, zero tail
  std::array<float, kPad> s_{};           // SHS sums
  std::array<std::int32_t, kPad> pk_{};   // positions of the local maxima of s_
};

// Streaming Viterbi over the 6 candidate slots + unvoiced, buffer length 40.
// Decision rule (features.md §4.1 step 3): after each push, every frame up to the point where
// the back-pointer paths of all 7 current states agree is decided; if buffer_len frames are
// still undecided, the oldest is forced from the current lowest-cost path (lag ≤ buffer_len−1).
// Lag after push(frame t), measured as t − (last decided frame): ≥ 1; on the reference speech
// 1 for ~35 % of frames, 2 for ~56 %, ≤ 4 for 99.5 %, at most 7. Until the forced decision
// kicks in the decided values do not depend on buffer_len (≥ 5 reproduces 40 on libri_all).
class PitchViterbi {
 public:
  explicit PitchViterbi(int buffer_len = 40);
  // Push the candidates of the next frame (frames are numbered from 0 in push order).
  // Pop the decided frames after each push; if they pile up, the internal queue grows.
  void push(const PitchCandidates& c);
  // End of input: decide every remaining frame along the lowest-cost path. Further pushes
  // continue the same stream (the costs are not reset). This is the spec's flush; it does
  // not imitate openSMILE's end-of-input artefacts (features.md §3: rows after K−4).
  void flush();
  // Decided frames, in frame order, not yet popped: F0 in Hz, 0 = unvoiced.
  bool pop(float& f0_hz);
  // Frames pushed but not yet decided.
  int undecided() const;

 private:
  static constexpr int kStates = kPitchCandidates + 1;  // slots 0..5, then U = 6
  static constexpr int kU = kPitchCandidates;

  struct Frame {
    std::array<float, kPitchCandidates> f{};  // candidate frequencies (Hz)
    std::array<std::int8_t, kStates> back{};  // best previous state for each state
    float f0 = 0.0f;                          // decided F0 (Hz)
  };

  Frame& at(std::int64_t t) { return ring_[static_cast<std::size_t>(t % cap_)]; }
  const Frame& at(std::int64_t t) const { return ring_[static_cast<std::size_t>(t % cap_)]; }
  void grow();
  void decide_from(std::int64_t t, int state, std::int64_t first);
  int best_state() const;

  int buffer_len_;
  std::int64_t cap_;
  std::vector<Frame> ring_;          // frames [popped_, pushed_)
  std::int64_t pushed_ = 0;          // frames pushed
  std::int64_t decided_ = 0;         // frames [0, decided_) are decided
  std::int64_t popped_ = 0;          // frames [0, popped_) have been popped
  std::array<double, kStates> cost_{};  // accumulated path costs D_i (never normalised)
  double last_change_ = 1.0;         // the single global lastChange (quirk)
};

}  // namespace behave::features::detail
