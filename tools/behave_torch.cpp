// behave-torch: the whole command-line tool, LibTorch linked. `behave` (behave.cpp) runs the
// commands that need no network itself and executes this program for the others (commands.hpp).
#include <CLI/CLI.hpp>

#include <cstdio>
#include <string>

#include "commands.hpp"
#include "features_cmd.hpp"
#include "evaluate_cmd.hpp"
#include "generate_cmd.hpp"
#include "rules_cmd.hpp"
#include "train_cmd.hpp"

int main(int argc, char** argv) {
  CLI::App app{"behave: speech-driven facial behaviour (AUs, head rotation, gaze) for virtual agents"};
  app.require_subcommand(1);
  app.set_version_flag("-V,--version", behave::tools::version_string());
  app.footer("Run `behave COMMAND --help` for the options of a command.");
  int exit_code = 0;
  behave::tools::add_features_command(app, exit_code);
  behave::tools::add_train_command(app, exit_code);
  behave::tools::add_generate_command(app, exit_code);
  behave::tools::add_rules_command(app, exit_code);
  behave::tools::add_evaluate_command(app, exit_code);
  behave::tools::add_model_command(app, exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "behave: %s\n", e.what());
    return 1;
  }
  return exit_code;
}
