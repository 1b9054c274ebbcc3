// The epoch loop: batches of windows, validation, checkpoints, resume, the bundle (model.md §6).
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <set>

#include "behave/core/channels.hpp"
#include "behave/core/manifest.hpp"
#include "behave/core/train.hpp"
#include "behave/version.hpp"
#include "bundle_io.hpp"
#include "gan_step.hpp"
#include "nets.hpp"
#include "behave/core/json_reader.hpp"
#include "behave/core/rng.hpp"

namespace behave::core {

namespace fs = std::filesystem;

namespace {

constexpr std::int64_t kDefaultMaxSteps = 1000 * ((2437 + 31) / 32);  // model.md §6.2

// Each file's normalised features and targets, channel-major (C × frames).
struct FileData {
  std::vector<float> x, y;
  int frames = 0;
};

std::vector<FileData> normalise_corpus(const Corpus& c) {
  std::vector<FileData> out(c.files.size());
  // x' = (x − min)·scale with scale = 1/(max − min), or 1 for a constant channel.
  auto scaling = [](const auto& ranges, auto& min, auto& scale) {
    for (std::size_t k = 0; k < ranges.size(); ++k) {
      min[k] = static_cast<float>(ranges[k].min);
      const double r = ranges[k].max - ranges[k].min;
      scale[k] = static_cast<float>(r > 0 ? 1.0 / r : 1.0);
    }
  };
  std::array<float, kNumInputs> imin{}, iscale{};
  std::array<float, kNumOutputs> omin{}, oscale{};
  scaling(c.input_range, imin, iscale);
  scaling(c.output_range, omin, oscale);
  for (std::size_t f = 0; f < c.files.size(); ++f) {
    const auto& cf = c.files[f];
    FileData& d = out[f];
    d.frames = static_cast<int>(cf.x.size());
    d.x.resize(std::size_t(kNumInputs) * d.frames);
    d.y.resize(std::size_t(kNumOutputs) * d.frames);
    for (int t = 0; t < d.frames; ++t) {
      for (int k = 0; k < kNumInputs; ++k) d.x[std::size_t(k) * d.frames + t] = (cf.x[t][k] - imin[k]) * iscale[k];
      for (int k = 0; k < kNumOutputs; ++k) d.y[std::size_t(k) * d.frames + t] = (cf.y[t][k] - omin[k]) * oscale[k];
    }
  }
  return out;
}

void gather(const std::vector<FileData>& data, const std::vector<Window>& windows, const std::size_t* idx, int n, int T,
            torch::Tensor& x, torch::Tensor& y) {
  x = torch::empty({n, kNumInputs, T});
  y = torch::empty({n, kNumOutputs, T});
  float* px = x.data_ptr<float>();
  float* py = y.data_ptr<float>();
  for (int b = 0; b < n; ++b) {
    const Window& w = windows[idx[b]];
    const FileData& d = data[static_cast<std::size_t>(w.file)];
    for (int k = 0; k < kNumInputs; ++k)
      std::copy_n(d.x.data() + std::size_t(k) * d.frames + w.start, T, px + (std::size_t(b) * kNumInputs + k) * T);
    for (int k = 0; k < kNumOutputs; ++k)
      std::copy_n(d.y.data() + std::size_t(k) * d.frames + w.start, T, py + (std::size_t(b) * kNumOutputs + k) * T);
  }
}

struct Checkpoint {
  fs::path dir;
  fs::path state() const { return dir / "state.json"; }
};

nlohmann::json stats_json(const EpochStats& e) {
  return {{"epoch", e.epoch},       {"step", e.step},         {"loss_g", e.loss_g},   {"loss_d", e.loss_d},
          {"mse_gaze", e.mse_gaze}, {"mse_head", e.mse_head}, {"mse_au", e.mse_au},   {"val_gaze", e.val_gaze},
          {"val_head", e.val_head}, {"val_au", e.val_au},     {"val_mse", e.val_mse}, {"seconds", e.seconds},
          {"moment", e.moment},     {"val_std_ratio_min", e.val_std_ratio_min},
          {"val_std_ratio_median", e.val_std_ratio_median}, {"val_std_ratio_max", e.val_std_ratio_max}};
}

EpochStats stats_from_json(const nlohmann::json& j) {
  EpochStats e;
  e.epoch = j.at("epoch");
  e.step = j.at("step");
  e.loss_g = j.at("loss_g");
  e.loss_d = j.at("loss_d");
  e.mse_gaze = j.at("mse_gaze");
  e.mse_head = j.at("mse_head");
  e.mse_au = j.at("mse_au");
  e.val_gaze = j.at("val_gaze");
  e.val_head = j.at("val_head");
  e.val_au = j.at("val_au");
  e.val_mse = j.at("val_mse");
  e.moment = j.value("moment", 0.0);
  e.val_std_ratio_min = j.value("val_std_ratio_min", 0.0);
  e.val_std_ratio_median = j.value("val_std_ratio_median", 0.0);
  e.val_std_ratio_max = j.value("val_std_ratio_max", 0.0);
  e.seconds = j.at("seconds");
  return e;
}

nlohmann::json history_json(const std::vector<EpochStats>& h) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& e : h) a.push_back(stats_json(e));
  return a;
}

// Runs g over `windows` in batches of 64 (z = 0 for the CGAN) and hands each batch's output
// (B, 28, T) and targets to use(pred, y). The caller sets the mode and the guard.
template <class F>
void for_val_batches(nets::Generator& g, const std::vector<FileData>& data, const std::vector<Window>& windows, int T, F&& use) {
  std::vector<std::size_t> idx(windows.size());
  std::iota(idx.begin(), idx.end(), std::size_t(0));
  for (std::size_t first = 0; first < idx.size(); first += 64) {
    const int n = static_cast<int>(std::min<std::size_t>(64, idx.size() - first));
    torch::Tensor x, y;
    gather(data, windows, idx.data() + first, n, T, x, y);
    torch::Tensor z;
    if (g.noise_size() > 0) z = torch::zeros({n, g.noise_size()});
    use(g.forward(x, z), y);
  }
}

// Per-channel first and second moments of output and targets over all frames added (double).
struct SpreadMoments {
  std::array<double, kNumOutputs> ps{}, pss{}, ys{}, yss{};
  double frames = 0;

  void add(const torch::Tensor& pred, const torch::Tensor& y) {
    const std::array<std::int64_t, 2> bt{0, 2};  // an IntArrayRef of a braced list would dangle
    const auto p64 = pred.to(torch::kFloat64), y64 = y.to(torch::kFloat64);
    // One (4, 28) tensor read once, not 112 scalar reads.
    const auto s = torch::stack({p64.sum(bt), p64.pow(2).sum(bt), y64.sum(bt), y64.pow(2).sum(bt)}).contiguous();
    const double* v = s.data_ptr<double>();
    for (int k = 0; k < kNumOutputs; ++k) {
      ps[k] += v[k];
      pss[k] += v[kNumOutputs + k];
      ys[k] += v[2 * kNumOutputs + k];
      yss[k] += v[3 * kNumOutputs + k];
    }
    frames += static_cast<double>(pred.size(0) * pred.size(2));
  }
  static double sd(double s, double ss, double n) { return n > 0 ? std::sqrt(std::max(0.0, ss / n - (s / n) * (s / n))) : 0.0; }
  double output_std(int k) const { return sd(ps[k], pss[k], frames); }
  double target_std(int k) const { return sd(ys[k], yss[k], frames); }
  double ratio(int k) const { return target_std(k) > 0 ? output_std(k) / target_std(k) : 0.0; }
};

// TrainOptions::calibrate_spread. Per channel: the validation logits u of the output, their
// mean ū, and the gain with std(sigmoid(ū + gain·(u − ū))) equal to the targets' std, by
// bisection on log(gain) in [1/8, 8] (the spread grows with the gain); then folded into g.
void calibrate_spread(nets::Generator& g, const std::vector<FileData>& data, const std::vector<Window>& val, int T,
                      TrainResult& r) {
  constexpr double kMinGain = 1.0 / 8.0, kMaxGain = 8.0;
  g.eval();
  std::vector<std::vector<float>> u(kNumOutputs);
  SpreadMoments before;
  {
    torch::InferenceMode guard;
    for_val_batches(g, data, val, T, [&](const torch::Tensor& pred, const torch::Tensor& y) {
      before.add(pred, y);
      const auto lg = torch::logit(pred, 1e-6).contiguous();
      const float* p = lg.data_ptr<float>();
      const std::int64_t n = pred.size(0);
      for (std::int64_t b = 0; b < n; ++b)
        for (int k = 0; k < kNumOutputs; ++k) {
          const float* row = p + (b * kNumOutputs + k) * T;
          u[std::size_t(k)].insert(u[std::size_t(k)].end(), row, row + T);
        }
    });
  }
  r.spread_gain.assign(kNumOutputs, 1.0);
  r.spread_ratio_before.assign(kNumOutputs, 0.0);
  r.spread_ratio_after.assign(kNumOutputs, 0.0);
  r.gain_at_limit.clear();
  for (int k = 0; k < kNumOutputs; ++k) {
    r.spread_ratio_before[std::size_t(k)] = before.ratio(k);
    const double target = before.target_std(k);
    const auto& v = u[std::size_t(k)];
    if (!(target > 0) || v.empty()) continue;
    const double centre = std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
    auto spread = [&](double gain) {
      double s = 0, ss = 0;
      for (const float x : v) {
        const double q = 1.0 / (1.0 + std::exp(-(centre + gain * (double(x) - centre))));
        s += q;
        ss += q * q;
      }
      return SpreadMoments::sd(s, ss, static_cast<double>(v.size()));
    };
    double gain;
    if (spread(kMaxGain) <= target) {
      gain = kMaxGain;
      r.gain_at_limit.push_back(k);
    } else if (spread(kMinGain) >= target) {
      gain = kMinGain;
      r.gain_at_limit.push_back(k);
    } else {
      double lo = std::log(kMinGain), hi = std::log(kMaxGain);
      for (int it = 0; it < 40; ++it) {
        const double mid = 0.5 * (lo + hi);
        (spread(std::exp(mid)) < target ? lo : hi) = mid;
      }
      gain = std::exp(0.5 * (lo + hi));
    }
    r.spread_gain[std::size_t(k)] = gain;
    nets::scale_output_logit(g, k, gain, centre);
  }
  // The network as it will be saved, measured again.
  SpreadMoments after;
  {
    torch::InferenceMode guard;
    for_val_batches(g, data, val, T, [&](const torch::Tensor& pred, const torch::Tensor& y) { after.add(pred, y); });
  }
  for (int k = 0; k < kNumOutputs; ++k) r.spread_ratio_after[std::size_t(k)] = after.ratio(k);
}

std::string first_line(const std::string& s) { return s.substr(0, s.find('\n')); }

nlohmann::json options_fingerprint(const TrainOptions& o, const Corpus& c) {
  return {{"model", model_kind_name(o.kind)}, {"batch", o.batch},         {"lr_g", o.lr_g},
          {"lr_d", o.lr_d},                   {"unroll", o.unroll},       {"width", o.width},
          {"adv_weight", o.adv_weight},       {"cgan_l2_weight", o.cgan_l2_weight},
          {"moment_weight", o.moment_weight}, {"dropout", o.dropout},
          {"disc_head", o.disc_head},         {"seed", o.seed},           {"split_hash", c.split_hash}};
}

std::string iso_now() {
  const auto t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return b;
}

}  // namespace

TrainOptions resolve_train_options(TrainOptions o, std::int64_t train_windows) {
  if (o.lr_g <= 0) o.lr_g = o.kind == ModelKind::cgan ? 1e-5 : 1e-3;
  if (o.lr_d <= 0) o.lr_d = 1e-5;
  if (o.unroll < 0) o.unroll = o.kind == ModelKind::cgan ? 10 : 0;
  if (o.kind == ModelKind::ed) o.unroll = 0;
  const std::int64_t per_epoch = std::max<std::int64_t>(1, (train_windows + o.batch - 1) / o.batch);
  if (o.epochs <= 0) {
    const std::int64_t steps = o.max_steps > 0 ? o.max_steps : kDefaultMaxSteps;
    o.epochs = static_cast<int>(std::max<std::int64_t>(1, (steps + per_epoch - 1) / per_epoch));
  }
  return o;
}

TrainResult train(const Corpus& corpus, const TrainOptions& options, const TrainCallbacks& cb) {
  if (corpus.train.empty()) throw CorpusError("the corpus has no training window");
  if (options.batch < 1) throw std::invalid_argument("batch must be >= 1");
  if (options.out_dir.empty()) throw std::invalid_argument("no output directory");
  if (options.calibrate_spread && corpus.val.empty())
    throw CorpusError("spread calibration needs a validation split, and the corpus has none");
  const TrainOptions o = resolve_train_options(options, static_cast<std::int64_t>(corpus.train.size()));
  const int T = kWindowFrames;

  nets::set_compute_threads(std::max(1, o.threads));
  torch::manual_seed(o.seed);

  Architecture arch;
  arch.kind = o.kind;
  if (o.kind == ModelKind::cgan) arch.hidden_size = o.width;
  else arch.base_width = o.width;
  arch.disc_head = o.disc_head;
  arch.dropout = o.dropout;
  if (!(o.dropout >= 0.0 && o.dropout < 1.0)) throw std::invalid_argument("dropout must be in [0, 1)");
  if (o.moment_weight > 0 && o.dropout > 0 && cb.on_message)
    cb.on_message("warning: std matching with dropout " + std::to_string(o.dropout) +
                  ": in training, dropout noise supplies spread that the model lacks at inference; consider --dropout 0");
  arch.window_frames = T;
  auto g = nets::make_generator(arch);
  std::shared_ptr<nets::Discriminator> d;
  if (o.kind != ModelKind::ed) d = nets::make_discriminator(arch);
  torch::optim::Adam opt_g(g->parameters(), torch::optim::AdamOptions(o.lr_g).betas({0.9, 0.999}));
  std::unique_ptr<torch::optim::Adam> opt_d;
  if (d) opt_d = std::make_unique<torch::optim::Adam>(d->parameters(), torch::optim::AdamOptions(o.lr_d).betas({0.9, 0.999}));

  const auto data = normalise_corpus(corpus);
  TrainResult result;
  result.bundle_dir = o.out_dir;

  // Baseline: the per-channel mean of the training targets (normalised), scored on validation.
  std::array<double, kNumOutputs> mean{};
  {
    std::array<double, kNumOutputs> sum{};
    double n = 0;
    for (const Window& w : corpus.train) {
      const FileData& fd = data[std::size_t(w.file)];
      for (int k = 0; k < kNumOutputs; ++k)
        for (int t = 0; t < T; ++t) sum[k] += fd.y[std::size_t(k) * fd.frames + w.start + t];
      n += T;
    }
    for (int k = 0; k < kNumOutputs; ++k) mean[k] = sum[k] / n;
    std::array<double, 3> se{};
    std::array<double, 3> cnt{};
    for (const Window& w : corpus.val) {
      const FileData& fd = data[std::size_t(w.file)];
      for (int k = 0; k < kNumOutputs; ++k) {
        const int grp = k < 8 ? 0 : k < 11 ? 1 : 2;
        for (int t = 0; t < T; ++t) {
          const double e = fd.y[std::size_t(k) * fd.frames + w.start + t] - mean[k];
          se[grp] += e * e;
          cnt[grp] += 1;
        }
      }
    }
    if (!corpus.val.empty()) {
      result.baseline_gaze = se[0] / cnt[0];
      result.baseline_head = se[1] / cnt[1];
      result.baseline_au = se[2] / cnt[2];
      result.baseline_mse = (result.baseline_gaze + result.baseline_head + result.baseline_au) / 3.0;
    }
  }

  StepConfig sc;
  sc.kind = o.kind;
  sc.adv_weight = o.adv_weight;
  sc.cgan_l2_weight = o.cgan_l2_weight;
  sc.moment_weight = o.moment_weight;
  sc.unroll = o.unroll;
  StepRunner runner(sc, g, d, &opt_g, opt_d.get());

  Checkpoint ck{fs::path(o.out_dir) / "checkpoint"};
  int start_epoch = 1;
  std::int64_t step = 0;
  const auto fingerprint = options_fingerprint(o, corpus);
  if (o.resume) {
    if (!fs::exists(ck.state()))
      throw std::runtime_error(ck.state().string() + ": no checkpoint to resume from");
    nlohmann::json st;
    try {
      st = parse_json_file(ck.state().string());
    } catch (const JsonError& e) {
      throw std::runtime_error(ck.state().string() + ": damaged checkpoint: " + e.what());
    }
    if (st.value("options", nlohmann::json()) != fingerprint)
      throw std::runtime_error(ck.state().string() + ": the checkpoint was made with other options or another corpus split: " +
                               st.value("options", nlohmann::json()).dump() + " vs " + fingerprint.dump());
    load_module_weights(*g, (ck.dir / "generator.pt").string());
    if (d) load_module_weights(*d, (ck.dir / "discriminator.pt").string());
    // LibTorch's errors carry a C++ backtrace: the message names the file instead.
    auto checkpoint_part = [&](const char* name, const auto& read) {
      const fs::path file = ck.dir / name;
      if (!fs::exists(file)) throw std::runtime_error(file.string() + ": missing from the checkpoint");
      try {
        read(file.string());
      } catch (const c10::Error& e) {
        throw std::runtime_error(file.string() + ": damaged checkpoint: " + first_line(e.what_without_backtrace()));
      }
    };
    auto optimizer_from = [](torch::optim::Optimizer& opt) {
      return [&opt](const std::string& file) {
        std::ifstream f(file, std::ios::binary);
        load_optimizer(opt, std::string(std::istreambuf_iterator<char>(f), {}));
      };
    };
    checkpoint_part("opt_g.bin", optimizer_from(opt_g));
    if (opt_d) checkpoint_part("opt_d.bin", optimizer_from(*opt_d));
    {
      torch::Tensor rng_state;
      checkpoint_part("rng.pt", [&](const std::string& file) { torch::load(rng_state, file); });
      // The default generator is handed out const; its state is still the process's to set.
      auto gen = at::detail::getDefaultCPUGenerator();
      gen.set_state(rng_state);
    }
    for (const auto& e : st.at("history")) result.history.push_back(stats_from_json(e));
    start_epoch = st.at("epoch").get<int>() + 1;
    step = st.at("step").get<std::int64_t>();
    if (cb.on_message)
      cb.on_message("resuming after epoch " + std::to_string(start_epoch - 1) + " (step " + std::to_string(step) + ")");
  }

  std::vector<std::size_t> order(corpus.train.size());
  const std::int64_t per_epoch = (static_cast<std::int64_t>(order.size()) + o.batch - 1) / o.batch;
  const auto t_start = std::chrono::steady_clock::now();
  std::int64_t batches_done_here = 0;
  const std::int64_t batches_total_here = per_epoch * std::max(0, o.epochs - start_epoch + 1);

  for (int epoch = start_epoch; epoch <= o.epochs; ++epoch) {
    const auto t_epoch = std::chrono::steady_clock::now();
    std::iota(order.begin(), order.end(), std::size_t(0));
    // rng.hpp: the same order and noise on every standard library (std::shuffle's is not).
    Rng(mix_seed(o.seed, std::uint64_t(epoch))).shuffle(order.begin(), order.end());
    Rng noise_rng(mix_seed(o.seed ^ 0x5eedULL, std::uint64_t(epoch)));
    g->train();
    if (d) d->train();
    EpochStats es;
    es.epoch = epoch;
    double n_batches = 0;
    for (std::int64_t b = 0; b < per_epoch; ++b) {
      const std::size_t first = std::size_t(b) * std::size_t(o.batch);
      const int n = static_cast<int>(std::min<std::size_t>(std::size_t(o.batch), order.size() - first));
      if (n < 2 && per_epoch > 1) continue;  // BatchNorm needs two windows; a lone last one is skipped
      torch::Tensor x, y;
      gather(data, corpus.train, order.data() + first, n, T, x, y);
      const StepLosses l = runner.step(x, y, noise_rng);
      ++step;
      ++n_batches;
      es.loss_g += l.g;
      es.loss_d += l.d;
      es.mse_gaze += l.mse_gaze;
      es.mse_head += l.mse_head;
      es.mse_au += l.mse_au;
      es.moment += l.moment;
      ++batches_done_here;
      if (cb.on_batch) {
        TrainProgress p;
        p.epoch = epoch;
        p.epochs = o.epochs;
        p.batch_in_epoch = b + 1;
        p.batches_per_epoch = per_epoch;
        p.loss_g = es.loss_g / n_batches;
        p.loss_d = es.loss_d / n_batches;
        p.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
        p.eta_s = p.elapsed_s / double(batches_done_here) * double(batches_total_here - batches_done_here);
        cb.on_batch(p);
      }
    }
    if (n_batches > 0) {
      es.loss_g /= n_batches;
      es.loss_d /= n_batches;
      es.mse_gaze /= n_batches;
      es.mse_head /= n_batches;
      es.mse_au /= n_batches;
      es.moment /= n_batches;
    }
    es.step = step;

    // Validation in eval mode, without gradients (model.md §6.2).
    if (!corpus.val.empty()) {
      g->eval();
      torch::InferenceMode guard;
      std::array<double, 3> sum{};
      double count = 0;
      SpreadMoments mom;
      for_val_batches(*g, data, corpus.val, T, [&](const torch::Tensor& pred, const torch::Tensor& y) {
        const auto m = group_mse(pred, y);
        const auto n = static_cast<double>(pred.size(0));
        for (int k = 0; k < 3; ++k) sum[k] += m[k].item<double>() * n;
        count += n;
        mom.add(pred, y);
      });
      std::vector<double> ratios;
      for (int k = 0; k < kNumOutputs; ++k)
        if (mom.target_std(k) > 0) ratios.push_back(mom.ratio(k));
      if (!ratios.empty()) {
        std::sort(ratios.begin(), ratios.end());
        es.val_std_ratio_min = ratios.front();
        es.val_std_ratio_max = ratios.back();
        es.val_std_ratio_median = ratios.size() % 2 ? ratios[ratios.size() / 2]
                                                    : 0.5 * (ratios[ratios.size() / 2 - 1] + ratios[ratios.size() / 2]);
      }
      es.val_gaze = sum[0] / count;
      es.val_head = sum[1] / count;
      es.val_au = sum[2] / count;
      es.val_mse = (es.val_gaze + es.val_head + es.val_au) / 3.0;
    }
    es.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_epoch).count();
    result.history.push_back(es);

    // Checkpoint: G, D, both optimisers, RNG, step, history (kept apart from the bundle).
    fs::create_directories(ck.dir);
    save_module_weights(*g, (ck.dir / "generator.pt").string());
    if (d) save_module_weights(*d, (ck.dir / "discriminator.pt").string());
    {
      std::ofstream f(ck.dir / "opt_g.bin", std::ios::binary);
      f << save_optimizer(opt_g);
    }
    if (opt_d) {
      std::ofstream f(ck.dir / "opt_d.bin", std::ios::binary);
      f << save_optimizer(*opt_d);
    }
    torch::save(at::detail::getDefaultCPUGenerator().get_state(), (ck.dir / "rng.pt").string());
    const nlohmann::json hist = history_json(result.history);
    {
      const auto tmp = ck.state().string() + ".tmp";
      std::ofstream f(tmp);
      f << nlohmann::json{{"epoch", epoch}, {"step", step}, {"options", fingerprint}, {"history", hist}}.dump(1) << "\n";
      f.close();
      fs::rename(tmp, ck.state());
    }
    if (cb.on_epoch) cb.on_epoch(es, result);
  }

  if (o.calibrate_spread) {
    calibrate_spread(*g, data, corpus.val, T, result);
    if (cb.on_message) {
      auto range = [](const std::vector<double>& v) {
        const auto [a, b] = std::minmax_element(v.begin(), v.end());
        char t[64];
        std::snprintf(t, sizeof t, "%.2f-%.2f", *a, *b);
        return std::string(t);
      };
      cb.on_message("spread calibration on validation: logit gains " + range(result.spread_gain) + "; output std / target std " +
                    range(result.spread_ratio_before) + " before, " + range(result.spread_ratio_after) + " after");
      for (const int k : result.gain_at_limit) {
        char t[256];
        std::snprintf(t, sizeof t, "warning: spread calibration: %s needs a gain outside [1/8, 8]; kept %.3f (std ratio %.2f)",
                      std::string(output_channels()[std::size_t(k)].name).c_str(), result.spread_gain[std::size_t(k)],
                      result.spread_ratio_after[std::size_t(k)]);
        cb.on_message(t);
      }
    }
  }

  // The bundle.
  Manifest m = new_manifest(arch);
  for (int k = 0; k < kNumInputs; ++k) {
    m.inputs[k].min = corpus.input_range[k].min;
    m.inputs[k].max = corpus.input_range[k].max;
  }
  for (int k = 0; k < kNumOutputs; ++k) {
    m.outputs[k].min = corpus.output_range[k].min;
    m.outputs[k].max = corpus.output_range[k].max;
  }
  m.train_hop_frames = 9;
  m.created = iso_now();
  m.git_revision = kGitRevision;
  m.git_dirty = kGitDirty;
  m.name = model_kind_name(o.kind) + "-w" + std::to_string(o.width) + "-s" + std::to_string(o.seed);
  const nlohmann::json hist = history_json(result.history);
  nlohmann::json spread_json;  // null when not calibrated
  if (!result.spread_gain.empty()) {
    nlohmann::json ch = nlohmann::json::object();
    for (int k = 0; k < kNumOutputs; ++k)
      ch[std::string(output_channels()[std::size_t(k)].name)] = {{"gain", result.spread_gain[std::size_t(k)]},
                                                               {"val_std_ratio_before", result.spread_ratio_before[std::size_t(k)]},
                                                               {"val_std_ratio_after", result.spread_ratio_after[std::size_t(k)]}};
    spread_json = {{"method", "per channel, on the validation frames in eval mode: the logit u becomes mean(u) + gain*(u - mean(u)), "
                              "gain by bisection in [1/8, 8] so that the output std equals the targets'; folded into the output convolution"},
                   {"channels", ch}};
  }
  nlohmann::json dropped = nlohmann::json::object();
  std::array<std::int64_t, int(InvalidReason::count)> inv{};
  for (const auto& f : corpus.files)
    for (int r = 0; r < int(InvalidReason::count); ++r) inv[r] += f.invalid[r];
  for (int r = 0; r < int(InvalidReason::count); ++r) dropped[invalid_reason_name(InvalidReason(r))] = inv[r];
  std::set<std::string> speakers;
  for (const auto& f : corpus.files)
    if (!f.speaker.empty()) speakers.insert(f.speaker);
  m.training = {
      {"corpus",
       {{"name", corpus.name},
        {"description", corpus.description},
        {"files", corpus.files.size()},
        {"speakers", speakers.size()},
        {"hours", corpus.hours()},
        {"split_hash", corpus.split_hash},
        {"openface_version", corpus.openface_version},
        {"train_windows", corpus.train.size()},
        {"val_windows", corpus.val.size()},
        {"windows_dropped", corpus.windows_dropped},
        {"frames_invalid", dropped}}},
      {"losses", o.kind == ModelKind::cgan ? "bce_adv + cgan_l2_weight*(mse_gaze + mse_head + mse_au)"
                 : std::string(o.kind == ModelKind::ed ? "mse_gaze + mse_head + mse_au" : "mse_gaze + mse_head + mse_au + w*bce_adv") +
                       (o.moment_weight > 0 ? " + moment_weight*std_match" : "")},
      {"moment_weight", o.moment_weight},
      {"spread_calibration", spread_json},
      {"adv_weight", o.adv_weight},
      {"cgan_l2_weight", o.cgan_l2_weight},
      {"optimiser", {{"name", "adam"}, {"lr_g", o.lr_g}, {"lr_d", o.lr_d}, {"betas", {0.9, 0.999}}}},
      {"batch", o.batch},
      {"steps", step},
      {"epochs", o.epochs},
      {"unroll_k", o.unroll},
      {"unroll_mode", "first_order"},
      {"seed", o.seed},
      {"threads", o.threads},
      {"baseline_val_mse", result.baseline_mse},
      {"history", hist}};
  save_bundle(o.out_dir, m, *g, d.get());
  return result;
}

}  // namespace behave::core
