// The HTTP request target and static-file resolution: parse_target (percent-decoding, query),
// then static_relative_path on the decoded path. Whatever the target, a resolved file stays
// below the web root: relative, no "." or ".." segment, no hidden segment, no backslash, no NUL,
// no empty segment. Also the Origin check and the content type, which see the same bytes.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "fuzz_check.hpp"
#include "http_util.hpp"

using namespace behave::net;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view target(reinterpret_cast<const char*>(data), size);
  detail::Target t;
  if (detail::parse_target(target, t)) {
    FUZZ_CHECK(!t.path.empty() && t.path[0] == '/');
    for (const auto& [k, v] : t.query) (void)t.param(k);
    std::string rel;
    if (detail::static_relative_path(t.path, rel)) {
      FUZZ_CHECK(!rel.empty() && rel[0] != '/');
      FUZZ_CHECK(rel.find('\\') == std::string::npos);
      FUZZ_CHECK(rel.find('\0') == std::string::npos);
      std::size_t start = 0;
      for (;;) {
        const std::size_t end = rel.find('/', start);
        const std::string_view seg = std::string_view(rel).substr(start, end == std::string::npos ? end : end - start);
        FUZZ_CHECK(!seg.empty() && seg[0] != '.');
        if (end == std::string::npos) break;
        start = end + 1;
      }
      (void)detail::content_type_for(rel);
    }
  }
  const std::vector<std::string> allowed = {"https://agent.example.org", "http://[2001:db8::1]:8080/"};
  (void)detail::origin_allowed(target, allowed);
  return 0;
}
