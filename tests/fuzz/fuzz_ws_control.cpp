// WebSocket control messages on /v1/ingest and /v1/frames (protocols.md §2.3): parse_ingest_text
// must answer every text with a kind and never throw (an exception escaping it wedged the
// session: issue 14, bug 1); an accepted start is within the documented ranges; the style of a
// start or of a {"type":"style"} message is either refused with std::invalid_argument or within
// its fields' ranges (core::style_from_json, what the daemon runs on them).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string_view>

#include <nlohmann/json.hpp>

#include "behave/core/style.hpp"
#include "fuzz_check.hpp"
#include "http_util.hpp"

using namespace behave::net;

namespace {
void check_style(const nlohmann::json& j) {
  try {
    const behave::core::Style s = behave::core::style_from_json(j, behave::core::Style{}, "style", {"type", "stream"});
    for (const auto& f : behave::core::style_fields()) {
      const double v = s.*(f.member);
      FUZZ_CHECK(std::isfinite(v) && v >= f.lo && v <= f.hi);
    }
  } catch (const std::invalid_argument& e) {
    FUZZ_CHECK(std::string_view(e.what()).find("style") != std::string_view::npos);
  }
}
}  // namespace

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
    FUZZ_CHECK(s.role.empty() || s.role == "agent" || s.role == "partner");
    FUZZ_CHECK(s.partner.empty() || (detail::valid_stream_id(s.partner) && s.partner != s.stream_id && s.role != "partner"));
    FUZZ_CHECK(!s.publish || s.role == "partner");
    if (!s.style_json.empty()) {
      FUZZ_CHECK(s.role != "partner");
      check_style(nlohmann::json::parse(s.style_json));  // the parser dumped a JSON object
    }
  } else if (m.kind == detail::IngestText::kStyle && m.start_ok) {
    FUZZ_CHECK(m.style_stream.empty() || detail::valid_stream_id(m.style_stream));
    check_style(nlohmann::json::parse(text));  // what the daemon's handler parses
  } else if (m.kind != detail::IngestText::kStop) {
    FUZZ_CHECK(!m.error.empty() || m.kind == detail::IngestText::kStart);
  }
  if ((m.kind == detail::IngestText::kStart || m.kind == detail::IngestText::kStyle) && !m.start_ok) FUZZ_CHECK(!m.error.empty());
  return 0;
}
