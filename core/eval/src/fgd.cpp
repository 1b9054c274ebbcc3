#include "behave/core/fgd.hpp"

#include <torch/torch.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "behave/core/json_reader.hpp"
#include "behave/core/manifest.hpp"
#include "bundle_io.hpp"

namespace behave::core {

namespace {

namespace fs = std::filesystem;
constexpr int kBottleneckFrames = kWindowFrames / 8;  // 120 → 60 → 30 → 15
constexpr int kFlat = 128 * kBottleneckFrames;

torch::nn::Conv1dOptions conv(int in, int out) { return torch::nn::Conv1dOptions(in, out, 5).stride(2).padding(2); }
torch::nn::Conv1dOptions same(int in, int out) { return torch::nn::Conv1dOptions(in, out, 5).padding(2); }

struct AutoencoderImpl : torch::nn::Module {
  AutoencoderImpl()
      : e1(register_module("enc1", torch::nn::Conv1d(conv(kNumOutputs, 64)))),
        e2(register_module("enc2", torch::nn::Conv1d(conv(64, 128)))),
        e3(register_module("enc3", torch::nn::Conv1d(conv(128, 128)))),
        to_latent(register_module("to_latent", torch::nn::Linear(kFlat, kFgdLatent))),
        from_latent(register_module("from_latent", torch::nn::Linear(kFgdLatent, kFlat))),
        d1(register_module("dec1", torch::nn::Conv1d(same(128, 128)))),
        d2(register_module("dec2", torch::nn::Conv1d(same(128, 64)))),
        d3(register_module("dec3", torch::nn::Conv1d(same(64, kNumOutputs)))) {}

  // x: (B, 28, 120) → (B, 32)
  torch::Tensor encode(const torch::Tensor& x) {
    auto h = torch::relu(e1(x));
    h = torch::relu(e2(h));
    h = torch::relu(e3(h));
    return to_latent(h.flatten(1));
  }
  torch::Tensor decode(const torch::Tensor& z) {
    // Each step doubles the time axis (nearest neighbour) then convolves: the mirror of a
    // stride-2 convolution, and much faster on CPU than a transposed convolution.
    auto up = [](const torch::Tensor& x) { return x.repeat_interleave(2, 2); };
    auto h = torch::relu(from_latent(z)).view({-1, 128, kBottleneckFrames});
    h = torch::relu(d1(up(h)));
    h = torch::relu(d2(up(h)));
    return d3(up(h));
  }
  torch::Tensor forward(const torch::Tensor& x) { return decode(encode(x)); }

  torch::nn::Conv1d e1, e2, e3;
  torch::nn::Linear to_latent, from_latent;
  torch::nn::Conv1d d1, d2, d3;
};
TORCH_MODULE(Autoencoder);

// (N, 28, 120) from time-major windows, validated.
torch::Tensor stack(const std::vector<FgdWindow>& windows) {
  constexpr std::size_t kSize = static_cast<std::size_t>(kWindowFrames) * kNumOutputs;
  auto t = torch::empty({static_cast<std::int64_t>(windows.size()), kWindowFrames, kNumOutputs});
  float* p = t.data_ptr<float>();
  for (std::size_t i = 0; i < windows.size(); ++i) {
    if (windows[i].size() != kSize)
      throw std::invalid_argument("fgd: window " + std::to_string(i) + " has " + std::to_string(windows[i].size()) +
                                  " values, expected 120 × 28 = 3360");
    for (std::size_t j = 0; j < kSize; ++j) {
      if (!std::isfinite(windows[i][j]))
        throw std::invalid_argument("fgd: window " + std::to_string(i) + " frame " + std::to_string(j / kNumOutputs) +
                                    " channel " + std::to_string(j % kNumOutputs) + " is not finite");
      p[i * kSize + j] = windows[i][j];
    }
  }
  return t.permute({0, 2, 1}).contiguous();
}

nlohmann::json info_json(const FgdInfo& i) {
  return {{"format", "behave-fgd-autoencoder/1"},
          {"architecture", "conv1d 28-64-128-128 k5 s2, linear 1920-32; decoder linear 32-1920, 3 x (upsample 2 + conv1d k5) 128-128-64-28"},
          {"window_frames", kWindowFrames},
          {"latent", kFgdLatent},
          {"windows", i.windows},
          {"epochs", i.epochs},
          {"final_loss", i.final_loss},
          {"seed", i.seed},
          {"trained_on", i.trained_on},
          {"norm_min", i.norm_min},
          {"norm_max", i.norm_max}};
}

}  // namespace

struct FgdEncoder::Impl {
  Autoencoder net;
  FgdInfo info;
  std::string hash;
};

FgdEncoder::FgdEncoder(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
FgdEncoder::~FgdEncoder() = default;
FgdEncoder::FgdEncoder(FgdEncoder&&) noexcept = default;
FgdEncoder& FgdEncoder::operator=(FgdEncoder&&) noexcept = default;
const FgdInfo& FgdEncoder::info() const { return impl_->info; }
const std::string& FgdEncoder::hash() const { return impl_->hash; }

FgdEncoder FgdEncoder::train(const std::vector<FgdWindow>& windows, const FgdTrainOptions& o, FgdInfo info,
                             const std::function<void(int, int, double)>& progress) {
  if (windows.empty()) throw std::invalid_argument("fgd: no training windows");
  if (o.epochs < 1 || o.batch < 1 || o.min_steps < 0 || !(o.learning_rate > 0.0))
    throw std::invalid_argument("fgd: epochs and batch must be at least 1, min_steps at least 0 and the learning rate positive");
  const torch::Tensor data = stack(windows);
  torch::manual_seed(o.seed);
  auto impl = std::make_unique<Impl>();
  Autoencoder& net = impl->net;
  net->train();
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(o.learning_rate));
  const std::int64_t n = data.size(0);
  torch::Generator gen = at::detail::createCPUGenerator(o.seed);
  double loss_epoch = 0.0;
  const std::int64_t per_epoch = (n + o.batch - 1) / o.batch;
  const int epochs = static_cast<int>(std::max<std::int64_t>(o.epochs, (o.min_steps + per_epoch - 1) / per_epoch));
  for (int e = 0; e < epochs; ++e) {
    const torch::Tensor order = torch::randperm(n, gen, torch::kLong);
    double sum = 0.0;
    for (std::int64_t b = 0; b < n; b += o.batch) {
      const auto idx = order.slice(0, b, std::min(n, b + o.batch));
      const auto x = data.index_select(0, idx);
      opt.zero_grad();
      const auto loss = torch::mse_loss(net->forward(x), x);
      loss.backward();
      opt.step();
      sum += loss.item<double>() * static_cast<double>(idx.size(0));
    }
    loss_epoch = sum / static_cast<double>(n);
    if (progress) progress(e + 1, epochs, loss_epoch);
  }
  net->eval();
  info.windows = n;
  info.epochs = epochs;
  info.final_loss = loss_epoch;
  info.seed = o.seed;
  impl->info = std::move(info);
  return FgdEncoder(std::move(impl));
}

std::string FgdEncoder::save(const std::string& dir) const {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw BundleError(dir + ": cannot create the directory: " + ec.message());
  const std::string weights = (fs::path(dir) / "autoencoder.pt").string();
  save_module_weights(*impl_->net, weights);
  impl_->hash = bundle_file_sha256(weights);
  nlohmann::json j = info_json(impl_->info);
  j["sha256"] = impl_->hash;
  std::ofstream f(fs::path(dir) / "fgd.json");
  f << j.dump(2) << "\n";
  if (!f) throw BundleError((fs::path(dir) / "fgd.json").string() + ": cannot write");
  return impl_->hash;
}

FgdEncoder FgdEncoder::load(const std::string& dir) {
  const std::string meta_path = (fs::path(dir) / "fgd.json").string();
  const std::string weights = (fs::path(dir) / "autoencoder.pt").string();
  if (!std::ifstream(meta_path)) throw BundleError(meta_path + ": cannot be opened (an FGD encoder directory has fgd.json and autoencoder.pt)");
  nlohmann::json j;
  try {
    j = parse_json_file(meta_path);
  } catch (const JsonError& e) {
    throw BundleError(std::string(e.what()) + " (not valid JSON)");
  }
  auto impl = std::make_unique<Impl>();
  try {
    if (j.at("format").get<std::string>() != "behave-fgd-autoencoder/1")
      throw BundleError(meta_path + ": format " + j.at("format").dump() + " is not behave-fgd-autoencoder/1");
    FgdInfo& i = impl->info;
    i.windows = j.at("windows").get<std::int64_t>();
    i.epochs = j.at("epochs").get<int>();
    i.final_loss = j.at("final_loss").get<double>();
    i.seed = j.at("seed").get<std::uint64_t>();
    i.trained_on = j.at("trained_on").get<std::string>();
    i.norm_min = j.at("norm_min").get<std::array<double, kNumOutputs>>();
    i.norm_max = j.at("norm_max").get<std::array<double, kNumOutputs>>();
  } catch (const nlohmann::json::exception& e) {
    throw BundleError(meta_path + ": " + e.what());
  }
  impl->hash = bundle_file_sha256(weights);
  if (j.contains("sha256") && j["sha256"].is_string() && j["sha256"].get<std::string>() != impl->hash)
    throw BundleError(weights + ": sha256 " + impl->hash + " differs from fgd.json's " + j["sha256"].get<std::string>());
  load_module_weights(*impl->net, weights);
  impl->net->eval();
  return FgdEncoder(std::move(impl));
}

std::vector<std::array<double, kFgdLatent>> FgdEncoder::encode(const std::vector<FgdWindow>& windows) const {
  std::vector<std::array<double, kFgdLatent>> out(windows.size());
  if (windows.empty()) return out;
  torch::NoGradGuard ng;
  const torch::Tensor data = stack(windows);
  for (std::int64_t b = 0; b < data.size(0); b += 256) {
    const auto z = impl_->net->encode(data.slice(0, b, std::min<std::int64_t>(data.size(0), b + 256))).contiguous();
    const float* p = z.data_ptr<float>();
    for (std::int64_t i = 0; i < z.size(0); ++i)
      for (int k = 0; k < kFgdLatent; ++k) out[static_cast<std::size_t>(b + i)][static_cast<std::size_t>(k)] = p[i * kFgdLatent + k];
  }
  return out;
}

double FgdEncoder::reconstruction_mse(const std::vector<FgdWindow>& windows) const {
  if (windows.empty()) return 0.0;
  torch::NoGradGuard ng;
  const torch::Tensor data = stack(windows);
  return torch::mse_loss(impl_->net->forward(data), data).item<double>();
}

}  // namespace behave::core
