// A bundle's selftest.json: parse_selftest returns 28 × window_frames numbers or throws
// BundleError naming the file. Byte 0 picks window_frames (1-8) so that small valid documents
// exist; the rest is the text.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>

#include "behave/core/manifest.hpp"
#include "fuzz_check.hpp"

using namespace behave::core;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const int window = 1 + data[0] % 8;
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  const std::string file = "x.behave/selftest.json";
  try {
    const SelfTest st = parse_selftest(text, file, window);
    FUZZ_CHECK(st.frames == window);
    FUZZ_CHECK(st.output.size() == static_cast<std::size_t>(28 * window));
    for (double v : st.output) FUZZ_CHECK(std::isfinite(v));
  } catch (const BundleError& e) {
    FUZZ_CHECK(std::string(e.what()).rfind(file, 0) == 0);
  }
  return 0;
}
