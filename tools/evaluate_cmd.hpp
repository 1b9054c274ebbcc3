// `behave evaluate`: generated behaviour against real behaviour with every metric of
// evaluation.md, under the control conditions (GT, GT-mismatched, mean pose) and each model
// condition; writes report.json, CSV tables, SVG plots and index.html.
#pragma once

#include <CLI/CLI.hpp>

namespace behave::tools {

void add_evaluate_command(CLI::App& app, int& exit_code);

}  // namespace behave::tools
