// HttpServer: the only Boost.Beast translation unit of the server (see http_server.hpp).
//
// Threads and strands. One io_context, run by options.io_threads threads. Every connection's
// socket lives on its own strand (make_strand at accept), so an HttpSession / WsSession touches its
// state only from its strand. The fan-out state (streams, current hellos, who subscribes to what)
// lives in the Hub, touched only on the hub strand. Publishing posts to the hub strand; the hub
// posts each message (a shared_ptr to the one serialised string) to every interested session's
// strand; a session queues it and keeps one write in flight. No mutex guards any of this, so no
// handler call can deadlock with publishing (the only mutex, live_mu, guards stop()'s wait).
#include "behave/net/http_server.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <deque>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <stdexcept>
#include <thread>
#include <unordered_map>

#include <boost/asio/dispatch.hpp>
#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <spdlog/logger.h>

#include "http_util.hpp"
#include "server_context.hpp"

namespace behave::net {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using detail::Clock;
using detail::ClientSlot;
using detail::ServerContext;
using detail::secs;
using detail::tcp;
namespace asio = detail::asio;
namespace fs = detail::fs;

namespace {

enum class MsgKind : std::uint8_t { hello, frame, end };
struct Msg {
  std::shared_ptr<const std::string> text;
  MsgKind kind = MsgKind::frame;
  std::string stream;
};

class WsSession;

}  // namespace

struct HttpServer::Impl {
  Impl(HttpServerOptions o, ServerHandler& h, std::shared_ptr<spdlog::logger> l);
  ~Impl();

  void start();
  void stop();
  void run_io();
  void do_accept();

  // Hub, on the hub strand only.
  void hub_register(const std::weak_ptr<WsSession>& w, std::uint64_t sid, bool ingest, const std::string& target);
  void hub_remove(std::uint64_t sid);
  void hub_add_receiver(std::uint64_t sid, const std::string& id);
  void hub_remove_receiver(std::uint64_t sid, const std::string& id);
  void hub_hello(const std::string& id, std::shared_ptr<const std::string> hello, long long epoch, bool ingest);
  void hub_frame(const std::string& id, const std::shared_ptr<const std::string>& frame);
  void hub_end(const std::string& id, std::shared_ptr<const std::string> end);
  void hub_shutdown();
  Msg hub_hello_msg(const std::string& id);
  void hub_send(std::uint64_t sid, const Msg& m);
  void hub_send_all(const std::vector<std::uint64_t>& sids, const Msg& m);
  void hub_retarget_auto();

  ServerContext ctx;

  std::unique_ptr<asio::io_context> ioc;
  std::optional<asio::strand<asio::io_context::executor_type>> hub;
  std::optional<tcp::acceptor> acceptor;
  std::optional<asio::steady_timer> accept_retry;
  std::optional<asio::executor_work_guard<asio::io_context::executor_type>> work;
  std::vector<std::thread> threads;

  std::atomic<bool> start_called{false}, running{false}, stopped{false};
  std::atomic<std::uint16_t> bound_port{0};

  struct HubStream {
    std::shared_ptr<const std::string> hello;
    long long epoch = -1;
  };
  struct Hub {
    std::unordered_map<std::uint64_t, std::weak_ptr<WsSession>> sessions;
    std::unordered_map<std::string, std::vector<std::uint64_t>> subs;  // explicit ?stream=<id>
    std::vector<std::uint64_t> auto_subs;
    std::unordered_map<std::string, std::vector<std::uint64_t>> recv;  // ingest sessions, own stream
    std::unordered_map<std::string, HubStream> streams;               // active streams
    std::vector<std::string> ingest_order;                             // active ingest ids, by start
    std::string auto_target = "mic";
    bool shutting_down = false;
  } hs;
};

namespace {

// ---------------------------------------------------------------- WebSocket session

class WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  enum class Kind { frames, ingest };

  WsSession(HttpServer::Impl& srv, beast::tcp_stream&& stream, ClientSlot slot, Kind kind, std::string target,
            std::string remote)
      : srv_(srv),
        ws_(std::move(stream)),
        ex_(ws_.get_executor()),
        tick_timer_(ex_),
        poll_timer_(ex_),
        kind_(kind),
        target_(std::move(target)),
        id_(srv.ctx.next_session.fetch_add(1)),
        remote_(std::move(remote)),
        slot_(std::move(slot)) {}

  ~WsSession() {
    if (stream_open_) {  // only when the io_context is destroyed with the session still open
      srv_.ctx.open_ingest_streams.fetch_sub(1);
      try {
        srv_.ctx.handler.ingest_stop(id_, srv_.ctx.stopping ? "shutdown" : "disconnect");
      } catch (const std::exception& e) {
        srv_.ctx.log->error("ws {}: ingest_stop threw: {}", id_, e.what());
      }
    }
  }

  const asio::any_io_executor& executor() const { return ex_; }
  std::uint64_t id() const { return id_; }

  void run(http::request<http::string_body>&& req) {
    req_ = std::move(req);
    beast::get_lowest_layer(ws_).expires_never();
    websocket::stream_base::timeout t{};
    t.handshake_timeout = secs(srv_.ctx.opt.handshake_timeout_s);
    t.idle_timeout = websocket::stream_base::none();
    t.keep_alive_pings = false;
    ws_.set_option(t);
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "behaved"); }));
    ws_.read_message_max(0);  // sizes are enforced per read_some below (protocols.md §2.1)
    ws_.auto_fragment(false);
    ws_.control_callback([this](websocket::frame_type, beast::string_view) { last_rx_ = Clock::now(); });
    ws_.async_accept(req_, beast::bind_front_handler(&WsSession::on_accept, shared_from_this()));
  }

  // From the hub (posted to this strand).
  void deliver(const Msg& m) {
    if (finished_ || close_queued_) return;
    if (kind_ == Kind::ingest) {
      const auto it = recv_ids_.find(m.stream);
      if (it == recv_ids_.end()) return;
      if (m.kind == MsgKind::frame && !it->second) return;  // frames:false
      if (m.kind == MsgKind::end && !(stream_open_ && st_.stream_id == m.stream)) {
        recv_ids_.erase(it);
        asio::post(*srv_.hub, [impl = &srv_, sid = id_, s = m.stream] { impl->hub_remove_receiver(sid, s); });
      }
    }
    enqueue(Item{m.text, m.kind == MsgKind::frame, 0});
  }

  // stop(): flush what is queued, then error shutdown and close 1001 (bounded by shutdown_grace_s).
  void shutdown() {
    if (finished_) return;
    const auto deadline = Clock::now() + secs(srv_.ctx.opt.shutdown_grace_s);
    force_deadline_ = std::min(force_deadline_, deadline);
    if (!accepted_) return;  // on_accept will see `stopping`
    end_stream("shutdown");
    if (!close_queued_) send_error("shutdown", "the daemon is stopping", 1001, false);
  }

 private:
  struct Item {
    std::shared_ptr<const std::string> text;  // null: close only
    bool is_frame = false;
    int close_code = 0;  // after writing `text`, close with this code
  };

  void on_accept(beast::error_code ec) {
    if (ec) {
      srv_.ctx.log->debug("ws {} {}: handshake failed: {}", id_, remote_, ec.message());
      return;
    }
    accepted_ = true;
    const auto now = Clock::now();
    last_rx_ = last_audio_ = no_stream_since_ = now;
    next_ping_ = now + secs(srv_.ctx.opt.ping_interval_s);
    srv_.ctx.log->info("ws {} {}: {} connected{}", id_, remote_, kind_ == Kind::ingest ? "/v1/ingest" : "/v1/frames",
                   kind_ == Kind::frames ? " (stream " + target_ + ")" : std::string());
    asio::post(*srv_.hub, [impl = &srv_, w = weak_from_this(), sid = id_, ing = kind_ == Kind::ingest, t = target_] {
      impl->hub_register(w, sid, ing, t);
    });
    arm_tick();
    if (srv_.ctx.stopping) shutdown();
    do_read();
  }

  // ---- housekeeping: pings, dead peers, idle streams, sockets without stream, forced close
  void arm_tick() {
    tick_timer_.expires_after(srv_.ctx.tick);
    tick_timer_.async_wait(beast::bind_front_handler(&WsSession::on_tick, shared_from_this()));
  }

  void on_tick(beast::error_code ec) {
    if (ec || finished_) return;
    const auto now = Clock::now();
    const auto& o = srv_.ctx.opt;
    if (now >= force_deadline_) {
      force_close("did not close in time");
      return;
    }
    if (paused_) last_rx_ = now;  // we are not reading: the peer's pongs cannot be seen
    if (now - last_rx_ > secs(o.dead_after_s)) {
      force_close("silent for ws.dead_after_s");
      return;
    }
    if (!close_queued_ && !closing_ && !ping_inflight_ && now >= next_ping_) {
      ping_inflight_ = true;
      next_ping_ = now + secs(o.ping_interval_s);
      ws_.async_ping({}, [self = shared_from_this()](beast::error_code) { self->ping_inflight_ = false; });
    }
    if (kind_ == Kind::ingest && !close_queued_) {
      if (stream_open_ && !paused_ && now - last_audio_ > secs(o.ingest_idle_s)) {
        srv_.ctx.log->info("ws {}: stream {} idle for ws.ingest_idle_s, ending it", id_, st_.stream_id);
        end_stream("idle");
      } else if (!stream_open_ && now - no_stream_since_ > secs(o.no_stream_close_s)) {
        srv_.ctx.log->info("ws {}: no stream for ws.no_stream_close_s, closing", id_);
        enqueue(Item{nullptr, false, static_cast<int>(websocket::close_code::normal)});
      }
    }
    if (!finished_) arm_tick();
  }

  // ---- reading
  void do_read() {
    if (finished_ || reading_ || paused_ || close_queued_ || closing_) return;
    reading_ = true;
    ws_.async_read_some(rbuf_, kReadChunk, beast::bind_front_handler(&WsSession::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    reading_ = false;
    if (finished_) return;
    if (ec) {
      if (ec == websocket::error::closed) {
        const auto& r = ws_.reason();
        finish("closed by peer (" + std::to_string(r.code) + ")");
      } else {
        if (ec != asio::error::operation_aborted) srv_.ctx.log->debug("ws {}: read: {}", id_, ec.message());
        finish("read: " + ec.message());
        beast::get_lowest_layer(ws_).close();
      }
      return;
    }
    last_rx_ = Clock::now();
    const bool text = ws_.got_text();
    const std::size_t limit = text ? srv_.ctx.opt.max_text_bytes : srv_.ctx.opt.max_message_bytes;
    if (rbuf_.size() > limit) {
      srv_.ctx.too_large.fetch_add(1);
      srv_.ctx.log->info("ws {} {}: {} message over {} bytes, closing", id_, remote_, text ? "text" : "binary", limit);
      send_error("message_too_large",
                 std::string(text ? "text" : "binary") + " message over " + std::to_string(limit) + " bytes (ws." +
                     (text ? "max_text_bytes" : "max_message_bytes") + ")",
                 static_cast<int>(websocket::close_code::too_big));
      rbuf_.clear();
      return;
    }
    if (!ws_.is_message_done()) {
      do_read();
      return;
    }
    if (!close_queued_) {
      const auto* p = static_cast<const std::uint8_t*>(rbuf_.data().data());
      const std::size_t n = rbuf_.size();
      if (kind_ == Kind::frames)
        send_error("unexpected_message", "subscribers do not send data");
      else if (text)
        handle_text(std::string_view(reinterpret_cast<const char*>(p), n));
      else
        handle_binary(p, n);
    }
    rbuf_.clear();
    do_read();
  }

  void handle_text(std::string_view s) {
    const auto m = detail::parse_ingest_text(s, id_);
    switch (m.kind) {
      case detail::IngestText::kBadJson: send_error("bad_json", m.error); break;
      case detail::IngestText::kUnknownType: send_error("unknown_type", m.error); break;
      case detail::IngestText::kStart:
        if (stream_open_)
          send_error("already_started", "stream \"" + st_.stream_id + "\" is open; send stop first");
        else if (!m.start_ok)
          send_error("bad_start", m.error);
        else
          start_stream(m.start);
        break;
      case detail::IngestText::kStop:
        if (!stream_open_)
          send_error("not_started", "stop without an open stream");
        else
          end_stream("stop");
        break;
    }
  }

  void handle_binary(const std::uint8_t* p, std::size_t n) {
    if (!stream_open_) {
      send_error("not_started", "audio without an open stream: send start first");
      return;
    }
    const auto r = detail::decode_pcm(p, n, st_.format, st_.channels, mono_);
    if (!r.code.empty()) {
      send_error(r.code, r.message);
      return;
    }
    if (r.clipped > 0) {
      srv_.ctx.clipped_samples.fetch_add(r.clipped);
      srv_.ctx.count_ingest_error("clipped_samples");
      if (!clip_reported_) {
        clip_reported_ = true;
        send_error("clipped_samples",
                   std::to_string(r.clipped) + " f32 samples beyond ±1 clipped (reported once per stream)", 0, false);
      }
    }
    double buffered = 0;
    try {
      buffered = srv_.ctx.handler.ingest_audio(id_, mono_.data(), mono_.size());
    } catch (const std::exception& e) {
      srv_.ctx.log->error("ws {}: ingest_audio threw: {}", id_, e.what());
      send_error("internal", "the daemon failed to take the audio", static_cast<int>(websocket::close_code::internal_error));
      return;
    }
    last_audio_ = Clock::now();
    if (buffered > srv_.ctx.opt.ingest_buffer_s) {
      paused_ = true;  // TCP backpressure: the next read waits for the pipeline
      arm_poll();
    }
  }

  void arm_poll() {
    poll_timer_.expires_after(std::chrono::milliseconds(20));
    poll_timer_.async_wait(beast::bind_front_handler(&WsSession::on_poll, shared_from_this()));
  }

  void on_poll(beast::error_code ec) {
    if (ec || finished_ || !paused_) return;
    double b = 0;
    if (stream_open_) {
      try {
        b = srv_.ctx.handler.buffered_seconds(id_);
      } catch (const std::exception& e) {
        srv_.ctx.log->error("ws {}: buffered_seconds threw: {}", id_, e.what());
      }
    }
    if (b > srv_.ctx.opt.ingest_buffer_s) {
      arm_poll();
      return;
    }
    paused_ = false;
    last_audio_ = last_rx_ = Clock::now();
    do_read();
  }

  void start_stream(const IngestStart& s) {
    auto cur = srv_.ctx.open_ingest_streams.load();
    do {
      if (cur >= static_cast<std::int64_t>(srv_.ctx.opt.max_ingest)) {
        send_error("too_many_streams", std::to_string(cur) + " WebSocket ingest streams are open (ws.max_ingest)");
        return;
      }
    } while (!srv_.ctx.open_ingest_streams.compare_exchange_weak(cur, cur + 1));
    std::string message, code;
    try {
      code = srv_.ctx.handler.ingest_start(id_, s, message);
    } catch (const std::exception& e) {
      srv_.ctx.log->error("ws {}: ingest_start threw: {}", id_, e.what());
      code = "internal";
      message = "the daemon could not open the stream";
    }
    if (!code.empty()) {
      srv_.ctx.open_ingest_streams.fetch_sub(1);
      srv_.ctx.log->info("ws {}: start of stream {} refused: {} {}", id_, s.stream_id, code, message);
      if (message.empty()) message = "start refused";
      send_error(code, message, code == "internal" ? static_cast<int>(websocket::close_code::internal_error) : 0);
      return;
    }
    stream_open_ = true;
    st_ = s;
    clip_reported_ = false;
    last_audio_ = Clock::now();
    const bool had = recv_ids_.count(s.stream_id) > 0;
    recv_ids_[s.stream_id] = s.frames;
    if (!had)
      asio::post(*srv_.hub, [impl = &srv_, sid = id_, sidn = s.stream_id] { impl->hub_add_receiver(sid, sidn); });
    srv_.ctx.log->info("ws {} {}: stream {} started ({} Hz, {}, {} ch)", id_, remote_, s.stream_id, s.sample_rate,
                   s.format == PcmFormat::s16le ? "s16le" : "f32le", s.channels);
  }

  void end_stream(const char* reason) {
    if (!stream_open_) return;
    stream_open_ = false;
    srv_.ctx.open_ingest_streams.fetch_sub(1);
    srv_.ctx.log->info("ws {}: stream {} ended ({})", id_, st_.stream_id, reason);
    try {
      srv_.ctx.handler.ingest_stop(id_, reason);
    } catch (const std::exception& e) {
      srv_.ctx.log->error("ws {}: ingest_stop threw: {}", id_, e.what());
    }
    no_stream_since_ = Clock::now();
    if (paused_) {
      paused_ = false;
      poll_timer_.cancel();
      do_read();
    }
  }

  // ---- writing
  void send_error(std::string_view code, std::string_view message, int close_code = 0, bool count = true) {
    if (finished_ || close_queued_) return;
    if (count && kind_ == Kind::ingest) srv_.ctx.count_ingest_error(code);
    srv_.ctx.log->debug("ws {}: error {}: {}", id_, code, message);
    enqueue(Item{std::make_shared<const std::string>(detail::error_json(code, message, close_code != 0)), false,
                 close_code});
  }

  void enqueue(Item it) {
    if (finished_ || close_queued_) return;
    if (queue_.size() >= srv_.ctx.opt.send_queue) {
      const auto f = std::find_if(queue_.begin(), queue_.end(), [](const Item& q) { return q.is_frame; });
      if (f != queue_.end()) {
        queue_.erase(f);
        --queued_frames_;
        note_drop();
      } else if (it.is_frame) {
        note_drop();
        return;
      }
    }
    if (it.is_frame) ++queued_frames_;
    if (it.close_code != 0) {
      close_queued_ = true;
      force_deadline_ = std::min(force_deadline_, Clock::now() + secs(srv_.ctx.opt.handshake_timeout_s));
    }
    queue_.push_back(std::move(it));
    if (queue_.size() > 4 * srv_.ctx.opt.send_queue + 64) {  // only errors/hellos piling up on a stalled peer
      force_close("send queue overflow");
      return;
    }
    if (!writing_) do_write();
  }

  void note_drop() {
    srv_.ctx.frames_dropped.fetch_add(1);
    if (drops_++ == 0) srv_.ctx.log->info("ws {} {}: client too slow, dropping its oldest frames", id_, remote_);
  }

  void do_write() {
    if (writing_ || closing_ || finished_ || queue_.empty()) return;
    current_ = std::move(queue_.front());
    queue_.pop_front();
    if (current_.is_frame) --queued_frames_;
    if (!current_.text) {
      do_close(current_.close_code);
      return;
    }
    writing_ = true;
    ws_.text(true);
    ws_.async_write(asio::buffer(*current_.text), beast::bind_front_handler(&WsSession::on_write, shared_from_this()));
  }

  void on_write(beast::error_code ec, std::size_t) {
    writing_ = false;
    if (finished_) return;
    if (ec) {
      finish("write: " + ec.message());
      beast::get_lowest_layer(ws_).close();
      return;
    }
    if (current_.close_code != 0) {
      do_close(current_.close_code);
      return;
    }
    current_ = Item{};
    do_write();
  }

  void do_close(int code) {
    if (closing_) return;
    closing_ = true;
    ws_.async_close(websocket::close_reason(static_cast<std::uint16_t>(code)),
                    beast::bind_front_handler(&WsSession::on_close, shared_from_this()));
  }

  void on_close(beast::error_code ec) {
    if (finished_) return;
    finish(ec ? "close: " + ec.message() : std::string("closed"));
    beast::get_lowest_layer(ws_).close();
  }

  void force_close(const std::string& why) {
    if (finished_) return;
    srv_.ctx.log->info("ws {} {}: dropped: {}", id_, remote_, why);
    finish(why);
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().shutdown(tcp::socket::shutdown_both, ec);
    beast::get_lowest_layer(ws_).close();
  }

  // The connection is over (idempotent): the open stream ends, the hub forgets us.
  void finish(const std::string& why) {
    if (finished_) return;
    if (stream_open_) end_stream(srv_.ctx.stopping ? "shutdown" : "disconnect");
    finished_ = true;
    srv_.ctx.log->debug("ws {}: finished: {}", id_, why);
    queue_.clear();
    tick_timer_.cancel();
    poll_timer_.cancel();
    if (accepted_) asio::post(*srv_.hub, [impl = &srv_, sid = id_] { impl->hub_remove(sid); });
  }

  static constexpr std::size_t kReadChunk = 16 * 1024;

  HttpServer::Impl& srv_;
  websocket::stream<beast::tcp_stream> ws_;
  asio::any_io_executor ex_;
  asio::steady_timer tick_timer_, poll_timer_;
  const Kind kind_;
  const std::string target_;  // subscribers: "auto" or a stream id
  const std::uint64_t id_;
  const std::string remote_;
  http::request<http::string_body> req_;
  beast::flat_buffer rbuf_;
  std::vector<float> mono_;

  bool accepted_ = false, reading_ = false, paused_ = false, finished_ = false;
  bool close_queued_ = false, closing_ = false, writing_ = false, ping_inflight_ = false;
  Clock::time_point last_rx_{}, next_ping_{}, last_audio_{}, no_stream_since_{};
  Clock::time_point force_deadline_ = Clock::time_point::max();

  std::deque<Item> queue_;
  std::size_t queued_frames_ = 0;
  std::uint64_t drops_ = 0;
  Item current_;

  bool stream_open_ = false;
  bool clip_reported_ = false;
  IngestStart st_;
  std::unordered_map<std::string, bool> recv_ids_;  // own stream ids still expecting hello/frames/end → frames wanted
  ClientSlot slot_;  // released after the destructor's ingest_stop
};

// ---------------------------------------------------------------- HTTP session

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(HttpServer::Impl& srv, tcp::socket&& socket) : srv_(srv), stream_(std::move(socket)) {
    beast::error_code ec;
    const auto ep = stream_.socket().remote_endpoint(ec);
    remote_ = ec ? std::string("?") : detail::endpoint_string(ep);
  }

  void run() {
    asio::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::do_read, shared_from_this()));
  }

 private:
  using Response = http::response<http::string_body>;

  void do_read() {
    parser_.emplace();
    parser_->header_limit(16 * 1024);
    parser_->body_limit(16 * 1024);
    stream_.expires_after(secs(srv_.ctx.opt.handshake_timeout_s));
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec == http::error::end_of_stream) {
      stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
      return;
    }
    if (ec) {
      if (ec == http::error::header_limit || ec == http::error::body_limit) {
        auto res = make(http::status::payload_too_large, false, "application/json",
                        detail::http_error_json("request_too_large"), 11);
        write(std::move(res));
      }
      return;
    }
    handle(parser_->release());
  }

  std::shared_ptr<Response> make(http::status st, bool keep_alive, std::string_view type, std::string body,
                                 unsigned version) {
    auto res = std::make_shared<Response>(st, version);
    res->set(http::field::server, "behaved");
    res->set(http::field::content_type, beast::string_view(type.data(), type.size()));
    res->set(http::field::cache_control, "no-store");
    res->keep_alive(keep_alive);
    res->body() = std::move(body);
    res->prepare_payload();
    return res;
  }

  std::shared_ptr<Response> error(http::status st, const http::request<http::string_body>& req, std::string_view code,
                                  std::string_view message = {}, bool keep_alive = true) {
    return make(st, keep_alive && req.keep_alive(), "application/json", detail::http_error_json(code, message),
                req.version());
  }

  bool authorized(const http::request<http::string_body>& req, const detail::Target& t) const {
    const auto& token = srv_.ctx.opt.token;
    if (token.empty()) return true;
    if (const auto a = req.find(http::field::authorization); a != req.end()) {
      const auto b = detail::bearer_token(std::string_view(a->value().data(), a->value().size()));
      if (b && detail::token_equal(*b, token)) return true;
    }
    if (const auto* q = t.param("token"); q && detail::token_equal(*q, token)) return true;
    return false;
  }

  bool resolve_static(const std::string& path, fs::path& out) const {
    if (srv_.ctx.web_root.empty()) return false;
    std::string rel;
    if (!detail::static_relative_path(path, rel)) return false;
    std::error_code ec;
    const fs::path full = srv_.ctx.web_root / fs::path(rel);
    if (!fs::is_regular_file(full, ec) || ec) return false;
    const fs::path canon = fs::canonical(full, ec);
    if (ec) return false;
    const auto [root_end, _] = std::mismatch(srv_.ctx.web_root.begin(), srv_.ctx.web_root.end(), canon.begin(), canon.end());
    if (root_end != srv_.ctx.web_root.end()) return false;  // a symlink out of the root
    out = canon;
    return true;
  }

  void handle(http::request<http::string_body>&& req) {
    detail::Target t;
    const std::string_view raw(req.target().data(), req.target().size());
    if (!detail::parse_target(raw, t)) {
      srv_.ctx.log->debug("http {}: malformed target", remote_);
      return write(error(http::status::bad_request, req, "bad_request", "malformed request target"));
    }
    enum class Route { healthz, metrics, frames, ingest, file, none } route = Route::none;
    fs::path file;
    if (t.path == "/healthz") route = Route::healthz;
    else if (t.path == "/metrics") route = Route::metrics;
    else if (t.path == "/v1/frames") route = Route::frames;
    else if (t.path == "/v1/ingest") route = Route::ingest;
    else if (t.path == "/v1/audio" && !srv_.ctx.opt.audio_file.empty()) {
      route = Route::file;  // the file source's audio, for the viewer's audio-visual sync
      file = srv_.ctx.opt.audio_file;
    } else if (resolve_static(t.path, file)) route = Route::file;
    // Log the path only: the query may carry the token.
    srv_.ctx.log->debug("http {}: {} {}", remote_, std::string(req.method_string()), t.path);
    if (route == Route::none) return write(error(http::status::not_found, req, "not_found"));
    if (req.method() != http::verb::get) {
      auto res = error(http::status::method_not_allowed, req, "method_not_allowed");
      res->set(http::field::allow, "GET");
      return write(std::move(res));
    }
    switch (route) {
      case Route::healthz: {
        int status = 200;
        std::string body;
        try {
          body = srv_.ctx.handler.healthz(status);
        } catch (const std::exception& e) {
          srv_.ctx.log->error("healthz threw: {}", e.what());
          return write(error(http::status::internal_server_error, req, "internal"));
        }
        if (status < 200 || status > 599) status = 500;
        return write(make(static_cast<http::status>(status), req.keep_alive(), "application/json", std::move(body),
                          req.version()));
      }
      case Route::metrics: {
        if (!authorized(req, t)) return unauthorized(req, false);
        std::string body;
        try {
          body = srv_.ctx.handler.metrics_text();
        } catch (const std::exception& e) {
          srv_.ctx.log->error("metrics_text threw: {}", e.what());
          return write(error(http::status::internal_server_error, req, "internal"));
        }
        return write(make(http::status::ok, req.keep_alive(), "text/plain; version=0.0.4; charset=utf-8",
                          detail::merge_metrics(std::move(body), srv_.ctx.families()), req.version()));
      }
      case Route::frames:
      case Route::ingest: return upgrade(std::move(req), t, route == Route::ingest);
      case Route::file: return serve_file(req, file);
      case Route::none: break;
    }
  }

  void unauthorized(const http::request<http::string_body>& req, bool ws) {
    if (ws) srv_.ctx.refused[detail::kUnauthorized].fetch_add(1);
    srv_.ctx.log->info("http {}: {}: missing or wrong token", remote_, ws ? "WebSocket refused" : "/metrics refused");
    auto res = error(http::status::unauthorized, req, "unauthorized", {}, !ws);
    res->set(http::field::www_authenticate, "Bearer");
    write(std::move(res));
  }

  void upgrade(http::request<http::string_body>&& req, const detail::Target& t, bool ingest) {
    if (!authorized(req, t)) return unauthorized(req, true);
    if (const auto o = req.find(http::field::origin); o != req.end()) {
      const std::string_view origin(o->value().data(), o->value().size());
      if (!detail::origin_allowed(origin, srv_.ctx.opt.allowed_origins)) {
        srv_.ctx.refused[detail::kForbiddenOrigin].fetch_add(1);
        srv_.ctx.log->info("http {}: WebSocket refused: Origin {} not allowed", remote_, std::string(origin.substr(0, 100)));
        return write(error(http::status::forbidden, req, "forbidden_origin",
                           "Origin not allowed (localhost or ws.allowed_origins)", false));
      }
    }
    if (!websocket::is_upgrade(req)) {
      auto res = error(http::status::upgrade_required, req, "upgrade_required", "this endpoint is a WebSocket");
      res->set(http::field::upgrade, "websocket");
      return write(std::move(res));
    }
    std::string target = "auto";
    if (!ingest) {
      if (const auto* s = t.param("stream")) {
        if (*s != "auto" && !detail::valid_stream_id(*s))
          return write(error(http::status::bad_request, req, "bad_stream",
                             "stream must be auto or match [A-Za-z0-9_.-]{1,32}", false));
        target = *s;
      }
    }
    if (srv_.ctx.stopping) {
      srv_.ctx.refused[detail::kShuttingDown].fetch_add(1);
      auto res = error(http::status::service_unavailable, req, "shutdown", "the daemon is stopping", false);
      res->set(http::field::retry_after, "5");
      return write(std::move(res));
    }
    auto slot = srv_.ctx.reserve(ingest);
    if (!slot) {
      srv_.ctx.refused[detail::kTooManyClients].fetch_add(1);
      srv_.ctx.log->info("http {}: WebSocket refused: limit reached (ws.max_clients {}, ws.max_ingest {})", remote_,
                     srv_.ctx.opt.max_clients, srv_.ctx.opt.max_ingest);
      auto res = error(http::status::service_unavailable, req, "too_many_clients",
                       ingest ? "too many clients or ingest connections" : "too many clients", false);
      res->set(http::field::retry_after, "5");
      return write(std::move(res));
    }
    stream_.expires_never();
    auto s = std::make_shared<WsSession>(srv_, std::move(stream_), std::move(*slot),
                                         ingest ? WsSession::Kind::ingest : WsSession::Kind::frames, target, remote_);
    s->run(std::move(req));
  }

  void serve_file(const http::request<http::string_body>& req, const fs::path& file) {
    constexpr std::uintmax_t kMaxFile = 32ull * 1024 * 1024;
    std::error_code ec;
    const auto size = fs::file_size(file, ec);
    std::string body;
    if (!ec && size <= kMaxFile) {
      std::ifstream in(file, std::ios::binary);
      body.resize(static_cast<std::size_t>(size));
      if (!in.read(body.data(), static_cast<std::streamsize>(size))) ec = std::make_error_code(std::errc::io_error);
    }
    if (ec || size > kMaxFile) {
      srv_.ctx.log->warn("http: cannot serve {}: {}", file.string(), ec ? ec.message() : "larger than 32 MiB");
      return write(error(http::status::not_found, req, "not_found"));
    }
    auto res = make(http::status::ok, req.keep_alive(), detail::content_type_for(file.string()), std::move(body),
                    req.version());
    res->set(http::field::cache_control, "no-cache");
    res->set("X-Content-Type-Options", "nosniff");
    write(std::move(res));
  }

  void write(std::shared_ptr<Response> res) {
    stream_.expires_after(secs(srv_.ctx.opt.handshake_timeout_s));
    const bool close = res->need_eof();
    http::async_write(stream_, *res, [self = shared_from_this(), res, close](beast::error_code ec, std::size_t) {
      if (ec) return;
      if (close) {
        self->stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
        return;
      }
      self->do_read();
    });
  }

  HttpServer::Impl& srv_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::string remote_;
};

}  // namespace

// ---------------------------------------------------------------- Impl

HttpServer::Impl::Impl(HttpServerOptions o, ServerHandler& h, std::shared_ptr<spdlog::logger> l)
    : ctx(std::move(o), h, std::move(l)) {
  ioc = std::make_unique<asio::io_context>(static_cast<int>(ctx.opt.io_threads));
  hub.emplace(asio::make_strand(*ioc));
}

HttpServer::Impl::~Impl() {
  stop();
  // Queued handlers (and the sessions they own) are destroyed with the io_context, while every
  // other member is still alive.
  work.reset();
  accept_retry.reset();
  acceptor.reset();
  hub.reset();  // strands must go before their io_context
  ioc.reset();
}

void HttpServer::Impl::start() {
  if (start_called.exchange(true)) throw std::logic_error("HttpServer::start() called twice");
  const auto& opt = ctx.opt;
  if (!opt.web_root.empty()) {
    std::error_code ec;
    ctx.web_root = fs::canonical(opt.web_root, ec);
    if (ec || !fs::is_directory(ctx.web_root, ec))
      throw std::runtime_error("http: web_root " + opt.web_root + ": " + (ec ? ec.message() : "not a directory"));
  }
  beast::error_code ec;
  const auto addr = asio::ip::make_address(opt.bind, ec);
  if (ec) throw std::runtime_error("http: http.bind \"" + opt.bind + "\" is not an IP address");
  const tcp::endpoint ep(addr, opt.port);
  acceptor.emplace(asio::make_strand(*ioc));
  accept_retry.emplace(acceptor->get_executor());
  const auto fail = [&](const char* what) {
    const std::string m = ec.message();
    acceptor.reset();
    throw std::runtime_error(std::string("http: cannot ") + what + " " + detail::endpoint_string(ep) + ": " + m);
  };
  acceptor->open(ep.protocol(), ec);
  if (ec) fail("open a socket for");
  acceptor->set_option(asio::socket_base::reuse_address(true), ec);
  if (ec) fail("set SO_REUSEADDR on");
  acceptor->bind(ep, ec);
  if (ec) fail("bind");
  acceptor->listen(asio::socket_base::max_listen_connections, ec);
  if (ec) fail("listen on");
  const auto local = acceptor->local_endpoint(ec);
  bound_port = local.port();
  work.emplace(ioc->get_executor());
  do_accept();
  running = true;
  for (unsigned i = 0; i < opt.io_threads; ++i) threads.emplace_back([this] { run_io(); });
  ctx.log->info("listening on http://{} (/v1/frames, /v1/ingest, /healthz, /metrics{}); token {}",
                detail::endpoint_string(local), ctx.web_root.empty() ? "" : ", /", opt.token.empty() ? "off" : "on");
}

void HttpServer::Impl::run_io() {
  for (;;) {
    try {
      ioc->run();
      return;
    } catch (const std::exception& e) {
      ctx.log->error("I/O thread: unexpected exception: {}", e.what());
    }
  }
}

void HttpServer::Impl::do_accept() {
  acceptor->async_accept(asio::make_strand(*ioc), [this](beast::error_code ec, tcp::socket s) {
    if (ctx.stopping) return;
    if (ec) {
      if (ec == asio::error::operation_aborted) return;
      ctx.log->warn("accept: {}", ec.message());
      accept_retry->expires_after(std::chrono::milliseconds(100));  // e.g. EMFILE: do not spin
      accept_retry->async_wait([this](beast::error_code e) {
        if (!e && !ctx.stopping) do_accept();
      });
      return;
    }
    std::make_shared<HttpSession>(*this, std::move(s))->run();
    do_accept();
  });
}

void HttpServer::Impl::stop() {
  if (!running || stopped.exchange(true)) return;
  ctx.stopping = true;
  asio::post(acceptor->get_executor(), [this] {
    beast::error_code ec;
    acceptor->close(ec);
    accept_retry->cancel();
  });
  asio::post(*hub, [this] { hub_shutdown(); });
  ctx.wait_for_no_clients(secs(ctx.opt.shutdown_grace_s) + std::chrono::seconds(1));
  const auto left = ctx.ws_clients.load();
  work.reset();
  ioc->stop();
  for (auto& t : threads) t.join();
  threads.clear();
  ctx.log->info("stopped{}", left > 0 ? " (" + std::to_string(left) + " WebSocket clients cut)" : std::string());
}

// ---- hub (hub strand only)

Msg HttpServer::Impl::hub_hello_msg(const std::string& id) {
  if (const auto it = hs.streams.find(id); it != hs.streams.end()) return Msg{it->second.hello, MsgKind::hello, id};
  std::string h;
  try {
    h = ctx.handler.inactive_hello(id);
  } catch (const std::exception& e) {
    ctx.log->error("inactive_hello({}) threw: {}", id, e.what());
  }
  if (h.empty()) return Msg{nullptr, MsgKind::hello, id};
  return Msg{std::make_shared<const std::string>(std::move(h)), MsgKind::hello, id};
}

void HttpServer::Impl::hub_send(std::uint64_t sid, const Msg& m) {
  if (!m.text) return;
  const auto it = hs.sessions.find(sid);
  if (it == hs.sessions.end()) return;
  if (auto s = it->second.lock()) asio::post(s->executor(), [s, m] { s->deliver(m); });
}

void HttpServer::Impl::hub_send_all(const std::vector<std::uint64_t>& sids, const Msg& m) {
  for (const auto sid : sids) hub_send(sid, m);
}

void HttpServer::Impl::hub_register(const std::weak_ptr<WsSession>& w, std::uint64_t sid, bool ingest,
                                    const std::string& target) {
  const auto s = w.lock();
  if (!s) return;
  hs.sessions[sid] = w;
  if (hs.shutting_down) {
    asio::post(s->executor(), [s] { s->shutdown(); });
    return;
  }
  if (ingest) return;
  if (target == "auto") {
    hs.auto_subs.push_back(sid);
    hub_send(sid, hub_hello_msg(hs.auto_target));
  } else {
    hs.subs[target].push_back(sid);
    hub_send(sid, hub_hello_msg(target));
  }
}

void HttpServer::Impl::hub_remove(std::uint64_t sid) {
  hs.sessions.erase(sid);
  const auto drop = [sid](std::vector<std::uint64_t>& v) { v.erase(std::remove(v.begin(), v.end(), sid), v.end()); };
  drop(hs.auto_subs);
  for (auto it = hs.subs.begin(); it != hs.subs.end();) {
    drop(it->second);
    it = it->second.empty() ? hs.subs.erase(it) : std::next(it);
  }
  for (auto it = hs.recv.begin(); it != hs.recv.end();) {
    drop(it->second);
    it = it->second.empty() ? hs.recv.erase(it) : std::next(it);
  }
}

void HttpServer::Impl::hub_add_receiver(std::uint64_t sid, const std::string& id) {
  if (!hs.sessions.count(sid)) return;
  auto& v = hs.recv[id];
  if (std::find(v.begin(), v.end(), sid) != v.end()) return;
  v.push_back(sid);
  // The daemon may have published the hello before this registration arrived (e.g. from inside
  // ingest_start): the ack is then the stream's current hello.
  if (const auto it = hs.streams.find(id); it != hs.streams.end())
    hub_send(sid, Msg{it->second.hello, MsgKind::hello, id});
}

void HttpServer::Impl::hub_remove_receiver(std::uint64_t sid, const std::string& id) {
  const auto it = hs.recv.find(id);
  if (it == hs.recv.end()) return;
  it->second.erase(std::remove(it->second.begin(), it->second.end(), sid), it->second.end());
  if (it->second.empty()) hs.recv.erase(it);
}

void HttpServer::Impl::hub_retarget_auto() {
  const std::string next = hs.ingest_order.empty() ? std::string("mic") : hs.ingest_order.back();
  if (next == hs.auto_target) return;
  hs.auto_target = next;
  if (!hs.auto_subs.empty()) hub_send_all(hs.auto_subs, hub_hello_msg(next));
}

void HttpServer::Impl::hub_hello(const std::string& id, std::shared_ptr<const std::string> hello, long long epoch,
                                 bool ingest) {
  auto& st = hs.streams[id];
  const long long prev_epoch = st.hello ? st.epoch : std::numeric_limits<long long>::min();
  st.hello = hello;
  st.epoch = epoch;
  auto& order = hs.ingest_order;
  const auto pos = std::find(order.begin(), order.end(), id);
  if (ingest) {
    if (pos == order.end()) {
      order.push_back(id);
    } else if (epoch != prev_epoch || epoch < 0) {  // a restart, not a re-announcement
      order.erase(pos);
      order.push_back(id);
    }
  } else if (pos != order.end()) {
    order.erase(pos);
  }
  const Msg m{std::move(hello), MsgKind::hello, id};
  if (const auto s = hs.subs.find(id); s != hs.subs.end()) hub_send_all(s->second, m);
  if (const auto r = hs.recv.find(id); r != hs.recv.end()) hub_send_all(r->second, m);
  const std::string before = hs.auto_target;
  hub_retarget_auto();  // sends the new target's hello (this one, if it is the new target)
  if (before == hs.auto_target && hs.auto_target == id) hub_send_all(hs.auto_subs, m);
}

void HttpServer::Impl::hub_frame(const std::string& id, const std::shared_ptr<const std::string>& frame) {
  const Msg m{frame, MsgKind::frame, id};
  if (const auto s = hs.subs.find(id); s != hs.subs.end()) hub_send_all(s->second, m);
  if (const auto r = hs.recv.find(id); r != hs.recv.end()) hub_send_all(r->second, m);
  if (hs.auto_target == id) hub_send_all(hs.auto_subs, m);
}

void HttpServer::Impl::hub_end(const std::string& id, std::shared_ptr<const std::string> end) {
  const Msg m{std::move(end), MsgKind::end, id};
  if (const auto s = hs.subs.find(id); s != hs.subs.end()) hub_send_all(s->second, m);
  if (const auto r = hs.recv.find(id); r != hs.recv.end()) hub_send_all(r->second, m);
  if (hs.auto_target == id) hub_send_all(hs.auto_subs, m);
  hs.streams.erase(id);
  hs.ingest_order.erase(std::remove(hs.ingest_order.begin(), hs.ingest_order.end(), id), hs.ingest_order.end());
  hub_retarget_auto();
}

void HttpServer::Impl::hub_shutdown() {
  hs.shutting_down = true;
  for (const auto& [sid, w] : hs.sessions)
    if (auto s = w.lock()) asio::post(s->executor(), [s] { s->shutdown(); });
}

// ---------------------------------------------------------------- HttpServer

HttpServer::HttpServer(HttpServerOptions options, ServerHandler& handler, std::shared_ptr<spdlog::logger> log)
    : impl_(std::make_unique<Impl>(std::move(options), handler, std::move(log))) {}

HttpServer::~HttpServer() = default;

void HttpServer::start() { impl_->start(); }
void HttpServer::stop() { impl_->stop(); }
std::uint16_t HttpServer::port() const { return impl_->bound_port.load(); }

void HttpServer::stream_hello(const std::string& stream_id, std::string hello_json, bool is_ingest) {
  if (impl_->stopped) return;
  const long long epoch = detail::hello_epoch(hello_json);
  auto p = std::make_shared<const std::string>(std::move(hello_json));
  asio::post(*impl_->hub, [impl = impl_.get(), id = stream_id, p = std::move(p), epoch, is_ingest]() mutable {
    impl->hub_hello(id, std::move(p), epoch, is_ingest);
  });
}

void HttpServer::stream_frame(const std::string& stream_id, std::shared_ptr<const std::string> frame_json) {
  if (impl_->stopped || !frame_json) return;
  asio::post(*impl_->hub, [impl = impl_.get(), id = stream_id, f = std::move(frame_json)] { impl->hub_frame(id, f); });
}

void HttpServer::stream_end(const std::string& stream_id, std::string end_json) {
  if (impl_->stopped) return;
  auto p = std::make_shared<const std::string>(std::move(end_json));
  asio::post(*impl_->hub, [impl = impl_.get(), id = stream_id, p = std::move(p)]() mutable {
    impl->hub_end(id, std::move(p));
  });
}

std::string HttpServer::server_metrics_text() const { return detail::merge_metrics({}, impl_->ctx.families()); }

}  // namespace behave::net
