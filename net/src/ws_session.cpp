#include "ws_session.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <utility>

#include <spdlog/logger.h>

#include "http_util.hpp"

namespace behave::net::detail {

WsSession::WsSession(ServerContext& ctx, Hub& hub, beast::tcp_stream&& stream, ClientSlot slot, std::string remote)
    : ctx_(ctx),
      hub_(hub),
      id_(ctx.next_session.fetch_add(1)),
      remote_(std::move(remote)),
      ws_(std::move(stream)),
      ex_(ws_.get_executor()),
      tick_timer_(ex_),
      slot_(std::move(slot)) {}

void WsSession::run(http::request<http::string_body>&& req) {
  req_ = std::move(req);
  beast::get_lowest_layer(ws_).expires_never();
  websocket::stream_base::timeout t{};
  t.handshake_timeout = secs(ctx_.opt.handshake_timeout_s);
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

void WsSession::shutdown() {
  if (finished_) return;
  const auto deadline = Clock::now() + secs(ctx_.opt.shutdown_grace_s);
  force_deadline_ = std::min(force_deadline_, deadline);
  if (!accepted_) return;  // on_accept will see `stopping`
  on_shutdown();
  if (!close_queued_) send_error("shutdown", "the daemon is stopping", 1001, false);
}

void WsSession::on_accept(beast::error_code ec) {
  if (ec) {
    ctx_.log->debug("ws {} {}: handshake failed: {}", id_, remote_, ec.message());
    return;
  }
  accepted_ = true;
  const auto now = Clock::now();
  last_rx_ = now;
  next_ping_ = now + secs(ctx_.opt.ping_interval_s);
  on_open(now);
  arm_tick();
  if (ctx_.stopping) shutdown();
  do_read();
}

// ---- housekeeping: pings, dead peers, forced close (and the subclass's on_housekeeping)

void WsSession::arm_tick() {
  tick_timer_.expires_after(ctx_.tick);
  tick_timer_.async_wait(beast::bind_front_handler(&WsSession::on_tick, shared_from_this()));
}

void WsSession::on_tick(beast::error_code ec) {
  if (ec || finished_) return;
  const auto now = Clock::now();
  const auto& o = ctx_.opt;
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
  on_housekeeping(now);
  if (!finished_) arm_tick();
}

// ---- reading

void WsSession::do_read() {
  if (finished_ || reading_ || paused_ || close_queued_ || closing_) return;
  reading_ = true;
  ws_.async_read_some(rbuf_, kReadChunk, beast::bind_front_handler(&WsSession::on_read, shared_from_this()));
}

void WsSession::on_read(beast::error_code ec, std::size_t) {
  reading_ = false;
  if (finished_) return;
  if (ec) {
    if (ec == websocket::error::closed) {
      const auto& r = ws_.reason();
      finish("closed by peer (" + std::to_string(r.code) + ")");
    } else {
      if (ec != asio::error::operation_aborted) ctx_.log->debug("ws {}: read: {}", id_, ec.message());
      finish("read: " + ec.message());
      beast::get_lowest_layer(ws_).close();
    }
    return;
  }
  last_rx_ = Clock::now();
  const bool text = ws_.got_text();
  const std::size_t limit = text ? ctx_.opt.max_text_bytes : ctx_.opt.max_message_bytes;
  if (rbuf_.size() > limit) {
    ctx_.too_large.fetch_add(1);
    ctx_.log->info("ws {} {}: {} message over {} bytes, closing", id_, remote_, text ? "text" : "binary", limit);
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
  if (!close_queued_) on_message(text, static_cast<const std::uint8_t*>(rbuf_.data().data()), rbuf_.size());
  rbuf_.clear();
  do_read();
}

// ---- writing

void WsSession::send_error(std::string_view code, std::string_view message, int close_code, bool count) {
  if (finished_ || close_queued_) return;
  if (count) count_error(code);
  ctx_.log->debug("ws {}: error {}: {}", id_, code, message);
  enqueue(Item{std::make_shared<const std::string>(error_json(code, message, close_code != 0)), false, close_code});
}

void WsSession::style_request(const std::string& stream, const std::string& json) {
  std::string reply, code;
  try {
    code = ctx_.handler.set_style(id_, stream, json, reply);
  } catch (const std::exception& e) {
    ctx_.log->error("ws {}: set_style threw: {}", id_, e.what());
    code = "internal";
    reply = "the daemon could not apply the style";
  }
  if (!code.empty()) {
    send_error(code, reply);
    return;
  }
  ctx_.log->info("ws {}: style of stream {}: {}", id_, stream, reply);
  std::string ack = "{\"type\":\"style\"";
  if (!stream.empty()) ack += ",\"stream\":" + nlohmann::json(stream).dump();
  ack += ",\"style\":" + reply + "}";
  enqueue(Item{std::make_shared<const std::string>(std::move(ack)), false, 0});
}

void WsSession::enqueue(Item it) {
  if (finished_ || close_queued_) return;
  if (queue_.size() >= ctx_.opt.send_queue) {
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
    force_deadline_ = std::min(force_deadline_, Clock::now() + secs(ctx_.opt.handshake_timeout_s));
  }
  queue_.push_back(std::move(it));
  if (queue_.size() > 4 * ctx_.opt.send_queue + 64) {  // only errors/hellos piling up on a stalled peer
    force_close("send queue overflow");
    return;
  }
  if (!writing_) do_write();
}

void WsSession::note_drop() {
  ctx_.frames_dropped.fetch_add(1);
  if (drops_++ == 0) ctx_.log->info("ws {} {}: client too slow, dropping its oldest frames", id_, remote_);
}

void WsSession::do_write() {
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

void WsSession::on_write(beast::error_code ec, std::size_t) {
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

void WsSession::do_close(int code) {
  if (closing_) return;
  closing_ = true;
  ws_.async_close(websocket::close_reason(static_cast<std::uint16_t>(code)),
                  beast::bind_front_handler(&WsSession::on_close, shared_from_this()));
}

void WsSession::on_close(beast::error_code ec) {
  if (finished_) return;
  finish(ec ? "close: " + ec.message() : std::string("closed"));
  beast::get_lowest_layer(ws_).close();
}

void WsSession::force_close(const std::string& why) {
  if (finished_) return;
  ctx_.log->info("ws {} {}: dropped: {}", id_, remote_, why);
  finish(why);
  beast::error_code ec;
  beast::get_lowest_layer(ws_).socket().shutdown(tcp::socket::shutdown_both, ec);
  beast::get_lowest_layer(ws_).close();
}

// The connection is over (idempotent): the subclass ends what is open, the hub forgets us.
void WsSession::finish(const std::string& why) {
  if (finished_) return;
  on_finish();
  finished_ = true;
  ctx_.log->debug("ws {}: finished: {}", id_, why);
  queue_.clear();
  tick_timer_.cancel();
  if (accepted_) hub_.leave(id_);
}

}  // namespace behave::net::detail
