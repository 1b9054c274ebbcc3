// Framing, windows and FFTs of the two analysis branches (features.md §3).
// Thread safety: the window tables are immutable after first use (thread-safe static init);
// a RealFft or Spectrum object belongs to one thread.
#pragma once

#include <complex>
#include <cstddef>
#include <memory>
#include <vector>

namespace behave::features::dsp {

inline constexpr int kRateHz = 16000;
inline constexpr int kHopSamples = 160;     // 10 ms
inline constexpr int kLen20 = 320;          // "20 ms" branch frame
inline constexpr int kLen60 = 960;          // "60 ms" branch frame
inline constexpr int kFft20 = 512;
inline constexpr int kFft60 = 1024;
inline constexpr int kBins20 = kFft20 / 2 + 1;  // 257, 31.25 Hz apart
inline constexpr int kBins60 = kFft60 / 2 + 1;  // 513, 15.625 Hz apart

// Hamming w[i] = 0.54 − 0.46·cos(2πi/(N−1)), N = 320.
const std::vector<float>& hamming320();
// Gaussian w[i] = exp(−½·((i − 479.5)/(0.4·479.5))²), N = 960.
const std::vector<float>& gauss960();

// Real-input FFT of fixed size n (even): n real samples in, n/2+1 complex bins out,
// X_k = Σ x[i]·e^(−j2πki/n), not normalised.
// The FFT library this build uses ("FFTW3" or "KissFFT"; CMake option BEHAVE_FFT).
const char* fft_backend();

class RealFft {
 public:
  explicit RealFft(int n);
  ~RealFft();
  RealFft(const RealFft&) = delete;
  RealFft& operator=(const RealFft&) = delete;
  int size() const { return n_; }
  void forward(const float* in, std::complex<float>* out);
  // In place: write the n inputs into input(), call forward(), read n/2+1 bins from output().
  float* input();
  const std::complex<float>* output() const;
  void forward();

 private:
  int n_;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One branch's spectrum of one frame: the raw frame is windowed, centred in the FFT buffer
// (symmetric zero padding) and transformed.
struct Spectrum {
  std::vector<std::complex<float>> X;  // bins 0..n/2
  std::vector<float> mag;              // |X_k|
};

class BranchAnalyser {
 public:
  // frame_len 320 with fft 512 (Hamming) or frame_len 960 with fft 1024 (Gaussian).
  BranchAnalyser(int frame_len, int fft_len, const std::vector<float>& window);
  // x: frame_len raw (unwindowed) samples.
  void analyse(const float* x, Spectrum& out);
  int frame_len() const { return frame_len_; }
  int bins() const { return fft_.size() / 2 + 1; }
  // √(mean of the squared windowed samples) of the last analysed frame: for the 60 ms branch,
  // the energy-gate value of features.md §4.1 step 4.
  float windowed_rms() const { return rms_; }

 private:
  int frame_len_;
  const std::vector<float>& window_;
  RealFft fft_;
  float rms_ = 0.0f;
};

BranchAnalyser make_analyser20();
BranchAnalyser make_analyser60();


}  // namespace behave::features::dsp
