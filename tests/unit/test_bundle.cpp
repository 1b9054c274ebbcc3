// Model bundles (model.md §8): a round trip gives bit-identical outputs, and every kind of
// damage is refused with a message that names the file and the field or key.
#include <gtest/gtest.h>

#include <torch/torch.h>

#include <filesystem>
#include <fstream>
#include <functional>

#include "behave/core/manifest.hpp"
#include "behave/core/model.hpp"
#include "bundle_io.hpp"
#include "nets.hpp"
#include "wav.hpp"

using namespace behave::core;
namespace fs = std::filesystem;

namespace {

Architecture small_aed() {
  Architecture a;
  a.base_width = 8;
  return a;
}

// A generator with non-trivial BatchNorm statistics (a few train-mode passes).
std::shared_ptr<nets::Generator> trained_looking(const Architecture& a) {
  torch::manual_seed(3);
  auto g = nets::make_generator(a);
  g->train();
  torch::NoGradGuard ng;
  for (int i = 0; i < 3; ++i) g->forward(torch::rand({4, 27, 120}), {});
  g->eval();
  return g;
}

Manifest manifest_for(const Architecture& a) {
  Manifest m = new_manifest(a);
  for (std::size_t i = 0; i < m.inputs.size(); ++i) {
    m.inputs[i].min = -1.0 - double(i);
    m.inputs[i].max = 2.0 + double(i);
  }
  for (std::size_t i = 0; i < m.outputs.size(); ++i) {
    m.outputs[i].min = -0.5;
    m.outputs[i].max = 0.5 + 0.1 * double(i);
  }
  m.name = "test-aed-w8";
  m.created = "2026-12-13T00:00:00Z";
  m.git_revision = "test";
  return m;
}

class Bundle : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = behave::test::temp_dir("bundle");
    good_ = root_ + "/good.behave";
    gen_ = trained_looking(small_aed());
    save_bundle(good_, manifest_for(small_aed()), *gen_, nullptr);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }

  // A copy of the good bundle, damaged by `mutate`.
  static std::string damaged(const std::string& tag, const std::function<void(const std::string&)>& mutate) {
    const std::string d = root_ + "/" + tag + ".behave";
    fs::remove_all(d);
    fs::copy(good_, d, fs::copy_options::recursive);
    mutate(d);
    return d;
  }
  static void edit_manifest(const std::string& d, const std::function<void(nlohmann::json&)>& f) {
    nlohmann::json j;
    {
      std::ifstream in(d + "/manifest.json");
      j = nlohmann::json::parse(in);
    }
    f(j);
    std::ofstream(d + "/manifest.json") << j.dump(2);
  }
  // Rewrites generator.pt from a modified set of tensors and updates the manifest's sha256,
  // so that the damage is found by the deeper checks, not by the checksum.
  static void edit_weights(const std::string& d, const std::function<void(std::map<std::string, torch::Tensor>&,
                                                                          std::map<std::string, torch::Tensor>&)>& f) {
    std::map<std::string, torch::Tensor> params, buffers;
    for (const auto& p : gen_->named_parameters()) params[p.key()] = p.value().detach().clone();
    for (const auto& b : gen_->named_buffers()) buffers[b.key()] = b.value().clone();
    f(params, buffers);
    torch::serialize::OutputArchive ar;
    for (auto& [k, v] : params) ar.write(k, v, false);
    for (auto& [k, v] : buffers) ar.write(k, v, true);
    ar.save_to(d + "/generator.pt");
    const std::string sha = bundle_file_sha256(d + "/generator.pt");
    edit_manifest(d, [&](nlohmann::json& j) { j["weights"]["sha256"] = sha; });
  }
  static std::string load_error(const std::string& d) {
    try {
      Model::load(d);
    } catch (const BundleError& e) {
      return e.what();
    }
    return "(loaded without error)";
  }
  static void expect_refused(const std::string& d, const std::string& file, const std::string& what) {
    const std::string e = load_error(d);
    EXPECT_NE(e.find(d + "/" + file), std::string::npos) << "does not name " << file << ": " << e;
    EXPECT_NE(e.find(what), std::string::npos) << "expected '" << what << "' in: " << e;
  }

  static inline std::string root_, good_;
  static inline std::shared_ptr<nets::Generator> gen_;
};

}  // namespace

TEST_F(Bundle, RoundTripGivesBitIdenticalOutputs) {
  const Model m = Model::load(good_);
  EXPECT_EQ(m.manifest().name, "test-aed-w8");
  EXPECT_EQ(m.manifest().weights.parameter_count, nets::parameter_count(*gen_));
  EXPECT_EQ(m.manifest().inputs[3].min, -4.0);
  torch::manual_seed(11);
  const auto x = torch::rand({3, 27, 120});
  std::vector<float> out(3 * 28 * 120);
  m.run_normalised(x.data_ptr<float>(), 3, 120, out.data());
  // Bit-identical to the same inference path on the generator that was saved...
  torch::Tensor want, module;
  {
    torch::InferenceMode guard;
    want = nets::make_inference_net(*gen_)->run(x, {}).contiguous();
    module = gen_->forward(x, {}).contiguous();
  }
  for (std::size_t i = 0; i < out.size(); ++i) ASSERT_EQ(out[i], want.data_ptr<float>()[i]) << i;
  // ...and equal to the training module's eval forward up to float rounding (folded BatchNorm).
  for (std::size_t i = 0; i < out.size(); ++i) ASSERT_NEAR(out[i], module.data_ptr<float>()[i], 1e-6) << i;
  // Denormalised output: y = min + y'·(max − min), inside each channel's training range.
  std::vector<float> raw(out.size());
  m.run(x.data_ptr<float>(), 3, 120, raw.data());
  for (int c = 0; c < 28; ++c) {
    const double lo = -0.5, hi = 0.5 + 0.1 * c;
    for (int t = 0; t < 120; ++t) {
      const float v = raw[std::size_t(c) * 120 + t];
      ASSERT_NEAR(v, lo + out[std::size_t(c) * 120 + t] * (hi - lo), 1e-5);
      ASSERT_GE(v, lo);
      ASSERT_LE(v, hi);
    }
  }
}

TEST_F(Bundle, EvalModeIsDeterministicAndStochasticModesVary) {
  const Model m = Model::load(good_);
  const auto x = torch::rand({2, 27, 120});
  std::vector<float> a(2 * 28 * 120), b(a.size()), c(a.size()), d(a.size());
  m.run_normalised(x.data_ptr<float>(), 2, 120, a.data());
  m.run_normalised(x.data_ptr<float>(), 2, 120, b.data());
  EXPECT_EQ(a, b);
  InferenceOptions drop{Stochastic::dropout, 5};
  const std::uint64_t idx[2] = {10, 11};
  m.run_normalised(x.data_ptr<float>(), 2, 120, c.data(), drop, idx);
  m.run_normalised(x.data_ptr<float>(), 2, 120, d.data(), drop, idx);
  EXPECT_NE(a, c);
  EXPECT_EQ(c, d);  // reseeded with (seed, window index): reproducible
}

TEST_F(Bundle, ManifestDamage) {
  expect_refused(damaged("nan", [](const std::string& d) {
                   edit_manifest(d, [](nlohmann::json& j) { j["inputs"][5]["max"] = nullptr; });
                 }),
                 "manifest.json", "inputs[5].max is NaN");
  expect_refused(damaged("nofps", [](const std::string& d) { edit_manifest(d, [](nlohmann::json& j) { j.erase("fps"); }); }),
                 "manifest.json", "fps is missing");
  expect_refused(damaged("major", [](const std::string& d) {
                   edit_manifest(d, [](nlohmann::json& j) { j["format_version"] = "2.0"; });
                 }),
                 "manifest.json", "format_version 2.0 is not supported");
  expect_refused(damaged("arch", [](const std::string& d) {
                   edit_manifest(d, [](nlohmann::json& j) { j["architecture"]["name"] = "transformer"; });
                 }),
                 "manifest.json", "architecture.name \"transformer\" is unknown");
  expect_refused(damaged("inname", [](const std::string& d) {
                   edit_manifest(d, [](nlohmann::json& j) { j["inputs"][3]["name"] = "jitterLocal_sma3nz"; });
                 }),
                 "manifest.json", "inputs[3].name is \"jitterLocal_sma3nz\"");
  expect_refused(damaged("fxver", [](const std::string& d) {
                   edit_manifest(d, [](nlohmann::json& j) { j["feature_extractor"]["version"] = "0.9"; });
                 }),
                 "manifest.json", "feature_extractor is behave-egemaps-v02-lld 0.9; this build runs behave-egemaps-v02-lld");
  expect_refused(damaged("minmax", [](const std::string& d) {
                   edit_manifest(d, [](nlohmann::json& j) { j["outputs"][2]["max"] = -9.0; });
                 }),
                 "manifest.json", "outputs[2].max");
  expect_refused(damaged("hop", [](const std::string& d) {
                   edit_manifest(d, [](nlohmann::json& j) { j["train_hop_frames"] = 500; });
                 }),
                 "manifest.json", "train_hop_frames = 500");
  expect_refused(damaged("json", [](const std::string& d) { std::ofstream(d + "/manifest.json") << "{\"format_version\": "; }),
                 "manifest.json", "invalid JSON");
  expect_refused(damaged("count", [](const std::string& d) {
                   edit_manifest(d, [](nlohmann::json& j) { j["weights"]["parameter_count"] = 12345; });
                 }),
                 "manifest.json", "weights.parameter_count = 12345");
  const std::string e = load_error(root_ + "/no-such.behave");
  EXPECT_NE(e.find("no-such.behave"), std::string::npos) << e;
}

TEST_F(Bundle, NewerMinorVersionOnlyWarns) {
  const auto d = damaged("minor", [](const std::string& dd) {
    edit_manifest(dd, [](nlohmann::json& j) { j["format_version"] = "1.7"; });
  });
  std::vector<std::string> warnings;
  EXPECT_NO_THROW(Model::load(d, &warnings));
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("newer"), std::string::npos);
}

TEST_F(Bundle, WeightsDamage) {
  expect_refused(damaged("sha", [](const std::string& d) {
                   std::fstream f(d + "/generator.pt", std::ios::in | std::ios::out | std::ios::binary);
                   f.seekp(200);
                   f.put('\x5a');
                 }),
                 "generator.pt", "sha256");
  expect_refused(damaged("missing", [](const std::string& d) {
                   edit_weights(d, [](auto& p, auto&) { p.erase("inc.c1.weight"); });
                 }),
                 "generator.pt", "missing keys: inc.c1.weight");
  expect_refused(damaged("extra", [](const std::string& d) {
                   edit_weights(d, [](auto& p, auto&) { p["dec_face.out.weight"] = torch::zeros({2}); });
                 }),
                 "generator.pt", "unexpected keys: dec_face.out.weight");
  expect_refused(damaged("shape", [](const std::string& d) {
                   edit_weights(d, [](auto& p, auto&) { p["down2.c1.weight"] = torch::zeros({3, 3, 3}); });
                 }),
                 "generator.pt", "down2.c1.weight has shape [3, 3, 3]; expected");
  expect_refused(damaged("nanw", [](const std::string& d) {
                   edit_weights(d, [](auto& p, auto&) {
                     p["dec_au.out.bias"][2] = std::numeric_limits<float>::quiet_NaN();
                   });
                 }),
                 "generator.pt", "dec_au.out.bias has 1 NaN");
  expect_refused(damaged("dtype", [](const std::string& d) {
                   edit_weights(d, [](auto& p, auto&) { p["inc.bn1.weight"] = p["inc.bn1.weight"].to(torch::kDouble); });
                 }),
                 "generator.pt", "inc.bn1.weight has dtype Double");
  expect_refused(damaged("var", [](const std::string& d) {
                   edit_weights(d, [](auto&, auto& b) { b["down1.bn2.running_var"][0] = -1.0f; });
                 }),
                 "generator.pt", "down1.bn2.running_var has 1 values <= 0");
  expect_refused(damaged("notorch", [](const std::string& d) {
                   std::ofstream(d + "/generator.pt") << "not an archive";
                   const std::string sha = bundle_file_sha256(d + "/generator.pt");
                   edit_manifest(d, [&](nlohmann::json& j) { j["weights"]["sha256"] = sha; });
                 }),
                 "generator.pt", "not a readable LibTorch archive");
  expect_refused(damaged("gone", [](const std::string& d) { fs::remove(d + "/generator.pt"); }), "generator.pt", "missing");
}

TEST_F(Bundle, SelftestCatchesAWrongModel) {
  const auto d = damaged("selftest", [](const std::string& dd) {
    nlohmann::json st;
    {
      std::ifstream in(dd + "/selftest.json");
      st = nlohmann::json::parse(in);
    }
    st["output"][100] = st["output"][100].get<double>() + 0.01;
    std::ofstream(dd + "/selftest.json") << st.dump();
  });
  expect_refused(d, "selftest.json", "does not reproduce its self-test (output[100]");
}
