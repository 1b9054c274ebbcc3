// The whole front end on synthetic signals with known answers (issue: F0 of a harmonic tone,
// silence and noise unvoiced, loudness rising with amplitude).
#include <gtest/gtest.h>

#include <cmath>

#include "behave/features/extractor.hpp"
#include "wav.hpp"

using namespace behave::features;

namespace {
constexpr int kF0 = 1, kLoud = 0;
double semitones(double hz) { return 12.0 * std::log2(hz / 27.5); }
}  // namespace

class ToneF0 : public ::testing::TestWithParam<double> {};

TEST_P(ToneF0, HarmonicToneIsVoicedWithItsF0InSemitones) {
  const double f0 = GetParam();
  const Features f = extract(behave::test::harmonic_tone(f0, 2.0));
  ASSERT_GT(f.lld.size(), 150u);
  const double expect = semitones(f0);
  // Away from the 20 ms fades and their 60 ms frames.
  for (std::size_t n = 10; n + 10 < f.lld.size(); ++n) {
    ASSERT_GT(f.lld[n].v[kF0], 0.0f) << "row " << n << " unvoiced";
    EXPECT_NEAR(f.lld[n].v[kF0], expect, 0.05) << "row " << n;
  }
  // The 30 fps frames inside the tone carry the same value.
  for (std::size_t i = 4; i + 4 < f.frames.size(); ++i) EXPECT_NEAR(f.frames[i].v[kF0], expect, 0.05) << "frame " << i;
}

INSTANTIATE_TEST_SUITE_P(Pitches, ToneF0, ::testing::Values(90.0, 120.0, 150.0, 220.0, 330.0, 500.0));

TEST(Synthetic, SilenceIsUnvoicedWithFloorValues) {
  const Features f = extract(std::vector<float>(32000, 0.0f));
  ASSERT_FALSE(f.lld.empty());
  for (const auto& r : f.lld) {
    EXPECT_NEAR(r.v[kLoud], 1.033966e-3, 1e-9);
    for (int c = 1; c < kNumLld; ++c) EXPECT_EQ(r.v[c], 0.0f) << "column " << c;
  }
  const auto s = silence_features();
  EXPECT_NEAR(s[0], 1.033966e-3, 1e-9);
  for (int c = 1; c < kNumFeatures; ++c) EXPECT_EQ(s[c], 0.0f);
}

TEST(Synthetic, WhiteNoiseIsUnvoiced) {
  const Features f = extract(behave::test::white_noise(2.0, 0.05, 1234));
  for (const auto& r : f.lld) {
    EXPECT_EQ(r.v[kF0], 0.0f);
    EXPECT_EQ(r.v[2], 0.0f);
    EXPECT_EQ(r.v[3], 0.0f);
    EXPECT_EQ(r.v[4], 0.0f);
  }
}

TEST(Synthetic, LoudnessRisesWithAmplitudeAsGainTo066) {
  double prev = 0;
  for (double peak : {0.02, 0.05, 0.1, 0.2, 0.4, 0.8}) {
    const Features f = extract(behave::test::harmonic_tone(150.0, 1.0, peak));
    double mean = 0;
    int n = 0;
    for (std::size_t i = 10; i + 10 < f.lld.size(); ++i, ++n) mean += f.lld[i].v[kLoud];
    mean /= n;
    EXPECT_GT(mean, prev) << "peak " << peak;
    if (prev > 0 && peak >= 0.1) {
      EXPECT_NEAR(mean / prev, std::pow(2.0, 0.66), 0.06) << "peak " << peak;
    }
    prev = mean;
  }
}

TEST(Synthetic, EnergyGateSilencesAVeryQuietTone) {
  // Peak 0.001: the Gaussian-windowed RMS stays below the absolute gate 0.001 → unvoiced.
  const Features f = extract(behave::test::harmonic_tone(150.0, 1.0, 0.001));
  for (const auto& r : f.lld) EXPECT_EQ(r.v[kF0], 0.0f);
}

TEST(Synthetic, NamesAndOrderOfTheVector) {
  const auto& n = feature_names();
  EXPECT_EQ(n[0], "Loudness_sma3");
  EXPECT_EQ(n[1], "F0semitoneFrom27.5Hz_sma3nz");
  EXPECT_EQ(n[8], "mfcc4_sma3");
  EXPECT_EQ(n[9], "Loudness_sma3_de");
  EXPECT_EQ(n[17], "mfcc4_sma3_de");
  EXPECT_EQ(n[18], "Loudness_sma3_de_de");
  EXPECT_EQ(n[26], "mfcc4_sma3_de_de");
}

TEST(Synthetic, DeltasOfTheFeatureStreamAreRegressionDeltas) {
  // On a real signal, Δ and ΔΔ in the frames equal the causal regression of the base columns.
  const Features f = extract(behave::test::read_reference_wav(behave::test::data_path("libri_0880.wav")));
  ASSERT_GT(f.frames.size(), 20u);
  auto x = [&](std::int64_t t, int c) { return double(f.frames[std::size_t(std::max<std::int64_t>(t, 0))].v[c]); };
  auto d = [&](std::int64_t t, int c) {
    return ((x(t - 1, c) - x(t - 3, c)) + 2 * (x(t, c) - x(t - 4, c))) / 10.0;
  };
  for (std::int64_t t = 0; t < std::int64_t(f.frames.size()); ++t)
    for (int c = 0; c < kNumLld; ++c) {
      const double scale = 1e-4 * (1 + std::abs(d(t, c)));
      EXPECT_NEAR(f.frames[t].v[kNumLld + c], d(t, c), scale) << "t " << t << " c " << c;
      const double dd = ((d(t - 1, c) - d(t - 3, c)) + 2 * (d(t, c) - d(t - 4, c))) / 10.0;
      EXPECT_NEAR(f.frames[t].v[2 * kNumLld + c], dd, 1e-4 * (1 + std::abs(dd))) << "t " << t << " c " << c;
    }
}

TEST(Synthetic, DeclaredLookAheadMatchesTheSpecification) {
  Extractor ex;
  EXPECT_DOUBLE_EQ(ex.total_lookahead_ms(false), 90.0);   // features.md §7: ≈ 90 ms typical
  EXPECT_DOUBLE_EQ(ex.total_lookahead_ms(true), 460.0);   // forced Viterbi decision at 39 frames
  ExtractorOptions o;
  o.viterbi_buffer_frames = 10;
  Extractor ex10(o);
  EXPECT_DOUBLE_EQ(ex10.total_lookahead_ms(true), 160.0);
}
