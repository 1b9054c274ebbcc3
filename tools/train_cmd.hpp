// `behave train` and `behave model info`.
#pragma once

#include <CLI/CLI.hpp>

namespace behave::tools {
void add_train_command(CLI::App& app, int& exit_code);
void add_model_command(CLI::App& app, int& exit_code);
}  // namespace behave::tools
