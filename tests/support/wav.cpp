#include "wav.hpp"

#include <sndfile.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <stdexcept>

#ifndef BEHAVE_TEST_DATA_DIR
#error "BEHAVE_TEST_DATA_DIR must be defined by the build"
#endif

namespace behave::test {

std::string data_dir() { return BEHAVE_TEST_DATA_DIR; }
std::string data_path(const std::string& name) { return data_dir() + "/" + name; }

std::string temp_dir(const std::string& tag) {
  namespace fs = std::filesystem;
  std::random_device rd;
  const fs::path p = fs::temp_directory_path() / ("behave-test-" + tag + "-" + std::to_string(rd()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

std::vector<float> harmonic_tone(double f0, double seconds, double peak, int rate) {
  const auto n = static_cast<std::size_t>(seconds * rate);
  std::vector<double> x(n, 0.0);
  for (int k = 1; k * f0 < 7800.0; ++k)
    for (std::size_t i = 0; i < n; ++i) x[i] += std::sin(2.0 * M_PI * k * f0 * i / rate) / k;
  double mx = 0.0;
  for (double v : x) mx = std::max(mx, std::abs(v));
  const auto fade = static_cast<std::size_t>(0.02 * rate);
  std::vector<float> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    double g = 1.0;
    if (i < fade) g = 0.5 - 0.5 * std::cos(M_PI * i / fade);
    if (n - 1 - i < fade) g = 0.5 - 0.5 * std::cos(M_PI * (n - 1 - i) / fade);
    out[i] = static_cast<float>(peak * g * x[i] / mx);
  }
  return out;
}

std::vector<float> white_noise(double seconds, double rms, std::uint32_t seed, int rate) {
  std::mt19937 gen(seed);
  std::normal_distribution<double> d(0.0, rms);
  std::vector<float> out(static_cast<std::size_t>(seconds * rate));
  for (auto& v : out) v = static_cast<float>(d(gen));
  return out;
}

std::vector<float> sine(double f, double seconds, double a, int rate) {
  std::vector<float> out(static_cast<std::size_t>(seconds * rate));
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<float>(a * std::sin(2.0 * M_PI * f * i / rate));
  return out;
}

void write_audio(const std::string& path, const std::vector<float>& x, int rate, int channels, int fmt) {
  SF_INFO info{};
  info.samplerate = rate;
  info.channels = channels;
  info.format = fmt;
  SNDFILE* f = sf_open(path.c_str(), SFM_WRITE, &info);
  if (!f) throw std::runtime_error(path + ": " + sf_strerror(nullptr));
  // Integer formats: scale like the reader (q/32767 for 16 bit) so round trips are exact.
  sf_command(f, SFC_SET_CLIPPING, nullptr, SF_TRUE);
  if ((fmt & SF_FORMAT_SUBMASK) == SF_FORMAT_PCM_16) {
    std::vector<short> s(x.size());
    for (std::size_t i = 0; i < x.size(); ++i) s[i] = static_cast<short>(std::lrint(std::clamp(x[i], -1.0f, 1.0f) * 32767.0f));
    sf_writef_short(f, s.data(), static_cast<sf_count_t>(x.size() / channels));
  } else {
    sf_writef_float(f, x.data(), static_cast<sf_count_t>(x.size() / channels));
  }
  sf_close(f);
}

std::vector<float> read_reference_wav(const std::string& path) {
  SF_INFO info{};
  SNDFILE* f = sf_open(path.c_str(), SFM_READ, &info);
  if (!f) throw std::runtime_error(path + ": " + sf_strerror(nullptr));
  std::vector<short> s(static_cast<std::size_t>(info.frames * info.channels));
  sf_readf_short(f, s.data(), info.frames);
  sf_close(f);
  std::vector<float> x(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) x[i] = static_cast<float>(s[i]) / 32767.0f;
  return x;
}

}  // namespace behave::test
