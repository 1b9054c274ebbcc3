// The WebSocket plumbing both session kinds share (SubscriberSession on /v1/frames, IngestSession
// on /v1/ingest): the handshake, reads with the per-message size limits (ws.max_text_bytes,
// ws.max_message_bytes), a bounded send queue (ws.send_queue; when full the oldest frame is
// dropped and counted) with one write in flight, error messages and close codes, pings and the
// dead-peer check, the forced close after a deadline, leaving the hub when the connection is
// over, and the ClientSlot it holds until destroyed. The subclasses fill in the hooks.
// Thread safety: a session touches its state only on its strand (its socket's executor); the
// hub reaches it only by posting deliver() and shutdown() there.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <string_view>

#include <boost/asio/any_io_executor.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include "hub.hpp"
#include "server_context.hpp"

namespace behave::net::detail {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;

class WsSession : public std::enable_shared_from_this<WsSession> {
 public:
  virtual ~WsSession() = default;
  WsSession(const WsSession&) = delete;
  WsSession& operator=(const WsSession&) = delete;

  const asio::any_io_executor& executor() const { return ex_; }
  std::uint64_t id() const { return id_; }

  // The upgrade request (checked by HttpSession): accept it, then on_open().
  void run(http::request<http::string_body>&& req);

  // From the hub (posted to this strand).
  virtual void deliver(const Msg& m) = 0;

  // stop(): flush what is queued, then error shutdown and close 1001 (bounded by shutdown_grace_s).
  void shutdown();

 protected:
  struct Item {
    std::shared_ptr<const std::string> text;  // null: close only
    bool is_frame = false;
    int close_code = 0;  // after writing `text`, close with this code
  };

  WsSession(ServerContext& ctx, Hub& hub, beast::tcp_stream&& stream, ClientSlot slot, std::string remote);

  // Hooks, on the strand.
  // The handshake is done (at `now`): log the connection, join the hub.
  virtual void on_open(Clock::time_point now) = 0;
  // A whole client message, while no close is queued.
  virtual void on_message(bool text, const std::uint8_t* p, std::size_t n) = 0;
  // Every tick after the ping, while the peer is alive and the session not finished.
  virtual void on_housekeeping(Clock::time_point) {}
  // shutdown() reached an accepted session, before the shutdown error is queued.
  virtual void on_shutdown() {}
  // The connection is over: called once, before the session counts as finished().
  virtual void on_finish() {}
  // send_error() queues an error message that is to be counted.
  virtual void count_error(std::string_view) {}

  bool finished() const { return finished_; }
  bool close_queued() const { return close_queued_; }
  // TCP backpressure: while paused no read is started and the peer counts as alive.
  bool reading_paused() const { return paused_; }
  void pause_reading() { paused_ = true; }
  void resume_reading() {
    paused_ = false;
    do_read();
  }
  void peer_seen(Clock::time_point t) { last_rx_ = t; }

  void do_read();
  void send_error(std::string_view code, std::string_view message, int close_code = 0, bool count = true);
  void enqueue(Item it);
  // A style message (`json`, its type checked) for `stream` ("" = the handler's choice): the
  // handler's error, or the reply {"type":"style","stream":…,"style":{…}} to this client.
  void style_request(const std::string& stream, const std::string& json);

  ServerContext& ctx_;
  Hub& hub_;
  const std::uint64_t id_;
  const std::string remote_;

 private:
  void on_accept(beast::error_code ec);
  void arm_tick();
  void on_tick(beast::error_code ec);
  void on_read(beast::error_code ec, std::size_t);
  void note_drop();
  void do_write();
  void on_write(beast::error_code ec, std::size_t);
  void do_close(int code);
  void on_close(beast::error_code ec);
  void force_close(const std::string& why);
  void finish(const std::string& why);

  static constexpr std::size_t kReadChunk = 16 * 1024;

  websocket::stream<beast::tcp_stream> ws_;
  asio::any_io_executor ex_;
  asio::steady_timer tick_timer_;
  http::request<http::string_body> req_;
  beast::flat_buffer rbuf_;

  bool accepted_ = false, reading_ = false, paused_ = false, finished_ = false;
  bool close_queued_ = false, closing_ = false, writing_ = false, ping_inflight_ = false;
  Clock::time_point last_rx_{}, next_ping_{};
  Clock::time_point force_deadline_ = Clock::time_point::max();

  std::deque<Item> queue_;
  std::size_t queued_frames_ = 0;
  std::uint64_t drops_ = 0;
  Item current_;

  ClientSlot slot_;  // released after the subclass's destructor
};

}  // namespace behave::net::detail
