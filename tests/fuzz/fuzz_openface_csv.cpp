// An OpenFace CSV (a corpus's behaviour, `behave evaluate`'s input): parse_behaviour_csv places
// the rows on the 30 fps grid or throws CorpusError naming the file. The track is consistent:
// one value row and one validity flag per grid frame, every valid value finite, the invalid
// counts add up to the invalid frames.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "behave/core/corpus.hpp"
#include "fuzz_check.hpp"

using namespace behave::core;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const std::string file = "speaker.csv";
  try {
    const BehaviourTrack t = parse_behaviour_csv(text, file);
    FUZZ_CHECK(t.name == "speaker");
    FUZZ_CHECK(t.y.size() == t.valid.size() && !t.y.empty());
    std::int64_t invalid = 0, counted = 0;
    for (std::size_t k = 0; k < t.y.size(); ++k) {
      if (!t.valid[k]) {
        ++invalid;
        continue;
      }
      for (float v : t.y[k]) FUZZ_CHECK(std::isfinite(v));
    }
    for (auto n : t.invalid) counted += n;
    FUZZ_CHECK(counted == invalid);
  } catch (const CorpusError& e) {
    FUZZ_CHECK(std::string(e.what()).rfind(file, 0) == 0);
  }
  return 0;
}
