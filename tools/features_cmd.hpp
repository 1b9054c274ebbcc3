// `behave features`: the 27 speech features (or the 100 Hz LLDs) of an audio file as CSV.
#pragma once

#include <CLI/CLI.hpp>

namespace behave::tools {
void add_features_command(CLI::App& app, int& exit_code);
}
