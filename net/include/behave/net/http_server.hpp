// The HTTP + WebSocket server of behaved (protocols.md §2, §7), one port:
//   GET /v1/frames[?stream=<id>|auto]  WebSocket subscriber (hello, frame, end)
//   GET /v1/ingest[?stream=<id>]       WebSocket audio in (start, PCM, stop), frames back
//   GET /healthz, GET /metrics         HTTP/1.1
//   GET /livez                         200 {"status":"alive"} whenever the server answers
//   GET / and files below web_root     the live viewer
// Frames are not built here: the daemon publishes serialised JSON (core/formats.hpp) through
// stream_hello / stream_frame / stream_end and the server fans it out.
//
// Thread safety:
//   - stream_hello / stream_frame / stream_end may be called from any thread at any time (before
//     start(), during, after stop()). They never block: they post to the I/O context and return.
//     Messages of one stream published from one thread reach every client in publication order.
//   - start(), stop() and the destructor must be called from one controlling thread, never from an
//     I/O thread (e.g. never from inside a ServerHandler callback).
//   - ServerHandler methods are called on I/O threads (concurrently if io_threads > 1) and must
//     return quickly; the server never holds a lock of its own while calling them, so they may
//     publish (stream_hello etc.) and take the daemon's locks. The handler must outlive the server.
//
// Server-side /metrics families, appended to ServerHandler::metrics_text() (merged into a family
// of the same name if the daemon already emits one, e.g. behave_frames_dropped_total{output="udp"}):
//   behave_ws_clients                             gauge    open WebSocket connections (incl. handshakes)
//   behave_ws_ingest_clients                      gauge    of which on /v1/ingest
//   behave_frames_dropped_total{output="ws"}      counter  frames dropped from full send queues
//   behave_ingest_errors_total{code="..."}        counter  error messages sent on /v1/ingest, by code
//                                                          (clipped_samples: every message that clipped)
//   behave_ingest_clipped_samples_total           counter  f32 samples beyond ±1 clipped
//   behave_ws_messages_too_large_total            counter  messages over max_text/max_message_bytes
//   behave_ws_refused_total{reason="..."}         counter  upgrades refused: too_many_clients,
//                                                          unauthorized, forbidden_origin, shutdown,
//                                                          ingest_disabled (ws.max_ingest = 0: 403),
//                                                          draining (set_draining(): ingest only)
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "behave/net/udp_audio.hpp"  // PcmFormat

namespace spdlog {
class logger;
}

namespace behave::net {

struct HttpServerOptions {
  std::string bind = "127.0.0.1";           // http.bind: an IP address (v4 or v6)
  std::uint16_t port = 8765;                // http.port; 0 = ephemeral (see HttpServer::port())
  std::string token;                        // http.token; empty = no token needed
  std::vector<std::string> allowed_origins; // ws.allowed_origins: exact Origin values, e.g. "https://app.example"
  std::size_t max_clients = 16;             // ws.max_clients: WebSocket connections
  std::size_t max_ingest = 4;               // ws.max_ingest: /v1/ingest connections and open WS ingest streams; 0 = no ingest
  std::size_t max_message_bytes = 65536;    // ws.max_message_bytes: largest client binary message
  std::size_t max_text_bytes = 4096;        // ws.max_text_bytes: largest client text message
  double ping_interval_s = 10;              // ws.ping_interval_s
  double dead_after_s = 30;                 // ws.dead_after_s: a peer silent this long is dropped
  double ingest_idle_s = 10;                // ws.ingest_idle_s: an open stream without audio ends ("idle")
  double no_stream_close_s = 30;            // ws.no_stream_close_s: an ingest socket without stream closes (1000)
  std::size_t send_queue = 60;              // ws.send_queue: per-client queue; full → oldest frame dropped
  double ingest_buffer_s = 10;              // ws.ingest_buffer_s: above, reading pauses (TCP backpressure)
  double handshake_timeout_s = 10;          // HTTP request read + WebSocket handshake (and closing handshake)
  double shutdown_grace_s = 2;              // stop(): how long clients get to receive shutdown + close 1001
  std::string web_root;                     // directory served at GET /; "" = no viewer (GET / → 404)
  std::string audio_file;                   // served at GET /v1/audio (the file source's audio); "" → 404
  unsigned io_threads = 1;                  // threads running the io_context

  // "" when valid, else a message naming key, value and range ("ws.max_clients = 0: must be 1-1024"),
  // from the table in net_schema.hpp.
  [[nodiscard]] std::string validate() const;
  bool operator==(const HttpServerOptions&) const = default;
};

// A validated `start` message (protocols.md §2.3).
struct IngestStart {
  std::uint32_t sample_rate = 0;            // 8000–48000
  PcmFormat format = PcmFormat::s16le;
  unsigned channels = 1;                    // 1–8
  std::string stream_id;                    // [A-Za-z0-9_.-]{1,32}, default "ws-<session>"; never "auto"
  bool frames = true;                       // false: hello and end still come back, frames do not
  // Conversation (core/conversation.hpp), checked by the daemon: "agent" or "partner" ("" = the
  // configuration's), the partner stream's id, a partner's own face too, the style (a JSON object).
  std::string role, partner;
  bool publish = false;
  std::string style_json;
  // An agent whose face lives between its utterances: the daemon fills its audio with silence
  // while the client sends none, and ws.ingest_idle_s does not end it (the pings keep it).
  bool continuous = false;
};

// Implemented by the daemon; see the thread-safety rules above. Exceptions thrown by these methods
// are caught: the HTTP request gets 500, the ingest session an `internal` error (close 1011).
struct ServerHandler {
  virtual ~ServerHandler() = default;

  // GET /healthz: the JSON body; set http_status (preset 200), e.g. 503 when unavailable.
  virtual std::string healthz(int& http_status) = 0;
  // GET /metrics: Prometheus text (version 0.0.4); the server appends its own families (above).
  virtual std::string metrics_text() = 0;
  // The `hello` of a stream id that does not exist (active:false, epoch:0), sent to subscribers of
  // that id (or to `auto` subscribers while they follow an id that has no hello, e.g. "mic").
  virtual std::string inactive_hello(const std::string& stream_id) = 0;

  // A /v1/ingest session (a unique id per WebSocket connection) asks to open a stream. `s` is
  // validated and the server's max_ingest count is checked. Return "" to accept (the daemon then
  // publishes the stream's hello via stream_hello(..., is_ingest=true), from here or from a worker),
  // else an error code: "stream_busy", "too_many_streams", "bad_start" (non-fatal) or "internal"
  // (fatal, close 1011), with a human-readable `message`.
  virtual std::string ingest_start(std::uint64_t session, const IngestStart& s, std::string& message) = 0;
  // Mono samples at the client rate: channels averaged, s16le as q/32767 (as features/audio.cpp
  // reads 16-bit files, so -32768 maps to -1.00003), f32le as sent except values beyond ±1 clipped.
  // Length checked (a whole number of sample frames, n ≥ 1), non-finite messages never arrive.
  // Returns the seconds of audio this stream has buffered but not yet processed: above
  // ingest_buffer_s the session stops reading (TCP backpressure, nothing dropped) and polls
  // buffered_seconds() every 20 ms until it is back at or below the limit.
  virtual double ingest_audio(std::uint64_t session, const float* mono, std::size_t n) = 0;
  virtual double buffered_seconds(std::uint64_t session) = 0;
  // The stream of `session` ended: "stop" (flush, then publish the remaining frames and end),
  // "idle" (no audio for ingest_idle_s), "disconnect" (socket closed or failed) or "shutdown"
  // (stop() found the stream still open). Called exactly once per accepted ingest_start.
  virtual void ingest_stop(std::uint64_t session, const std::string& reason) = 0;
  // A {"type":"style", …} message: on an ingest connection (`session`, its stream unless the
  // message names one) or a subscriber's (`stream` named, or the one it subscribed to). `json` is
  // the whole message. Returns "" and the style in effect (JSON) in `reply`, or an error code and
  // its message.
  virtual std::string set_style(std::uint64_t session, const std::string& stream, const std::string& json, std::string& reply) {
    (void)session, (void)stream, (void)json;
    reply = "this server has no styles";
    return "unknown_type";
  }
};

class HttpServer {
 public:
  // Throws std::invalid_argument when options.validate() fails. `log` may be null (silent).
  // Never logs tokens: request targets are logged without their query string.
  HttpServer(HttpServerOptions options, ServerHandler& handler, std::shared_ptr<spdlog::logger> log = nullptr);
  ~HttpServer();  // stop()
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // Binds, listens and starts the I/O threads. Throws std::runtime_error naming the address and the
  // system error ("http: cannot bind 127.0.0.1:8765: Address already in use"). Call once.
  void start();
  // Graceful and bounded (≈ shutdown_grace_s): stops accepting; every WebSocket gets what was
  // already published to it (the daemon's `end` messages, if published before stop()), then
  // {"type":"error","code":"shutdown",...,"fatal":true} and close 1001; ingest streams still open
  // get ingest_stop("shutdown"). Clients that do not finish in time are cut. Idempotent.
  void stop();
  // The bound port (useful with options.port = 0); 0 before start().
  std::uint16_t port() const;
  // Before a graceful stop: new /v1/ingest connections get 503 "draining" (Retry-After 5) and a
  // `start` on an open connection gets the error "draining"; open streams and subscribers go on.
  // Any thread; idempotent.
  void set_draining();
  // A new /v1/ingest connection would be refused now (ws.max_ingest ingest connections or
  // ws.max_clients connections open): /healthz then says "full". False when ws.max_ingest is 0
  // (ingest is off, not full). Any thread.
  bool ingest_full() const;

  // Publishing API (any thread, non-blocking; ignored after stop()).
  // A stream (re)started, or re-announced its hello (e.g. a new latency): remembered as the
  // stream's current hello and sent to its subscribers. is_ingest marks WS/UDP ingest streams,
  // which `auto` subscribers follow (the most recently started active one, else "mic"); a hello
  // with the same stream.epoch as the current one is a re-announcement and does not reorder.
  void stream_hello(const std::string& stream_id, std::string hello_json, bool is_ingest);
  // A frame for the stream's subscribers (/v1/frames), at its release time.
  void stream_frame(const std::string& stream_id, std::shared_ptr<const std::string> frame_json);
  // The stream ended: `end` goes to its subscribers; later subscribers of the id get
  // inactive_hello(id); `auto` subscribers then switch to the next target and get its hello.
  void stream_end(const std::string& stream_id, std::string end_json);
  // The same for the /v1/ingest session that sends the stream's audio: its frames as soon as they
  // are computed, then its `end` (the stream's subscribers are not affected).
  void ingest_frame(const std::string& stream_id, std::shared_ptr<const std::string> frame_json);
  void ingest_end(const std::string& stream_id, std::string end_json);

  // The server's own metric families (see above) as Prometheus text.
  std::string server_metrics_text() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace behave::net
