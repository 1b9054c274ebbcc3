// UDP frame output (protocols.md §3.1): one JSON datagram per frame to each target — the §2.2
// `frame` plus "v":1, "stream", "epoch" right after "type" — `hello` at stream start and every
// second while the stream lives, `end` three times 50 ms apart. No datagram exceeds 1200 bytes.
//
// Thread safety: hello(), frame(), end(), stop() and counters() may be called from any thread.
// The message is serialised on the caller's thread, then the send is asio::post-ed to a strand of
// the io_context given at construction; the caller runs that io_context (the daemon's I/O
// threads). Sends are synchronous on a non-blocking socket inside that strand: a datagram the
// kernel cannot take at once (EAGAIN) or any other send error is counted in `failed` and logged
// (rate-limited), never thrown at the caller. Timers (hello re-send, end repeats) run on the same
// strand. The object may be destroyed from any thread: pending handlers keep the internal state
// alive; after stop() they only finish end repeats already under way.
#pragma once

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "behave/core/formats.hpp"

namespace spdlog {
class logger;
}

namespace behave::net {

// Lets at most one message per `period` through, appending how many were suppressed since the
// last one (the net sinks use it for per-packet and per-send problems). Thread-safe.
class RateLimitedLog {
 public:
  explicit RateLimitedLog(std::chrono::steady_clock::duration period = std::chrono::seconds(10))
      : period_(period) {}
  // The message to log now, or nullopt to stay quiet.
  std::optional<std::string> pass(const std::string& msg);

 private:
  std::mutex m_;
  std::chrono::steady_clock::duration period_;
  std::chrono::steady_clock::time_point last_{};
  bool have_last_ = false;
  std::uint64_t suppressed_ = 0;
};

// Parses "host:port" or "[ipv6]:port" (port 1-65535, or 0-65535 with allow_port_zero; host
// non-empty). Returns "" and fills host and port, or the reason, e.g. "expected host:port".
[[nodiscard]] std::string parse_host_port(const std::string& s, std::string& host, std::uint16_t& port,
                                          bool allow_port_zero = false);

// Stream ids of protocols.md §1.3: [A-Za-z0-9_.-]{1,32}.
bool valid_stream_id(std::string_view id);

// The §3.1 frame datagram: {"type":"frame","v":1,"stream":…,"epoch":…,"seq":…,"t":…,…}.
// Throws std::invalid_argument on a bad stream id or a non-finite value (from core::frame_json).
// `frame_json`: the frame message already serialised (core::frame_json with its FrameMeta), else
// core::frame_json(f).
std::string udp_frame_json(const std::string& stream, std::uint64_t epoch, const core::BehaviourFrame& f,
                           const std::string* frame_json = nullptr);

struct UdpFrameSinkConfig {
  bool enabled = false;                                // udp_out.enabled (the daemon's switch)
  std::vector<std::string> targets{"127.0.0.1:8766"};  // udp_out.targets
  double hello_interval_s = 1.0;                       // hello re-send period
  double end_interval_s = 0.05;                        // spacing of the end repeats
  int end_repeats = 3;
  std::size_t max_datagram = 1200;                     // larger messages are refused (logged, counted)
  bool operator==(const UdpFrameSinkConfig&) const = default;
};

// "" when valid, else the key, value and rule, e.g.
// `udp_out.targets[1] = "localhost": expected host:port`.
[[nodiscard]] std::string validate(const UdpFrameSinkConfig& c);

struct UdpFrameSinkCounters {
  std::uint64_t sent = 0;      // datagrams handed to the kernel (per target)
  std::uint64_t failed = 0;    // send errors, EAGAIN included (per target)
  std::uint64_t oversize = 0;  // messages above max_datagram, not sent
  std::uint64_t refused = 0;   // bad stream id or non-finite frame, not sent
};

class UdpFrameSink {
 public:
  // Validates `cfg` and resolves the targets (names allowed, resolved once, here); throws
  // std::invalid_argument naming the bad entry. Opens one UDP socket per address family used.
  // `log` (default: a logger without sinks, "net.udp_out") gets errors and rate-limited warnings.
  UdpFrameSink(boost::asio::io_context& io, const UdpFrameSinkConfig& cfg,
               std::shared_ptr<spdlog::logger> log = nullptr);
  ~UdpFrameSink();  // stop()
  UdpFrameSink(const UdpFrameSink&) = delete;
  UdpFrameSink& operator=(const UdpFrameSink&) = delete;

  // Sends `hello_json` now and re-sends it every hello_interval_s until end() for this stream; a
  // second call (a new epoch, a changed latency) replaces the message and restarts the period.
  void hello(const std::string& stream, std::uint64_t epoch, std::string hello_json);
  // Sends udp_frame_json(stream, epoch, f).
  // `frame_json`: the frame message as the daemon serialised it (with its conversation members,
  // e.g. "mode"), else core::frame_json(f).
  void frame(const std::string& stream, std::uint64_t epoch, const core::BehaviourFrame& f, const std::string* frame_json = nullptr);
  // Stops the stream's hello re-sends and sends `end_json` end_repeats times, end_interval_s apart.
  void end(const std::string& stream, std::uint64_t epoch, std::string end_json);
  // Stops the hello re-sends and refuses later calls; end repeats already under way still go out
  // (≤ 100 ms), then the sockets close. Idempotent; the io_context must keep running for that.
  void stop();

  UdpFrameSinkCounters counters() const;
  std::vector<boost::asio::ip::udp::endpoint> targets() const;

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

}  // namespace behave::net
