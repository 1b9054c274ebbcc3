// WebSocket control messages on /v1/ingest (protocols.md §2.3): parse_ingest_text must answer
// every text with a kind and never throw (an exception escaping it wedged the session: issue 14,
// bug 1); an accepted start is within the documented ranges.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fuzz_check.hpp"
#include "http_util.hpp"

using namespace behave::net;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const detail::IngestText m = detail::parse_ingest_text(text, 7);
  if (m.kind == detail::IngestText::kStart && m.start_ok) {
    const IngestStart& s = m.start;
    FUZZ_CHECK(s.sample_rate >= 8000 && s.sample_rate <= 48000);
    FUZZ_CHECK(s.channels >= 1 && s.channels <= 8);
    FUZZ_CHECK(s.format == PcmFormat::s16le || s.format == PcmFormat::f32le);
    FUZZ_CHECK(detail::valid_stream_id(s.stream_id));
    FUZZ_CHECK(s.stream_id == "ws-7" || detail::reserved_stream_id(s.stream_id).empty());
  } else if (m.kind != detail::IngestText::kStop) {
    FUZZ_CHECK(!m.error.empty() || m.kind == detail::IngestText::kStart);
  }
  if (m.kind == detail::IngestText::kStart && !m.start_ok) FUZZ_CHECK(!m.error.empty());
  return 0;
}
