#include "behave/net/greta_asap.hpp"

#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <mutex>
#include <thread>

#include <spdlog/sinks/null_sink.h>
#include <spdlog/spdlog.h>

#include "behave/core/formats.hpp"
#include "behave/net/addresses.hpp"

namespace behave::net {

namespace {
using Clock = std::chrono::steady_clock;

// A connected TCP socket to host:port within timeout_ms, or -1 (errno-style reason in `why`).
int connect_to(const std::string& host, int port, int timeout_ms, std::string& why) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  if (const int e = ::getaddrinfo(host.c_str(), std::to_string(port).c_str(), &hints, &res); e != 0) {
    why = ::gai_strerror(e);
    return -1;
  }
  int fd = -1;
  for (addrinfo* a = res; a && fd < 0; a = a->ai_next) {
    fd = ::socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, a->ai_protocol);
    if (fd < 0) continue;
    int rc = ::connect(fd, a->ai_addr, a->ai_addrlen);
    if (rc != 0 && errno == EINPROGRESS) {
      pollfd p{fd, POLLOUT, 0};
      rc = ::poll(&p, 1, timeout_ms) == 1 ? 0 : -1;
      int err = rc == 0 ? 0 : ETIMEDOUT;
      socklen_t len = sizeof err;
      if (rc == 0) ::getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len);
      if (err != 0) {
        errno = err;
        rc = -1;
      }
    }
    if (rc != 0) {
      why = std::strerror(errno);
      ::close(fd);
      fd = -1;
    }
  }
  ::freeaddrinfo(res);
  return fd;
}
}  // namespace

std::string validate(const GretaAsapConfig& c) {
  if (const std::string e = check_target(c.connect); !e.empty()) return "greta.asap.connect = \"" + c.connect + "\": " + e;
  if (!(c.retry_s >= 0.1 && c.retry_s <= 600)) return "greta.asap.retry_s = " + std::to_string(c.retry_s) + ": must be 0.1 to 600";
  if (c.queue_lines < 1 || c.queue_lines > 10000)
    return "greta.asap.queue_lines = " + std::to_string(c.queue_lines) + ": must be 1-10000";
  return {};
}

std::string asap_line(const std::string& row) {
  const auto comma = row.find(',');
  return "0.000" + (comma == std::string::npos ? std::string(",") : row.substr(comma)) + "\n";
}

struct GretaAsapClient::Impl {
  GretaAsapConfig cfg;
  std::shared_ptr<spdlog::logger> log;
  std::string host;
  int port = 0;
  mutable std::mutex mu;
  std::condition_variable cv;
  std::deque<std::string> lines;
  core::GretaCsvWriter rows;
  std::string buf;
  bool quit = false;
  GretaAsapCounters counters;
  std::thread thread;

  void run() {
    int fd = -1;
    auto next_try = Clock::now();
    std::string last_error;
    for (;;) {
      if (fd < 0) {
        {
          std::unique_lock<std::mutex> l(mu);
          cv.wait_until(l, next_try, [&] { return quit; });
          if (quit) break;
          // Lines queued while disconnected are stale by now.
          counters.dropped += lines.size();
          lines.clear();
        }
        std::string why;
        fd = connect_to(host, port, 1000, why);
        if (fd < 0) {
          if (why != last_error) log->warn("greta.asap: cannot connect to {}: {}; retrying every {} s", cfg.connect, why, cfg.retry_s);
          last_error = why;
          next_try = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(cfg.retry_s));
          continue;
        }
        log->info("greta.asap: connected to {}", cfg.connect);
        last_error.clear();
        std::lock_guard<std::mutex> l(mu);
        ++counters.connects;
        counters.connected = true;
      }
      std::string line;
      {
        std::unique_lock<std::mutex> l(mu);
        cv.wait_for(l, std::chrono::milliseconds(200), [&] { return quit || !lines.empty(); });
        if (quit) break;
        if (lines.empty()) {
          // Idle: notice a peer that closed (a read of 0 bytes), so the next line is not lost.
          pollfd p{fd, POLLIN, 0};
          char b[256];
          if (::poll(&p, 1, 0) == 1 && ::recv(fd, b, sizeof b, MSG_DONTWAIT) == 0) {
            counters.connected = false;
            l.unlock();
            log->warn("greta.asap: {} closed the connection; reconnecting", cfg.connect);
            ::close(fd);
            fd = -1;
            next_try = Clock::now();
          }
          continue;
        }
        line = std::move(lines.front());
        lines.pop_front();
      }
      std::size_t off = 0;
      bool ok = true;
      while (off < line.size() && ok) {
        pollfd p{fd, POLLOUT, 0};
        if (::poll(&p, 1, 1000) != 1) {
          ok = false;
          break;
        }
        const ssize_t n = ::send(fd, line.data() + off, line.size() - off, MSG_NOSIGNAL | MSG_DONTWAIT);
        if (n > 0) off += static_cast<std::size_t>(n);
        else if (n < 0 && errno != EAGAIN && errno != EINTR) ok = false;
      }
      std::lock_guard<std::mutex> l(mu);
      if (ok) {
        ++counters.lines;
      } else {
        ++counters.dropped;
        counters.connected = false;
        log->warn("greta.asap: sending to {} failed; reconnecting", cfg.connect);
        ::close(fd);
        fd = -1;
        next_try = Clock::now();
      }
    }
    if (fd >= 0) ::close(fd);
  }
};

GretaAsapClient::GretaAsapClient(const GretaAsapConfig& cfg, std::shared_ptr<spdlog::logger> log) : impl_(std::make_unique<Impl>()) {
  if (const std::string e = validate(cfg); !e.empty()) throw std::invalid_argument(e);
  impl_->cfg = cfg;
  impl_->log = log ? std::move(log) : std::make_shared<spdlog::logger>("net.greta_asap", std::make_shared<spdlog::sinks::null_sink_mt>());
  const HostPort hp = split_host_port(cfg.connect);
  impl_->host = hp.host;
  impl_->port = hp.port;
  impl_->thread = std::thread([this] { impl_->run(); });
}

GretaAsapClient::~GretaAsapClient() { stop(); }

void GretaAsapClient::push(const core::BehaviourFrame& f) {
  Impl& m = *impl_;
  std::lock_guard<std::mutex> l(m.mu);
  if (m.quit) return;
  m.buf.clear();
  try {
    m.rows.push(f, m.buf);
  } catch (const std::invalid_argument&) {  // seq went back: a new stream without end_of_stream()
    m.rows = {};
    try {
      m.rows.push(f, m.buf);
    } catch (const std::invalid_argument&) {  // a non-finite value (the pipeline replaces them)
      ++m.counters.dropped;
      return;
    }
  }
  for (std::size_t at = 0; at < m.buf.size();) {
    const std::size_t nl = m.buf.find('\n', at);
    m.lines.push_back(asap_line(m.buf.substr(at, nl - at)));
    at = nl + 1;
    if (m.lines.size() > m.cfg.queue_lines) {
      m.lines.pop_front();
      ++m.counters.dropped;
    }
  }
  m.cv.notify_one();
}

void GretaAsapClient::end_of_stream() {
  std::lock_guard<std::mutex> l(impl_->mu);
  impl_->rows = {};
}

void GretaAsapClient::stop() {
  {
    std::lock_guard<std::mutex> l(impl_->mu);
    if (impl_->quit) return;
    impl_->quit = true;
  }
  impl_->cv.notify_all();
  if (impl_->thread.joinable()) impl_->thread.join();
}

GretaAsapCounters GretaAsapClient::counters() const {
  std::lock_guard<std::mutex> l(impl_->mu);
  return impl_->counters;
}

}  // namespace behave::net
