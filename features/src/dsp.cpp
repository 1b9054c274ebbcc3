#include "dsp.hpp"

#include <kissfft/kiss_fftr.h>

#include <cmath>
#include <stdexcept>
#include <string>

namespace behave::features::dsp {

const std::vector<float>& hamming320() {
  static const std::vector<float> w = [] {
    std::vector<float> v(kLen20);
    for (int i = 0; i < kLen20; ++i)
      v[i] = static_cast<float>(0.54 - 0.46 * std::cos(2.0 * M_PI * i / (kLen20 - 1)));
    return v;
  }();
  return w;
}

const std::vector<float>& gauss960() {
  static const std::vector<float> w = [] {
    std::vector<float> v(kLen60);
    const double half = (kLen60 - 1) / 2.0;
    for (int i = 0; i < kLen60; ++i) {
      const double z = (i - half) / (0.4 * half);
      v[i] = static_cast<float>(std::exp(-0.5 * z * z));
    }
    return v;
  }();
  return w;
}

struct RealFft::Impl {
  kiss_fftr_cfg cfg = nullptr;
  ~Impl() { kiss_fftr_free(cfg); }
};

RealFft::RealFft(int n) : n_(n), impl_(std::make_unique<Impl>()) {
  if (n <= 0 || n % 2 != 0) throw std::invalid_argument("RealFft: size must be even, got " + std::to_string(n));
  impl_->cfg = kiss_fftr_alloc(n, 0, nullptr, nullptr);
  if (!impl_->cfg) throw std::runtime_error("RealFft: kiss_fftr_alloc failed");
}

RealFft::~RealFft() = default;

void RealFft::forward(const float* in, std::complex<float>* out) {
  static_assert(sizeof(kiss_fft_cpx) == sizeof(std::complex<float>));
  kiss_fftr(impl_->cfg, in, reinterpret_cast<kiss_fft_cpx*>(out));
}

BranchAnalyser::BranchAnalyser(int frame_len, int fft_len, const std::vector<float>& window)
    : frame_len_(frame_len), window_(window), fft_(fft_len), buf_(fft_len, 0.0f) {
  if (static_cast<int>(window.size()) != frame_len || fft_len < frame_len)
    throw std::invalid_argument("BranchAnalyser: inconsistent frame, window and FFT sizes");
}

void BranchAnalyser::analyse(const float* x, Spectrum& out) {
  const int pad = (fft_.size() - frame_len_) / 2;  // symmetric zero padding
  for (int i = 0; i < frame_len_; ++i) buf_[pad + i] = x[i] * window_[i];
  const int nb = bins();
  out.X.resize(nb);
  out.mag.resize(nb);
  fft_.forward(buf_.data(), out.X.data());
  for (int k = 0; k < nb; ++k) {
    const float re = out.X[k].real(), im = out.X[k].imag();
    out.mag[k] = std::sqrt(re * re + im * im);
  }
}

BranchAnalyser make_analyser20() { return BranchAnalyser(kLen20, kFft20, hamming320()); }
BranchAnalyser make_analyser60() { return BranchAnalyser(kLen60, kFft60, gauss960()); }

float energy60(const float* x) {
  const auto& w = gauss960();
  float s = 0.0f;
  for (int i = 0; i < kLen60; ++i) {
    const float v = w[i] * x[i];
    s += v * v;
  }
  return std::sqrt(s / kLen60);
}

}  // namespace behave::features::dsp
