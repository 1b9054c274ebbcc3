// Sliding-window generation with a real network (model.md §10): the stream library's stitcher
// over a bundle (ModelSource): the window grid, silence padding, and the combination of
// overlapping predictions for L = 0 and for the largest look-ahead; streaming in random chunks
// equals the whole sequence exactly (the network gives a window the same result in any batch).
#include <gtest/gtest.h>

#include <torch/torch.h>

#include <filesystem>
#include <random>

#include "behave/core/model.hpp"
#include "behave/core/stream.hpp"
#include "behave/features/audio.hpp"
#include "bundle_io.hpp"
#include "nets.hpp"
#include "wav.hpp"

using namespace behave::core;

namespace {

const Model& model() {
  static const Model m = [] {
    const std::string dir = behave::test::temp_dir("gen") + "/m.behave";
    Architecture a;
    a.base_width = 8;
    torch::manual_seed(9);
    auto g = nets::make_generator(a);
    Manifest mf = new_manifest(a);
    for (auto& c : mf.inputs) { c.min = -2; c.max = 30; }
    for (std::size_t i = 0; i < mf.outputs.size(); ++i) { mf.outputs[i].min = -1; mf.outputs[i].max = 1 + 0.1 * i; }
    mf.created = "2026-12-13T00:00:00Z";
    mf.git_revision = "test";
    g->eval();
    save_bundle(dir, mf, *g, nullptr);
    return Model::load(dir);
  }();
  return m;
}

std::vector<FeatureVec> random_features(int n, unsigned seed) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<float> u(0.f, 25.f);
  std::vector<FeatureVec> f(static_cast<std::size_t>(n));
  for (auto& a : f)
    for (auto& v : a) v = u(gen);
  return f;
}

// The model's raw prediction for window j (ending at frame 9j + 8), position p.
std::vector<float> window_prediction(const std::vector<FeatureVec>& feats, std::int64_t j) {
  const int T = 120;
  const auto& sf = model().manifest().feature_extractor.silence_features;
  std::vector<float> raw(T * 27), x(27 * T), y(28 * T);
  for (int p = 0; p < T; ++p) {
    const std::int64_t t = 9 * j + 8 - 119 + p;
    for (int c = 0; c < 27; ++c)
      raw[p * 27 + c] = (t >= 0 && t < std::int64_t(feats.size())) ? feats[std::size_t(t)][c] : float(sf[std::size_t(c)]);
  }
  model().normalise_inputs(raw.data(), T, x.data());
  model().run(x.data(), 1, T, y.data());
  return y;
}

// The whole sequence through the source's stitcher, windows in batches of `batch` (what
// run_offline does after the features).
std::vector<BehaviourVec> generate_sequence(const Model& m, const std::vector<FeatureVec>& feats, const WindowOptions& o,
                                            const InferenceOptions& io = {}, int batch = 16) {
  const ModelSource src(m, o, io);
  auto s = src.open();
  for (const auto& f : feats) s->push(f);
  s->finish();
  run_due_windows(*s, src, batch);
  std::vector<BehaviourVec> out;
  s->pull(out);
  EXPECT_TRUE(s->done());
  return out;
}

}  // namespace

TEST(Generate, NoLookAheadTakesTheNewestFramesOfEachWindow) {
  const auto feats = random_features(250, 1);
  WindowOptions o;  // hop 9, L = 0
  const auto out = generate_sequence(model(), feats, o);
  ASSERT_EQ(out.size(), feats.size());
  for (std::int64_t t : {0, 1, 8, 9, 100, 242, 249}) {
    const std::int64_t j = t / 9;  // j*(t) = min{j : 9j + 8 ≥ t}
    const auto y = window_prediction(feats, j);
    const int p = static_cast<int>(t - (9 * j + 8) + 119);
    for (int c = 0; c < 28; ++c) EXPECT_NEAR(out[std::size_t(t)][c], y[std::size_t(c) * 120 + p], 2e-5) << "t " << t << " c " << c;
  }
}

TEST(Generate, FullLookAheadAveragesEveryWindowContainingTheFrame) {
  const auto feats = random_features(200, 2);
  WindowOptions o;
  o.lookahead_frames = 111;
  const auto out = generate_sequence(model(), feats, o, {}, 5);
  for (std::int64_t t : {0, 50, 130, 199}) {
    std::vector<double> mean(28, 0.0);
    int n = 0;
    for (std::int64_t j = 0; 9 * j + 8 - 119 <= t; ++j) {
      if (9 * j + 8 < t) continue;
      const auto y = window_prediction(feats, j);
      const int p = static_cast<int>(t - (9 * j + 8) + 119);
      for (int c = 0; c < 28; ++c) mean[std::size_t(c)] += y[std::size_t(c) * 120 + p];
      ++n;
    }
    EXPECT_TRUE(n == 13 || n == 14) << "t " << t << ": " << n << " windows";
    for (int c = 0; c < 28; ++c) EXPECT_NEAR(out[std::size_t(t)][c], mean[std::size_t(c)] / n, 5e-5) << "t " << t << " c " << c;
  }
}

TEST(Generate, OutputsStayInTheTrainingRangeAndOptionsAreChecked) {
  const auto feats = random_features(100, 3);
  const auto out = generate_sequence(model(), feats, {});
  for (const auto& f : out)
    for (int c = 0; c < 28; ++c) {
      ASSERT_GE(f[c], -1.0f);
      ASSERT_LE(f[c], 1.0f + 0.1f * c + 1e-5f);
    }
  WindowOptions bad;
  bad.hop_frames = 200;
  EXPECT_THROW(ModelSource(model(), bad), std::invalid_argument);
  bad.hop_frames = 9;
  bad.lookahead_frames = 112;
  EXPECT_THROW(ModelSource(model(), bad), std::invalid_argument);
  EXPECT_THROW(ModelSource(model(), {}, {Stochastic::noise, 1}), std::invalid_argument) << "noise needs a CGAN";
  // Stochastic dropout with a seed: reproducible, and different from eval mode.
  const InferenceOptions s{Stochastic::dropout, 7};
  const auto a = generate_sequence(model(), feats, {}, s), b = generate_sequence(model(), feats, {}, s);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, out);
}

// model.md §10 invariant: streaming in chunks of random size gives, for every frame, the
// offline path's value (same bundle, hop, L, weights, padding). It is the same code, and the
// network gives each window the same output alone as in a batch of 16, so the values are equal
// bit for bit.
TEST(StreamGenerator, StreamingInRandomChunksEqualsTheOfflinePath) {
  struct Case {
    int n, L;
    WindowOptions::Weights w;
  };
  for (const Case c : {Case{301, 0, WindowOptions::Weights::uniform}, Case{250, 111, WindowOptions::Weights::hann},
                       Case{95, 20, WindowOptions::Weights::uniform}, Case{9, 0, WindowOptions::Weights::uniform}}) {
    const auto feats = random_features(c.n, 40 + c.n);
    WindowOptions o;
    o.lookahead_frames = c.L;
    o.weights = c.w;
    const auto offline = generate_sequence(model(), feats, o);
    const ModelSource src(model(), o);
    auto sg = src.open();
    std::mt19937 gen(c.n);
    std::vector<BehaviourVec> out;
    std::vector<float> x, y(28 * 120);
    std::uint64_t j = 0;
    auto drain = [&] {
      // Several windows may be handed out before the predictions come back (a batch).
      std::vector<std::pair<std::uint64_t, std::vector<float>>> batch;
      for (x.clear(); sg->next_window(x, j); x.clear()) batch.emplace_back(j, x);
      for (auto& [jj, xx] : batch) {
        model().run_normalised(xx.data(), 1, 120, y.data());
        sg->accept(jj, y.data());
      }
      sg->pull(out);
    };
    std::size_t t = 0;
    while (t < feats.size()) {
      const std::size_t k = std::min<std::size_t>(feats.size() - t, 1 + gen() % 25);
      for (std::size_t i = 0; i < k; ++i) sg->push(feats[t + i]);
      t += k;
      drain();
    }
    sg->finish();
    drain();
    ASSERT_TRUE(sg->done());
    ASSERT_EQ(out.size(), offline.size()) << c.n;
    for (std::size_t i = 0; i < out.size(); ++i) ASSERT_EQ(out[i], offline[i]) << "frame " << i;
  }
}

TEST(StreamGenerator, WithoutLookAheadEachWindowReleasesItsNewestHop) {
  const ModelSource src(model(), {});
  auto sg = src.open();
  const auto feats = random_features(40, 3);
  std::vector<BehaviourVec> out;
  std::vector<float> x, y(28 * 120, 0.5f);
  std::uint64_t j = 0;
  for (int t = 0; t < 8; ++t) sg->push(feats[std::size_t(t)]);
  EXPECT_FALSE(sg->next_window(x, j)) << "window 0 needs frame 8";
  sg->push(feats[8]);
  ASSERT_TRUE(sg->next_window(x, j));
  EXPECT_EQ(j, 0u);
  EXPECT_EQ(x.size(), 27u * 120);
  sg->accept(0, y.data());
  EXPECT_EQ(sg->pull(out), 9u);
  EXPECT_THROW(sg->accept(0, y.data()), std::logic_error);
}

// A whole recording: the model source through the stream library gives floor(n·30/16000) frames,
// the same frames however the audio is chunked and the windows batched.
TEST(StreamGenerator, AWholeRecordingThroughTheStreamLibrary) {
  const auto audio = behave::features::load_audio(std::string(BEHAVE_SOURCE_DIR) + "/models/samples/libri_sense_and_sensibility.wav");
  const ModelSource src(model(), {});
  const auto offline = run_offline(src, {}, audio, 16000, 16);
  ASSERT_EQ(offline.size(), audio.size() * 30 / 16000);
  Stream s(src, {}, 16000);
  std::vector<BehaviourFrame> live;
  std::mt19937 gen(7);
  for (std::size_t i = 0; i < audio.size();) {
    const std::size_t k = std::min<std::size_t>(audio.size() - i, 1 + gen() % 4000);
    s.push_audio(audio.data() + i, k);
    i += k;
    std::vector<float> x, y;
    std::vector<std::uint64_t> idx;
    std::uint64_t j = 0;
    while (s.next_window(x, j)) idx.push_back(j);
    y.resize(idx.size() * 28 * 120);
    if (!idx.empty()) src.run_windows(x.data(), static_cast<int>(idx.size()), y.data(), idx.data());
    for (std::size_t b = 0; b < idx.size(); ++b) s.accept(idx[b], y.data() + b * 28 * 120);
    s.pull(live);
    if (i == audio.size()) s.finish();
  }
  for (int round = 0; round < 3 && !s.done(); ++round) {
    std::vector<float> x, y;
    std::uint64_t j = 0;
    while (s.next_window(x, j)) {
      y.resize(28 * 120);
      src.run_windows(x.data(), 1, y.data(), &j);
      s.accept(j, y.data());
      x.clear();
    }
    s.pull(live);
  }
  ASSERT_TRUE(s.done());
  EXPECT_EQ(live, offline);
}
