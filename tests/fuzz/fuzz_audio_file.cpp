// Audio files through the reader (libsndfile's virtual I/O over the input bytes): WAV, FLAC, Ogg,
// AIFF, … headers and data. Every input is 16 kHz mono audio, all finite, or an AudioError naming
// the file.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "behave/features/audio.hpp"
#include "fuzz_check.hpp"

using namespace behave::features;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string file = "input.wav";
  try {
    AudioInfo info;
    const std::vector<float> x = load_audio_memory(data, size, file, &info);
    FUZZ_CHECK(!x.empty());
    FUZZ_CHECK(info.channels >= 1 && info.channels <= kMaxChannels);
    FUZZ_CHECK(info.sample_rate >= kMinInputRateHz && info.sample_rate <= kMaxInputRateHz);
    for (float v : x) FUZZ_CHECK(std::isfinite(v));
  } catch (const AudioError& e) {
    FUZZ_CHECK(std::string(e.what()).rfind(file, 0) == 0);
  }
  return 0;
}
