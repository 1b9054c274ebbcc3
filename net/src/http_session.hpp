// One accepted TCP connection while it speaks HTTP/1.1 (keep-alive, 16 KiB header and body limits,
// http.handshake_timeout_s per request and response): GET /healthz, /metrics (token), the viewer's
// files below web_root, /v1/audio; on /v1/frames and /v1/ingest the token, Origin, upgrade
// (websocket::is_upgrade), ?stream= and connection-limit checks, after which the socket goes to a
// new SubscriberSession or IngestSession holding the reserved ClientSlot. Request targets are
// logged without their query string (it may carry the token).
// Thread safety: touched only on its socket's strand.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include "http_util.hpp"
#include "hub.hpp"
#include "server_context.hpp"

namespace behave::net::detail {

namespace beast = boost::beast;
namespace http = beast::http;

class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(ServerContext& ctx, Hub& hub, tcp::socket&& socket);

  void run();

 private:
  using Response = http::response<http::string_body>;

  void do_read();
  void on_read(beast::error_code ec, std::size_t);
  std::shared_ptr<Response> make(http::status st, bool keep_alive, std::string_view type, std::string body,
                                 unsigned version);
  std::shared_ptr<Response> error(http::status st, const http::request<http::string_body>& req, std::string_view code,
                                  std::string_view message = {}, bool keep_alive = true);
  bool authorized(const http::request<http::string_body>& req, const Target& t) const;
  bool resolve_static(const std::string& path, fs::path& out) const;
  void handle(http::request<http::string_body>&& req);
  void unauthorized(const http::request<http::string_body>& req, bool ws, std::string_view path);
  void upgrade(http::request<http::string_body>&& req, const Target& t, bool ingest);
  void serve_file(const http::request<http::string_body>& req, const fs::path& file);
  void write(std::shared_ptr<Response> res);

  ServerContext& ctx_;
  Hub& hub_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::string remote_;
};

}  // namespace behave::net::detail
