#include "behave/net/udp_frames.hpp"

#include "behave/net/net_schema.hpp"

#include <atomic>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <chrono>
#include <cmath>
#include <map>
#include <mutex>
#include <spdlog/logger.h>
#include <stdexcept>

namespace behave::net {

namespace asio = boost::asio;
using udp = asio::ip::udp;

std::string parse_host_port(const std::string& s, std::string& host, std::uint16_t& port,
                            bool allow_port_zero) {
  std::string h, p;
  if (!s.empty() && s.front() == '[') {
    const auto close = s.find(']');
    if (close == std::string::npos || close + 1 >= s.size() || s[close + 1] != ':')
      return "expected [ipv6]:port";
    h = s.substr(1, close - 1);
    p = s.substr(close + 2);
  } else {
    const auto colon = s.rfind(':');
    if (colon == std::string::npos) return "expected host:port";
    h = s.substr(0, colon);
    p = s.substr(colon + 1);
    if (h.find(':') != std::string::npos) return "an IPv6 address needs brackets: [addr]:port";
  }
  if (h.empty()) return "empty host, expected host:port";
  const std::string range = allow_port_zero ? "0-65535" : "1-65535";
  if (p.empty() || p.size() > 5) return "port \"" + p + "\": must be " + range;
  unsigned long v = 0;
  for (char c : p) {
    if (c < '0' || c > '9') return "port \"" + p + "\": must be " + range;
    v = v * 10 + static_cast<unsigned long>(c - '0');
  }
  if (v > 65535 || (v == 0 && !allow_port_zero)) return "port " + p + ": must be " + range;
  host = h;
  port = static_cast<std::uint16_t>(v);
  return {};
}

bool valid_stream_id(std::string_view id) {
  if (id.empty() || id.size() > 32) return false;
  for (char c : id) {
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '.' || c == '-';
    if (!ok) return false;
  }
  return true;
}

std::string udp_frame_json(const std::string& stream, std::uint64_t epoch, const core::BehaviourFrame& f,
                           const std::string* frame_json) {
  if (!valid_stream_id(stream))
    throw std::invalid_argument("udp_out: stream id \"" + stream + "\" is not [A-Za-z0-9_.-]{1,32}");
  const std::string j = frame_json ? *frame_json : core::frame_json(f);
  static constexpr std::string_view kPrefix = "{\"type\":\"frame\",";
  if (j.compare(0, kPrefix.size(), kPrefix) != 0)
    throw std::logic_error("udp_out: core::frame_json no longer starts with {\"type\":\"frame\",");
  std::string out;
  out.reserve(j.size() + stream.size() + 40);
  out += kPrefix;
  out += "\"v\":1,\"stream\":\"";
  out += stream;  // validated: nothing to escape
  out += "\",\"epoch\":";
  out += std::to_string(epoch);
  out += ',';
  out.append(j, kPrefix.size(), std::string::npos);
  return out;
}

std::optional<std::string> RateLimitedLog::pass(const std::string& msg) {
  std::lock_guard lk(m_);
  const auto now = std::chrono::steady_clock::now();
  if (have_last_ && now - last_ < period_) {
    ++suppressed_;
    return std::nullopt;
  }
  std::string m = msg;
  if (suppressed_) m += " (" + std::to_string(suppressed_) + " similar suppressed)";
  suppressed_ = 0;
  last_ = now;
  have_last_ = true;
  return m;
}

std::string validate(const UdpFrameSinkConfig& c) {
  if (c.targets.empty()) return "udp_out.targets: empty, expected at least one host:port";
  if (std::string e = schema_error(udp_out_schema(), c); !e.empty()) return e;
  if (!(c.hello_interval_s >= 0.05 && c.hello_interval_s <= 60))
    return "udp_out.hello_interval_s = " + std::to_string(c.hello_interval_s) + ": must be 0.05-60";
  if (!(c.end_interval_s >= 0 && c.end_interval_s <= 1))
    return "udp_out.end_interval_s = " + std::to_string(c.end_interval_s) + ": must be 0-1";
  if (c.end_repeats < 1 || c.end_repeats > 10)
    return "udp_out.end_repeats = " + std::to_string(c.end_repeats) + ": must be 1-10";
  if (c.max_datagram < 256 || c.max_datagram > 65507)
    return "udp_out.max_datagram = " + std::to_string(c.max_datagram) + ": must be 256-65507";
  return {};
}

namespace {

std::chrono::steady_clock::duration seconds_to_duration(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(s));
}

}  // namespace

struct UdpFrameSink::Impl : std::enable_shared_from_this<Impl> {
  using Strand = asio::strand<asio::io_context::executor_type>;
  using Msg = std::shared_ptr<const std::string>;

  Impl(asio::io_context& io, UdpFrameSinkConfig c, std::shared_ptr<spdlog::logger> l)
      : cfg(std::move(c)), log(std::move(l)), strand(asio::make_strand(io)), sock4(strand), sock6(strand) {}

  struct HelloState {
    std::uint64_t epoch = 0;
    Msg json;
    std::shared_ptr<asio::steady_timer> timer;
  };

  UdpFrameSinkConfig cfg;
  std::shared_ptr<spdlog::logger> log;
  Strand strand;
  udp::socket sock4, sock6;
  std::vector<udp::endpoint> endpoints;
  std::map<std::string, HelloState> hellos;  // strand only
  std::vector<std::shared_ptr<asio::steady_timer>> end_timers;  // strand only
  bool stopped = false;                      // strand only
  std::atomic<bool> stop_requested{false};
  std::atomic<std::uint64_t> sent{0}, failed{0}, oversize{0}, refused{0};
  RateLimitedLog send_log{std::chrono::seconds(10)};
  RateLimitedLog input_log{std::chrono::seconds(10)};

  // Checks the size on the caller's thread; false (logged, counted) if too large.
  bool size_ok(const std::string& m, const char* what) {
    if (m.size() <= cfg.max_datagram) return true;
    ++oversize;
    if (auto msg = input_log.pass(std::string("udp_out: ") + what + " of " + std::to_string(m.size()) +
                                  " bytes exceeds max_datagram " + std::to_string(cfg.max_datagram) + ", not sent"))
      log->error(*msg);
    return false;
  }

  void send_now(const std::string& m) {  // strand only
    for (const auto& ep : endpoints) {
      boost::system::error_code ec;
      udp::socket& s = ep.address().is_v6() ? sock6 : sock4;
      s.send_to(asio::buffer(m), ep, 0, ec);
      if (ec) {
        ++failed;
        if (auto msg = send_log.pass("udp_out: send to " + ep.address().to_string() + ":" +
                                     std::to_string(ep.port()) + " failed: " + ec.message()))
          log->warn(*msg);
      } else {
        ++sent;
      }
    }
  }

  void close_sockets() {
    boost::system::error_code ec;
    sock4.close(ec);
    sock6.close(ec);
  }

  void arm_hello(const std::string& stream, const std::shared_ptr<asio::steady_timer>& t) {
    t->expires_after(seconds_to_duration(cfg.hello_interval_s));
    std::weak_ptr<asio::steady_timer> wt = t;
    t->async_wait([self = shared_from_this(), stream, wt](const boost::system::error_code& ec) {
      if (ec || self->stopped) return;
      auto it = self->hellos.find(stream);
      auto timer = wt.lock();
      if (it == self->hellos.end() || !timer || it->second.timer != timer) return;  // replaced or ended
      self->send_now(*it->second.json);
      self->arm_hello(stream, timer);
    });
  }

  // End repeats already under way finish after stop(); the sockets close after the last one.
  void send_end(Msg m, int remaining, std::shared_ptr<asio::steady_timer> t) {  // strand only
    send_now(*m);
    if (remaining <= 1) {
      std::erase(end_timers, t);
      if (stopped && end_timers.empty()) close_sockets();
      return;
    }
    t->expires_after(seconds_to_duration(cfg.end_interval_s));
    t->async_wait([self = shared_from_this(), m, remaining, t](const boost::system::error_code& ec) {
      if (ec) return;
      self->send_end(m, remaining - 1, t);
    });
  }
};

UdpFrameSink::UdpFrameSink(asio::io_context& io, const UdpFrameSinkConfig& cfg, std::shared_ptr<spdlog::logger> log) {
  if (const std::string e = validate(cfg); !e.empty()) throw std::invalid_argument(e);
  if (!log) log = std::make_shared<spdlog::logger>("net.udp_out", spdlog::sinks_init_list{});
  impl_ = std::make_shared<Impl>(io, cfg, std::move(log));
  udp::resolver resolver(io);
  bool v4 = false, v6 = false;
  for (std::size_t i = 0; i < cfg.targets.size(); ++i) {
    std::string host;
    std::uint16_t port = 0;
    (void)parse_host_port(cfg.targets[i], host, port);  // validated above
    boost::system::error_code ec;
    const auto res = resolver.resolve(host, std::to_string(port), udp::resolver::numeric_service, ec);
    if (ec || res.empty())
      throw std::invalid_argument("udp_out.targets[" + std::to_string(i) + "] = \"" + cfg.targets[i] +
                                  "\": cannot resolve host: " + (ec ? ec.message() : "no address"));
    const udp::endpoint ep = *res.begin();  // the first address only: one datagram per target
    (ep.address().is_v6() ? v6 : v4) = true;
    impl_->endpoints.push_back(ep);
  }
  auto open = [&](udp::socket& s, udp proto) {
    boost::system::error_code ec;
    s.open(proto, ec);
    if (!ec) s.non_blocking(true, ec);
    if (ec) throw std::runtime_error("udp_out: cannot open a UDP socket: " + ec.message());
  };
  if (v4) open(impl_->sock4, udp::v4());
  if (v6) open(impl_->sock6, udp::v6());
}

UdpFrameSink::~UdpFrameSink() { stop(); }

void UdpFrameSink::hello(const std::string& stream, std::uint64_t epoch, std::string hello_json) {
  auto& im = *impl_;
  if (im.stop_requested) return;
  if (!valid_stream_id(stream)) {
    ++im.refused;
    if (auto msg = im.input_log.pass("udp_out: hello for bad stream id \"" + stream + "\" refused"))
      im.log->error(*msg);
    return;
  }
  if (!im.size_ok(hello_json, "hello")) return;
  auto m = std::make_shared<const std::string>(std::move(hello_json));
  asio::post(im.strand, [self = impl_, stream, epoch, m] {
    if (self->stopped) return;
    auto& h = self->hellos[stream];
    if (h.timer) h.timer->cancel();
    h.epoch = epoch;
    h.json = m;
    h.timer = std::make_shared<asio::steady_timer>(self->strand);
    self->send_now(*m);
    self->arm_hello(stream, h.timer);
  });
}

void UdpFrameSink::frame(const std::string& stream, std::uint64_t epoch, const core::BehaviourFrame& f,
                         const std::string* frame_json) {
  auto& im = *impl_;
  if (im.stop_requested) return;
  std::string j;
  try {
    j = udp_frame_json(stream, epoch, f, frame_json);
  } catch (const std::invalid_argument& e) {
    ++im.refused;
    if (auto msg = im.input_log.pass(std::string("udp_out: frame refused: ") + e.what())) im.log->error(*msg);
    return;
  }
  if (!im.size_ok(j, "frame")) return;
  auto m = std::make_shared<const std::string>(std::move(j));
  asio::post(im.strand, [self = impl_, m] {
    if (!self->stopped) self->send_now(*m);
  });
}

void UdpFrameSink::end(const std::string& stream, std::uint64_t epoch, std::string end_json) {
  auto& im = *impl_;
  if (im.stop_requested) return;
  if (!im.size_ok(end_json, "end")) return;
  auto m = std::make_shared<const std::string>(std::move(end_json));
  asio::post(im.strand, [self = impl_, stream, epoch, m] {
    if (self->stopped) return;
    auto it = self->hellos.find(stream);
    if (it != self->hellos.end() && it->second.epoch <= epoch) {
      if (it->second.timer) it->second.timer->cancel();
      self->hellos.erase(it);
    }
    auto t = std::make_shared<asio::steady_timer>(self->strand);
    self->end_timers.push_back(t);
    self->send_end(m, self->cfg.end_repeats, t);
  });
}

void UdpFrameSink::stop() {
  if (!impl_ || impl_->stop_requested.exchange(true)) return;
  asio::post(impl_->strand, [self = impl_] {
    self->stopped = true;
    for (auto& [name, h] : self->hellos)
      if (h.timer) h.timer->cancel();
    self->hellos.clear();
    if (self->end_timers.empty()) self->close_sockets();  // else after the last end repeat
  });
}

UdpFrameSinkCounters UdpFrameSink::counters() const {
  return {impl_->sent.load(), impl_->failed.load(), impl_->oversize.load(), impl_->refused.load()};
}

std::vector<udp::endpoint> UdpFrameSink::targets() const { return impl_->endpoints; }

}  // namespace behave::net
