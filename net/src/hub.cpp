#include "hub.hpp"

#include <algorithm>
#include <exception>
#include <limits>
#include <utility>

#include <boost/asio/post.hpp>
#include <spdlog/logger.h>

#include "http_util.hpp"
#include "ws_session.hpp"

namespace behave::net::detail {

Hub::Hub(asio::io_context& ioc, ServerContext& ctx) : strand_(asio::make_strand(ioc)), ctx_(ctx) {}

// ---- any thread: post to the hub strand

void Hub::join(std::weak_ptr<WsSession> w, std::uint64_t sid, std::optional<std::string> subscribe) {
  asio::post(strand_, [this, w = std::move(w), sid, s = std::move(subscribe)] { do_join(w, sid, s); });
}

void Hub::leave(std::uint64_t sid) {
  asio::post(strand_, [this, sid] { do_leave(sid); });
}

void Hub::add_receiver(std::uint64_t sid, std::string id) {
  asio::post(strand_, [this, sid, id = std::move(id)] { do_add_receiver(sid, id); });
}

void Hub::remove_receiver(std::uint64_t sid, std::string id) {
  asio::post(strand_, [this, sid, id = std::move(id)] { do_remove_receiver(sid, id); });
}

void Hub::hello(const std::string& id, std::string hello_json, bool ingest) {
  const long long epoch = hello_epoch(hello_json);
  auto p = std::make_shared<const std::string>(std::move(hello_json));
  asio::post(strand_, [this, id, p = std::move(p), epoch, ingest]() mutable { do_hello(id, std::move(p), epoch, ingest); });
}

void Hub::frame(const std::string& id, std::shared_ptr<const std::string> frame_json) {
  asio::post(strand_, [this, id, f = std::move(frame_json)] { do_frame(id, f); });
}

void Hub::end(const std::string& id, std::string end_json) {
  auto p = std::make_shared<const std::string>(std::move(end_json));
  asio::post(strand_, [this, id, p = std::move(p)]() mutable { do_end(id, std::move(p)); });
}

void Hub::to_receivers(const std::string& id, std::shared_ptr<const std::string> text, MsgKind kind) {
  asio::post(strand_, [this, id, m = Msg{std::move(text), kind, id}] {
    if (const auto r = recv_.find(id); r != recv_.end()) send_all(r->second, m);
  });
}

void Hub::shutdown() {
  asio::post(strand_, [this] { do_shutdown(); });
}

// ---- hub strand only

Msg Hub::hello_msg(const std::string& id) {
  if (const auto it = streams_.find(id); it != streams_.end()) return Msg{it->second.hello, MsgKind::hello, id};
  std::string h;
  try {
    h = ctx_.handler.inactive_hello(id);
  } catch (const std::exception& e) {
    ctx_.log->error("inactive_hello({}) threw: {}", id, e.what());
  }
  if (h.empty()) return Msg{nullptr, MsgKind::hello, id};
  return Msg{std::make_shared<const std::string>(std::move(h)), MsgKind::hello, id};
}

void Hub::send(std::uint64_t sid, const Msg& m) {
  if (!m.text) return;
  const auto it = sessions_.find(sid);
  if (it == sessions_.end()) return;
  if (auto s = it->second.lock()) asio::post(s->executor(), [s, m] { s->deliver(m); });
}

void Hub::send_all(const std::vector<std::uint64_t>& sids, const Msg& m) {
  for (const auto sid : sids) send(sid, m);
}

void Hub::do_join(const std::weak_ptr<WsSession>& w, std::uint64_t sid, const std::optional<std::string>& subscribe) {
  const auto s = w.lock();
  if (!s) return;
  sessions_[sid] = w;
  if (shutting_down_) {
    asio::post(s->executor(), [s] { s->shutdown(); });
    return;
  }
  if (!subscribe) return;
  if (*subscribe == "auto") {
    auto_subs_.push_back(sid);
    send(sid, hello_msg(auto_target_));
  } else {
    subs_[*subscribe].push_back(sid);
    send(sid, hello_msg(*subscribe));
  }
}

void Hub::do_leave(std::uint64_t sid) {
  sessions_.erase(sid);
  const auto drop = [sid](std::vector<std::uint64_t>& v) { v.erase(std::remove(v.begin(), v.end(), sid), v.end()); };
  drop(auto_subs_);
  for (auto it = subs_.begin(); it != subs_.end();) {
    drop(it->second);
    it = it->second.empty() ? subs_.erase(it) : std::next(it);
  }
  for (auto it = recv_.begin(); it != recv_.end();) {
    drop(it->second);
    it = it->second.empty() ? recv_.erase(it) : std::next(it);
  }
}

void Hub::do_add_receiver(std::uint64_t sid, const std::string& id) {
  if (!sessions_.count(sid)) return;
  auto& v = recv_[id];
  if (std::find(v.begin(), v.end(), sid) != v.end()) return;
  v.push_back(sid);
  // The daemon may have published the hello before this registration arrived (e.g. from inside
  // ingest_start): the ack is then the stream's current hello.
  if (const auto it = streams_.find(id); it != streams_.end()) send(sid, Msg{it->second.hello, MsgKind::hello, id});
}

void Hub::do_remove_receiver(std::uint64_t sid, const std::string& id) {
  const auto it = recv_.find(id);
  if (it == recv_.end()) return;
  it->second.erase(std::remove(it->second.begin(), it->second.end(), sid), it->second.end());
  if (it->second.empty()) recv_.erase(it);
}

void Hub::retarget_auto() {
  const std::string next = ingest_order_.empty() ? std::string("mic") : ingest_order_.back();
  if (next == auto_target_) return;
  auto_target_ = next;
  if (!auto_subs_.empty()) send_all(auto_subs_, hello_msg(next));
}

void Hub::do_hello(const std::string& id, std::shared_ptr<const std::string> hello, long long epoch, bool ingest) {
  auto& st = streams_[id];
  const long long prev_epoch = st.hello ? st.epoch : std::numeric_limits<long long>::min();
  st.hello = hello;
  st.epoch = epoch;
  auto& order = ingest_order_;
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
  if (const auto s = subs_.find(id); s != subs_.end()) send_all(s->second, m);
  if (const auto r = recv_.find(id); r != recv_.end()) send_all(r->second, m);
  const std::string before = auto_target_;
  retarget_auto();  // sends the new target's hello (this one, if it is the new target)
  if (before == auto_target_ && auto_target_ == id) send_all(auto_subs_, m);
}

void Hub::do_frame(const std::string& id, const std::shared_ptr<const std::string>& frame) {
  const Msg m{frame, MsgKind::frame, id};
  if (const auto s = subs_.find(id); s != subs_.end()) send_all(s->second, m);
  if (auto_target_ == id) send_all(auto_subs_, m);
}

void Hub::do_end(const std::string& id, std::shared_ptr<const std::string> end) {
  const Msg m{std::move(end), MsgKind::end, id};
  if (const auto s = subs_.find(id); s != subs_.end()) send_all(s->second, m);
  if (auto_target_ == id) send_all(auto_subs_, m);
  streams_.erase(id);
  ingest_order_.erase(std::remove(ingest_order_.begin(), ingest_order_.end(), id), ingest_order_.end());
  retarget_auto();
}

void Hub::do_shutdown() {
  shutting_down_ = true;
  for (const auto& [sid, w] : sessions_)
    if (auto s = w.lock()) asio::post(s->executor(), [s] { s->shutdown(); });
}

}  // namespace behave::net::detail
