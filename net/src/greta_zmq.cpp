#include "behave/net/greta_zmq.hpp"

#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <spdlog/logger.h>
#include <stdexcept>
#include <thread>
#include <zmq.hpp>

#include "behave/net/udp_frames.hpp"  // RateLimitedLog
#include "behave/net/bind_error.hpp"
#include "behave/net/net_schema.hpp"
#include "paced_sender.hpp"

namespace behave::net {

std::string validate(const GretaZmqConfig& c) {
  if (std::string e = schema_error(greta_zmq_schema(), c); !e.empty()) return e;
  if (c.sndhwm < 1 || c.sndhwm > 100000)
    return "greta.zmq.sndhwm = " + std::to_string(c.sndhwm) + ": must be 1-100000";
  if (!(c.idle_after_s >= 0 && c.idle_after_s <= 10))
    return "greta.zmq.idle_after_s = " + std::to_string(c.idle_after_s) + ": must be 0-10";
  if (!(c.neutral_fps >= 1 && c.neutral_fps <= 240))
    return "greta.zmq.neutral_fps = " + std::to_string(c.neutral_fps) + ": must be 1-240";
  if (c.queue_frames < 1 || c.queue_frames > 4096)
    return "greta.zmq.queue_frames = " + std::to_string(c.queue_frames) + ": must be 1-4096";
  return {};
}

std::string greta_data_line(std::uint64_t frame, const std::array<float, core::kNumOutputs>& v,
                            const GretaZmqConfig& c) {
  if (!c.invert_gaze_y) return core::greta_zmq_data(frame, v, c.au_c == GretaAuC::threshold);
  auto w = v;
  for (std::size_t i : {std::size_t(1), std::size_t(4), std::size_t(7)}) w[i] = -w[i];  // gaze_0_y, gaze_1_y, gaze_angle_y
  return core::greta_zmq_data(frame, w, c.au_c == GretaAuC::threshold);
}

struct GretaZmqPublisher::Impl {
  Impl(const GretaZmqConfig& c, std::shared_ptr<spdlog::logger> l) : cfg(c), log(std::move(l)), ctx(1), sock(ctx, zmq::socket_type::xpub) {}

  GretaZmqConfig cfg;
  std::shared_ptr<spdlog::logger> log;
  zmq::context_t ctx;
  zmq::socket_t sock;
  std::string bound;
  const std::string header = core::greta_zmq_header();

  std::uint64_t frame = 0;  // sender thread only
  std::atomic<std::uint64_t> headers{0}, data{0}, neutral{0}, send_failed{0}, bad_frames{0}, last_frame{0};
  std::uint64_t subscriptions = 0;  // sender thread only
  RateLimitedLog send_log, frame_log;
  std::unique_ptr<PacedSender> sender;  // the last member: started last, destroyed first

  // XPUB queues a message for each subscription and unsubscription (the first and the last of a
  // topic): read them, or they pile up with every subscriber that comes and goes.
  void drain_subscriptions() {
    try {
      zmq::message_t m;
      while (sock.recv(m, zmq::recv_flags::dontwait)) ++subscriptions;
    } catch (const zmq::error_t&) {
    }
  }
  void send(const std::string& s) {
    drain_subscriptions();
    try {
      if (!sock.send(zmq::buffer(s), zmq::send_flags::dontwait)) {
        ++send_failed;
        if (auto msg = send_log.pass("greta.zmq: send would block, message dropped")) log->warn(*msg);
      }
    } catch (const zmq::error_t& e) {
      ++send_failed;
      if (auto msg = send_log.pass(std::string("greta.zmq: send failed: ") + e.what())) log->warn(*msg);
    }
  }
  void send_header() {
    send(header);
    ++headers;
  }
  // Returns false (counted, logged) on a non-finite frame.
  bool send_data(const std::array<float, core::kNumOutputs>& v, bool is_neutral) {
    std::string line;
    try {
      line = greta_data_line(frame + 1, v, cfg);
    } catch (const std::invalid_argument& e) {
      ++bad_frames;
      if (auto msg = frame_log.pass(std::string("greta.zmq: frame not sent: ") + e.what())) log->error(*msg);
      return false;
    }
    ++frame;
    send(line);
    ++(is_neutral ? neutral : data);
    last_frame = frame;
    return true;
  }
};

GretaZmqPublisher::GretaZmqPublisher(const GretaZmqConfig& cfg, std::shared_ptr<spdlog::logger> log) {
  if (std::string e = validate(cfg); !e.empty()) throw std::invalid_argument(e);
  if (!log) log = std::make_shared<spdlog::logger>("net.greta", spdlog::sinks_init_list{});
  impl_ = std::make_unique<Impl>(cfg, std::move(log));
  auto& im = *impl_;
  try {
    im.sock.set(zmq::sockopt::sndhwm, cfg.sndhwm);
    im.sock.set(zmq::sockopt::linger, 0);
    // Every subscriber's first message is the HEADER: libzmq writes it into the new connection
    // before anything published (Greta's reader warns for every DATA line before a HEADER).
    im.sock.set(zmq::sockopt::xpub_welcome_msg, im.header);
    im.sock.bind(cfg.endpoint);
    im.bound = im.sock.get(zmq::sockopt::last_endpoint);
  } catch (const zmq::error_t& e) {
    throw BindError("greta.zmq.endpoint = \"" + cfg.endpoint + "\": cannot bind: " + e.what());
  }
  im.send_header();
  PacedSender::Config pc;
  pc.queue_frames = static_cast<std::size_t>(cfg.queue_frames);
  pc.idle_after_s = cfg.idle_after_s;
  pc.neutral_period_s = 1.0 / cfg.neutral_fps;
  pc.task_period_s = cfg.header_interval_s;  // the first header went out above
  im.sender = std::make_unique<PacedSender>(
      pc, [&im](const PacedSender::Values& v, bool is_neutral) { im.send_data(v, is_neutral); }, [&im] { im.send_header(); });
}

GretaZmqPublisher::~GretaZmqPublisher() { stop(); }

const std::string& GretaZmqPublisher::endpoint() const { return impl_->bound; }

void GretaZmqPublisher::push(const core::BehaviourFrame& f) { impl_->sender->push(f.v); }

void GretaZmqPublisher::stop() {
  if (!impl_ || !impl_->sender) return;
  impl_->sender->stop();
  impl_->sock.close();  // after the join: the sender thread was its only user
}

GretaZmqCounters GretaZmqPublisher::counters() const {
  const auto& im = *impl_;
  return {im.headers.load(),       im.data.load(),       im.neutral.load(),   im.send_failed.load(),
          im.sender->dropped(), im.bad_frames.load(), im.last_frame.load()};
}

}  // namespace behave::net
