#include "subscriber_session.hpp"

#include <utility>

#include <spdlog/logger.h>

namespace behave::net::detail {

SubscriberSession::SubscriberSession(ServerContext& ctx, Hub& hub, beast::tcp_stream&& stream, ClientSlot slot,
                                     std::string target, std::string remote)
    : WsSession(ctx, hub, std::move(stream), std::move(slot), std::move(remote)), target_(std::move(target)) {}

void SubscriberSession::deliver(const Msg& m) { enqueue(Item{m.text, m.kind == MsgKind::frame, 0}); }

void SubscriberSession::on_open(Clock::time_point) {
  ctx_.log->info("ws {} {}: /v1/frames connected (stream {})", id_, remote_, target_);
  hub_.join(weak_from_this(), id_, target_);
}

void SubscriberSession::on_message(bool, const std::uint8_t*, std::size_t) {
  send_error("unexpected_message", "subscribers do not send data");
}

}  // namespace behave::net::detail
