// Training (model.md §6): the unrolled-GAN step restores D exactly; ED and AED learn a known
// mapping from a generated corpus; the same seed gives the same loss history; resume
// continues exactly; the std-matching term keeps the spread of unpredictable targets.
#include <gtest/gtest.h>

#include <torch/torch.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "behave/core/channels.hpp"
#include "behave/core/corpus.hpp"
#include "behave/core/model.hpp"
#include "behave/core/train.hpp"
#include "gan_step.hpp"
#include "nets.hpp"
#include "synth_corpus.hpp"
#include "wav.hpp"

using namespace behave::core;
namespace fs = std::filesystem;

namespace {

const Corpus& synth_corpus() {
  static const Corpus c = [] {
    const std::string dir = behave::test::temp_dir("synthcorpus");
    behave::test::write_synth_corpus(dir, {6, 15.0, 7});
    CorpusOptions o;
    o.seed = 1;
    o.val_fraction = 0.2;
    Corpus corpus = load_corpus(dir, o);
    fs::remove_all(dir);
    return corpus;
  }();
  return c;
}

void unrolled_step_restores(ModelKind kind) {
  torch::manual_seed(1);
  Architecture a;
  a.kind = kind;
  a.base_width = 8;
  a.hidden_size = 16;
  auto g = nets::make_generator(a);
  auto d = nets::make_discriminator(a);
  torch::optim::Adam og(g->parameters(), torch::optim::AdamOptions(1e-3));
  torch::optim::Adam od(d->parameters(), torch::optim::AdamOptions(1e-3));
  StepConfig sc;
  sc.kind = kind;
  sc.unroll = 3;
  StepRunner r(sc, g, d, &og, &od);
  Rng rng(3);
  const auto x = torch::rand({4, 27, 120}), y = torch::rand({4, 28, 120});
  r.step(x, y, rng);  // the optimisers now have state to snapshot
  DiscriminatorSnapshot after_step1;
  int unrolled_changes = 0;
  r.after_d_step = [&] { after_step1 = snapshot(*d, od); };
  const auto g_before = g->parameters()[0].detach().clone();
  r.step(x, y, rng);
  std::string why;
  EXPECT_TRUE(identical(*d, od, after_step1, &why)) << why;
  EXPECT_FALSE(torch::equal(g_before, g->parameters()[0])) << "G did not move";
  // The check can fail: one more D step makes the state differ.
  od.zero_grad();
  d->forward(y, x).sum().backward();
  od.step();
  unrolled_changes += !identical(*d, od, after_step1, &why);
  EXPECT_EQ(unrolled_changes, 1);
}

double final_val(const TrainResult& r) { return r.history.back().val_mse; }

// A small run on the synthetic corpus: batch 16, its own temporary bundle directory.
TrainOptions small_run(ModelKind kind, int width, int epochs, std::uint64_t seed, const std::string& tag) {
  TrainOptions o;
  o.kind = kind;
  o.width = width;
  o.epochs = epochs;
  o.batch = 16;
  o.seed = seed;
  o.out_dir = behave::test::temp_dir(tag);
  return o;
}

}  // namespace

TEST(Unroll, AedStepLeavesTheDiscriminatorAsAfterItsOwnStep) { unrolled_step_restores(ModelKind::aed); }
TEST(Unroll, CganStepLeavesTheDiscriminatorAsAfterItsOwnStep) { unrolled_step_restores(ModelKind::cgan); }

TEST(Training, SyntheticCorpusHasTrainingAndValidationWindows) {
  const Corpus& c = synth_corpus();
  EXPECT_EQ(c.files.size(), 6u);
  EXPECT_GT(c.train.size(), 100u);
  EXPECT_GT(c.val.size(), 10u);
}

// ED and AED recover the mapping: validation MSE (normalised, mean of the three groups) well
// below the mean predictor's. Threshold: under 20 % of the baseline after 25 epochs at width
// 16 (measured: see the issue note).
class Learns : public ::testing::TestWithParam<ModelKind> {};

TEST_P(Learns, ValidationLossFallsWellBelowTheMeanPredictor) {
  const TrainOptions o = small_run(GetParam(), 16, 25, 2, "learn");
  const TrainResult r = train(synth_corpus(), o);
  std::printf("%s: baseline %.5f, first epoch %.5f, last %.5f (gaze %.5f head %.5f au %.5f)\n", model_kind_name(o.kind).c_str(),
              r.baseline_mse, r.history.front().val_mse, final_val(r), r.history.back().val_gaze, r.history.back().val_head,
              r.history.back().val_au);
  EXPECT_LT(final_val(r), 0.2 * r.baseline_mse);
  // The bundle it wrote loads and reproduces its self-test.
  EXPECT_NO_THROW(Model::load(o.out_dir));
  fs::remove_all(o.out_dir);
}

INSTANTIATE_TEST_SUITE_P(Models, Learns, ::testing::Values(ModelKind::ed, ModelKind::aed),
                         [](const ::testing::TestParamInfo<ModelKind>& p) { return model_kind_name(p.param); });

TEST(Training, SameSeedSameLossHistoryAndResumeContinuesExactly) {
  const TrainOptions o = small_run(ModelKind::aed, 8, 3, 5, "seedA");
  const TrainResult a = train(synth_corpus(), o);
  TrainOptions o2 = o;
  o2.out_dir = behave::test::temp_dir("seedB");
  const TrainResult b = train(synth_corpus(), o2);
  ASSERT_EQ(a.history.size(), 3u);
  for (std::size_t i = 0; i < a.history.size(); ++i) {
    EXPECT_EQ(a.history[i].loss_g, b.history[i].loss_g) << "epoch " << i + 1;
    EXPECT_EQ(a.history[i].loss_d, b.history[i].loss_d) << "epoch " << i + 1;
    EXPECT_EQ(a.history[i].val_mse, b.history[i].val_mse) << "epoch " << i + 1;
  }
  TrainOptions o3 = o;
  o3.seed = 6;
  o3.out_dir = behave::test::temp_dir("seedC");
  const TrainResult c = train(synth_corpus(), o3);
  EXPECT_NE(a.history[0].loss_g, c.history[0].loss_g);

  // Interrupted after epoch 1, then resumed: the same history as the uninterrupted run.
  TrainOptions p = o;
  p.out_dir = behave::test::temp_dir("resume");
  p.epochs = 1;
  train(synth_corpus(), p);
  p.epochs = 3;
  p.resume = true;
  const TrainResult r = train(synth_corpus(), p);
  ASSERT_EQ(r.history.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(r.history[i].loss_g, a.history[i].loss_g) << "epoch " << i + 1;
    EXPECT_EQ(r.history[i].val_mse, a.history[i].val_mse) << "epoch " << i + 1;
  }
  for (const auto& d : {o.out_dir, o2.out_dir, o3.out_dir, p.out_dir}) fs::remove_all(d);
}

TEST(Training, ResumeRefusesAnotherConfiguration) {
  TrainOptions p = small_run(ModelKind::ed, 8, 1, 1, "resume2");
  train(synth_corpus(), p);
  p.epochs = 2;
  p.resume = true;
  p.batch = 8;
  try {
    train(synth_corpus(), p);
    FAIL() << "resumed with another batch size";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("other options"), std::string::npos) << e.what();
  }
  fs::remove_all(p.out_dir);
}

// A damaged checkpoint part: the error names the file and carries no LibTorch backtrace.
TEST(Training, ResumeFromADamagedCheckpointNamesTheFile) {
  const TrainOptions p = small_run(ModelKind::ed, 8, 1, 1, "damaged");
  train(synth_corpus(), p);
  for (const char* part : {"opt_g.bin", "rng.pt"}) {
    const auto file = fs::path(p.out_dir) / "checkpoint" / part;
    const auto saved = file.string() + ".saved";
    fs::copy_file(file, saved, fs::copy_options::overwrite_existing);
    { std::ofstream(file, std::ios::binary | std::ios::trunc) << "not an archive"; }
    TrainOptions r = p;
    r.epochs = 2;
    r.resume = true;
    try {
      train(synth_corpus(), r);
      ADD_FAILURE() << "resumed from a damaged " << part;
    } catch (const std::runtime_error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find(file.string() + ": damaged checkpoint"), std::string::npos) << m;
      EXPECT_EQ(m.find("frame #"), std::string::npos) << m;
      EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    }
    fs::rename(saved, file);
  }
  fs::remove_all(p.out_dir);
}

// The std-matching term (gan_step.hpp moment_loss): zero when the spreads match, the analytic
// value for a scaled copy, a finite gradient for a constant output.
TEST(MomentLoss, ZeroForEqualSpreadsAndAnalyticForAScaledCopy) {
  torch::manual_seed(11);
  const auto y = torch::rand({6, 28, 120}, torch::kFloat64);
  // Batch order and time reversal change neither pooled std nor velocity std.
  const auto shuffled = y.flip({0}).flip({2});
  EXPECT_NEAR(moment_loss(shuffled, y).item<double>(), 0.0, 1e-12);
  // pred = mean + 2 (y - mean): each std doubles, so each channel adds σ² + σ_v².
  const auto mean = y.mean(torch::IntArrayRef{0, 2}, /*keepdim=*/true);
  const auto scaled = mean + 2.0 * (y - mean);
  const auto sd = y.std(torch::IntArrayRef{0, 2}, /*unbiased=*/false);
  const auto dy = y.slice(2, 1, 120) - y.slice(2, 0, 119);
  const auto sdv = dy.std(torch::IntArrayRef{0, 2}, /*unbiased=*/false);
  const auto per = sd.pow(2) + sdv.pow(2);
  const double expected =
      (per.slice(0, 0, 8).mean() + per.slice(0, 8, 11).mean() + per.slice(0, 11, 28).mean()).item<double>();
  EXPECT_NEAR(moment_loss(scaled, y).item<double>(), expected, 1e-6 * expected);
  // A constant output: the loss is the targets' spread and its gradient is finite.
  auto flat = torch::full({6, 28, 120}, 0.5, torch::dtype(torch::kFloat64).requires_grad(true));
  const auto l = moment_loss(flat, y);
  l.backward();
  EXPECT_GT(l.item<double>(), 0.5 * expected);
  EXPECT_TRUE(torch::isfinite(flat.grad()).all().item<bool>());
}

// Targets that the input cannot predict: the plain MSE model regresses to the mean (output
// std a small fraction of the targets'), the std-matched one keeps at least half the spread.
// With weight λ the per-channel optimum of s² + λ(s − σ)² is s = λσ/(1 + λ): 0.75σ for λ = 3
// (measured 0.71 after 400 steps; MSE only 0.013). Measured in eval mode (dropout off) on fresh
// data, as at inference.
namespace {
double eval_std_ratio(double moment_weight, double dropout) {
  torch::manual_seed(21);
  Architecture a;
  a.kind = ModelKind::ed;
  a.base_width = 8;
  a.dropout = dropout;
  auto g = nets::make_generator(a);
  torch::optim::Adam og(g->parameters(), torch::optim::AdamOptions(1e-3));
  StepConfig sc;
  sc.kind = ModelKind::ed;
  sc.moment_weight = moment_weight;
  StepRunner r(sc, g, nullptr, &og, nullptr);
  Rng rng(3);
  // Input and targets: independent smooth noise (9-frame moving averages of Gaussian noise).
  auto smooth = [](int b, int c) { return 0.5 + 0.3 * torch::avg_pool1d(torch::randn({b, c, 128}), 9, 1).slice(2, 0, 120); };
  g->train();
  for (int step = 0; step < 400; ++step) r.step(smooth(16, 27), smooth(16, 28), rng);
  g->eval();
  torch::NoGradGuard ng;
  const auto x = smooth(64, 27);
  const auto y = smooth(64, 28);
  const auto p = g->forward(x, {});
  const auto ratio = p.std(torch::IntArrayRef{0, 2}, false) / y.std(torch::IntArrayRef{0, 2}, false);
  return ratio.median().item<double>();
}
}  // namespace

TEST(MomentLoss, KeepsTheSpreadOfTargetsTheInputCannotPredict) {
  const double plain = eval_std_ratio(0.0, 0.0), matched = eval_std_ratio(3.0, 0.0);
  // With dropout, the spread the term asks for comes partly from dropout noise, which eval
  // mode removes: why the default model is trained with dropout 0.
  const double with_dropout = eval_std_ratio(3.0, 0.4);
  std::printf("median output std / target std, eval mode: MSE only %.3f, with std matching (3) %.3f, the same with dropout 0.4 %.3f\n",
              plain, matched, with_dropout);
  EXPECT_LT(plain, 0.3);
  EXPECT_GT(matched, 0.5);
  EXPECT_LT(matched, 1.5);
  EXPECT_LT(with_dropout, matched);
}

// TrainOptions::calibrate_spread. A short ED run spreads its outputs less than the targets;
// calibrated, every channel's validation std equals the targets' (within 2 %: the bisection is
// exact, the rest is float rounding and the logit clamp). The training is the same run (same
// history), the manifest records the gains, and the saved bundle, reloaded and run through
// the inference path, gives the calibrated spread (the fold into the output layer survives
// save and load), while the uncalibrated bundle gives the uncalibrated one.
namespace {
// Per-channel validation output std / target std of a bundle, run through Model (normalised units).
std::vector<double> bundle_val_std_ratio(const std::string& dir, const Corpus& c) {
  const Model m = Model::load(dir);
  const int T = 120, n = static_cast<int>(c.val.size());
  std::vector<float> x(std::size_t(n) * 27 * T), p(std::size_t(n) * 28 * T), raw(std::size_t(T) * 27);
  for (int b = 0; b < n; ++b) {
    const auto& w = c.val[std::size_t(b)];
    for (int t = 0; t < T; ++t)
      std::copy_n(c.files[std::size_t(w.file)].x[std::size_t(w.start + t)].data(), 27, raw.data() + std::size_t(t) * 27);
    m.normalise_inputs(raw.data(), T, x.data() + std::size_t(b) * 27 * T);
  }
  m.run_normalised(x.data(), n, T, p.data());
  std::vector<double> r(28, 0.0);
  for (int k = 0; k < 28; ++k) {
    double ps = 0, pss = 0, ys = 0, yss = 0;
    const double lo = c.output_range[std::size_t(k)].min, span = c.output_range[std::size_t(k)].max - lo;
    for (int b = 0; b < n; ++b) {
      const auto& w = c.val[std::size_t(b)];
      for (int t = 0; t < T; ++t) {
        const double q = p[(std::size_t(b) * 28 + std::size_t(k)) * T + std::size_t(t)];
        const double y = (c.files[std::size_t(w.file)].y[std::size_t(w.start + t)][std::size_t(k)] - lo) / span;
        ps += q, pss += q * q, ys += y, yss += y * y;
      }
    }
    const double N = double(n) * T;
    const double vy = yss / N - (ys / N) * (ys / N), vp = pss / N - (ps / N) * (ps / N);
    r[std::size_t(k)] = vy > 0 ? std::sqrt(std::max(0.0, vp) / vy) : 0.0;
  }
  return r;
}
}  // namespace

TEST(SpreadCalibration, ValidationStdMatchesTheTargetsAndTheBundleCarriesIt) {
  TrainOptions o = small_run(ModelKind::ed, 8, 4, 3, "calA");
  o.dropout = 0;
  const TrainResult plain = train(synth_corpus(), o);
  TrainOptions oc = o;
  oc.calibrate_spread = true;
  oc.out_dir = behave::test::temp_dir("calB");
  std::vector<std::string> messages;
  TrainCallbacks cb;
  cb.on_message = [&](const std::string& m) { messages.push_back(m); };
  const TrainResult cal = train(synth_corpus(), oc, cb);

  EXPECT_TRUE(plain.spread_gain.empty());
  EXPECT_EQ(cal.history.back().val_mse, plain.history.back().val_mse) << "calibration changed the training";
  ASSERT_EQ(cal.spread_gain.size(), 28u);
  auto message_with = [&](const std::string& what) {
    return std::any_of(messages.begin(), messages.end(), [&](const std::string& m) { return m.find(what) != std::string::npos; });
  };
  EXPECT_TRUE(message_with("spread calibration on validation"));
  double before_min = 10, before_max = 0;
  int varying = 0, matched = 0;
  for (int k = 0; k < 28; ++k) {
    const double before = cal.spread_ratio_before[std::size_t(k)], after = cal.spread_ratio_after[std::size_t(k)];
    if (before == 0) continue;  // constant targets
    ++varying;
    before_min = std::min(before_min, before);
    before_max = std::max(before_max, before);
    const bool at_limit = std::find(cal.gain_at_limit.begin(), cal.gain_at_limit.end(), k) != cal.gain_at_limit.end();
    if (at_limit) {
      // Too flat to reach the target within [1/8, 8]: the nearest gain, said in a warning.
      const double g = cal.spread_gain[std::size_t(k)];
      EXPECT_TRUE(g == 8.0 || g == 0.125) << "channel " << k << " gain " << g;
      EXPECT_TRUE(g == 8.0 ? after < 1.0 : after > 1.0) << "channel " << k;
      EXPECT_TRUE(message_with(std::string(output_channels()[std::size_t(k)].name) + " needs a gain outside")) << "channel " << k;
    } else {
      ++matched;
      EXPECT_NEAR(after, 1.0, 0.02) << "channel " << k;
    }
  }
  std::printf("%d varying channels, %d matched, %zu at the gain limit: std ratio before %.3f-%.3f (last epoch's val min %.3f)\n",
              varying, matched, cal.gain_at_limit.size(), before_min, before_max, cal.history.back().val_std_ratio_min);
  EXPECT_GE(matched, 15);
  EXPECT_LT(before_min, 0.8) << "the short run should under-spread, or the test shows nothing";
  EXPECT_NEAR(before_min, cal.history.back().val_std_ratio_min, 1e-6);

  // Through save, load and the inference path.
  const auto r_plain = bundle_val_std_ratio(o.out_dir, synth_corpus());
  const auto r_cal = bundle_val_std_ratio(oc.out_dir, synth_corpus());
  for (int k = 0; k < 28; ++k) {
    EXPECT_NEAR(r_plain[std::size_t(k)], cal.spread_ratio_before[std::size_t(k)], 2e-3) << "channel " << k;
    EXPECT_NEAR(r_cal[std::size_t(k)], cal.spread_ratio_after[std::size_t(k)], 2e-3) << "channel " << k;
  }
  const auto mf = Model::load(oc.out_dir).manifest().training;
  ASSERT_TRUE(mf.contains("spread_calibration") && mf["spread_calibration"].is_object());
  EXPECT_DOUBLE_EQ(mf["spread_calibration"]["channels"]["AU12_r"]["gain"].get<double>(), cal.spread_gain[19]);
  EXPECT_TRUE(Model::load(o.out_dir).manifest().training["spread_calibration"].is_null());
  fs::remove_all(o.out_dir);
  fs::remove_all(oc.out_dir);
}

TEST(SpreadCalibration, RefusedUpFrontWithoutAValidationSplit) {
  Corpus c = synth_corpus();
  c.val.clear();
  TrainOptions o = small_run(ModelKind::ed, 8, 1, 1, "calC");
  o.calibrate_spread = true;
  try {
    train(c, o);
    FAIL() << "calibrated without validation data";
  } catch (const CorpusError& e) {
    EXPECT_NE(std::string(e.what()).find("validation split"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(fs::path(o.out_dir) / "checkpoint")) << "trained before refusing";
  fs::remove_all(o.out_dir);
}
