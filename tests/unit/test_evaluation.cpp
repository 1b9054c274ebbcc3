// The evaluation protocol (evaluation.hpp, evaluation.md §2) called directly on small synthetic
// tracks whose answers are known: a copy of the real files scores exactly as GT (CCC 1, RMSE 0),
// identical halves give FGD 0, the mean pose is constant with CCC 0 and the RMSE of predicting
// the mean, a known offset gives the expected RMSE and CCC, the mismatched pairing is a seeded
// derangement, generated files are cropped to their real files, and bad options and inputs are
// refused with a message naming what is wrong.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <numeric>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "behave/core/evaluation.hpp"
#include "behave/core/rng.hpp"

using namespace behave::core;
using namespace behave::core::evaluation;
using metrics::Sequence;
using nlohmann::json;

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr std::size_t kPoseRy = kNumGaze + 1;

// Every channel a sum of two seeded sinusoids, in OpenFace-like ranges: gaze and head around 0
// (radians), AUs around 1.2 so that each is active (> 1.0) part of the time, blinks included.
Sequence track(int frames, std::uint64_t seed) {
  Rng rng(seed);
  Sequence s;
  s.y.resize(static_cast<std::size_t>(frames));
  for (std::size_t c = 0; c < kNumOutputs; ++c) {
    const double f1 = rng.uniform(0.2, 1.0), f2 = rng.uniform(1.0, 3.0), p1 = rng.uniform(0, 2 * kPi),
                 p2 = rng.uniform(0, 2 * kPi);
    const bool au = c >= static_cast<std::size_t>(kNumGaze + kNumHead);
    const double centre = au ? 1.2 : 0.0, a1 = au ? 0.9 : 0.2, a2 = au ? 0.3 : 0.05;
    for (std::size_t t = 0; t < s.y.size(); ++t) {
      const double time = static_cast<double>(t) / kFps;
      s.y[t][c] = static_cast<float>(centre + a1 * std::sin(2 * kPi * f1 * time + p1) + a2 * std::sin(2 * kPi * f2 * time + p2));
    }
  }
  return s;
}

// A loudness track with a peak every half second (phase per file).
std::vector<float> loudness(int frames, double phase) {
  std::vector<float> l(static_cast<std::size_t>(frames));
  for (std::size_t t = 0; t < l.size(); ++t)
    l[t] = static_cast<float>(60.0 + 10.0 * std::sin(2 * kPi * 2.0 * static_cast<double>(t) / kFps + phase));
  return l;
}

Inputs inputs_of(const std::vector<Sequence>& real) {
  Inputs in;
  for (std::size_t i = 0; i < real.size(); ++i) {
    std::string name = "f";
    name += std::to_string(i);
    in.names.push_back(name);
    in.real_paths.push_back("real/" + name + ".csv");
    in.real.push_back(real[i]);
    in.invalid_frames.emplace_back();
  }
  return in;
}

std::vector<Sequence> distinct_files(std::size_t n, int frames = 240) {
  std::vector<Sequence> f;
  for (std::size_t i = 0; i < n; ++i) f.push_back(track(frames, 100 + i));
  return f;
}

Options fast_options() {
  Options o;
  o.max_frames = 1000;
  o.fgd_epochs = 1;
  o.fgd_min_steps = 20;
  return o;
}

const json& condition(const json& report, const std::string& name) {
  for (const auto& c : report["conditions"])
    if (c["name"] == name) return c;
  throw std::runtime_error("no condition " + name);
}

const json& metrics_of(const json& report, const std::string& name) { return condition(report, name)["metrics"]; }

// Expects fn() to throw E whose message contains `part`.
template <class E = std::invalid_argument, class F>
void expect_error(F fn, const std::string& part) {
  try {
    fn();
    ADD_FAILURE() << "no exception, expected one mentioning \"" << part << "\"";
  } catch (const E& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << "message: " << e.what();
  }
}

class Evaluation : public ::testing::Test {
 protected:
  // One encoder for every test: FGD values only compare under one encoder, and any encoder
  // gives 0 for identical window sets.
  static void SetUpTestSuite() { fgd_.emplace(train_fgd_encoder(inputs_of(distinct_files(4)), fast_options())); }
  static void TearDownTestSuite() { fgd_.reset(); }

  static Result run(const Inputs& in, const Options& o = fast_options()) { return evaluate(in, o, *fgd_); }

  static inline std::optional<FgdEncoder> fgd_;
};

}  // namespace

TEST_F(Evaluation, ACopyOfTheRealFilesScoresExactlyAsGroundTruth) {
  Inputs in = inputs_of(distinct_files(4));
  for (std::size_t i = 0; i < in.real.size(); ++i) in.loudness.push_back(loudness(240, 0.7 * static_cast<double>(i)));
  in.audio_paths = {"a0.wav", "a1.wav", "a2.wav", "a3.wav"};
  in.generated.push_back({"copy", "the real files", in.real});
  const Result r = run(in);

  std::vector<std::string> names;
  for (const auto& c : r.report["conditions"]) names.push_back(c["name"]);
  EXPECT_EQ(names, (std::vector<std::string>{"GT", "GT-mismatched", "mean pose", "copy"}));
  EXPECT_EQ(condition(r.report, "copy")["kind"], "model");
  EXPECT_EQ(condition(r.report, "copy")["source"], "the real files");
  // The same output for every file: every metric identical to GT's, beat alignment included.
  const json& cp = metrics_of(r.report, "copy");
  EXPECT_EQ(cp, metrics_of(r.report, "GT"));
  for (const auto& [ch, v] : cp["agreement"]["pooled"]["ccc"].items()) {
    EXPECT_EQ(v.get<double>(), 1.0) << ch;
    EXPECT_EQ(cp["agreement"]["pooled"]["rmse"][ch].get<double>(), 0.0) << ch;
    EXPECT_NEAR(cp["agreement"]["pooled"]["pearson"][ch].get<double>(), 1.0, 1e-12) << ch;
  }
  EXPECT_EQ(cp["agreement"]["frames"], 4 * 240);
  EXPECT_DOUBLE_EQ(cp["dynamics"]["groups"]["head"]["acc_ratio_to_gt"].get<double>(), 1.0);
  const double ba = cp["beat_alignment"]["head"]["over_motion_beats"].get<double>();
  EXPECT_GT(ba, 0.0);
  EXPECT_LE(ba, 1.0);
  // The A half (files 0 and 2) against the real B half (files 1 and 3): other files, FGD > 0.
  EXPECT_EQ(r.report["halves"]["A"], json::array({"f0", "f2"}));
  EXPECT_EQ(r.report["halves"]["B"], json::array({"f1", "f3"}));
  EXPECT_GT(cp["fgd"]["value"].get<double>(), 0.0);
  EXPECT_EQ(cp["fgd"]["windows"], 10);  // (240 − 120)/30 + 1 = 5 windows per file
  // Plot data for every condition, curves for all but GT-mismatched.
  EXPECT_EQ(r.plots.size(), 4u);
  ASSERT_EQ(r.curves.size(), 3u);
  EXPECT_EQ(r.curves[1].name, "mean pose");
  EXPECT_EQ(r.curves[2].seq.y, in.real[0].y);
  EXPECT_EQ(r.report["inputs"]["audio"], json::array({"a0.wav", "a1.wav", "a2.wav", "a3.wav"}));
}

TEST_F(Evaluation, IdenticalHalvesGiveFgdZero) {
  // Files 1 and 3 repeat files 0 and 2: the A half and the real B half are the same frames.
  auto files = distinct_files(2);
  files = {files[0], files[0], files[1], files[1]};
  Inputs in = inputs_of(files);
  in.generated.push_back({"copy", "copy", in.real});
  const Result r = run(in);
  for (const char* name : {"GT", "copy"}) {
    const json& M = metrics_of(r.report, name);
    EXPECT_NEAR(M["fgd"]["value"].get<double>(), 0.0, 1e-9) << name;
    EXPECT_NEAR(M["pca"]["shift"].get<double>(), 0.0, 1e-9) << name;
    EXPECT_NEAR(M["pca"]["spread"].get<double>(), 1.0, 1e-9) << name;
    for (const char* g : {"gaze", "head", "au"}) EXPECT_EQ(M["velocity_hellinger"][g]["hellinger"].get<double>(), 0.0) << g;
    EXPECT_EQ(M["au_activation"]["cooccurrence_distance_to_real"].get<double>(), 0.0) << name;
    EXPECT_EQ(M["kde"]["raw"]["forward"], M["kde"]["raw"]["reverse"]) << name;
  }
  EXPECT_EQ(metrics_of(r.report, "GT")["beat_alignment"]["note"], "no --audio given");
}

TEST_F(Evaluation, TheMeanPoseIsConstantWithCccZeroAndTheRmseOfPredictingTheMean) {
  Inputs in = inputs_of(distinct_files(4));
  in.loudness.assign(4, loudness(240, 0.0));
  in.audio_paths.assign(4, "a.wav");
  const Result r = run(in);
  const json& mp = metrics_of(r.report, "mean pose");
  const metrics::ChannelValues sd = metrics::channel_std(in.real);
  for (std::size_t k = 0; k < kNumOutputs; ++k) {
    const std::string ch(output_channels()[k].name);
    EXPECT_EQ(mp["std"]["per_channel"][ch].get<double>(), 0.0) << ch;
    EXPECT_EQ(mp["agreement"]["pooled"]["ccc"][ch].get<double>(), 0.0) << ch;
    // The mean pose is the mean of the real test frames: its RMSE is their population std.
    EXPECT_NEAR(mp["agreement"]["pooled"]["rmse"][ch].get<double>(), sd[k], 1e-6) << ch;
  }
  EXPECT_EQ(mp["agreement"]["mean_ccc"].get<double>(), 0.0);
  EXPECT_EQ(mp["dynamics"]["groups"]["head"]["mean_abs_acc"].get<double>(), 0.0);
  EXPECT_EQ(mp["beat_alignment"]["note"], "n/a: the mean pose has no motion beats");
  EXPECT_EQ(r.report["mean_pose"], "the per-channel mean of the real test frames (no --train-real given)");

  // From a training split offset by 0.2 on every channel: RMSE² = std² + 0.2².
  in.train_real = in.real;
  for (auto& s : in.train_real)
    for (auto& f : s.y)
      for (auto& v : f) v += 0.2f;
  in.train_real_source = "train/";
  const Result t = run(in);
  const json& mt = metrics_of(t.report, "mean pose");
  for (std::size_t k = 0; k < kNumOutputs; ++k) {
    const std::string ch(output_channels()[k].name);
    EXPECT_NEAR(mt["agreement"]["pooled"]["rmse"][ch].get<double>(), std::sqrt(sd[k] * sd[k] + 0.04), 1e-6) << ch;
    EXPECT_EQ(mt["agreement"]["pooled"]["ccc"][ch].get<double>(), 0.0) << ch;
  }
  EXPECT_EQ(t.report["mean_pose"], "the per-channel mean of the --train-real frames");
  EXPECT_EQ(t.report["normalisation"], "min-max fitted on the --train-real frames");
  EXPECT_EQ(t.report["inputs"]["train_real"], "train/");
}

TEST_F(Evaluation, AKnownOffsetGivesTheExpectedRmseAndCcc) {
  Inputs in = inputs_of(distinct_files(3));
  auto offset = in.real;
  for (auto& s : offset)
    for (auto& f : s.y) f[kPoseRy] += 0.1f;
  in.generated.push_back({"offset", "offset", offset});
  const Result r = run(in);
  const json& p = metrics_of(r.report, "offset")["agreement"]["pooled"];
  const double s = metrics::channel_std(in.real)[kPoseRy];
  EXPECT_NEAR(p["rmse"]["pose_Ry"].get<double>(), 0.1, 1e-6);
  EXPECT_NEAR(p["ccc"]["pose_Ry"].get<double>(), 2 * s * s / (2 * s * s + 0.01), 1e-5);
  EXPECT_NEAR(p["pearson"]["pose_Ry"].get<double>(), 1.0, 1e-6);
  EXPECT_EQ(p["rmse"]["pose_Rx"].get<double>(), 0.0);
  EXPECT_EQ(p["ccc"]["AU12_r"].get<double>(), 1.0);
}

TEST_F(Evaluation, TheMismatchedPairingIsASeededDerangement) {
  for (std::size_t n = 2; n <= 12; ++n) {
    std::set<std::vector<std::size_t>> seen;
    for (std::uint64_t seed = 1; seed <= 20; ++seed) {
      const auto p = derangement(n, seed);
      ASSERT_EQ(p.size(), n);
      EXPECT_EQ(p, derangement(n, seed)) << "reproducible for a seed";
      std::vector<std::size_t> sorted = p;
      std::sort(sorted.begin(), sorted.end());
      std::vector<std::size_t> all(n);
      std::iota(all.begin(), all.end(), std::size_t{0});
      EXPECT_EQ(sorted, all) << "a permutation";
      for (std::size_t i = 0; i < n; ++i) EXPECT_NE(p[i], i) << "n " << n << " seed " << seed << ": file " << i << " keeps its own";
      // Sattolo: one cycle through every file.
      std::size_t len = 1;
      for (std::size_t i = p[0]; i != 0; i = p[i]) ++len;
      EXPECT_EQ(len, n);
      seen.insert(p);
    }
    if (n >= 4) {
      EXPECT_GT(seen.size(), 1u) << "the seed changes the pairing";
    }
  }
  expect_error([] { derangement(1, 1); }, "derangement: n = 1");

  Inputs in = inputs_of(distinct_files(4));
  Options o = fast_options();
  o.seed = 5;
  const Result a = run(in, o), b = run(in, o);
  EXPECT_EQ(a.report, b.report) << "the same seed gives the same report";
  const auto p = derangement(4, 5);
  ASSERT_EQ(a.report["mismatch_pairing"].size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) {
    const json& pair = a.report["mismatch_pairing"][i];
    EXPECT_EQ(pair["audio_of"], in.names[i]);
    EXPECT_EQ(pair["behaviour_of"], in.names[p[i]]);
  }
  // The mismatched condition pairs real motion with the wrong file: the same distribution as GT,
  // the coupling gone.
  const json& mm = metrics_of(a.report, "GT-mismatched");
  const json& gt = metrics_of(a.report, "GT");
  EXPECT_EQ(mm["kde"], gt["kde"]);
  EXPECT_EQ(mm["fgd"], gt["fgd"]);
  EXPECT_LT(mm["agreement"]["mean_ccc"].get<double>(), 0.5);
  EXPECT_EQ(gt["agreement"]["mean_ccc"].get<double>(), 1.0);
}

TEST_F(Evaluation, OneTestFileIsSplitInTime) {
  Inputs in = inputs_of(distinct_files(1, 480));
  in.generated.push_back({"copy", "copy", in.real});
  const Result r = run(in);
  EXPECT_EQ(r.report["halves"]["A"], json::array({"f0[first half]"}));
  EXPECT_EQ(r.report["halves"]["B"], json::array({"f0[second half]"}));
  EXPECT_EQ(r.report["mismatch_pairing"][0]["behaviour_of"], "f0 rotated by half its length");
  EXPECT_EQ(metrics_of(r.report, "copy")["fgd"]["windows"], 5);  // the first 240 frames
  EXPECT_EQ(metrics_of(r.report, "copy"), metrics_of(r.report, "GT"));
  EXPECT_LT(metrics_of(r.report, "GT-mismatched")["agreement"]["mean_ccc"].get<double>(), 0.5);
}

TEST_F(Evaluation, GeneratedFilesAreCroppedToTheirRealFiles) {
  Inputs in = inputs_of(distinct_files(2));
  auto longer = in.real, shorter = in.real;
  for (auto& s : longer) s.y.insert(s.y.end(), 12, metrics::Frame{});  // beyond the real file: not scored
  for (auto& s : shorter) s.y.resize(230);
  in.generated.push_back({"longer", "longer", longer});
  in.generated.push_back({"shorter", "shorter", shorter});
  const Result r = run(in);
  EXPECT_EQ(metrics_of(r.report, "longer"), metrics_of(r.report, "GT"));
  const json& sh = metrics_of(r.report, "shorter")["agreement"];
  EXPECT_EQ(sh["frames"], 2 * 230);
  EXPECT_EQ(sh["mean_ccc"].get<double>(), 1.0);
}

TEST_F(Evaluation, ReportsProgress) {
  const Inputs in = inputs_of(distinct_files(2));
  std::vector<std::string> steps;
  int epochs = 0;
  Progress progress{[&](const std::string& s) { steps.push_back(s); }, [&](int, int, double) { ++epochs; }};
  const FgdEncoder e = train_fgd_encoder(in, fast_options(), progress);
  ASSERT_EQ(steps.size(), 1u);
  EXPECT_EQ(steps[0], "training the FGD autoencoder on 14 windows (at least 1 epochs and 20 steps)");
  EXPECT_EQ(epochs, 20);  // 14 windows are one batch: 20 steps are 20 epochs
  EXPECT_EQ(e.info().trained_on, "the real B half of the test files (no --train-real given)");
  steps.clear();
  evaluate(in, fast_options(), e, progress);
  EXPECT_EQ(steps, (std::vector<std::string>{"condition 1/3: GT", "condition 2/3: GT-mismatched", "condition 3/3: mean pose"}));
}

TEST_F(Evaluation, RefusesBadOptionsNamingTheOption) {
  Options o;
  EXPECT_NO_THROW(o.validate());
  o.max_frames = 99;
  expect_error([&] { o.validate(); }, "evaluation: max_frames = 99 is outside [100, 1000000]");
  o.max_frames = 1000001;
  expect_error([&] { o.validate(); }, "max_frames = 1000001 is outside [100, 1000000]");
  o = Options{};
  o.fgd_epochs = 0;
  expect_error([&] { o.validate(); }, "fgd_epochs = 0 is outside [1, 10000]");
  o = Options{};
  o.fgd_min_steps = -1;
  expect_error([&] { o.validate(); }, "fgd_min_steps = -1 is outside [0, 1000000]");
  // Both entry points check them before doing anything.
  const Inputs in = inputs_of(distinct_files(2));
  expect_error([&] { train_fgd_encoder(in, o); }, "fgd_min_steps");
  expect_error([&] { evaluate(in, o, *fgd_); }, "fgd_min_steps");
}

TEST_F(Evaluation, RefusesInconsistentInputs) {
  const Inputs good = inputs_of(distinct_files(3));
  expect_error([&] { run(Inputs{}); }, "evaluation: no real test file");
  Inputs in = good;
  in.names.pop_back();
  expect_error([&] { run(in); }, "names has 2 entries for 3 real files");
  in = good;
  in.names[2] = "f0";
  expect_error([&] { run(in); }, "two real files are called f0");
  in = good;
  in.generated.push_back({"short", "s", {in.real[0], in.real[1]}});
  expect_error([&] { run(in); }, "generated set short has 2 entries for 3 real files");
  in = good;
  in.generated.push_back({"mean pose", "m", in.real});
  expect_error([&] { run(in); }, "two conditions are called mean pose");
  in = good;
  in.generated.push_back({"a", "a", in.real});
  in.generated.push_back({"a", "a again", in.real});
  expect_error([&] { run(in); }, "two conditions are called a");
  in = good;
  in.loudness.assign(2, loudness(240, 0));
  in.audio_paths.assign(2, "x.wav");
  expect_error([&] { run(in); }, "loudness has 2 entries for 3 real files");
}

TEST_F(Evaluation, NoWindowForTheFgdEncoderIsAnEvaluationError) {
  // An invalid frame every 100 frames: no 120-frame window of valid frames anywhere.
  Inputs in = inputs_of(distinct_files(2));
  for (auto& s : in.real) {
    s.valid.assign(s.y.size(), 1);
    for (std::size_t t = 50; t < s.valid.size(); t += 100) s.valid[t] = 0;
  }
  expect_error<EvaluationError>([&] { train_fgd_encoder(in, fast_options()); },
                                "FGD: no window of 120 valid frames in the real B half of the test files");
}
