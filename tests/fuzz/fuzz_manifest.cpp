// A bundle's manifest.json: parse_manifest_text accepts a valid manifest or throws BundleError
// naming the file; an accepted manifest round-trips through to_json().
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "behave/core/manifest.hpp"
#include "fuzz_check.hpp"

using namespace behave::core;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  const std::string file = "x.behave/manifest.json";
  Manifest m;
  std::vector<std::string> warnings;
  try {
    m = parse_manifest_text(text, file, &warnings);
  } catch (const BundleError& e) {
    FUZZ_CHECK(std::string(e.what()).rfind(file, 0) == 0);
    return 0;
  }
  FUZZ_CHECK(m.inputs.size() == 27 && m.outputs.size() == 28);
  for (const auto& ch : m.outputs) FUZZ_CHECK(ch.max >= ch.min);
  const Manifest again = parse_manifest_text(m.to_json().dump(), file);
  FUZZ_CHECK(again.to_json() == m.to_json());
  return 0;
}
