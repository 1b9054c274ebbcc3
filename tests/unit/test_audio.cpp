// Audio input: formats, scaling, downmix, resampling (features.md §2).
#include <gtest/gtest.h>

#include <sndfile.h>

#include <cmath>
#include <filesystem>

#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"
#include "wav.hpp"

using namespace behave::features;

namespace {
double dominant_frequency(const std::vector<float>& x, int rate, double lo, double hi) {
  double best = 0, best_f = 0;
  for (double f = lo; f <= hi; f += 1.0) {
    double re = 0, im = 0;
    for (std::size_t i = 0; i < x.size(); ++i) {
      re += x[i] * std::cos(2 * M_PI * f * i / rate);
      im += x[i] * std::sin(2 * M_PI * f * i / rate);
    }
    const double p = re * re + im * im;
    if (p > best) { best = p; best_f = f; }
  }
  return best_f;
}
}  // namespace

TEST(Audio, Pcm16IsScaledBy32767) {
  const auto x = load_audio(behave::test::data_path("libri_0880.wav"));
  const auto ref = behave::test::read_reference_wav(behave::test::data_path("libri_0880.wav"));
  ASSERT_EQ(x.size(), ref.size());
  for (std::size_t i = 0; i < x.size(); ++i) ASSERT_EQ(x[i], ref[i]);
}

TEST(Audio, EveryIntegerAndFloatFormatReadsBack) {
  const std::string dir = behave::test::temp_dir("fmt");
  const auto tone = behave::test::sine(440.0, 0.5, 0.5);
  const std::pair<int, double> formats[] = {
      {SF_FORMAT_WAV | SF_FORMAT_PCM_U8, 1.0 / 100}, {SF_FORMAT_WAV | SF_FORMAT_PCM_16, 1.0 / 30000},
      {SF_FORMAT_WAV | SF_FORMAT_PCM_24, 1e-6},      {SF_FORMAT_WAV | SF_FORMAT_PCM_32, 1e-6},
      {SF_FORMAT_WAV | SF_FORMAT_FLOAT, 1e-7},       {SF_FORMAT_WAV | SF_FORMAT_DOUBLE, 1e-7},
      {SF_FORMAT_FLAC | SF_FORMAT_PCM_16, 1.0 / 30000}, {SF_FORMAT_FLAC | SF_FORMAT_PCM_24, 1e-6}};
  int i = 0;
  for (const auto& [fmt, tol] : formats) {
    const std::string p = dir + "/f" + std::to_string(i++) + ((fmt & SF_FORMAT_FLAC) ? ".flac" : ".wav");
    behave::test::write_audio(p, tone, 16000, 1, fmt);
    AudioInfo info;
    const auto x = load_audio(p, &info);
    ASSERT_EQ(x.size(), tone.size()) << info.format;
    double err = 0;
    for (std::size_t k = 0; k < x.size(); ++k) err = std::max(err, double(std::abs(x[k] - tone[k])));
    EXPECT_LT(err, tol) << info.format;
  }
  std::filesystem::remove_all(dir);
}

TEST(Audio, StereoIsDownmixedByAveraging) {
  const std::string dir = behave::test::temp_dir("stereo");
  std::vector<float> st;
  for (int i = 0; i < 8000; ++i) {
    st.push_back(0.5f);
    st.push_back(-0.25f);
  }
  behave::test::write_audio(dir + "/s.wav", st, 16000, 2, SF_FORMAT_WAV | SF_FORMAT_FLOAT);
  AudioInfo info;
  const auto x = load_audio(dir + "/s.wav", &info);
  EXPECT_EQ(info.channels, 2);
  ASSERT_EQ(x.size(), 8000u);
  for (float v : x) ASSERT_FLOAT_EQ(v, 0.125f);
  std::filesystem::remove_all(dir);
}

TEST(Audio, OtherRatesAreResampledKeepingFrequencyAndDuration) {
  const std::string dir = behave::test::temp_dir("rate");
  for (int rate : {8000, 22050, 44100, 48000}) {
    const auto tone = behave::test::sine(1000.0, 1.0, 0.5, rate);
    const std::string p = dir + "/r" + std::to_string(rate) + ".wav";
    behave::test::write_audio(p, tone, rate, 1, SF_FORMAT_WAV | SF_FORMAT_FLOAT);
    const auto x = load_audio(p);
    EXPECT_NEAR(double(x.size()), 16000.0, 2.0) << rate;
    EXPECT_NEAR(dominant_frequency(std::vector<float>(x.begin() + 2000, x.begin() + 6000), 16000, 950, 1050), 1000.0,
                1.0)
        << rate;
    // Amplitude preserved (band-limited, no gain change): RMS of a 0.5 sine is 0.3536.
    double s = 0;
    for (std::size_t i = 2000; i < 14000; ++i) s += double(x[i]) * x[i];
    EXPECT_NEAR(std::sqrt(s / 12000), 0.5 / std::sqrt(2.0), 2e-3) << rate;
  }
  std::filesystem::remove_all(dir);
}

TEST(Audio, StreamingResamplerEqualsOneShot) {
  const auto tone = behave::test::white_noise(1.0, 0.1, 9, 44100);
  Resampler a(44100), b(44100);
  std::vector<float> whole, chunked;
  a.process(tone.data(), tone.size(), whole);
  a.flush(whole);
  for (std::size_t p = 0; p < tone.size(); p += 441) b.process(tone.data() + p, std::min<std::size_t>(441, tone.size() - p), chunked);
  b.flush(chunked);
  ASSERT_EQ(whole.size(), chunked.size());
  for (std::size_t i = 0; i < whole.size(); ++i) ASSERT_NEAR(whole[i], chunked[i], 1e-6) << i;
}
