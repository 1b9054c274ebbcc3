// Binary PCM on /v1/ingest: decode_pcm for every format and channel count. Byte 0 picks the
// format, byte 1 the channels (1-8); the rest is the payload. A decoded block has n/(bytes·ch)
// finite samples in [-1, 1] (s16: q/32767, so -32768 gives -32768/32767); an error names its code.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "fuzz_check.hpp"
#include "http_util.hpp"

using namespace behave::net;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 2) return 0;
  const PcmFormat format = (data[0] & 1) ? PcmFormat::f32le : PcmFormat::s16le;
  const unsigned channels = 1 + data[1] % 8;
  const std::uint8_t* payload = data + 2;
  const std::size_t n = size - 2;
  std::vector<float> mono;
  const detail::PcmDecode d = detail::decode_pcm(payload, n, format, channels, mono);
  const std::size_t frame_bytes = (format == PcmFormat::s16le ? 2 : 4) * channels;
  if (d.code.empty()) {
    FUZZ_CHECK(n % frame_bytes == 0);
    FUZZ_CHECK(mono.size() == n / frame_bytes);
    const float lo = format == PcmFormat::s16le ? -32768.0f / 32767.0f : -1.0f;
    for (float v : mono) FUZZ_CHECK(std::isfinite(v) && v >= lo && v <= 1.0f);
  } else {
    FUZZ_CHECK(d.code == "bad_length" || d.code == "nonfinite_samples");
    FUZZ_CHECK(!d.message.empty());
    if (d.code == "bad_length") FUZZ_CHECK(n % frame_bytes != 0 || n == 0);
  }
  return 0;
}
