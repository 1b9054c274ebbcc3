// The daemon's configuration (behaved.json, also what SIGHUP rereads): parse_json then
// parse_config. Every input is a DaemonConfig or a ConfigError/JsonError naming the source;
// an accepted configuration round-trips: parse_config(to_json(c)) == c.
#include <cstddef>
#include <cstdint>
#include <string>

#include "behave/config/daemon_config.hpp"
#include "behave/core/json_reader.hpp"
#include "fuzz_check.hpp"

using namespace behave;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  config::DaemonConfig c;
  try {
    c = config::parse_config(core::parse_json(text, "fuzz.json"), "fuzz.json");
  } catch (const core::JsonError& e) {
    FUZZ_CHECK(std::string(e.what()).rfind("fuzz.json", 0) == 0);
    return 0;
  }
  const config::DaemonConfig again = config::parse_config(config::to_json(c), "round-trip");
  FUZZ_CHECK(again == c);
  return 0;
}
