// The Authorization header: bearer_token extracts the token of "Bearer <token>" (scheme case-
// insensitive); token_equal is an exact comparison. A header is accepted for the token "s3cr3t"
// exactly when it is that scheme followed by that token.
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>

#include "fuzz_check.hpp"
#include "http_util.hpp"

using namespace behave::net;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view header(reinterpret_cast<const char*>(data), size);
  const std::optional<std::string_view> token = detail::bearer_token(header);
  if (token) {
    FUZZ_CHECK(token->size() < header.size());
    FUZZ_CHECK(detail::token_equal(*token, *token));
    const bool ok = detail::token_equal(*token, "s3cr3t");
    FUZZ_CHECK(ok == (*token == "s3cr3t"));
  }
  // The comparison itself on arbitrary halves.
  const std::string_view a = header.substr(0, size / 2), b = header.substr(size / 2);
  FUZZ_CHECK(detail::token_equal(a, b) == (a == b && !b.empty()));  // an empty expected token matches nothing
  return 0;
}
