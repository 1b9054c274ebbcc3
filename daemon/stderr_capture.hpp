// What the libraries write to standard error (ALSA's "ALSA lib ..." lines, PortAudio's
// "Expression ... failed" lines, libmpg123's frame errors, libzmq's assertions) goes through the
// daemon's log instead of around it: fd 2 becomes a pipe that one thread reads, line by line, into
// spdlog at warning level ("stderr: ..."), rate-limited: at most `max_lines` per `window_s`, then
// one line that counts the rest. The log's own sink writes to the original standard error
// (original()), so nothing loops. A flood (PortAudio's ALSA thread has been seen printing 10^8
// lines in minutes) costs the reader some CPU and the writer its pipe's backpressure, not the disk.
#pragma once

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include <spdlog/logger.h>

namespace behave::daemon {

class StderrCapture {
 public:
  struct Options {
    int max_lines = 20;     // per window, logged as they are
    double window_s = 10;   // beyond max_lines in a window: counted, summarised at its end
    std::size_t max_line = 1000;  // longer lines are cut (the log says how long they were)
  };
  // Moves fd 2 to the pipe. nullptr with `error` if a pipe or a dup cannot be had (the daemon then
  // goes on with stderr as it is). Lines wait in the pipe until forward().
  static std::unique_ptr<StderrCapture> open(Options o, std::string& error);
  // Starts the reader: its lines go to `log` (the daemon's logger, whose sink writes to original()).
  void forward(std::shared_ptr<spdlog::logger> log);
  // Puts fd 2 back and joins the reader, after logging what it still holds.
  ~StderrCapture();
  StderrCapture(const StderrCapture&) = delete;
  StderrCapture& operator=(const StderrCapture&) = delete;

  // The original standard error, for the log's sink.
  FILE* original() const { return original_; }

 private:
  StderrCapture(Options o, int read_fd, int original_fd, FILE* original);
  void run();
  void emit(std::string& l);

  Options o_;
  int read_fd_ = -1, original_fd_ = -1;
  FILE* original_ = nullptr;
  std::shared_ptr<spdlog::logger> log_;
  std::atomic<bool> closing_{false};
  std::thread th_;
};

}  // namespace behave::daemon
