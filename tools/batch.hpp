// Many inputs for one command (`behave features`, `behave rules`): files and directories of audio
// in, one output file each in an output directory, run on --threads workers with one progress
// line for the batch. A file that fails is named (by the command's own message); by default the
// batch stops after it, with --keep-going it goes on, and either way the exit status is 1.
#pragma once

#include <CLI/CLI.hpp>

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

namespace behave::tools {

struct BatchItem {
  std::string input, output;
};

struct BatchOptions {
  std::string verb;  // "features": the messages' prefix, "behave features: ..."
  int threads = 1;
  bool keep_going = false;
  bool quiet = false;
};

// The audio files of `inputs`: files as given, directories' audio files (.wav .flac .ogg .oga .mp3
// .aif .aiff .au, any case; not recursive) in name order. "" or an error naming the input.
std::string expand_audio_inputs(const std::vector<std::string>& inputs, std::vector<std::string>& files);

// One input and an output that is not a directory: that file. Otherwise `output` is a directory
// (created if missing) and input d/NAME.ext writes output/NAME + suffix; two inputs with the same
// NAME are an error. "" or the error.
// `inputs` as given, `files` as expand_audio_inputs made them.
std::string plan_outputs(const std::vector<std::string>& inputs, const std::vector<std::string>& files,
                         const std::string& output, const std::string& suffix, std::vector<BatchItem>& items);

// Runs `one(item, index, audio_seconds)` for every item on o.threads threads (it returns false
// after printing its own error); prints a progress line on a terminal and, unless quiet, a summary
// line. Returns the exit status: 0, or 1 if any item failed.
int run_batch(const std::vector<BatchItem>& items, const BatchOptions& o,
              const std::function<bool(const BatchItem&, std::size_t, double&)>& one);

// A command's whole run over its inputs: expand_audio_inputs, plan_outputs (errors printed as
// "behave VERB: ..."), then run_batch with `one(item, index, batch, audio_seconds)`, batch being
// true when there are several items (no per-file summary or progress).
int run_inputs(const std::vector<std::string>& inputs, const std::string& output, const std::string& suffix, BatchOptions o,
               const std::function<bool(const BatchItem&, std::size_t, bool, double&)>& one);

// The batch options of a command: --threads (default: the machine's cores) and --keep-going.
void add_batch_options(CLI::App* cmd, BatchOptions& o);

}  // namespace behave::tools
