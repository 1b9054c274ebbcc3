// A training corpus's corpus.json: parse_corpus_json returns the description or throws
// CorpusError naming the file; accepted splits are "", "train" or "val".
#include <cstddef>
#include <cstdint>
#include <string>

#include "behave/core/corpus.hpp"
#include "fuzz_check.hpp"

using namespace behave::core;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  const std::string file = "corpus/corpus.json";
  try {
    const CorpusDescription d = parse_corpus_json(text, file);
    for (const auto& [name, f] : d.files) {
      FUZZ_CHECK(!name.empty());
      FUZZ_CHECK(f.split.empty() || f.split == "train" || f.split == "val");
    }
  } catch (const CorpusError& e) {
    FUZZ_CHECK(std::string(e.what()).rfind(file, 0) == 0);
  }
  return 0;
}
