#include "commands.hpp"

#include <cstdio>

#include "behave/features/extractor.hpp"
#include "behave/version.hpp"

namespace behave::tools {

std::string version_string() {
  return std::string("behave ") + kVersion + " (git " + kGitRevision + (kGitDirty ? ", modified" : "") +
         "), feature extractor " + std::string(features::kExtractorName) + " " + std::string(features::kExtractorVersion) +
         " (FFT: " + features::fft_library() + ")";
}

void setup_app(CLI::App& app) {
  app.require_subcommand(1);
  app.set_version_flag("-V,--version", version_string());
  app.footer("Run `behave COMMAND --help` for the options of a command.");
}

int run(CLI::App& app, int argc, char** argv, const int& exit_code) {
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

}  // namespace behave::tools
