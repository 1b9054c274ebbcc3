// Pure helpers of the HTTP/WebSocket server (no Boost): request targets, tokens, origins, static
// paths, ingest message validation, PCM decoding, metrics merging. Unit tested on their own.
// Thread safety: pure functions.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "behave/net/http_server.hpp"

namespace behave::net::detail {

// RFC 3986 percent-decoding ('+' stays '+'). False on a malformed escape or a decoded NUL.
bool percent_decode(std::string_view in, std::string& out);

struct Target {
  std::string path;                                          // decoded
  std::vector<std::pair<std::string, std::string>> query;    // decoded, in order
  const std::string* param(std::string_view key) const;      // first match or null
};
// "/v1/frames?stream=tts&token=x" → path, query. False when the target is not origin-form
// ("/..."), or an escape is malformed.
bool parse_target(std::string_view target, Target& out);

// [A-Za-z0-9_.-]{1,32}
bool valid_stream_id(std::string_view id);
// Why an ingest client may not name its stream `id` ("" = it may): "auto", "mic", and the names
// the daemon gives UDP streams (udp-<n>) and default WebSocket streams (ws-<n>), so that no client
// can take another source's stream.
std::string reserved_stream_id(std::string_view id);

// "Bearer <token>" (scheme case-insensitive) → token; nullopt otherwise.
std::optional<std::string_view> bearer_token(std::string_view authorization);
// Constant-time (in the length of `expected`) comparison; an empty `expected` matches nothing.
bool token_equal(std::string_view given, std::string_view expected);

// protocols.md §2.1: http(s)://localhost, 127.0.0.1 or [::1], any port; or an exact (case-
// insensitive, trailing '/' ignored) member of `allowed`. An absent Origin is the caller's case.
bool origin_allowed(std::string_view origin, const std::vector<std::string>& allowed);

// Decoded URL path → a relative file path below the web root ("/" → "index.html",
// "/a/" → "a/index.html"). False for "..", ".", hidden ("."-prefixed) segments, backslashes,
// empty segments and anything not starting with '/'.
bool static_relative_path(std::string_view decoded_path, std::string& rel);
// Content-Type by extension (.html .js .mjs .css .svg .png .json .wav .ogg; else octet-stream).
std::string_view content_type_for(std::string_view path);

// One text message on /v1/ingest.
struct IngestText {
  enum Kind { kBadJson, kUnknownType, kStart, kStop, kStyle } kind = kBadJson;
  std::string error;       // bad_json / unknown_type / bad_start / bad_style message
  bool start_ok = false;   // kind == start: false → bad_start with `error`; style: false → bad_style
  IngestStart start;
  std::string style_stream;  // kind == style: its "stream" ("" = none)
};
// default stream id: `url_stream` when the session was opened as /v1/ingest?stream=<id> (a
// `stream` field must then be the same id), else "ws-<session>".
IngestText parse_ingest_text(std::string_view text, std::uint64_t session, const std::string& url_stream = {});

// The `stream.epoch` of a hello message, -1 if absent/unparseable.
long long hello_epoch(std::string_view hello_json);

// Binary PCM → mono floats (see ServerHandler::ingest_audio). On error `code` is
// "bad_length" or "nonfinite_samples" with `message`, and `mono` is unspecified.
struct PcmDecode {
  std::string code, message;
  std::size_t clipped = 0;  // f32 samples beyond ±1 that were clipped
};
PcmDecode decode_pcm(const std::uint8_t* data, std::size_t n, PcmFormat format, unsigned channels,
                     std::vector<float>& mono);

// `{"type":"error","code":…,"message":…,"fatal":…}` (message omitted when empty).
std::string error_json(std::string_view code, std::string_view message, bool fatal);
// `{"type":"error","code":…}` (+ "message" when not empty): HTTP error bodies.
std::string http_error_json(std::string_view code, std::string_view message = {});

// Prometheus text: appends `families` to `base`; a family whose name already has lines in `base`
// gets its samples inserted after that family's last line (one group per family, 0.0.4 rule).
struct MetricFamily {
  std::string name, type, help;
  std::vector<std::string> samples;  // complete lines without '\n', e.g. `x{output="ws"} 3`
};
std::string merge_metrics(std::string base, const std::vector<MetricFamily>& families);

}  // namespace behave::net::detail
