// Greta's ASAP / MODIFF line input (protocols.md §4.3): Greta runs the TCP server and takes one
// client; the daemon connects to greta.asap.connect and sends, per 25 fps row of the stream that
// the push outputs follow, one §4.2 Greta CSV row (32 columns, no header) with the timestamp
// 0.000, so that Greta plays each line at once. A lost or refused connection is retried every
// retry_s; lines that cannot be sent while disconnected are dropped (a stale face is worse than
// none), the newest `queue_lines` are kept while a slow Greta catches up.
// Threading: one thread owns the socket. push() and end_of_stream() may be called from any
// thread and never wait for I/O.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "behave/core/behaviour.hpp"

namespace spdlog {
class logger;
}

namespace behave::net {

struct GretaAsapConfig {
  bool enabled = false;                    // greta.asap.enabled (the daemon's switch)
  std::string connect = "127.0.0.1:4000";  // greta.asap.connect: Greta's server (MODIFF: 5561)
  double retry_s = 2.0;                    // greta.asap.retry_s
  std::size_t queue_lines = 50;            // 2 s at 25 fps
  bool operator==(const GretaAsapConfig&) const = default;
};

// "" when valid, else the key, value and rule.
[[nodiscard]] std::string validate(const GretaAsapConfig& c);

// The line of one 25 fps row: a Greta CSV row (core::GretaCsvWriter) with its timestamp set to
// 0.000, and '\n'.
std::string asap_line(const std::string& greta_csv_row);

struct GretaAsapCounters {
  std::uint64_t connects = 0;       // connections made
  std::uint64_t lines = 0;          // lines sent
  std::uint64_t dropped = 0;        // lines dropped (not connected, or the queue was full)
  bool connected = false;
};

class GretaAsapClient {
 public:
  // Validates (std::invalid_argument) and starts the thread, which connects at once.
  explicit GretaAsapClient(const GretaAsapConfig& cfg, std::shared_ptr<spdlog::logger> log = nullptr);
  ~GretaAsapClient();  // stop()
  GretaAsapClient(const GretaAsapClient&) = delete;
  GretaAsapClient& operator=(const GretaAsapClient&) = delete;

  // The followed stream's next frame (seq increasing within a stream); the 25 fps rows it
  // completes are queued.
  void push(const core::BehaviourFrame& f);
  // The followed stream ended (or the outputs follow another one): the next frame starts anew.
  void end_of_stream();
  void stop();  // idempotent; joins the thread
  GretaAsapCounters counters() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace behave::net
