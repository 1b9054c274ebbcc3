#include "generate_cmd.hpp"
#include "commands.hpp"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>

#include "behave/core/formats.hpp"
#include "behave/core/model.hpp"
#include "behave/core/postprocess.hpp"
#include "behave/core/stream.hpp"
#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"

namespace behave::tools {

namespace {

struct GenerateArgs {
  std::string input, bundle, output, format = "openface", smoothing = "paper", stochastic = "none", weights = "uniform";
  int hop = 9;
  double lookahead_ms = 0;
  std::uint64_t seed = 0;
  int threads = 1;
  bool quiet = false;
};

int run_generate(const GenerateArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<std::string> warnings;
  std::unique_ptr<core::Model> model;
  try {
    model = std::make_unique<core::Model>(core::Model::load(a.bundle, &warnings));
  } catch (const core::BundleError& e) {
    std::fprintf(stderr, "behave generate: %s\n", e.what());
    return 1;
  }
  for (const auto& w : warnings) std::fprintf(stderr, "behave generate: warning: %s\n", w.c_str());
  features::AudioInfo info;
  std::vector<float> audio;
  try {
    audio = features::load_audio(a.input, &info);
  } catch (const features::AudioError& e) {
    std::fprintf(stderr, "behave generate: %s\n", e.what());
    return 1;
  }
  const std::uint64_t n_frames = audio.size() * static_cast<std::uint64_t>(core::kFps) / features::kSampleRateHz;
  if (n_frames == 0) {
    std::fprintf(stderr, "behave generate: %s: too short: %.3f s of audio gives no 30 fps frame\n", a.input.c_str(),
                 info.duration_s());
    return 1;
  }
  core::WindowOptions wo;
  wo.hop_frames = a.hop;
  wo.lookahead_frames = static_cast<int>(std::ceil(a.lookahead_ms * core::kFps / 1000.0 - 1e-9));
  wo.weights = core::weights_from_name(a.weights);
  core::InferenceOptions io;
  io.seed = a.seed;
  io.stochastic = core::stochastic_from_name(a.stochastic);
  std::unique_ptr<core::ModelSource> source;
  try {
    source = std::make_unique<core::ModelSource>(*model, wo, io);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "behave generate: %s\n", e.what());
    return 2;
  }
  // The stream library over the whole file: the daemon's code path. "causal" keeps its
  // smoothers and blink rule; "paper" and "none" take the raw frames.
  core::StreamOptions so;
  so.causal_post = a.smoothing == "causal";
  const bool bar = !a.quiet && isatty(STDERR_FILENO) && n_frames > 30 * 120;
  std::vector<core::BehaviourFrame> frames = core::run_offline(*source, so, audio, features::kSampleRateHz, 16, [&](double p) {
    if (bar) std::fprintf(stderr, "\rbehave generate: %5.1f %%", 100.0 * p);
  });
  if (bar) std::fprintf(stderr, "\r%40s\r", "");

  std::vector<std::string> log;
  if (a.smoothing == "paper") {  // the paper's offline filters over the whole sequence
    std::vector<core::BehaviourVec> seq;
    seq.reserve(frames.size());
    for (const auto& f : frames) seq.push_back(f.v);
    core::BlinkRule blink;
    const auto r = source->au45_range();
    blink.range_min = r[0];
    blink.range_max = r[1];
    log = core::postprocess_offline(seq, core::OfflineSmoothing{}, blink);
    for (std::size_t k = 0; k < frames.size(); ++k) frames[k].v = seq[k];
  } else if (a.smoothing == "causal") {
    log.push_back("causal smoothers and blink rule, aligned delay " +
                  std::to_string(static_cast<int>(std::lround(core::stream_latency(*source, so).smoother_s * core::kFps))) +
                  " frames (content time kept)");
  }

  std::ofstream out(a.output, std::ios::binary);
  if (!out) {
    std::fprintf(stderr, "behave generate: %s: cannot write\n", a.output.c_str());
    return 1;
  }
  try {
    if (a.format == "greta") core::write_greta_csv(out, frames);
    else if (a.format == "openface") core::write_openface_csv(out, frames);
    else core::write_jsonl(out, frames, source->name(), info.duration_s());
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "behave generate: %s\n", e.what());
    return 1;
  }
  out.close();
  if (!out) {
    std::fprintf(stderr, "behave generate: %s: write failed\n", a.output.c_str());
    return 1;
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!a.quiet) {
    std::printf("behave generate: %s (%.2f s) with %s -> %s\n", a.input.c_str(), info.duration_s(), a.bundle.c_str(),
                a.output.c_str());
    std::printf("  frames      %zu at 30 fps, format %s%s\n", frames.size(), a.format.c_str(),
                a.format == "greta" ? " (resampled to Greta's 25 fps)" : "");
    std::printf("  windows     hop %d frames, look-ahead %d frames, %s weights, stochastic %s\n", wo.hop_frames,
                wo.lookahead_frames, a.weights.c_str(), a.stochastic.c_str());
    for (const auto& l : log) std::printf("  smoothing   %s\n", l.c_str());
    std::printf("  time        %.2f s (%.0fx real time)\n", secs, secs > 0 ? info.duration_s() / secs : 0.0);
  }
  return 0;
}

}  // namespace

void add_generate_command(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<GenerateArgs>();
  CLI::App* cmd = app.add_subcommand("generate",
                                     kGenerateDescription);
  cmd->add_option("IN", a->input, "Speech audio file")->required();
  cmd->add_option("-m,--model", a->bundle, "Model bundle directory")->required();
  cmd->add_option("-o,--output", a->output, "Output file")->required();
  cmd->add_option("--format", a->format,
                  "openface (OpenFace 2.x CSV, 30 fps), greta (Greta's AU Parser CSV, 25 fps) or jsonl (hello, frame and end "
                  "messages)")
      ->check(CLI::IsMember({"greta", "openface", "jsonl"}))
      ->default_val("openface");
  cmd->add_option("--smoothing", a->smoothing,
                  "paper (Savitzky-Golay per group and the AU45 blink rule), causal (the daemon's filters) or none")
      ->check(CLI::IsMember({"paper", "causal", "none"}))
      ->default_val("paper");
  cmd->add_option("--hop-frames", a->hop, "Window hop in 30 fps frames (9 = 300 ms)")->check(CLI::Range(1, 120))->default_val(9);
  cmd->add_option("--lookahead-ms", a->lookahead_ms, "Model look-ahead: average the windows ending up to this much after a frame")
      ->check(CLI::Range(0.0, 4000.0))
      ->default_val(0);
  cmd->add_option("--weights", a->weights, "Overlap weights: uniform or hann")->check(CLI::IsMember(core::weights_names()))->default_val("uniform");
  cmd->add_option("--stochastic", a->stochastic, "none (eval mode), dropout, or noise (CGAN)")
      ->check(CLI::IsMember(core::stochastic_names()))
      ->default_val("none");
  cmd->add_option("--seed", a->seed, "Seed of the stochastic modes (reseeded per window)")->default_val(0);
  cmd->add_flag("-q,--quiet", a->quiet, "No summary, no progress");
  cmd->footer("Example:\n  behave generate speech.wav -m models/default -o speech.greta.csv --format greta\n\n"
              "Exit status: 0 on success, 1 when the audio or the bundle cannot be used, 2 on a usage error.");
  cmd->callback([a, &exit_code] { exit_code = run_generate(*a); });
}

}  // namespace behave::tools
