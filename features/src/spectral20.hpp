// The "20 ms" branch descriptors before smoothing: loudness (features.md §4.3), MFCC 1–4 (§4.4)
// and the third formant F3 used by H1-A3 (§4.5).
// Thread safety: objects are immutable after construction except FormantF3, whose scratch
// buffers belong to one thread.
#pragma once

#include <array>
#include <complex>
#include <vector>

namespace behave::features::detail {

// The 26 mel bands over bins k = 2…255 of the 257-bin magnitude spectrum, loudness and MFCC.
class MelFeatures {
 public:
  static constexpr int kBands = 26;

  MelFeatures();
  // mag: the 257 magnitudes A_k of the 20 ms branch (not normalised).
  // Loudness before sma3: mean over 26 bands of (max(B_b, 9.3e-10)·E(f_b))^0.33.
  float loudness(const float* mag) const;
  // MFCC 1…4 before sma3 (HTK-style, floor 1.0, lifter 22, no c0).
  std::array<float, 4> mfcc(const float* mag) const;
  // Both at once, sharing the power spectrum (what the extractor calls).
  void compute(const float* mag, float& loudness, std::array<float, 4>& mfcc) const;

 private:
  void band_energies(const float* mag, std::array<float, kBands>& B) const;
  float loudness_from_bands(const std::array<float, kBands>& B) const;
  std::array<float, 4> mfcc_from_bands(const std::array<float, kBands>& B) const;

  // Band b owns the weights w_[off_[b] … off_[b+1]) for bins k0_[b], k0_[b]+1, ….
  std::array<int, kBands> k0_{};
  std::array<int, kBands + 1> off_{};
  std::vector<float> w_;                           // triangle weights, all bands back to back
  std::array<float, kBands> equal_loudness_{};     // E(f_b)
  std::array<std::array<float, kBands>, 4> dct_{}; // lifter·√(2/26)·cos(πi(b+½)/26)
};

// F3 of one 20 ms frame: band-limited resynthesis at 11 kHz, LPC order 11 (float32), roots of
// openSMILE's sign-flipped LPC polynomial (double), third formant in [50, 5450] Hz (§4.5).
// F3 only enters H1-A3, which is 0 on unvoiced rows, so a caller may skip unvoiced frames.
class FormantF3 {
 public:
  static constexpr int kOrder = 11;
  static constexpr int kResynthLen = 220;  // samples kept at 11 kHz
  static constexpr int kResynthBins = 110; // bins 0…109 (≤ 3.4 kHz)

  FormantF3();
  // X: the complex 512-point spectrum of the windowed, symmetrically padded 20 ms frame; only
  // bins 0…kResynthBins−1 are read. Returns F3 in Hz, or 0 if fewer than 3 formants lie in [50, 5450] Hz.
  float operator()(const std::complex<float>* X);

 private:
  // cos/sin(2πki/352) for k = 1…109, i = 0…219, laid out [i / 20][k − 1][i % 20] so that the
  // resynthesis streams through them in order. Immutable and the same for every instance: built
  // once per process and shared (building them was most of a new stream's start-up cost).
  struct Tables {
    std::vector<float> cos, sin;
  };
  static const Tables& tables();
  const Tables& t_;
  // Resynthesised samples, time-reversed, then kOrder + 1 zeros (lag padding).
  std::array<float, kResynthLen + kOrder + 1> y_rev_{};
};

}  // namespace behave::features::detail
