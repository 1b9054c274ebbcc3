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
#include "hub.hpp"
#include "ingest_session.hpp"
#include "server_context.hpp"
#include "subscriber_session.hpp"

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

struct HttpServer::Impl {
  Impl(HttpServerOptions o, ServerHandler& h, std::shared_ptr<spdlog::logger> l);
  ~Impl();

  void start();
  void stop();
  void run_io();
  void do_accept();

  ServerContext ctx;

  std::unique_ptr<asio::io_context> ioc;
  std::optional<detail::Hub> hub;
  std::optional<tcp::acceptor> acceptor;
  std::optional<asio::steady_timer> accept_retry;
  std::optional<asio::executor_work_guard<asio::io_context::executor_type>> work;
  std::vector<std::thread> threads;

  std::atomic<bool> start_called{false}, running{false}, stopped{false};
  std::atomic<std::uint16_t> bound_port{0};
};

namespace {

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
    std::shared_ptr<detail::WsSession> s;
    if (ingest)
      s = std::make_shared<detail::IngestSession>(srv_.ctx, *srv_.hub, std::move(stream_), std::move(*slot), remote_);
    else
      s = std::make_shared<detail::SubscriberSession>(srv_.ctx, *srv_.hub, std::move(stream_), std::move(*slot), target,
                                                      remote_);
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
  hub.emplace(*ioc, ctx);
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
  hub->shutdown();
  ctx.wait_for_no_clients(secs(ctx.opt.shutdown_grace_s) + std::chrono::seconds(1));
  const auto left = ctx.ws_clients.load();
  work.reset();
  ioc->stop();
  for (auto& t : threads) t.join();
  threads.clear();
  ctx.log->info("stopped{}", left > 0 ? " (" + std::to_string(left) + " WebSocket clients cut)" : std::string());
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
  impl_->hub->hello(stream_id, std::move(hello_json), is_ingest);
}

void HttpServer::stream_frame(const std::string& stream_id, std::shared_ptr<const std::string> frame_json) {
  if (impl_->stopped || !frame_json) return;
  impl_->hub->frame(stream_id, std::move(frame_json));
}

void HttpServer::stream_end(const std::string& stream_id, std::string end_json) {
  if (impl_->stopped) return;
  impl_->hub->end(stream_id, std::move(end_json));
}

std::string HttpServer::server_metrics_text() const { return detail::merge_metrics({}, impl_->ctx.families()); }

}  // namespace behave::net
