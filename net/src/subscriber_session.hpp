// A /v1/frames[?stream=<id>|auto] WebSocket: joins the hub as a subscriber of one stream id or of
// `auto` (which the hub retargets) and sends the client what the hub delivers (hello, frames, end).
// A subscriber sends nothing: any data message gets the error unexpected_message.
// Thread safety: as WsSession, on its strand only.
#pragma once

#include <string>

#include "ws_session.hpp"

namespace behave::net::detail {

class SubscriberSession final : public WsSession {
 public:
  // target: "auto" or a valid stream id (checked by HttpSession).
  SubscriberSession(ServerContext& ctx, Hub& hub, beast::tcp_stream&& stream, ClientSlot slot, std::string target,
                    std::string remote);

  void deliver(const Msg& m) override;

 private:
  void on_open(Clock::time_point now) override;
  void on_message(bool text, const std::uint8_t* p, std::size_t n) override;

  const std::string target_;
};

}  // namespace behave::net::detail
