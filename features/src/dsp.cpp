#include "dsp.hpp"

#if defined(BEHAVE_FFT_FFTW)
#include <fftw3.h>

#include <mutex>
#else
#include <kissfft/kiss_fftr.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstring>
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

#if defined(BEHAVE_FFT_FFTW)
// FFTW3 (GPL): planned once per size with FFTW_ESTIMATE, which picks the algorithm from the
// size alone, so results do not depend on timing measurements and are the same on every run.
// Planning is not thread-safe in FFTW, execution with private buffers is.
struct RealFft::Impl {
  fftwf_plan plan = nullptr;
  float* in = nullptr;
  fftwf_complex* out = nullptr;
  ~Impl() {
    static std::mutex& m = planner_mutex();
    std::lock_guard<std::mutex> lock(m);
    if (plan) fftwf_destroy_plan(plan);
    fftwf_free(in);
    fftwf_free(out);
  }
  static std::mutex& planner_mutex() {
    static std::mutex m;
    return m;
  }
};

RealFft::RealFft(int n) : n_(n), impl_(std::make_unique<Impl>()) {
  if (n <= 0 || n % 2 != 0) throw std::invalid_argument("RealFft: size must be even, got " + std::to_string(n));
  std::lock_guard<std::mutex> lock(Impl::planner_mutex());
  impl_->in = fftwf_alloc_real(static_cast<std::size_t>(n));
  impl_->out = fftwf_alloc_complex(static_cast<std::size_t>(n / 2 + 1));
  if (!impl_->in || !impl_->out) throw std::runtime_error("RealFft: fftwf_alloc failed");
  impl_->plan = fftwf_plan_dft_r2c_1d(n, impl_->in, impl_->out, FFTW_ESTIMATE | FFTW_DESTROY_INPUT);
  if (!impl_->plan) throw std::runtime_error("RealFft: fftwf_plan_dft_r2c_1d failed");
}

RealFft::~RealFft() = default;

float* RealFft::input() { return impl_->in; }
const std::complex<float>* RealFft::output() const {
  static_assert(sizeof(fftwf_complex) == sizeof(std::complex<float>));
  return reinterpret_cast<const std::complex<float>*>(impl_->out);
}
void RealFft::forward() { fftwf_execute(impl_->plan); }

const char* fft_backend() { return "FFTW3"; }
#else
// KissFFT (BSD): the default when the build avoids GPL code; about 4x slower than FFTW here.
struct RealFft::Impl {
  kiss_fftr_cfg cfg = nullptr;
  std::vector<float> in;
  std::vector<std::complex<float>> out;
  ~Impl() { kiss_fftr_free(cfg); }
};

RealFft::RealFft(int n) : n_(n), impl_(std::make_unique<Impl>()) {
  if (n <= 0 || n % 2 != 0) throw std::invalid_argument("RealFft: size must be even, got " + std::to_string(n));
  impl_->cfg = kiss_fftr_alloc(n, 0, nullptr, nullptr);
  if (!impl_->cfg) throw std::runtime_error("RealFft: kiss_fftr_alloc failed");
  impl_->in.assign(static_cast<std::size_t>(n), 0.0f);
  impl_->out.assign(static_cast<std::size_t>(n / 2 + 1), {});
}

RealFft::~RealFft() = default;

float* RealFft::input() { return impl_->in.data(); }
const std::complex<float>* RealFft::output() const { return impl_->out.data(); }
void RealFft::forward() {
  static_assert(sizeof(kiss_fft_cpx) == sizeof(std::complex<float>));
  kiss_fftr(impl_->cfg, impl_->in.data(), reinterpret_cast<kiss_fft_cpx*>(impl_->out.data()));
}

const char* fft_backend() { return "KissFFT"; }
#endif

void RealFft::forward(const float* in, std::complex<float>* out) {
  std::memcpy(input(), in, sizeof(float) * static_cast<std::size_t>(n_));
  forward();
  std::copy_n(output(), n_ / 2 + 1, out);
}

namespace {
// Σ v² over n values in 8 fixed interleaved partial sums (vectorisable, deterministic).
float sum_squares(const float* v, int n) {
  float acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  int i = 0;
  for (; i + 8 <= n; i += 8)
    for (int j = 0; j < 8; ++j) acc[j] += v[i + j] * v[i + j];
  for (int j = 0; i < n; ++i, ++j) acc[j & 7] += v[i] * v[i];
  return ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
}
}  // namespace

BranchAnalyser::BranchAnalyser(int frame_len, int fft_len, const std::vector<float>& window)
    : frame_len_(frame_len), window_(window), fft_(fft_len) {
  if (static_cast<int>(window.size()) != frame_len || fft_len < frame_len)
    throw std::invalid_argument("BranchAnalyser: inconsistent frame, window and FFT sizes");
  std::fill_n(fft_.input(), fft_len, 0.0f);
}

void BranchAnalyser::analyse(const float* x, Spectrum& out) {
  const int pad = (fft_.size() - frame_len_) / 2;  // symmetric zero padding
  float* buf = fft_.input();
  // FFTW may overwrite its input (FFTW_DESTROY_INPUT): the padding is rewritten every time.
  std::fill_n(buf, pad, 0.0f);
  std::fill_n(buf + pad + frame_len_, fft_.size() - pad - frame_len_, 0.0f);
  for (int i = 0; i < frame_len_; ++i) buf[pad + i] = x[i] * window_[i];
  rms_ = std::sqrt(sum_squares(buf + pad, frame_len_) / static_cast<float>(frame_len_));
  const int nb = bins();
  out.X.resize(nb);
  out.mag.resize(nb);
  fft_.forward();
  const std::complex<float>* X = fft_.output();
  std::copy_n(X, nb, out.X.begin());
  for (int k = 0; k < nb; ++k) {
    const float re = X[k].real(), im = X[k].imag();
    out.mag[k] = std::sqrt(re * re + im * im);
  }
}

BranchAnalyser make_analyser20() { return BranchAnalyser(kLen20, kFft20, hamming320()); }
BranchAnalyser make_analyser60() { return BranchAnalyser(kLen60, kFft60, gauss960()); }



}  // namespace behave::features::dsp
