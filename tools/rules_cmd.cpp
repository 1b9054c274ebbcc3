#include "rules_cmd.hpp"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include "behave/core/formats.hpp"
#include "behave/core/rules.hpp"
#include "behave/core/stream.hpp"
#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"
#include "batch.hpp"
#include "dialogue.hpp"

namespace behave::tools {

namespace {

struct RulesArgs {
  std::vector<std::string> inputs;
  std::string output, format = "openface", smoothing = "none";
  std::uint64_t seed = 1;
  bool seed_per_file = false;
  bool quiet = false;
  bool smoothing_given = false;
  DialogueOptions dialogue;
  BatchOptions batch{"rules"};
};

// One file: `input` to `output` with `seed`; `batch`: one of several (no line of its own).
int run_rules(const RulesArgs& a, const std::string& input, const std::string& output, std::uint64_t seed, bool batch,
              double& audio_s) {
  features::AudioInfo info;
  std::vector<float> audio;
  try {
    audio = features::load_audio(input, &info);
  } catch (const features::AudioError& e) {
    std::fprintf(stderr, "behave rules: %s\n", e.what());
    return 1;
  }
  if (audio.size() * static_cast<std::uint64_t>(core::kFps) / features::kSampleRateHz == 0) {
    std::fprintf(stderr, "behave rules: %s: too short: %.3f s of audio gives no 30 fps frame\n", input.c_str(), info.duration_s());
    return 1;
  }
  audio_s = info.duration_s();
  core::RulesOptions o;
  o.seed = seed;
  // The stream library over the whole file, as the daemon runs the teacher; "causal" adds the
  // daemon's smoothers.
  core::StreamOptions so;
  so.causal_post = a.smoothing == "causal";
  std::vector<core::BehaviourFrame> frames;
  try {
    frames = core::run_offline(core::RulesSource(o), so, audio, features::kSampleRateHz);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "behave rules: %s: %s\n", input.c_str(), e.what());
    return 1;
  }
  std::ofstream out(output, std::ios::binary);
  if (!out) {
    std::fprintf(stderr, "behave rules: %s: cannot write\n", output.c_str());
    return 1;
  }
  if (a.format == "greta") core::write_greta_csv(out, frames);
  else if (a.format == "jsonl") core::write_jsonl(out, frames, "rules", info.duration_s());
  else core::write_openface_csv(out, frames);
  out.close();
  if (!out) {
    std::fprintf(stderr, "behave rules: %s: write failed\n", output.c_str());
    return 1;
  }
  if (!a.quiet && !batch)
    std::printf("behave rules: %s (%.2f s) -> %s: %zu frames at 30 fps, seed %llu\n", input.c_str(), info.duration_s(),
                output.c_str(), frames.size(), static_cast<unsigned long long>(seed));
  return 0;
}

int run_rules_all(const RulesArgs& a) {
  if (a.dialogue.active()) {
    if (const int rc = check_dialogue_inputs("rules", a.inputs)) return rc;
    core::RulesOptions o;
    o.seed = a.seed;
    core::StreamOptions so;  // the daemon's path: its smoothers, unless --smoothing says otherwise
    so.causal_post = !a.smoothing_given || a.smoothing == "causal";
    return run_dialogue_file("rules", core::RulesSource(o), so, a.dialogue, a.inputs[0], a.output, a.format, a.seed, a.quiet);
  }
  BatchOptions o = a.batch;
  o.quiet = a.quiet;
  const char* suffix = a.format == "greta" ? ".greta.csv" : a.format == "jsonl" ? ".jsonl" : ".csv";
  return run_inputs(a.inputs, a.output, suffix, o, [&](const BatchItem& it, std::size_t i, bool batch, double& audio_s) {
    return run_rules(a, it.input, it.output, a.seed_per_file ? a.seed + i : a.seed, batch, audio_s) == 0;
  });
}

}  // namespace

void add_rules_command(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<RulesArgs>();
  CLI::App* cmd = app.add_subcommand(
      "rules",
      "Generate behaviour with the rule-based visual-prosody teacher: eyebrow raises on pitch accents, nods on stressed "
      "syllables, blinks at pauses, jaw and lips with loudness, gaze aversion at utterance starts; seeded.");
  cmd->add_option("IN", a->inputs, "Speech audio files, or directories of them")->required();
  cmd->add_option("-o,--output", a->output,
                  "Output file; with several inputs or a directory, the output directory: NAME.csv (openface), "
                  "NAME.greta.csv or NAME.jsonl for each NAME.wav")
      ->required();
  cmd->add_option("--format", a->format, "openface (OpenFace 2.x CSV, 30 fps), greta (25 fps) or jsonl")
      ->check(CLI::IsMember({"greta", "openface", "jsonl"}))
      ->default_val("openface");
  cmd->add_option("--seed", a->seed, "Seed of every stochastic rule")->default_val(1);
  cmd->add_flag("--seed-per-file", a->seed_per_file, "With several inputs, file k (from 0, in input order) gets seed + k");
  cmd->add_option("--smoothing", a->smoothing,
                  "none (the teacher's own tracks) or causal (the daemon's smoothers, as behaved plays it); with --partner, "
                  "--modes or --style the default is causal")
      ->check(CLI::IsMember({"none", "causal"}))
      ->default_val("none")
      ->each([a](const std::string&) { a->smoothing_given = true; });
  add_dialogue_options(cmd, a->dialogue);
  cmd->add_flag("-q,--quiet", a->quiet, "No summary");
  add_batch_options(cmd, a->batch);
  cmd->footer("Example:\n  behave rules speech.wav -o speech.csv --seed 3\n  behave rules corpus/wav -o corpus/teacher --seed-per-file\n"
              "  behave rules agent.wav --partner user.wav -o dialogue.csv --style spc=0.5\n\n"
              "Exit status: 0 on success, 1 when an input cannot be used (the message names it), 2 on a usage error.");
  cmd->callback([a, &exit_code] { exit_code = run_rules_all(*a); });
}

}  // namespace behave::tools
