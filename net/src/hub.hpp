// The state the WebSocket sessions share (as shared_state in Beast's chat-multi example): which
// session subscribes to which stream id or to `auto`, which ingest session receives its own
// streams, the current hello of every active stream, the order the active ingest streams started
// in (the `auto` target: the latest, else "mic"), and the fan-out of what the daemon publishes:
// each message is serialised once and its shared_ptr posted to every interested session's strand.
// Thread safety: the public methods may be called from any thread and never block: they post to
// the hub's strand, the only place the state is touched. No mutex: the hub never calls a session,
// it posts to the session's strand, so publishing cannot deadlock with a handler call.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/strand.hpp>

#include "server_context.hpp"

namespace behave::net::detail {

enum class MsgKind : std::uint8_t { hello, frame, end };
struct Msg {
  std::shared_ptr<const std::string> text;
  MsgKind kind = MsgKind::frame;
  std::string stream;
};

class WsSession;

class Hub {
 public:
  Hub(asio::io_context& ioc, ServerContext& ctx);

  // A session finished its handshake. `subscribe`: "auto" or the stream id of a subscriber, which
  // gets that stream's current hello at once; nullopt for an ingest session, which only receives
  // the streams it adds with add_receiver. After shutdown() a joining session is shut down.
  void join(std::weak_ptr<WsSession> w, std::uint64_t sid, std::optional<std::string> subscribe);
  void leave(std::uint64_t sid);
  // An ingest session receives hello, and the frames and end published with to_receivers, of its
  // stream `id` (the current hello at once, if the daemon already published it), until
  // remove_receiver.
  void add_receiver(std::uint64_t sid, std::string id);
  void remove_receiver(std::uint64_t sid, std::string id);

  // Publishing (HttpServer::stream_hello, stream_frame, stream_end): hellos to subscribers and
  // receivers; frames and end to the subscribers.
  void hello(const std::string& id, std::string hello_json, bool ingest);
  void frame(const std::string& id, std::shared_ptr<const std::string> frame_json);
  void end(const std::string& id, std::string end_json);
  // To the receivers of `id` only (HttpServer::ingest_frame, ingest_end).
  void to_receivers(const std::string& id, std::shared_ptr<const std::string> text, MsgKind kind);
  // stop(): every joined session (and every session joining later) gets shutdown().
  void shutdown();

 private:
  void do_join(const std::weak_ptr<WsSession>& w, std::uint64_t sid, const std::optional<std::string>& subscribe);
  void do_leave(std::uint64_t sid);
  void do_add_receiver(std::uint64_t sid, const std::string& id);
  void do_remove_receiver(std::uint64_t sid, const std::string& id);
  void do_hello(const std::string& id, std::shared_ptr<const std::string> hello, long long epoch, bool ingest);
  void do_frame(const std::string& id, const std::shared_ptr<const std::string>& frame);
  void do_end(const std::string& id, std::shared_ptr<const std::string> end);
  void do_shutdown();
  Msg hello_msg(const std::string& id);
  void send(std::uint64_t sid, const Msg& m);
  void send_all(const std::vector<std::uint64_t>& sids, const Msg& m);
  void retarget_auto();

  struct Stream {
    std::shared_ptr<const std::string> hello;
    long long epoch = -1;
  };

  asio::strand<asio::io_context::executor_type> strand_;
  ServerContext& ctx_;
  std::unordered_map<std::uint64_t, std::weak_ptr<WsSession>> sessions_;
  std::unordered_map<std::string, std::vector<std::uint64_t>> subs_;  // explicit ?stream=<id>
  std::vector<std::uint64_t> auto_subs_;
  std::unordered_map<std::string, std::vector<std::uint64_t>> recv_;  // ingest sessions, own stream
  std::unordered_map<std::string, Stream> streams_;                   // active streams
  std::vector<std::string> ingest_order_;                             // active ingest ids, by start
  std::string auto_target_ = "mic";
  bool shutting_down_ = false;
};

}  // namespace behave::net::detail
