// The synthetic reference files: the exact expectations of the reference README, and the
// values of their openSMILE CSVs at both rates.
#include <gtest/gtest.h>

#include <cmath>

#include "parity_common.hpp"

using namespace behave::test;

namespace {
const std::string kF0 = "F0semitoneFrom27.5Hz_sma3nz", kLoud = "Loudness_sma3", kShim = "shimmerLocaldB_sma3nz",
                  kH12 = "logRelF0-H1-H2_sma3nz", kH13 = "logRelF0-H1-A3_sma3nz";
std::size_t rows_of(const Table& t) { return t.begin()->second.size(); }
}  // namespace

TEST(SyntheticReference, SilenceHasTheFloorLoudnessAndZerosElsewhere) {
  const Produced p = produce("synth_silence");
  const Table ref = reference("synth_silence", true);
  ASSERT_GE(rows_of(p.lld), rows_of(ref));
  for (std::size_t i = 0; i < rows_of(p.lld); ++i) {
    EXPECT_NEAR(p.lld.at(kLoud)[i], 1.033966e-3, 5e-10) << i;
    for (const auto& [name, col] : p.lld)
      if (name != kLoud && name != "frameTime") {
        EXPECT_EQ(col[i], 0.0) << name << " row " << i;
      }
  }
}

TEST(SyntheticReference, NoiseIsUnvoicedWithItsLoudness) {
  const Produced p = produce("synth_noise");
  for (std::size_t i = 0; i < rows_of(p.lld); ++i) {
    EXPECT_EQ(p.lld.at(kF0)[i], 0.0);
    EXPECT_EQ(p.lld.at(kShim)[i], 0.0);
    EXPECT_EQ(p.lld.at(kH12)[i], 0.0);
    EXPECT_EQ(p.lld.at(kH13)[i], 0.0);
    if (i > 2 && i + 3 < rows_of(p.lld)) {
      EXPECT_GE(p.lld.at(kLoud)[i], 1.30) << i;
      EXPECT_LE(p.lld.at(kLoud)[i], 1.45) << i;
    }
  }
}

// The README states its bands rounded (the reference CSV has H1-H2 up to 3.5419, H1-A3 down to
// 17.0575, shimmer 0.1857–0.2732, loudness 2.47436–2.47503): each band is taken at its
// printed precision, i.e. widened by half a unit of its last digit.
TEST(SyntheticReference, Tone150HasOpenSmilesValues) {
  const Produced p = produce("synth_tone150");
  const Table ref = reference("synth_tone150", true);
  const std::size_t n = rows_of(ref);
  ASSERT_GE(rows_of(p.lld), n);
  for (std::size_t i = 0; i < n; ++i) {
    EXPECT_NEAR(p.lld.at(kF0)[i], 29.39422, 1e-4) << "row " << i;  // not 29.3695: the SHS grid offset
    EXPECT_GE(p.lld.at(kH12)[i], 3.525) << i;
    EXPECT_LT(p.lld.at(kH12)[i], 3.545) << i;
    EXPECT_GE(p.lld.at(kH13)[i], 17.05) << i;
    EXPECT_LT(p.lld.at(kH13)[i], 18.85) << i;
    if (i >= 10 && i + 10 < n) {
      EXPECT_GE(p.lld.at(kLoud)[i], 2.47435) << i;
      EXPECT_LT(p.lld.at(kLoud)[i], 2.47505) << i;
      EXPECT_GE(p.lld.at(kShim)[i], 0.185) << i;
      EXPECT_LT(p.lld.at(kShim)[i], 0.275) << i;
    }
  }
}

TEST(SyntheticReference, GlideRisesAndTracksItsFrequency) {
  const Produced p = produce("synth_glide100_300");
  const Table ref = reference("synth_glide100_300", true);
  const std::size_t n = rows_of(ref);
  ASSERT_GE(rows_of(p.lld), n);
  // f(t) = 100·3^(t/T), T = 3 s; each row's F0 describes the centre of its 60 ms frame.
  for (std::size_t i = 0; i < n; ++i) {
    const double st = p.lld.at(kF0)[i];
    ASSERT_GT(st, 0.0) << i;
    if (i > 0) {
      EXPECT_GT(st, p.lld.at(kF0)[i - 1]) << "row " << i << " not rising";
    }
    const double tc = 0.01 * double(i) + 0.03;
    const double expect = 12.0 * std::log2(100.0 * std::pow(3.0, tc / 3.0) / 27.5);
    if (i >= 2 && i + 2 < n) {
      EXPECT_NEAR(st, expect, 0.06) << i;
    }
  }
  EXPECT_NEAR(p.lld.at(kF0)[0], 22.59, 0.005);
  // openSMILE's last reference row already reads its first end-of-input artefact row through
  // sma3nz (41.062); a stream has the genuine next frame there, so it ends a little higher.
  EXPECT_NEAR(p.lld.at(kF0)[n - 1], 41.06, 0.03);
}

class SyntheticCsv : public ::testing::TestWithParam<std::string> {};

// Every value against the reference CSVs, to their printed precision (7 significant digits).
// Not compared: the last reference row (and the 30 fps frames averaging it), which reads
// openSMILE's first end-of-input artefact row through the 3-row smoothers (features.md §3).
// H1-A3 depends on the ill-conditioned LPC of §4.5: 0.01 dB on 90 % of rows (the §8.2 tier),
// 1.5 dB on all.
TEST_P(SyntheticCsv, EveryColumnMatchesTheReferenceAtBothRates) {
  const Produced p = produce(GetParam());
  for (bool lld : {true, false}) {
    const Table ref = reference(GetParam(), lld);
    const Table& t = lld ? p.lld : p.fps30;
    ASSERT_GE(rows_of(t), rows_of(ref));
    const std::size_t n = rows_of(ref) - (lld ? 1 : 2);
    for (const auto& [name, col] : ref) {
      if (name == "frameTime" || name == "frame" || name == "time") continue;
      ASSERT_TRUE(t.count(name)) << name;
      std::size_t h13_close = 0;
      for (std::size_t i = 0; i < n; ++i) {
        const double got = t.at(name)[i], want = col[i];
        const std::string where = GetParam() + (lld ? " lld " : " 30fps ") + name + " row " + std::to_string(i);
        if (name == kH13) {
          EXPECT_NEAR(got, want, 1.5) << where;
          h13_close += std::abs(got - want) <= 0.01;
        } else if (name.rfind("mfcc", 0) == 0) {
          EXPECT_NEAR(got, want, 1e-3) << where;
        } else if (name == kLoud) {
          EXPECT_NEAR(got, want, 2e-6 * std::abs(want) + 1e-9) << where;
        } else {  // F0 in ST, shimmer and H1-H2 in dB: float32 rounding of the amplitudes
          EXPECT_NEAR(got, want, name == kF0 ? 5e-5 : 1e-5) << where;
        }
      }
      if (name == kH13) {
        EXPECT_GE(double(h13_close), 0.90 * double(n)) << GetParam() << " H1-A3";
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Files, SyntheticCsv,
                         ::testing::Values("synth_silence", "synth_noise", "synth_tone150", "synth_glide100_300"));
