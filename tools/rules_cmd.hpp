// `behave rules`: the rule-based visual-prosody teacher (core/rules.hpp) on a recording,
// written as an OpenFace 2.x CSV (protocols.md §5).
#pragma once

#include <CLI/CLI.hpp>

namespace behave::tools {

void add_rules_command(CLI::App& app, int& exit_code);

}  // namespace behave::tools
