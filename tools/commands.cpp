#include "commands.hpp"

#include "behave/features/extractor.hpp"
#include "behave/version.hpp"

namespace behave::tools {

std::string version_string() {
  return std::string("behave ") + kVersion + " (git " + kGitRevision + (kGitDirty ? ", modified" : "") +
         "), feature extractor " + std::string(features::kExtractorName) + " " + std::string(features::kExtractorVersion) +
         " (FFT: " + features::fft_library() + ")";
}

}  // namespace behave::tools
