// `behave generate` and `behave rules` over a recorded dialogue (--partner), or with the
// conversation layer alone (--modes, --style): the frames the daemon sends for the same audio
// (core/conversation: the agent's modes from both voices, the listener's rules, the style).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "behave/core/behaviour_source.hpp"
#include "behave/core/stream.hpp"
#include "behave/core/style.hpp"

namespace behave::tools {

struct DialogueOptions {
  std::string partner;          // the partner's recording
  double partner_offset_s = 0;  // the partner's audio starts this much before the agent's
  std::string style;            // JSON object or name=value,… (style.hpp)
  bool modes = false;           // the conversation layer without a partner
  bool active() const { return !partner.empty() || modes || !style.empty(); }
};

void add_dialogue_options(CLI::App* cmd, DialogueOptions& d);

// 0 when `inputs` is one file; else says why on standard error and returns 2 (a usage error).
int check_dialogue_inputs(const char* tool, const std::vector<std::string>& inputs);

// "--style" text (a JSON object, or name=value pairs separated by commas) to a style; throws
// std::invalid_argument naming the field.
core::Style parse_style_arg(const std::string& text);

// One agent recording through the conversation layer, written as `format` (openface: the
// OpenFace columns and a last column "mode"; greta; jsonl: frames carry "mode", and "style" where
// it starts). Returns the exit status (1: an input cannot be used, named on standard error).
int run_dialogue_file(const char* tool, const core::BehaviourSource& source, const core::StreamOptions& so,
                      const DialogueOptions& d, const std::string& input, const std::string& output, const std::string& format,
                      std::uint64_t seed, bool quiet);

}  // namespace behave::tools
