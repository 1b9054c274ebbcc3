// `behave generate`: behaviour for a whole recording, as Greta CSV, OpenFace CSV or JSON lines.
#pragma once

#include <CLI/CLI.hpp>

namespace behave::tools {
void add_generate_command(CLI::App& app, int& exit_code);
}
