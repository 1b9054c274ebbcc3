// UDP audio ingest (protocols.md §3.2): datagrams validated with parse_udp_audio(), one stream per
// stream_id named `udp-<id>`, placed by first_sample in a jitter buffer, delivered to the daemon
// as mono float samples through callbacks.
//
// Jitter buffer. Every stream keeps `next`, the sender index of the next sample to deliver.
// A packet that continues at `next` is delivered at once (no added delay); a packet beyond a hole
// waits until jitter_ms after its arrival (the first one after the hole), then the hole becomes
// exactly that many zeros, so stream time (samples delivered since the epoch's first sample)
// stays locked to the sender's first_sample. Sample 0 of an epoch is the first_sample of the
// packet that opened it (START, or a gap), or 0 for a stream that appears without START within
// max_gap_s of its start (the missing start becomes silence); a stream joined later begins at its
// first packet.
//
// Results (behave_udp_ingest_packets_total{result}), each datagram counted once:
//   ok              accepted (END-only packets included)
//   bad_length      shorter than 32 bytes, length ≠ 32 + sample_count·channels·bytes, or
//                   sample_count 0 without END
//   bad_magic, bad_version, bad_format, bad_channels, bad_flags, bad_stream_id, bad_rate,
//   bad_reserved    the header field of that name (parse_udp_audio's first error)
//   bad_first_sample first_sample ≥ 2^62 (no real stream gets there; keeps index arithmetic exact)
//   changed_params  format, channels or sample_rate differ from the open stream's (no START)
//   nonfinite       an f32 sample is NaN or ±Inf
//   late            wholly before `next` (already delivered or concealed), or a straggler of a
//                   stream closed by END less than idle_s ago
//   duplicate       a seq already received in this epoch, or data overlapping a buffered packet
//   too_many_streams a new stream_id while max_streams streams are open
// Dropped packets are concealed like loss. They do not count as activity for idle_s.
//
// Stream lifecycle (on_end reasons of protocols.md §2.2):
//   START on an open stream       → on_end("stop"), a new epoch starting at that packet;
//   first_sample beyond next + max_gap_s·rate → on_end("gap"), a new epoch at that packet
//                                   (backward jumps are `late`: a sender that restarts without
//                                   START is dropped until idle_s ends its old stream);
//   END                           → holes up to the END packet's end are waited for (jitter_ms)
//                                   and concealed, then on_end("stop");
//   idle_s without an accepted packet → on_end("idle");  stop() → on_end("shutdown").
// Before each on_end the buffered packets are delivered (holes between them concealed).
// Epochs count per stream_id from 1 for the process lifetime (the last 256 closed ids are
// remembered; an id forgotten since restarts at 1).
//
// Conversion: s16 q/32767 (as features/src/audio.cpp), f32 as is, channels averaged.
//
// Memory is bounded: at most max_streams streams, each buffering less than max_gap_s of audio.
//
// Thread safety: UdpIngestEngine is single-threaded (no locks; stats() excepted, which is safe
// from any thread). UdpIngest runs the engine on a strand of the caller's io_context: the callbacks
// are called on that strand, must be quick (copy into the stream's ring) and must not call back
// into UdpIngest. stats(), port() and stop() are safe from any thread. After stop() has run no
// callback is called; destroy it once stop() has run (on the io thread, or after the io_context
// stopped) if the callbacks reference objects about to die.
#pragma once

#include <array>
#include <boost/asio/io_context.hpp>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "behave/net/udp_audio.hpp"

namespace spdlog {
class logger;
}

namespace behave::net {

struct UdpIngestConfig {
  bool enabled = false;                 // udp_in.enabled (the daemon's switch)
  std::string bind = "127.0.0.1:8767";  // udp_in.bind; port 0 picks a free port (tests)
  int jitter_ms = 40;                   // udp_in.jitter_ms
  double max_gap_s = 1.0;               // udp_in.max_gap_s
  double idle_s = 2.0;                  // udp_in.idle_s
  std::size_t max_streams = 8;          // udp_in.max_streams
  bool operator==(const UdpIngestConfig&) const = default;
};

// "" when valid, else key, value and range, e.g. "udp_in.jitter_ms = 5000: must be 0-1000".
// bind must be an IP literal host:port (port 0 allowed).
[[nodiscard]] std::string validate(const UdpIngestConfig& c);

enum class UdpIngestResult : std::size_t {
  ok,
  bad_length,
  bad_magic,
  bad_version,
  bad_format,
  bad_channels,
  bad_flags,
  bad_stream_id,
  bad_rate,
  bad_reserved,
  bad_first_sample,
  changed_params,
  nonfinite,
  late,
  duplicate,
  too_many_streams,
};
inline constexpr std::size_t kNumUdpIngestResults = 16;
std::string_view result_name(UdpIngestResult r);
// Maps a parse_udp_audio() error message to its bad_* result.
UdpIngestResult classify_parse_error(const std::string& error);

struct UdpIngestCallbacks {
  std::function<void(const std::string& stream, std::uint64_t epoch, std::uint32_t sample_rate)> on_start;
  std::function<void(const std::string& stream, const float* mono, std::size_t n)> on_audio;
  std::function<void(const std::string& stream, const std::string& reason)> on_end;
};

struct UdpIngestStats {
  std::array<std::uint64_t, kNumUdpIngestResults> packets{};  // indexed by UdpIngestResult
  std::uint64_t concealed_samples = 0;  // zeros inserted for holes and missing starts
  std::uint64_t streams_started = 0;    // epochs opened
  std::uint64_t open_streams = 0;
  std::uint64_t operator[](UdpIngestResult r) const { return packets[static_cast<std::size_t>(r)]; }
};

// The socket-free state machine, time passed in (tests, fuzzing, UdpIngest).
class UdpIngestEngine {
 public:
  using Clock = std::chrono::steady_clock;
  // Throws std::invalid_argument if validate(cfg) fails.
  // `log` (default: a logger without sinks, "net.udp_in") gets rate-limited warnings per result.
  UdpIngestEngine(const UdpIngestConfig& cfg, UdpIngestCallbacks cb, std::shared_ptr<spdlog::logger> log = nullptr);
  ~UdpIngestEngine();
  UdpIngestEngine(const UdpIngestEngine&) = delete;
  UdpIngestEngine& operator=(const UdpIngestEngine&) = delete;

  // One datagram; `from` names the peer in log messages. Returns what happened to it.
  UdpIngestResult on_datagram(const std::uint8_t* data, std::size_t size, Clock::time_point now,
                              std::string_view from = {});
  // Conceals holes whose jitter delay has passed, finishes ENDed streams, ends idle ones.
  void service(Clock::time_point now);
  // When service() next has work to do; Clock::time_point::max() if never.
  Clock::time_point next_deadline() const;
  // Delivers what is buffered and ends every open stream with `reason`.
  void end_all(const std::string& reason);

  UdpIngestStats stats() const;  // any thread

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class UdpIngest {
 public:
  // Binds cfg.bind at once (throws std::runtime_error naming udp_in.bind on failure,
  // std::invalid_argument on a bad config) and starts receiving on `io`, which the caller runs.
  UdpIngest(boost::asio::io_context& io, const UdpIngestConfig& cfg, UdpIngestCallbacks cb,
            std::shared_ptr<spdlog::logger> log = nullptr);
  ~UdpIngest();  // stop()
  UdpIngest(const UdpIngest&) = delete;
  UdpIngest& operator=(const UdpIngest&) = delete;

  std::uint16_t port() const;  // the bound port
  // The socket's receive buffer: what it should hold (udp_in.max_streams streams of 50 datagrams/s
  // for max(udp_in.jitter_ms, 100 ms), at the kernel's 2 KiB accounting per datagram), and what
  // the kernel gave (SO_RCVBUFFORCE when the process may, else SO_RCVBUF up to
  // net.core.rmem_max; logged at start, with a warning when short).
  std::size_t receive_buffer_wanted() const;
  std::size_t receive_buffer_bytes() const;
  // Datagrams the kernel dropped because the buffer was full (SO_MEMINFO), since the bind.
  std::uint64_t kernel_drops() const;
  // Ends open streams ("shutdown") and closes the socket, on the strand. Idempotent.
  void stop();
  UdpIngestStats stats() const;

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

}  // namespace behave::net
