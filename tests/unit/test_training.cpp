// Training (model.md §6): the unrolled-GAN step restores D exactly; ED and AED learn a known
// mapping from a generated corpus; the same seed gives the same loss history; resume
// continues exactly.
#include <gtest/gtest.h>

#include <torch/torch.h>

#include <filesystem>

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
  std::mt19937_64 rng(3);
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
  TrainOptions o;
  o.kind = GetParam();
  o.width = 16;
  o.epochs = 25;
  o.batch = 16;
  o.seed = 2;
  o.out_dir = behave::test::temp_dir("learn");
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
  TrainOptions o;
  o.kind = ModelKind::aed;
  o.width = 8;
  o.epochs = 3;
  o.batch = 16;
  o.seed = 5;
  o.out_dir = behave::test::temp_dir("seedA");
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
  TrainOptions p;
  p.kind = ModelKind::ed;
  p.width = 8;
  p.epochs = 1;
  p.batch = 16;
  p.out_dir = behave::test::temp_dir("resume2");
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
