// Greta "OpenFace2 Output Stream Reader" publisher over ZeroMQ (protocols.md §4.1): an XPUB socket
// (a PUB to its subscribers) bound on greta.zmq.endpoint, single-part strings from
// core::greta_zmq_header() and core::greta_zmq_data(): HEADER as each subscriber's first message
// (ZMQ_XPUB_WELCOME_MSG), at bind and every header_interval_s, DATA per source frame with
// the publisher's own frame counter (from 1, never reset, timestamp (frame − 1)/30), and neutral
// frames (core::neutral_values()) at 30 fps once no source frame came for idle_after_s (67 ms).
//
// Threading: the publisher owns one thread, which owns the socket (bound in the constructor, then
// handed over; thread start is the memory barrier ZeroMQ asks for). push() may be called from any
// thread and never waits for I/O: it appends to a small queue under a mutex held for a push_back
// and notifies the thread, which sends at once. When the queue is full (queue_frames) the oldest
// frame is dropped and counted. Sends use ZMQ_DONTWAIT; PUB drops at SNDHWM (32) by itself.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "behave/core/formats.hpp"

namespace spdlog {
class logger;
}

namespace behave::net {

enum class GretaAuC { ones, threshold };  // greta.zmq.au_c: all 1, or 1 iff AU_r ≥ 1.0

struct GretaZmqConfig {
  bool enabled = true;                            // greta.zmq.enabled (the daemon's switch)
  std::string endpoint = "tcp://127.0.0.1:5000";  // greta.zmq.endpoint ("tcp://127.0.0.1:*" in tests)
  double header_interval_s = 1.0;                 // greta.zmq.header_interval_s
  GretaAuC au_c = GretaAuC::ones;                 // greta.zmq.au_c
  bool invert_gaze_y = false;                     // greta.zmq.invert_gaze_y
  int sndhwm = 32;
  double idle_after_s = 0.067;  // neutral frames start this long after the last source frame
  double neutral_fps = 30;
  std::size_t queue_frames = 64;
  bool operator==(const GretaZmqConfig&) const = default;
};

// "" when valid, else key, value and rule.
[[nodiscard]] std::string validate(const GretaZmqConfig& c);

// The DATA string for publisher frame `frame` (from 1) with the options applied
// (invert_gaze_y negates gaze_0_y, gaze_1_y, gaze_angle_y). Throws std::invalid_argument on a
// non-finite value (core::greta_zmq_data).
std::string greta_data_line(std::uint64_t frame, const std::array<float, core::kNumOutputs>& v,
                            const GretaZmqConfig& c);

struct GretaZmqCounters {
  std::uint64_t headers = 0;        // HEADER messages sent
  std::uint64_t data = 0;           // DATA from source frames
  std::uint64_t neutral = 0;        // DATA from neutral frames
  std::uint64_t send_failed = 0;    // zmq_send errors (EAGAIN included)
  std::uint64_t queue_dropped = 0;  // frames dropped because the queue was full
  std::uint64_t bad_frames = 0;     // non-finite frames, not sent
  std::uint64_t last_frame = 0;     // the last DATA frame number
};

class GretaZmqPublisher {
 public:
  // Validates `cfg` (std::invalid_argument), binds (std::runtime_error naming greta.zmq.endpoint),
  // sends the first HEADER and starts the thread. `log` (default: a logger without sinks,
  // "net.greta") gets rate-limited warnings.
  explicit GretaZmqPublisher(const GretaZmqConfig& cfg, std::shared_ptr<spdlog::logger> log = nullptr);
  ~GretaZmqPublisher();  // stop()
  GretaZmqPublisher(const GretaZmqPublisher&) = delete;
  GretaZmqPublisher& operator=(const GretaZmqPublisher&) = delete;

  // The bound endpoint (ZMQ_LAST_ENDPOINT), e.g. "tcp://127.0.0.1:40123".
  const std::string& endpoint() const;
  // Queues one source frame (its values; seq is not used). Any thread, never blocks on I/O.
  void push(const core::BehaviourFrame& f);
  // Stops and joins the thread, closes the socket (linger 0). Idempotent; not from the callback.
  void stop();
  GretaZmqCounters counters() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace behave::net
