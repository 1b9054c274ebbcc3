#include "generate_cmd.hpp"
#include "commands.hpp"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "behave/core/formats.hpp"
#include "behave/core/json_reader.hpp"
#include "behave/core/model.hpp"
#include "behave/core/postprocess.hpp"
#include "behave/core/stream.hpp"
#include "behave/core/stream_schema.hpp"
#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"
#include "batch.hpp"
#include "dialogue.hpp"

namespace behave::tools {

namespace {

struct GenerateArgs {
  std::vector<std::string> inputs;
  std::string bundle, output, format = "openface", smoothing = "paper", stochastic = "none", weights = "uniform";
  std::string smoothing_config;
  int hop = 9;
  double lookahead_ms = 0;
  std::uint64_t seed = 0;
  bool quiet = false;
  bool smoothing_given = false;
  DialogueOptions dialogue;
  BatchOptions batch{"generate"};
};

// The `smoothing` object of a behaved configuration file (the rest of the file is not read), or
// an error naming the file and the key.
std::string load_smoothing(const std::string& path, core::CausalSmoothing& s) {
  nlohmann::json doc;
  try {
    doc = core::parse_json_file(path);
  } catch (const core::JsonError& e) {
    return e.what();
  }
  if (!doc.is_object()) return path + ": must be a JSON object (a behaved configuration)";
  if (!doc.contains("smoothing")) return path + ": has no \"smoothing\" object";
  try {
    s = core::CausalSmoothing::defaults();
    core::smoothing_schema().parse(doc["smoothing"], s);
  } catch (const core::JsonError& e) {
    // The schema names keys from the smoothing object: "head.cutoff_hz = ...", "(root) = ...".
    const std::string what = e.what();
    return path + ": " + (what.rfind("(root)", 0) == 0 ? "smoothing" + what.substr(6) : "smoothing." + what);
  }
  return {};
}

// What every file of the run shares: the bundle, the source over it, the options.
struct Shared {
  std::unique_ptr<core::Model> model;
  std::unique_ptr<core::ModelSource> source;
  core::WindowOptions wo;
  core::StreamOptions so;
};

int generate_one(const GenerateArgs& a, const Shared& sh, const std::string& input, const std::string& output, bool batch,
                 double& audio_s) {
  const auto t0 = std::chrono::steady_clock::now();
  features::AudioInfo info;
  std::vector<float> audio;
  try {
    audio = features::load_audio(input, &info);
  } catch (const features::AudioError& e) {
    std::fprintf(stderr, "behave generate: %s\n", e.what());
    return 1;
  }
  const std::uint64_t n_frames = audio.size() * static_cast<std::uint64_t>(core::kFps) / features::kSampleRateHz;
  if (n_frames == 0) {
    std::fprintf(stderr, "behave generate: %s: too short: %.3f s of audio gives no 30 fps frame\n", input.c_str(),
                 info.duration_s());
    return 1;
  }
  audio_s = info.duration_s();
  const core::ModelSource& source = *sh.source;
  const bool bar = !batch && !a.quiet && isatty(STDERR_FILENO) && n_frames > 30 * 120;
  std::vector<core::BehaviourFrame> frames = core::run_offline(source, sh.so, audio, features::kSampleRateHz, 16, [&](double p) {
    if (bar) std::fprintf(stderr, "\rbehave generate: %5.1f %%", 100.0 * p);
  });
  if (bar) std::fprintf(stderr, "\r%40s\r", "");

  std::vector<std::string> log;
  if (a.smoothing == "paper") {  // the paper's offline filters over the whole sequence
    std::vector<core::BehaviourVec> seq;
    seq.reserve(frames.size());
    for (const auto& f : frames) seq.push_back(f.v);
    core::BlinkRule blink;
    const auto r = source.au45_range();
    blink.range_min = r[0];
    blink.range_max = r[1];
    log = core::postprocess_offline(seq, core::OfflineSmoothing{}, blink);
    for (std::size_t k = 0; k < frames.size(); ++k) frames[k].v = seq[k];
  } else if (a.smoothing == "causal") {
    const int d = static_cast<int>(std::lround(core::stream_latency(source, sh.so).smoother_s * core::kFps));
    log.push_back(std::string("causal smoothers and blink rule") +
                  (a.smoothing_config.empty() ? " (the defaults)" : " of " + a.smoothing_config) + ", " +
                  (sh.so.smoothing.align ? "aligned delay " + std::to_string(d) + " frames (content time kept)"
                                         : "not aligned (declared delay 0, the frames as behaved sends them)"));
  }

  std::ofstream out(output, std::ios::binary);
  if (!out) {
    std::fprintf(stderr, "behave generate: %s: cannot write\n", output.c_str());
    return 1;
  }
  try {
    if (a.format == "greta") core::write_greta_csv(out, frames);
    else if (a.format == "openface") core::write_openface_csv(out, frames);
    else core::write_jsonl(out, frames, source.name(), info.duration_s());
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "behave generate: %s\n", e.what());
    return 1;
  }
  out.close();
  if (!out) {
    std::fprintf(stderr, "behave generate: %s: write failed\n", output.c_str());
    return 1;
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!a.quiet && !batch) {
    std::printf("behave generate: %s (%.2f s) with %s -> %s\n", input.c_str(), info.duration_s(), a.bundle.c_str(),
                output.c_str());
    std::printf("  frames      %zu at 30 fps, format %s%s\n", frames.size(), a.format.c_str(),
                a.format == "greta" ? " (resampled to Greta's 25 fps)" : "");
    std::printf("  windows     hop %d frames, look-ahead %d frames, %s weights, stochastic %s\n", sh.wo.hop_frames,
                sh.wo.lookahead_frames, a.weights.c_str(), a.stochastic.c_str());
    for (const auto& l : log) std::printf("  smoothing   %s\n", l.c_str());
    std::printf("  time        %.2f s (%.0fx real time)\n", secs, secs > 0 ? info.duration_s() / secs : 0.0);
  }
  return 0;
}

int run_generate(const GenerateArgs& a) {
  Shared sh;
  if (!a.smoothing_config.empty()) {
    if (a.smoothing != "causal") {
      std::fprintf(stderr, "behave generate: --smoothing-config needs --smoothing causal (it sets the causal filters)\n");
      return 2;
    }
    if (const std::string err = load_smoothing(a.smoothing_config, sh.so.smoothing); !err.empty()) {
      std::fprintf(stderr, "behave generate: %s\n", err.c_str());
      return 1;
    }
  }
  std::vector<std::string> warnings;
  try {
    sh.model = std::make_unique<core::Model>(core::Model::load(a.bundle, &warnings));
  } catch (const core::BundleError& e) {
    std::fprintf(stderr, "behave generate: %s\n", e.what());
    return 1;
  }
  for (const auto& w : warnings) std::fprintf(stderr, "behave generate: warning: %s\n", w.c_str());
  sh.wo.hop_frames = a.hop;
  sh.wo.lookahead_frames = static_cast<int>(std::ceil(a.lookahead_ms * core::kFps / 1000.0 - 1e-9));
  sh.wo.weights = core::weights_from_name(a.weights);
  core::InferenceOptions io;
  io.seed = a.seed;
  io.stochastic = core::stochastic_from_name(a.stochastic);
  try {
    sh.source = std::make_unique<core::ModelSource>(*sh.model, sh.wo, io);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "behave generate: %s\n", e.what());
    return 2;
  }
  // The stream library over the whole file: the daemon's code path. "causal" keeps its
  // smoothers and blink rule; "paper" and "none" take the raw frames.
  sh.so.causal_post = a.smoothing == "causal";
  if (a.dialogue.active()) {
    if (const int rc = check_dialogue_inputs("generate", a.inputs)) return rc;
    if (a.smoothing_given && a.smoothing == "paper") {
      std::fprintf(stderr, "behave generate: --smoothing paper filters the whole file afterwards; with --partner, --modes or "
                           "--style the frames are the daemon's: --smoothing causal (the default then) or none\n");
      return 2;
    }
    sh.so.causal_post = !a.smoothing_given || a.smoothing == "causal";
    return run_dialogue_file("generate", *sh.source, sh.so, a.dialogue, a.inputs[0], a.output, a.format, a.seed == 0 ? 1 : a.seed,
                             a.quiet);
  }
  BatchOptions o = a.batch;
  o.quiet = a.quiet;
  // Files run on o.threads workers; LibTorch's threads share the cores among them (no
  // oversubscription: workers x LibTorch threads <= cores).
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::error_code ec;
  const bool many = a.inputs.size() > 1 || std::filesystem::is_directory(a.inputs[0], ec);
  const int files_at_once = many ? o.threads : 1;
  core::set_inference_threads(std::max(1, cores / files_at_once));
  const char* suffix = a.format == "greta" ? ".greta.csv" : a.format == "jsonl" ? ".jsonl" : ".csv";
  return run_inputs(a.inputs, a.output, suffix, o, [&](const BatchItem& it, std::size_t, bool batch, double& audio_s) {
    return generate_one(a, sh, it.input, it.output, batch, audio_s) == 0;
  });
}

}  // namespace

void add_generate_command(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<GenerateArgs>();
  CLI::App* cmd = app.add_subcommand("generate",
                                     kGenerateDescription);
  cmd->add_option("IN", a->inputs, "Speech audio files, or directories of them")->required();
  cmd->add_option("-m,--model", a->bundle, "Model bundle directory")->required();
  cmd->add_option("-o,--output", a->output,
                  "Output file; with several inputs or a directory, the output directory: NAME.csv (openface), "
                  "NAME.greta.csv or NAME.jsonl for each NAME.wav")
      ->required();
  cmd->add_option("--format", a->format,
                  "openface (OpenFace 2.x CSV, 30 fps), greta (Greta's AU Parser CSV, 25 fps) or jsonl (hello, frame and end "
                  "messages)")
      ->check(CLI::IsMember({"greta", "openface", "jsonl"}))
      ->default_val("openface");
  cmd->add_option("--smoothing", a->smoothing,
                  "paper (Savitzky-Golay per group and the AU45 blink rule), causal (the daemon's filters) or none; with "
                  "--partner, --modes or --style the default is causal")
      ->check(CLI::IsMember({"paper", "causal", "none"}))
      ->default_val("paper")
      ->each([a](const std::string&) { a->smoothing_given = true; });
  cmd->add_option("--smoothing-config", a->smoothing_config,
                  "With --smoothing causal: a behaved configuration file whose smoothing object sets the filters (the rest of "
                  "the file is not read); default: behaved's default smoothing");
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
  add_dialogue_options(cmd, a->dialogue);
  add_batch_options(cmd, a->batch);
  cmd->footer("Example:\n  behave generate speech.wav -m models/default -o speech.greta.csv --format greta\n"
              "  behave generate corpus/wav -m models/default -o corpus/generated --smoothing causal\n"
              "  behave generate agent.wav --partner user.wav -m models/default -o dialogue.jsonl --format jsonl\n\n"
              "Exit status: 0 on success, 1 when an input or the bundle cannot be used (the message names it), 2 on a usage "
              "error.");
  cmd->callback([a, &exit_code] { exit_code = run_generate(*a); });
}

}  // namespace behave::tools
