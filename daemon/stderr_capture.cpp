#include "stderr_capture.hpp"

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <algorithm>
#include <cstdint>
#include <cstring>

// Sanitizer builds: their reports go to the original stderr directly, not into the pipe (a report
// is written just before the process aborts, when the reader can no longer log it).
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define BEHAVE_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define BEHAVE_SANITIZED 1
#endif
#endif
#ifdef BEHAVE_SANITIZED
#include <sanitizer/common_interface_defs.h>
#endif

namespace behave::daemon {

std::unique_ptr<StderrCapture> StderrCapture::open(Options o, std::string& error) {
  if (o.max_lines < 0 || !(o.window_s > 0) || o.max_line == 0) {
    error = "stderr capture: bad options";
    return nullptr;
  }
  int p[2];
  if (::pipe2(p, O_CLOEXEC) != 0) {
    error = std::string("stderr capture: pipe: ") + std::strerror(errno);
    return nullptr;
  }
  std::fflush(stderr);
  const int orig = ::fcntl(2, F_DUPFD_CLOEXEC, 3);
  FILE* f = orig >= 0 ? ::fdopen(orig, "w") : nullptr;
  if (!f || ::dup2(p[1], 2) < 0) {
    error = std::string("stderr capture: dup: ") + std::strerror(errno);
    if (f) std::fclose(f);
    else if (orig >= 0) ::close(orig);
    ::close(p[0]);
    ::close(p[1]);
    return nullptr;
  }
  ::close(p[1]);  // fd 2 is the only write end: putting fd 2 back ends the reader
#ifdef BEHAVE_SANITIZED
  __sanitizer_set_report_fd(reinterpret_cast<void*>(static_cast<std::intptr_t>(orig)));
#endif
  std::setvbuf(stderr, nullptr, _IOLBF, 0);
  return std::unique_ptr<StderrCapture>(new StderrCapture(o, p[0], orig, f));
}

StderrCapture::StderrCapture(Options o, int read_fd, int original_fd, FILE* original)
    : o_(o), read_fd_(read_fd), original_fd_(original_fd), original_(original) {}

void StderrCapture::forward(std::shared_ptr<spdlog::logger> log) {
  if (th_.joinable() || !log) return;
  log_ = std::move(log);
  th_ = std::thread([this] { run(); });
}

StderrCapture::~StderrCapture() {
  std::fflush(stderr);
  ::dup2(original_fd_, 2);  // closes the pipe's write end: the reader reads to its end and stops
  closing_ = true;          // (or after a second, should a copy of the write end live on elsewhere)
  if (!th_.joinable()) {    // never forwarded: what waits in the pipe goes to the original stderr
    log_.reset();
    th_ = std::thread([this] { run(); });
  }
  th_.join();
  ::close(read_fd_);
  // original_ stays open: the log's sink may still write to it (fd 2 is a copy of it again).
}

void StderrCapture::emit(std::string& l) {
  while (!l.empty() && (l.back() == '\r' || l.back() == '\n')) l.pop_back();
  if (l.empty()) return;
  if (l.size() > o_.max_line) {
    const std::size_t n = l.size();
    l.resize(o_.max_line);
    l += "... (" + std::to_string(n) + " bytes)";
  }
  for (char& c : l)
    if (static_cast<unsigned char>(c) < 0x20 && c != '\t') c = '?';
  if (log_) log_->warn("stderr: {}", l);
  else std::fprintf(original_, "%s\n", l.c_str());
}

void StderrCapture::run() {
  using Clock = std::chrono::steady_clock;
  const auto window = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o_.window_s));
  auto window_start = Clock::now();
  std::uint64_t in_window = 0, held = 0;  // lines this window; of them not logged
  const auto end_window = [&](Clock::time_point now) {
    if (held > 0 && log_)
      log_->warn("stderr: {} more line(s) from the libraries in the last {:.0f} s not logged (at most {} per window)", held,
                 o_.window_s, o_.max_lines);
    held = in_window = 0;
    window_start = now;
  };
  const auto take = [&](std::string& l) {
    if (!log_ || in_window < static_cast<std::uint64_t>(o_.max_lines)) emit(l);
    else ++held;
    ++in_window;
  };
  std::string pending;
  char buf[4096];
  Clock::time_point closed_at{};
  for (;;) {
    if (closing_ && closed_at == Clock::time_point{}) closed_at = Clock::now();
    const auto now = Clock::now();
    if (now - window_start >= window) end_window(now);
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(window_start + window - now).count() + 1;
    pollfd pf{read_fd_, POLLIN, 0};
    const int r = ::poll(&pf, 1, static_cast<int>(held > 0 ? std::min<long long>(left, 200) : 200));
    if (r < 0 && errno == EINTR) continue;
    if (r == 0) {  // the window ended (its summary on the next turn), or nothing came for 200 ms
      if (closing_ && Clock::now() - closed_at > std::chrono::seconds(1)) break;
      continue;
    }
    const ssize_t n = r > 0 ? ::read(read_fd_, buf, sizeof buf) : -1;
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;  // end (fd 2 put back) or an error
    pending.append(buf, static_cast<std::size_t>(n));
    std::size_t from = 0;
    for (std::size_t nl; (nl = pending.find('\n', from)) != std::string::npos; from = nl + 1) {
      std::string l = pending.substr(from, nl - from);
      take(l);
    }
    pending.erase(0, from);
    if (pending.size() > o_.max_line) {  // a line without its end yet: it is cut here
      take(pending);
      pending.clear();
    }
  }
  if (!pending.empty()) take(pending);
  end_window(Clock::now());
}

}  // namespace behave::daemon
