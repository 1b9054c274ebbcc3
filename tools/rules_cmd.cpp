#include "rules_cmd.hpp"

#include <cstdio>
#include <fstream>
#include <memory>
#include <string>

#include "behave/core/formats.hpp"
#include "behave/core/rules.hpp"
#include "behave/core/stream.hpp"
#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"

namespace behave::tools {

namespace {

struct RulesArgs {
  std::string input, output, format = "openface", smoothing = "none";
  std::uint64_t seed = 1;
  bool quiet = false;
};

int run_rules(const RulesArgs& a) {
  features::AudioInfo info;
  std::vector<float> audio;
  try {
    audio = features::load_audio(a.input, &info);
  } catch (const features::AudioError& e) {
    std::fprintf(stderr, "behave rules: %s\n", e.what());
    return 1;
  }
  if (audio.size() * static_cast<std::uint64_t>(core::kFps) / features::kSampleRateHz == 0) {
    std::fprintf(stderr, "behave rules: %s: too short: %.3f s of audio gives no 30 fps frame\n", a.input.c_str(), info.duration_s());
    return 1;
  }
  core::RulesOptions o;
  o.seed = a.seed;
  // The stream library over the whole file, as the daemon runs the teacher; "causal" adds the
  // daemon's smoothers.
  core::StreamOptions so;
  so.causal_post = a.smoothing == "causal";
  std::vector<core::BehaviourFrame> frames;
  try {
    frames = core::run_offline(core::RulesSource(o), so, audio, features::kSampleRateHz);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "behave rules: %s: %s\n", a.input.c_str(), e.what());
    return 1;
  }
  std::ofstream out(a.output, std::ios::binary);
  if (!out) {
    std::fprintf(stderr, "behave rules: %s: cannot write\n", a.output.c_str());
    return 1;
  }
  if (a.format == "greta") core::write_greta_csv(out, frames);
  else if (a.format == "jsonl") core::write_jsonl(out, frames, "rules", info.duration_s());
  else core::write_openface_csv(out, frames);
  out.close();
  if (!out) {
    std::fprintf(stderr, "behave rules: %s: write failed\n", a.output.c_str());
    return 1;
  }
  if (!a.quiet)
    std::printf("behave rules: %s (%.2f s) -> %s: %zu frames at 30 fps, seed %llu\n", a.input.c_str(), info.duration_s(),
                a.output.c_str(), frames.size(), static_cast<unsigned long long>(a.seed));
  return 0;
}

}  // namespace

void add_rules_command(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<RulesArgs>();
  CLI::App* cmd = app.add_subcommand(
      "rules",
      "Generate behaviour with the rule-based visual-prosody teacher: eyebrow raises on pitch accents, nods on stressed "
      "syllables, blinks at pauses, jaw and lips with loudness, gaze aversion at utterance starts; seeded.");
  cmd->add_option("IN", a->input, "Speech audio file")->required();
  cmd->add_option("-o,--output", a->output, "Output file")->required();
  cmd->add_option("--format", a->format, "openface (OpenFace 2.x CSV, 30 fps), greta (25 fps) or jsonl")
      ->check(CLI::IsMember({"greta", "openface", "jsonl"}))
      ->default_val("openface");
  cmd->add_option("--seed", a->seed, "Seed of every stochastic rule")->default_val(1);
  cmd->add_option("--smoothing", a->smoothing, "none (the teacher's own tracks) or causal (the daemon's smoothers, as behaved plays it)")
      ->check(CLI::IsMember({"none", "causal"}))
      ->default_val("none");
  cmd->add_flag("-q,--quiet", a->quiet, "No summary");
  cmd->footer("Example:\n  behave rules speech.wav -o speech.csv --seed 3\n\n"
              "Exit status: 0 on success, 1 when the audio cannot be used, 2 on a usage error.");
  cmd->callback([a, &exit_code] { exit_code = run_rules(*a); });
}

}  // namespace behave::tools
