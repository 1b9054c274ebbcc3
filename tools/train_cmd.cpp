#include "train_cmd.hpp"
#include "commands.hpp"

#include <unistd.h>

#include <algorithm>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include "behave/core/corpus.hpp"
#include "behave/core/manifest.hpp"
#include "behave/core/model.hpp"
#include "behave/core/train.hpp"
#include "svg_plot.hpp"

namespace behave::tools {

namespace fs = std::filesystem;

namespace {

struct TrainArgs {
  std::string corpus, out, model = "aed", cache;
  core::TrainOptions opt;
  core::CorpusOptions corpus_opt;
  bool no_cache = false;
  bool quiet = false;
};

std::string duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  char b[32];
  const long t = std::lround(s);
  if (t >= 3600) std::snprintf(b, sizeof b, "%ldh%02ldm", t / 3600, (t / 60) % 60);
  else if (t >= 60) std::snprintf(b, sizeof b, "%ldm%02lds", t / 60, t % 60);
  else std::snprintf(b, sizeof b, "%lds", t);
  return b;
}

std::string default_cache_dir() {
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return std::string(x) + "/behave/features";
  if (const char* h = std::getenv("HOME"); h && *h) return std::string(h) + "/.cache/behave/features";
  return "";
}

void write_history(const std::string& dir, const core::TrainResult& r, core::ModelKind kind) {
  {
    std::ofstream f(fs::path(dir) / "loss.csv");
    f << "epoch,step,loss_g,loss_d,mse_gaze,mse_head,mse_au,val_gaze,val_head,val_au,val_mse,baseline_val_mse,seconds,moment,val_std_ratio_min,val_std_ratio_median,val_std_ratio_max\n";
    for (const auto& e : r.history) {
      char line[512];
      std::snprintf(line, sizeof line, "%d,%" PRId64 ",%.8g,%.8g,%.8g,%.8g,%.8g,%.8g,%.8g,%.8g,%.8g,%.8g,%.3f,%.8g,%.6g,%.6g,%.6g\n", e.epoch,
                    e.step, e.loss_g, e.loss_d, e.mse_gaze, e.mse_head, e.mse_au, e.val_gaze, e.val_head, e.val_au, e.val_mse,
                    r.baseline_mse, e.seconds, e.moment, e.val_std_ratio_min, e.val_std_ratio_median, e.val_std_ratio_max);
      f << line;
    }
  }
  Panel mse{"Mean squared error per group (normalised units), mean of gaze, head, AU", "epoch", "MSE", {}, true};
  Series tr{"train", "#1f77b4", {}, {}}, va{"validation", "#d62728", {}, {}}, base{"mean predictor (val)", "#7f7f7f", {}, {}, true};
  Series vg{"val gaze", "#2ca02c", {}, {}}, vh{"val head", "#9467bd", {}, {}}, vau{"val AU", "#ff7f0e", {}, {}};
  Panel adv{"Discriminator loss (BCE, real + fake)", "epoch", "loss", {}, false};
  Series dl{"D loss", "#8c564b", {}, {}};
  for (const auto& e : r.history) {
    tr.x.push_back(e.epoch);
    tr.y.push_back((e.mse_gaze + e.mse_head + e.mse_au) / 3.0);
    va.x.push_back(e.epoch);
    va.y.push_back(e.val_mse);
    base.x.push_back(e.epoch);
    base.y.push_back(r.baseline_mse);
    vg.x.push_back(e.epoch);
    vg.y.push_back(e.val_gaze);
    vh.x.push_back(e.epoch);
    vh.y.push_back(e.val_head);
    vau.x.push_back(e.epoch);
    vau.y.push_back(e.val_au);
    dl.x.push_back(e.epoch);
    dl.y.push_back(e.loss_d);
  }
  mse.series = {tr, va, base, vg, vh, vau};
  std::vector<Panel> panels{mse};
  // Output spread against the targets' on validation: a model regressing to the mean shows
  // ratios far below 1 even while its MSE improves.
  Panel spread{"Validation: output std / target std per channel (28 channels)", "epoch", "ratio", {}, false};
  Series rmin{"smallest", "#d62728", {}, {}}, rmed{"median", "#1f77b4", {}, {}}, rmax{"largest", "#2ca02c", {}, {}};
  Series one{"1 (target spread)", "#7f7f7f", {}, {}, true};
  for (const auto& e : r.history) {
    for (Series* q : {&rmin, &rmed, &rmax, &one}) q->x.push_back(e.epoch);
    rmin.y.push_back(e.val_std_ratio_min);
    rmed.y.push_back(e.val_std_ratio_median);
    rmax.y.push_back(e.val_std_ratio_max);
    one.y.push_back(1.0);
  }
  if (!r.history.empty() && r.history.back().val_std_ratio_median > 0) {
    spread.series = {rmin, rmed, rmax, one};
    panels.push_back(spread);
  }
  if (kind != core::ModelKind::ed) {
    adv.series = {dl};
    panels.push_back(adv);
  }
  write_svg_plot((fs::path(dir) / "loss.svg").string(), panels);
}

int run_train(TrainArgs a) {
  if (a.model == "aed") a.opt.kind = core::ModelKind::aed;
  else if (a.model == "ed") a.opt.kind = core::ModelKind::ed;
  else a.opt.kind = core::ModelKind::cgan;
  a.opt.out_dir = a.out;
  if (!a.opt.resume && (fs::exists(fs::path(a.out) / "manifest.json") || fs::exists(fs::path(a.out) / "checkpoint"))) {
    std::fprintf(stderr, "behave train: %s already holds a bundle or a checkpoint; use --resume to continue it, or another -o\n",
                 a.out.c_str());
    return 1;
  }
  a.corpus_opt.seed = a.opt.seed;
  a.corpus_opt.cache_dir = a.no_cache ? "" : (a.cache.empty() ? default_cache_dir() : a.cache);
  const bool tty = isatty(STDERR_FILENO) && !a.quiet;
  core::Corpus corpus;
  try {
    corpus = core::load_corpus(a.corpus, a.corpus_opt, [&](int done, int total, const std::string& name) {
      if (tty) std::fprintf(stderr, "\rreading corpus: %d/%d %-40.40s", done, total, name.c_str());
    });
  } catch (const core::CorpusError& e) {
    if (tty) std::fprintf(stderr, "\n");
    std::fprintf(stderr, "behave train: %s\n", e.what());
    return 1;
  }
  if (tty) std::fprintf(stderr, "\r%70s\r", "");
  for (const auto& w : corpus.warnings) std::fprintf(stderr, "behave train: warning: %s\n", w.c_str());
  std::printf("%s", corpus.summary().c_str());
  if (!corpus.summary().empty() && corpus.summary().back() != '\n') std::printf("\n");
  const core::TrainOptions eff = core::resolve_train_options(a.opt, static_cast<std::int64_t>(corpus.train.size()));
  std::printf("model %s, width %d, %d epochs, batch %d, lr G %g, lr D %g, unroll %d, seed %" PRIu64 ", %d thread%s -> %s\n",
              a.model.c_str(), eff.width, eff.epochs, eff.batch, eff.lr_g, eff.lr_d, eff.unroll, eff.seed, eff.threads,
              eff.threads == 1 ? "" : "s", a.out.c_str());
  std::fflush(stdout);

  core::TrainCallbacks cb;
  cb.on_message = [](const std::string& m) { std::printf("%s\n", m.c_str()); };
  cb.on_batch = [&](const core::TrainProgress& p) {
    if (!tty) return;
    const int width = 24;
    const int filled = static_cast<int>(width * p.batch_in_epoch / std::max<std::int64_t>(1, p.batches_per_epoch));
    std::string bar(static_cast<std::size_t>(filled), '#');
    bar.resize(width, '.');
    std::fprintf(stderr, "\repoch %d/%d [%s] %" PRId64 "/%" PRId64 "  G %.4f  D %.4f  elapsed %s  ETA %s   ", p.epoch, p.epochs,
                 bar.c_str(), p.batch_in_epoch, p.batches_per_epoch, p.loss_g, p.loss_d, duration(p.elapsed_s).c_str(),
                 duration(p.eta_s).c_str());
  };
  cb.on_epoch = [&](const core::EpochStats& e, const core::TrainResult& r) {
    if (tty) std::fprintf(stderr, "\r%110s\r", "");
    char dl[32] = "-";
    if (eff.kind != core::ModelKind::ed) std::snprintf(dl, sizeof dl, "%.5f", e.loss_d);
    std::printf("epoch %d/%d  step %" PRId64 "  train G %.5f D %s  val MSE %.5f (gaze %.5f head %.5f AU %.5f; mean predictor %.5f)"
                "  val std/target min %.2f median %.2f max %.2f  %.1f s\n",
                e.epoch, eff.epochs, e.step, e.loss_g, dl, e.val_mse, e.val_gaze, e.val_head, e.val_au, r.baseline_mse,
                e.val_std_ratio_min, e.val_std_ratio_median, e.val_std_ratio_max, e.seconds);
    std::fflush(stdout);
    fs::create_directories(a.out);
    write_history(a.out, r, eff.kind);
  };
  core::TrainResult r;
  try {
    r = core::train(corpus, a.opt, cb);
  } catch (const std::exception& e) {
    if (tty) std::fprintf(stderr, "\n");
    std::fprintf(stderr, "behave train: %s\n", e.what());
    return 1;
  }
  write_history(a.out, r, eff.kind);
  std::printf("bundle written: %s (manifest.json, generator.pt, %sselftest.json; loss.csv, loss.svg)\n", a.out.c_str(),
              eff.kind == core::ModelKind::ed ? "" : "discriminator.pt, ");
  return 0;
}

int run_model_info(const std::string& dir, bool json) {
  std::vector<std::string> warnings;
  try {
    const core::Model m = core::Model::load(dir, &warnings);
    for (const auto& w : warnings) std::fprintf(stderr, "behave model info: warning: %s\n", w.c_str());
    const core::Manifest& mf = m.manifest();
    if (json) {
      std::printf("%s\n", mf.to_json().dump(2).c_str());
      return 0;
    }
    const auto& a = mf.architecture;
    std::printf("bundle      %s (valid: manifest, weights sha256, keys, shapes, values%s)\n", dir.c_str(),
                fs::exists(fs::path(dir) / "selftest.json") ? ", self-test" : "");
    std::printf("name        %s\n", mf.name.c_str());
    std::printf("format      %d.%d\n", mf.format_major, mf.format_minor);
    std::printf("model       %s, base width %d, hidden %d, dropout %g, kernel %d, disc head %s\n",
                core::architecture_name(a.kind).c_str(), a.base_width, a.hidden_size, a.dropout, a.kernel, a.disc_head.c_str());
    std::printf("parameters  %" PRId64 " (generator), weights %s, sha256 %s\n", mf.weights.parameter_count,
                mf.weights.file.c_str(), mf.weights.sha256.c_str());
    std::printf("window      %d frames at %d fps, training hop %d\n", mf.window_frames, mf.fps, mf.train_hop_frames);
    std::printf("features    %s %s, %d Hz, deltas %s W=%d\n", mf.feature_extractor.name.c_str(),
                mf.feature_extractor.version.c_str(), mf.feature_extractor.rate_hz, mf.feature_extractor.delta_method.c_str(),
                mf.feature_extractor.delta_w);
    const auto& t = mf.training;
    if (t.is_object() && t.contains("corpus")) {
      const auto& c = t["corpus"];
      std::printf("corpus      %s: %s files, %s speakers, %.2f h, %s train / %s validation windows\n",
                  c.value("name", std::string("?")).c_str(), c.value("files", nlohmann::json()).dump().c_str(),
                  c.value("speakers", nlohmann::json()).dump().c_str(), c.value("hours", 0.0),
                  c.value("train_windows", nlohmann::json()).dump().c_str(), c.value("val_windows", nlohmann::json()).dump().c_str());
      std::printf("training    %s epochs, %s steps, batch %s, unroll %s (%s), seed %s\n", t.value("epochs", nlohmann::json()).dump().c_str(),
                  t.value("steps", nlohmann::json()).dump().c_str(), t.value("batch", nlohmann::json()).dump().c_str(),
                  t.value("unroll_k", nlohmann::json()).dump().c_str(), t.value("unroll_mode", std::string("?")).c_str(),
                  t.value("seed", nlohmann::json()).dump().c_str());
      if (t.contains("history") && t["history"].is_array() && !t["history"].empty()) {
        const auto& last = t["history"].back();
        std::printf("validation  MSE %.5f (gaze %.5f, head %.5f, AU %.5f); mean predictor %.5f\n", last.value("val_mse", 0.0),
                    last.value("val_gaze", 0.0), last.value("val_head", 0.0), last.value("val_au", 0.0),
                    t.value("baseline_val_mse", 0.0));
        if (last.contains("val_std_ratio_median"))
          std::printf("            output std / target std per channel (last epoch): min %.2f, median %.2f, max %.2f\n",
                      last.value("val_std_ratio_min", 0.0), last.value("val_std_ratio_median", 0.0),
                      last.value("val_std_ratio_max", 0.0));
      }
      if (t.contains("spread_calibration") && t["spread_calibration"].is_object()) {
        double gmin = 1e9, gmax = 0, bmin = 1e9, bmax = 0, amin = 1e9, amax = 0;
        const nlohmann::json channels = t["spread_calibration"].value("channels", nlohmann::json::object());
        for (const auto& ch : channels) {
          const double gn = ch.value("gain", 1.0), b = ch.value("val_std_ratio_before", 0.0), af = ch.value("val_std_ratio_after", 0.0);
          gmin = std::min(gmin, gn), gmax = std::max(gmax, gn);
          bmin = std::min(bmin, b), bmax = std::max(bmax, b);
          amin = std::min(amin, af), amax = std::max(amax, af);
        }
        std::printf("calibrated  output spread on validation: logit gains %.2f-%.2f; std / target std %.2f-%.2f before, %.2f-%.2f after\n",
                    gmin, gmax, bmin, bmax, amin, amax);
      }
      if (t.value("moment_weight", 0.0) > 0) {
        std::printf("losses      %s, moment weight %g\n", t.value("losses", std::string("?")).c_str(), t.value("moment_weight", 0.0));
      }
    }
    std::printf("created     %s, git %s%s, LibTorch %s\n", mf.created.c_str(), mf.git_revision.c_str(), mf.git_dirty ? " (modified)" : "",
                mf.libtorch_version.c_str());
    return 0;
  } catch (const core::BundleError& e) {
    std::fprintf(stderr, "behave model info: %s\n", e.what());
    return 1;
  }
}

}  // namespace

void add_train_command(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<TrainArgs>();
  CLI::App* cmd = app.add_subcommand(
      "train",
      kTrainDescription);
  cmd->add_option("CORPUS", a->corpus, "Corpus directory")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--model", a->model, "aed (m2), ed (m2 without discriminator) or cgan (m1)")
      ->check(CLI::IsMember({"aed", "ed", "cgan"}))
      ->default_val("aed");
  cmd->add_option("-o,--output", a->out, "Bundle directory to write (checkpoints go to its checkpoint/ folder)")->required();
  cmd->add_option("--epochs", a->opt.epochs, "Epochs (default: as many as 77,000 generator steps take, the paper's 1000 epochs)")
      ->check(CLI::Range(1, 1000000));
  cmd->add_option("--max-steps", a->opt.max_steps, "Generator steps instead of --epochs")->check(CLI::Range(1, 100000000));
  cmd->add_option("--batch", a->opt.batch, "Windows per batch")->check(CLI::Range(2, 4096))->default_val(32);
  cmd->add_option("--lr-g", a->opt.lr_g, "Generator learning rate (default: 1e-3 AED/ED, 1e-5 CGAN)")->check(CLI::Range(1e-9, 1.0));
  cmd->add_option("--lr-d", a->opt.lr_d, "Discriminator learning rate (default 1e-5)")->check(CLI::Range(1e-9, 1.0));
  cmd->add_option("--unroll", a->opt.unroll, "Unrolled-GAN steps k (default: 10 CGAN, 0 AED; ED has none)")->check(CLI::Range(0, 100));
  cmd->add_option("--width", a->opt.width, "Base width: AED/ED encoder base channels (paper 64), CGAN hidden size (paper 64)")
      ->check(CLI::Range(4, 512))
      ->default_val(64);
  cmd->add_option("--adv-weight", a->opt.adv_weight, "AED adversarial weight w")->check(CLI::Range(0.0, 100.0))->default_val(0.1);
  cmd->add_option("--moment-weight", a->opt.moment_weight,
                  "AED/ED: weight of a std-matching loss (each channel's std and velocity std against the targets'); "
                  "0 = the paper's losses. Use it, with --dropout 0, when much of the target motion cannot be "
                  "predicted from speech, which otherwise makes the model regress to the mean")
      ->check(CLI::Range(0.0, 100.0))
      ->default_val(0.0);
  cmd->add_flag("--calibrate-spread", a->opt.calibrate_spread,
                "After training, scale each output channel's spread so that its std on the validation split equals the "
                "targets' (logit gain per channel, folded into the output layer; recorded in the manifest)");
  cmd->add_option("--dropout", a->opt.dropout, "Dropout probability in the generator (the code's 0.4)")
      ->check(CLI::Range(0.0, 0.95))
      ->default_val(0.4);
  cmd->add_option("--disc-head", a->opt.disc_head, "Discriminator head: patch, time_linear or pool")
      ->check(CLI::IsMember({"patch", "time_linear", "pool"}))
      ->default_val("patch");
  cmd->add_option("--seed", a->opt.seed, "Seed: initialisation, shuffling, noise and the train/validation split")->default_val(1);
  cmd->add_flag("--resume", a->opt.resume, "Continue from the checkpoint in the output directory");
  cmd->add_option("--threads", a->opt.threads, "LibTorch threads")->check(CLI::Range(1, 256))->default_val(1);
  cmd->add_option("--hop", a->corpus_opt.hop_frames, "Training window hop in frames (paper's data: 110)")->check(CLI::Range(1, 120))->default_val(9);
  cmd->add_option("--val-fraction", a->corpus_opt.val_fraction, "Fraction of files for validation when corpus.json has no split")
      ->check(CLI::Range(0.0, 0.9))
      ->default_val(0.2);
  cmd->add_option("--min-confidence", a->corpus_opt.min_confidence, "OpenFace confidence below which a frame is invalid")
      ->check(CLI::Range(0.0, 1.0))
      ->default_val(0.8);
  cmd->add_flag("--skip-bad-files", a->corpus_opt.skip_bad_files, "Skip files with errors (warning) instead of stopping");
  cmd->add_option("--cache", a->cache, "Feature cache directory (default: $XDG_CACHE_HOME/behave/features or ~/.cache/behave/features)");
  cmd->add_flag("--no-cache", a->no_cache, "Do not cache features");
  cmd->add_flag("-q,--quiet", a->quiet, "No progress bar");
  cmd->footer("Example:\n  behave train corpus/ --model aed -o models/mine.behave --epochs 200 --threads 2\n\n"
              "Writes the bundle (manifest.json, generator.pt, discriminator.pt, selftest.json), loss.csv and loss.svg "
              "after every epoch, and checkpoints in OUT/checkpoint/ (--resume continues from them).\n"
              "Exit status: 0 on success, 1 on a corpus or training error, 2 on a usage error.");
  cmd->callback([a, &exit_code] { exit_code = run_train(*a); });
}

void add_model_command(CLI::App& app, int& exit_code) {
  CLI::App* cmd = app.add_subcommand("model", kModelDescription);
  cmd->require_subcommand(1);
  auto dir = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  CLI::App* info = cmd->add_subcommand("info", "Validate a bundle (manifest, weights, self-test) and print its manifest");
  info->add_option("BUNDLE", *dir, "Bundle directory")->required();
  info->add_flag("--json", *json, "Print the whole manifest as JSON");
  info->footer("Exit status: 0 if the bundle is valid, 1 if not (the message names the file and the field).");
  info->callback([dir, json, &exit_code] { exit_code = run_model_info(*dir, *json); });
}

}  // namespace behave::tools
