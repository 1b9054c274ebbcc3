// The FGD autoencoder (evaluation.md §4.1): trains deterministically, round-trips through its
// bundle with a hash, encodes identical sets identically (FGD 0), and refuses bad windows.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "behave/core/fgd.hpp"
#include "behave/core/manifest.hpp"
#include "behave/core/metrics.hpp"
#include "behave/core/rng.hpp"
#include "wav.hpp"

using namespace behave::core;
namespace fs = std::filesystem;

namespace {

// Windows on a two-dimensional manifold: a·p(t, c) + b·q(t, c) around 0.5, with fixed smooth
// patterns p and q and random (a, b) per window, so an autoencoder can learn them.
std::vector<FgdWindow> windows(int n, std::uint64_t seed) {
  Rng rng(seed);
  std::vector<FgdWindow> w(static_cast<std::size_t>(n), FgdWindow(kWindowFrames * kNumOutputs));
  for (auto& x : w) {
    const double a = 0.6 * rng.uniform() - 0.3, b = 0.6 * rng.uniform() - 0.3;
    for (int c = 0; c < kNumOutputs; ++c)
      for (int t = 0; t < kWindowFrames; ++t)
        x[static_cast<std::size_t>(t * kNumOutputs + c)] =
            static_cast<float>(0.5 + a * std::sin(0.1 * t + 0.3 * c) + b * std::cos(0.05 * t * (1 + c % 3)));
  }
  return w;
}

double fgd(const FgdEncoder& e, const std::vector<FgdWindow>& a, const std::vector<FgdWindow>& b) {
  auto rows = [](const std::vector<std::array<double, kFgdLatent>>& z, std::vector<float>& s) {
    s.clear();
    for (const auto& v : z) s.insert(s.end(), v.begin(), v.end());
    std::vector<const float*> r;
    for (std::size_t i = 0; i < z.size(); ++i) r.push_back(s.data() + i * kFgdLatent);
    return r;
  };
  std::vector<float> sa, sb;
  const auto za = e.encode(a), zb = e.encode(b);
  return metrics::frechet_distance(metrics::mean_cov(rows(za, sa), kFgdLatent), metrics::mean_cov(rows(zb, sb), kFgdLatent));
}

}  // namespace

TEST(Fgd, TrainsDeterministicallyAndRoundTripsThroughItsBundle) {
  const auto w = windows(64, 3);
  FgdTrainOptions o;
  o.epochs = 1;
  o.min_steps = 300;
  FgdInfo info;
  info.trained_on = "test windows";
  FgdEncoder a = FgdEncoder::train(w, o, info);
  o.min_steps = 0;
  FgdEncoder b = FgdEncoder::train(w, o, info), b2 = FgdEncoder::train(w, o, info);
  const std::string dir = behave::test::temp_dir("fgd");
  const std::string ha = a.save(dir + "/a"), hb = b.save(dir + "/b"), hb2 = b2.save(dir + "/b2");
  EXPECT_EQ(ha.size(), 64u);
  EXPECT_EQ(hb, hb2) << "the same windows and seed give the same weights";
  EXPECT_NE(ha, hb);
  // Training brings the reconstruction error below that of predicting the mean window.
  FgdWindow mean(w[0].size(), 0.0f);
  for (const auto& x : w)
    for (std::size_t j = 0; j < x.size(); ++j) mean[j] += x[j] / static_cast<float>(w.size());
  double baseline = 0;
  for (const auto& x : w)
    for (std::size_t j = 0; j < x.size(); ++j) baseline += (x[j] - mean[j]) * (x[j] - mean[j]);
  baseline /= static_cast<double>(w.size() * w[0].size());
  EXPECT_LT(a.reconstruction_mse(w), baseline);
  EXPECT_NEAR(a.reconstruction_mse(w), a.info().final_loss, 0.5 * baseline);
  FgdEncoder c = FgdEncoder::load(dir + "/a");
  EXPECT_EQ(c.hash(), ha);
  EXPECT_EQ(c.info().trained_on, "test windows");
  EXPECT_EQ(c.info().windows, 64);
  const auto za = a.encode(w), zc = c.encode(w);
  for (std::size_t i = 0; i < za.size(); ++i)
    for (int k = 0; k < kFgdLatent; ++k) ASSERT_EQ(za[i][static_cast<std::size_t>(k)], zc[i][static_cast<std::size_t>(k)]);
  // Identical sets: FGD 0; a different distribution (a constant offset) scores higher.
  EXPECT_NEAR(fgd(c, w, w), 0.0, 1e-6);
  auto shifted = w;
  for (auto& x : shifted)
    for (auto& v : x) v += 0.3f;
  EXPECT_GT(fgd(c, shifted, w), 0.1);
  // A tampered weights file is refused.
  {
    std::FILE* f = std::fopen((dir + "/a/autoencoder.pt").c_str(), "ab");
    std::fputc(0, f);
    std::fclose(f);
  }
  EXPECT_THROW(FgdEncoder::load(dir + "/a"), BundleError);
  EXPECT_THROW(FgdEncoder::load(dir + "/nowhere"), BundleError);
  fs::remove_all(dir);
}

TEST(Fgd, RefusesBadWindows) {
  FgdInfo info;
  EXPECT_THROW(FgdEncoder::train({}, {}, info), std::invalid_argument);
  auto w = windows(4, 1);
  w[2].pop_back();
  try {
    FgdEncoder::train(w, {}, info);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("window 2 has 3359 values"), std::string::npos) << e.what();
  }
  w = windows(4, 1);
  w[1][5 * kNumOutputs + 3] = std::nanf("");
  try {
    FgdEncoder::train(w, {}, info);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("window 1 frame 5 channel 3 is not finite"), std::string::npos) << e.what();
  }
}
