#include "subscriber_session.hpp"

#include <utility>

#include <spdlog/logger.h>

#include "http_util.hpp"

namespace behave::net::detail {

SubscriberSession::SubscriberSession(ServerContext& ctx, Hub& hub, beast::tcp_stream&& stream, ClientSlot slot,
                                     std::string target, std::string remote)
    : WsSession(ctx, hub, std::move(stream), std::move(slot), std::move(remote)), target_(std::move(target)) {}

void SubscriberSession::deliver(const Msg& m) { enqueue(Item{m.text, m.kind == MsgKind::frame, 0}); }

void SubscriberSession::on_open(Clock::time_point) {
  ctx_.log->info("ws {} {}: /v1/frames connected (stream {})", id_, remote_, target_);
  hub_.join(weak_from_this(), id_, target_);
}

// A subscriber sends one kind of message: {"type":"style", …} for the stream it watches (or the
// one it names), e.g. the viewer's sliders.
void SubscriberSession::on_message(bool text, const std::uint8_t* p, std::size_t n) {
  constexpr const char* kOnlyStyle = "subscribers send no data but {\"type\":\"style\"} messages";
  if (!text) {
    send_error("unexpected_message", kOnlyStyle);
    return;
  }
  const std::string_view s(reinterpret_cast<const char*>(p), n);
  const auto m = parse_ingest_text(s, id_);
  if (m.kind != IngestText::kStyle) {
    send_error("unexpected_message", kOnlyStyle);
    return;
  }
  if (!m.start_ok) {
    send_error("bad_style", m.error);
    return;
  }
  std::string stream = m.style_stream.empty() ? target_ : m.style_stream;
  if (stream == "auto") {
    send_error("bad_style", "this connection follows \"auto\": name the stream (\"stream\": \"<id>\")");
    return;
  }
  style_request(stream, std::string(s));
}

}  // namespace behave::net::detail
