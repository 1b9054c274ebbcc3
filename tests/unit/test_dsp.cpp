// Windows, FFT and the mel features on spectra with known answers (features.md §3, §4.3, §4.4).
#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <random>
#include <vector>

#include "behave/features/frame_grid.hpp"
#include "dsp.hpp"
#include "spectral20.hpp"

using namespace behave::features;

TEST(Dsp, WindowsFollowTheirFormulas) {
  const auto& h = dsp::hamming320();
  ASSERT_EQ(h.size(), 320u);
  EXPECT_NEAR(h[0], 0.08f, 1e-6);
  EXPECT_NEAR(h[319], 0.08f, 1e-6);
  EXPECT_NEAR(h[160], 0.54 - 0.46 * std::cos(2 * M_PI * 160 / 319), 1e-6);
  const auto& g = dsp::gauss960();
  ASSERT_EQ(g.size(), 960u);
  EXPECT_NEAR(g[479], std::exp(-0.5 * std::pow(-0.5 / (0.4 * 479.5), 2)), 1e-6);
  EXPECT_NEAR(g[0], std::exp(-0.5 / 0.16), 1e-6);  // (−479.5/(0.4·479.5))² = 1/0.16
}

TEST(Dsp, FftOfACosineHasOnePeakOfHalfTheSumOfTheWindow) {
  dsp::RealFft fft(512);
  std::vector<float> x(512);
  const int k0 = 37;
  for (int i = 0; i < 512; ++i) x[i] = std::cos(2 * M_PI * k0 * i / 512.0);
  std::vector<std::complex<float>> X(257);
  fft.forward(x.data(), X.data());
  for (int k = 0; k < 257; ++k) EXPECT_NEAR(std::abs(X[k]), k == k0 ? 256.0 : 0.0, 2e-3) << k;
}

TEST(Dsp, SymmetricPaddingChangesPhaseNotMagnitude) {
  auto a = dsp::make_analyser20();
  std::mt19937 gen(3);
  std::normal_distribution<float> n(0.f, 0.1f);
  std::vector<float> x(320);
  for (auto& v : x) v = n(gen);
  dsp::Spectrum s;
  a.analyse(x.data(), s);
  // Reference: the same windowed frame left-aligned; magnitudes agree, phases differ.
  dsp::RealFft fft(512);
  std::vector<float> buf(512, 0.f);
  for (int i = 0; i < 320; ++i) buf[i] = x[i] * dsp::hamming320()[i];
  std::vector<std::complex<float>> X(257);
  fft.forward(buf.data(), X.data());
  double phase_diff = 0;
  for (int k = 0; k < 257; ++k) {
    EXPECT_NEAR(s.mag[k], std::abs(X[k]), 1e-4 * (1 + std::abs(X[k])));
    phase_diff += std::abs(std::arg(s.X[k] * std::conj(X[k])));
  }
  EXPECT_GT(phase_diff, 1.0);
}

TEST(Dsp, EnergyGateValueIsTheRmsOfTheGaussianWindowedFrame) {
  std::vector<float> x(960);
  for (int i = 0; i < 960; ++i) x[i] = 0.5f * std::sin(0.05f * i);
  double s = 0;
  for (int i = 0; i < 960; ++i) s += std::pow(double(x[i]) * dsp::gauss960()[i], 2);
  auto a = dsp::make_analyser60();
  dsp::Spectrum spec;
  a.analyse(x.data(), spec);
  EXPECT_NEAR(a.windowed_rms(), std::sqrt(s / 960), 1e-6);
}

namespace {
// An independent double-precision evaluation of §4.3/§4.4 from the band definitions.
struct RefMel {
  static double mel(double f) { return 1127.0 * std::log(1.0 + f / 700.0); }
  static double imel(double m) { return 700.0 * (std::exp(m / 1127.0) - 1.0); }
  std::vector<double> bands(const std::vector<float>& mag) const {
    const double m0 = mel(20.0), m1 = mel(8000.0), step = (m1 - m0) / 27.0;
    std::vector<double> B(26, 0.0);
    for (int b = 0; b < 26; ++b) {
      const double lo = m0 + b * step, c = lo + step, hi = c + step;
      for (int k = 2; k <= 255; ++k) {
        const double m = mel(31.25 * k);
        double w = 0;
        if (m > lo && m <= c) w = (m - lo) / (c - lo);
        else if (m > c && m < hi) w = (hi - m) / (hi - c);
        B[b] += w * double(mag[k]) * double(mag[k]);
      }
    }
    return B;
  }
  std::array<double, 4> mfcc(const std::vector<float>& mag) const {
    const auto B = bands(mag);
    std::array<double, 4> c{};
    for (int i = 1; i <= 4; ++i) {
      double s = 0;
      for (int b = 0; b < 26; ++b) s += std::log(std::max(32767.0 * 32767.0 * B[b], 1.0)) * std::cos(M_PI * i * (b + 0.5) / 26);
      c[i - 1] = std::sqrt(2.0 / 26) * (1 + 11 * std::sin(M_PI * i / 22)) * s;
    }
    return c;
  }
};
std::vector<float> random_spectrum(unsigned seed, double scale) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<double> u(0.1, 1.0);
  std::vector<float> mag(257);
  for (int k = 0; k < 257; ++k) mag[k] = static_cast<float>(scale * u(gen) / (1 + k / 40.0));
  return mag;
}
}  // namespace

TEST(MelFeatures, DigitalSilenceGivesTheFloorValues) {
  detail::MelFeatures mel;
  std::vector<float> zero(257, 0.f);
  const auto c = mel.mfcc(zero.data());
  for (float v : c) EXPECT_EQ(v, 0.0f);
  EXPECT_NEAR(mel.loudness(zero.data()), 1.033966e-3, 1e-8);
}

TEST(MelFeatures, MfccMatchesAnIndependentEvaluationOfTheFormula) {
  detail::MelFeatures mel;
  RefMel ref;
  for (unsigned seed = 1; seed <= 5; ++seed) {
    const auto mag = random_spectrum(seed, 3.0);
    const auto c = mel.mfcc(mag.data());
    const auto r = ref.mfcc(mag);
    for (int i = 0; i < 4; ++i) EXPECT_NEAR(c[i], r[i], 2e-3 * (1 + std::abs(r[i]))) << "seed " << seed << " c" << i + 1;
  }
}

TEST(MelFeatures, MfccIgnoreGainAndSeeSpectralTilt) {
  detail::MelFeatures mel;
  const auto mag = random_spectrum(7, 2.0);
  auto louder = mag;
  for (auto& v : louder) v *= 8.0f;  // ×64 in power: a constant added to every log band
  const auto a = mel.mfcc(mag.data()), b = mel.mfcc(louder.data());
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(a[i], b[i], 1e-3);
  // Energy in the low bands gives a positive mfcc1, in the high bands a negative one.
  std::vector<float> low(257, 1e-3f), high(257, 1e-3f);
  for (int k = 2; k < 30; ++k) low[k] = 1.0f;
  for (int k = 200; k < 256; ++k) high[k] = 1.0f;
  EXPECT_GT(mel.mfcc(low.data())[0], 10.0f);
  EXPECT_LT(mel.mfcc(high.data())[0], -10.0f);
}

TEST(MelFeatures, LoudnessScalesAsPowerToThe033) {
  detail::MelFeatures mel;
  const auto mag = random_spectrum(11, 5.0);
  auto x2 = mag;
  for (auto& v : x2) v *= 2.0f;  // amplitude ×2 → power ×4 → loudness ×4^0.33
  EXPECT_NEAR(mel.loudness(x2.data()) / mel.loudness(mag.data()), std::pow(4.0, 0.33), 1e-4);
}

TEST(FrameGrid, RowsOfEachVideoFrameFollowTheIntegerRule) {
  EXPECT_EQ(first_row_of_frame(0), 0u);
  EXPECT_EQ(last_row_of_frame(0), 3u);
  for (std::uint64_t i = 1; i < 1000; ++i) {
    const auto a = first_row_of_frame(i), b = last_row_of_frame(i);
    EXPECT_EQ(b - a + 1, 5u) << i;
    for (std::uint64_t n = a > 3 ? a - 3 : 0; n <= b + 3; ++n) {
      const bool in = 3 * n < 10 * i + 10 && 3 * n + 6 > 10 * i;
      EXPECT_EQ(in, n >= a && n <= b) << "frame " << i << " row " << n;
    }
  }
}

TEST(CausalDelta, RampGivesItsSlopeAndZeroCurvature) {
  CausalDelta<1> d1, d2;
  const double a = 3.0, slope = 0.25;
  for (int t = 0; t < 40; ++t) {
    const auto d = d1.push({a + slope * t});
    const auto dd = d2.push(d);
    if (t >= 4) {
      EXPECT_NEAR(d[0], slope, 1e-12) << t;
    }
    if (t >= 8) {
      EXPECT_NEAR(dd[0], 0.0, 1e-12) << t;
    }
  }
}

TEST(CausalDelta, QuadraticGivesTheDelayedDerivativeAndConstantCurvature) {
  // x_t = t²: the centred regression delta at t − 2 is 2(t − 2); the second delta is 2.
  CausalDelta<1> d1, d2;
  for (int t = 0; t < 40; ++t) {
    const auto d = d1.push({double(t) * t});
    const auto dd = d2.push(d);
    if (t >= 4) {
      EXPECT_NEAR(d[0], 2.0 * (t - 2), 1e-9) << t;
    }
    if (t >= 8) {
      EXPECT_NEAR(dd[0], 2.0, 1e-9) << t;
    }
  }
}

TEST(CausalDelta, StartReplicatesTheFirstValue) {
  CausalDelta<1> d;
  EXPECT_EQ(d.push({5.0})[0], 0.0);  // x_{−k} = x_0: nothing has changed yet
  // t = 1: [(x0 − x0) + 2(x1 − x0)]/10
  EXPECT_NEAR(d.push({6.0})[0], 0.2, 1e-12);
}
