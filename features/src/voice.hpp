// Voice-quality descriptors of the "60 ms" branch before smoothing: shimmer (features.md §4.2)
// and the harmonic levels H1-H2, H1-A3 with openSMILE's partial-numbering quirk (§4.6).
// Thread safety: a ShimmerReader belongs to one stream; harmonics() is a pure function.
#pragma once

#include <array>
#include <cstdint>

namespace behave::features::detail {

// The stateful shimmer reader over the unwindowed waveform.
class ShimmerReader {
 public:
  // Frame n (frames must be processed in order 0, 1, 2, …) with its gated F0 in Hz (0 =
  // unvoiced). The waveform is given as a contiguous buffer holding samples
  // [buf_begin, buf_begin + buf_len) of the stream; the reader needs samples from
  // min_sample_needed() up to 160·n + 960 (more is fine; a voiced frame may stop short of
  // 160·n + 960, an unvoiced frame reads nothing and accepts buf = nullptr). Returns shimmer
  // in dB (before sma3nz): 0 when unvoiced. If the samples a voiced frame reads are not all in
  // the buffer, or n is not the next frame, it returns 0 and leaves the state unchanged
  // (nothing is read). F0 < 40 Hz, which the pitch tracker never outputs (55–1000 Hz), counts
  // as unvoiced. Allocation-free, no exceptions.
  float process(std::int64_t n, float f0_hz, const float* buf, std::int64_t buf_begin,
                std::int64_t buf_len);
  // Lowest stream sample index the next call may read (lets the caller discard older audio);
  // exact: a voiced next frame starts reading there. It trails 160·(next n) by lastMis ≤
  // 3·Tmax + 1 samples (≤ 961 for F0 ≥ 55 Hz, ≤ 1321 for 40 Hz; ≤ 336 on the reference speech).
  std::int64_t min_sample_needed() const;

 private:
  std::int64_t next_n_ = 0;    // the frame the next call must be
  std::int64_t last_idx_ = 0;  // §4.2 state: lastIdx, lastMis, lastShimmer
  std::int64_t last_mis_ = 0;
  float last_shimmer_ = 0.0f;
  // Scratch: correlation per period candidate Tmin…Tmax; F0 ≥ 40 Hz (voice.cpp) bounds the
  // count by 0.2·400 + 3 = 83.
  static constexpr int kMaxLags = 88;
  std::array<double, kMaxLags> cc_{};
};

struct HarmonicLevels {
  float h1h2 = 0.0f;  // dB, openSMILE's definition (partials at 2·F0 and 3·F0)
  float h1a3 = 0.0f;  // dB
};

// f0_hz: gated F0 (0 = unvoiced → both 0); mag: the 513 magnitudes of the 60 ms frame;
// f3_hz: F3 of the 20 ms frame with the same index (0 if none).
HarmonicLevels harmonics(float f0_hz, const float* mag, float f3_hz);

}  // namespace behave::features::detail
