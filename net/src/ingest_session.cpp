#include "ingest_session.hpp"

#include <chrono>
#include <exception>
#include <utility>

#include <spdlog/logger.h>

#include "http_util.hpp"

namespace behave::net::detail {

IngestSession::IngestSession(ServerContext& ctx, Hub& hub, beast::tcp_stream&& stream, ClientSlot slot,
                             std::string remote, std::string url_stream)
    : WsSession(ctx, hub, std::move(stream), std::move(slot), std::move(remote)),
      poll_timer_(executor()),
      url_stream_(std::move(url_stream)) {}

IngestSession::~IngestSession() {
  if (stream_open_) {  // only when the io_context is destroyed with the session still open
    ctx_.open_ingest_streams.fetch_sub(1);
    try {
      ctx_.handler.ingest_stop(id_, ctx_.stopping ? "shutdown" : "disconnect");
    } catch (const std::exception& e) {
      ctx_.log->error("ws {}: ingest_stop threw: {}", id_, e.what());
    }
  }
}

void IngestSession::deliver(const Msg& m) {
  if (finished() || close_queued()) return;
  const auto it = recv_ids_.find(m.stream);
  if (it == recv_ids_.end()) return;
  if (m.kind == MsgKind::frame && !it->second) return;  // frames:false
  if (m.kind == MsgKind::end && !(stream_open_ && st_.stream_id == m.stream)) {
    recv_ids_.erase(it);
    hub_.remove_receiver(id_, m.stream);
  }
  enqueue(Item{m.text, m.kind == MsgKind::frame, 0});
}

void IngestSession::on_open(Clock::time_point now) {
  last_audio_ = no_stream_since_ = now;
  ctx_.log->info("ws {} {}: /v1/ingest connected", id_, remote_);
  hub_.join(weak_from_this(), id_, std::nullopt);
}

void IngestSession::on_message(bool text, const std::uint8_t* p, std::size_t n) {
  if (text)
    handle_text(std::string_view(reinterpret_cast<const char*>(p), n));
  else
    handle_binary(p, n);
}

// Idle streams, sockets without stream.
void IngestSession::on_housekeeping(Clock::time_point now) {
  if (close_queued()) return;
  const auto& o = ctx_.opt;
  if (stream_open_ && !st_.continuous && !reading_paused() && now - last_audio_ > secs(o.ingest_idle_s)) {
    ctx_.log->info("ws {}: stream {} idle for ws.ingest_idle_s, ending it", id_, st_.stream_id);
    end_stream("idle");
  } else if (!stream_open_ && now - no_stream_since_ > secs(o.no_stream_close_s)) {
    ctx_.log->info("ws {}: no stream for ws.no_stream_close_s, closing", id_);
    enqueue(Item{nullptr, false, static_cast<int>(websocket::close_code::normal)});
  }
}

void IngestSession::on_shutdown() { end_stream("shutdown"); }

void IngestSession::on_finish() {
  if (stream_open_) end_stream(ctx_.stopping ? "shutdown" : "disconnect");
  poll_timer_.cancel();
}

void IngestSession::count_error(std::string_view code) { ctx_.count_ingest_error(code); }

void IngestSession::handle_text(std::string_view s) {
  const auto m = parse_ingest_text(s, id_, url_stream_);
  switch (m.kind) {
    case IngestText::kBadJson: send_error("bad_json", m.error); break;
    case IngestText::kUnknownType: send_error("unknown_type", m.error); break;
    case IngestText::kStart:
      if (stream_open_)
        send_error("already_started", "stream \"" + st_.stream_id + "\" is open; send stop first");
      else if (!m.start_ok)
        send_error("bad_start", m.error);
      else if (ctx_.draining)
        send_error("draining", "the daemon is draining before it stops: it accepts no new stream (retry on another instance)");
      else
        start_stream(m.start);
      break;
    case IngestText::kStyle: {
      if (!m.start_ok) {
        send_error("bad_style", m.error);
        break;
      }
      if (!stream_open_) {
        send_error("not_started", "style without an open stream: send start first");
        break;
      }
      if (!m.style_stream.empty() && m.style_stream != st_.stream_id) {
        send_error("bad_style", "stream \"" + m.style_stream + "\" is not this connection's stream \"" + st_.stream_id + "\"");
        break;
      }
      style_request(st_.stream_id, std::string(s));
      break;
    }
    case IngestText::kStop:
      if (!stream_open_)
        send_error("not_started", "stop without an open stream");
      else
        end_stream("stop");
      break;
  }
}

void IngestSession::handle_binary(const std::uint8_t* p, std::size_t n) {
  if (!stream_open_) {
    send_error("not_started", "audio without an open stream: send start first");
    return;
  }
  const auto r = decode_pcm(p, n, st_.format, st_.channels, mono_);
  if (!r.code.empty()) {
    send_error(r.code, r.message);
    return;
  }
  if (r.clipped > 0) {
    ctx_.clipped_samples.fetch_add(r.clipped);
    ctx_.count_ingest_error("clipped_samples");
    if (!clip_reported_) {
      clip_reported_ = true;
      send_error("clipped_samples",
                 std::to_string(r.clipped) + " f32 samples beyond ±1 clipped (reported once per stream)", 0, false);
    }
  }
  double buffered = 0;
  try {
    buffered = ctx_.handler.ingest_audio(id_, mono_.data(), mono_.size());
  } catch (const std::exception& e) {
    ctx_.log->error("ws {}: ingest_audio threw: {}", id_, e.what());
    send_error("internal", "the daemon failed to take the audio", static_cast<int>(websocket::close_code::internal_error));
    return;
  }
  last_audio_ = Clock::now();
  if (buffered > ctx_.opt.ingest_buffer_s) {
    pause_reading();  // TCP backpressure: the next read waits for the pipeline
    arm_poll();
  }
}

void IngestSession::arm_poll() {
  poll_timer_.expires_after(std::chrono::milliseconds(20));
  poll_timer_.async_wait(beast::bind_front_handler(&IngestSession::on_poll,
                                                   std::static_pointer_cast<IngestSession>(shared_from_this())));
}

void IngestSession::on_poll(beast::error_code ec) {
  if (ec || finished() || !reading_paused()) return;
  double b = 0;
  if (stream_open_) {
    try {
      b = ctx_.handler.buffered_seconds(id_);
    } catch (const std::exception& e) {
      ctx_.log->error("ws {}: buffered_seconds threw: {}", id_, e.what());
    }
  }
  if (b > ctx_.opt.ingest_buffer_s) {
    arm_poll();
    return;
  }
  last_audio_ = Clock::now();
  peer_seen(last_audio_);
  resume_reading();
}

void IngestSession::start_stream(const IngestStart& s) {
  auto cur = ctx_.open_ingest_streams.load();
  do {
    if (cur >= static_cast<std::int64_t>(ctx_.opt.max_ingest)) {
      send_error("too_many_streams", std::to_string(cur) + " WebSocket ingest streams are open (ws.max_ingest)");
      return;
    }
  } while (!ctx_.open_ingest_streams.compare_exchange_weak(cur, cur + 1));
  std::string message, code;
  try {
    code = ctx_.handler.ingest_start(id_, s, message);
  } catch (const std::exception& e) {
    ctx_.log->error("ws {}: ingest_start threw: {}", id_, e.what());
    code = "internal";
    message = "the daemon could not open the stream";
  }
  if (!code.empty()) {
    ctx_.open_ingest_streams.fetch_sub(1);
    ctx_.log->info("ws {}: start of stream {} refused: {} {}", id_, s.stream_id, code, message);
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
  if (!had) hub_.add_receiver(id_, s.stream_id);
  ctx_.log->info("ws {} {}: stream {} started ({} Hz, {}, {} ch)", id_, remote_, s.stream_id, s.sample_rate,
                 s.format == PcmFormat::s16le ? "s16le" : "f32le", s.channels);
}

void IngestSession::end_stream(const char* reason) {
  if (!stream_open_) return;
  stream_open_ = false;
  ctx_.open_ingest_streams.fetch_sub(1);
  ctx_.log->info("ws {}: stream {} ended ({})", id_, st_.stream_id, reason);
  try {
    ctx_.handler.ingest_stop(id_, reason);
  } catch (const std::exception& e) {
    ctx_.log->error("ws {}: ingest_stop threw: {}", id_, e.what());
  }
  no_stream_since_ = Clock::now();
  if (reading_paused()) {
    poll_timer_.cancel();
    resume_reading();
  }
}

}  // namespace behave::net::detail
