#include "ws_client.hpp"

#include <array>
#include <chrono>
#include <deque>
#include <functional>

#include <boost/asio/connect.hpp>
#include <boost/asio/write.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

namespace behave::test {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = asio::ip::tcp;

namespace {

std::chrono::steady_clock::duration secs(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(s));
}

// Runs `ioc` until `done()` or the timeout; false on timeout.
template <class Pred>
bool run_until(asio::io_context& ioc, double timeout_s, Pred done) {
  const auto deadline = std::chrono::steady_clock::now() + secs(timeout_s);
  while (!done()) {
    const auto now = std::chrono::steady_clock::now();
    if (now >= deadline) return false;
    ioc.restart();
    ioc.run_one_for(deadline - now);
  }
  return true;
}

std::string lower(std::string s) {
  for (auto& c : s)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  return s;
}

HttpResult request(std::uint16_t port, const std::string& method, const std::string& target, const Headers& headers,
                   double timeout_s, bool upgrade) {
  HttpResult r;
  asio::io_context ioc;
  beast::tcp_stream stream(ioc);
  bool done = false;
  beast::error_code ec;
  stream.expires_after(secs(timeout_s));
  stream.async_connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port), [&](beast::error_code e) {
    ec = e;
    done = true;
  });
  if (!run_until(ioc, timeout_s, [&] { return done; }) || ec) {
    r.error = "connect: " + (ec ? ec.message() : std::string("timeout"));
    return r;
  }
  http::request<http::string_body> req(http::string_to_verb(method), target, 11);
  req.set(http::field::host, "127.0.0.1:" + std::to_string(port));
  if (upgrade) {
    req.set(http::field::connection, "Upgrade");
    req.set(http::field::upgrade, "websocket");
    req.set(http::field::sec_websocket_key, "dGhlIHNhbXBsZSBub25jZQ==");
    req.set(http::field::sec_websocket_version, "13");
  }
  for (const auto& [k, v] : headers) req.set(k, v);
  req.prepare_payload();
  done = false;
  http::async_write(stream, req, [&](beast::error_code e, std::size_t) {
    ec = e;
    done = true;
  });
  if (!run_until(ioc, timeout_s, [&] { return done; }) || ec) {
    r.error = "write: " + (ec ? ec.message() : std::string("timeout"));
    return r;
  }
  beast::flat_buffer buf;
  http::response_parser<http::string_body> parser;
  parser.body_limit(64 * 1024 * 1024);
  done = false;
  http::async_read(stream, buf, parser, [&](beast::error_code e, std::size_t) {
    ec = e;
    done = true;
  });
  if (!run_until(ioc, timeout_s, [&] { return done; }) || ec) {
    r.error = "read: " + (ec ? ec.message() : std::string("timeout"));
    return r;
  }
  const auto& res = parser.get();
  r.status = static_cast<int>(res.result_int());
  for (const auto& f : res) r.headers[lower(std::string(f.name_string()))] = std::string(f.value());
  r.body = res.body();
  return r;
}

}  // namespace

HttpResult http_request(std::uint16_t port, const std::string& method, const std::string& target,
                        const Headers& headers, double timeout_s) {
  return request(port, method, target, headers, timeout_s, false);
}

HttpResult upgrade_request(std::uint16_t port, const std::string& target, const Headers& headers, double timeout_s) {
  return request(port, "GET", target, headers, timeout_s, true);
}

RawResult raw_exchange(std::uint16_t port, const std::string& bytes, double timeout_s) {
  RawResult r;
  asio::io_context ioc;
  tcp::socket s(ioc);
  beast::error_code ec;
  s.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port), ec);
  if (ec) return r;
  asio::write(s, asio::buffer(bytes), ec);
  std::array<char, 4096> buf;
  std::function<void()> next = [&] {
    s.async_read_some(asio::buffer(buf), [&](beast::error_code e, std::size_t n) {
      r.received.append(buf.data(), n);
      if (e) {
        r.closed = true;
        return;
      }
      next();
    });
  };
  next();
  if (!run_until(ioc, timeout_s, [&] { return r.closed; })) {
    s.close(ec);  // our close, not the server's
    ioc.restart();
    ioc.run_for(std::chrono::milliseconds(50));
    r.closed = false;
  }
  return r;
}

namespace {
// A client frame (RFC 6455 §5.2): FIN, the opcode, the masked payload length, a zero mask.
std::string ws_frame_header(int opcode, std::size_t len) {
  std::string h;
  h.push_back(static_cast<char>(0x80 | opcode));
  if (len < 126) {
    h.push_back(static_cast<char>(0x80 | len));
  } else if (len < 65536) {
    h.push_back(static_cast<char>(0x80 | 126));
    h.push_back(static_cast<char>(len >> 8));
    h.push_back(static_cast<char>(len & 0xff));
  } else {
    h.push_back(static_cast<char>(0x80 | 127));
    for (int i = 7; i >= 0; --i) h.push_back(static_cast<char>((static_cast<std::uint64_t>(len) >> (8 * i)) & 0xff));
  }
  h.append(4, '\0');  // mask 0: the payload is sent as is
  return h;
}
}  // namespace

bool ws_drop_mid_message(std::uint16_t port, const std::string& target, const std::string& text, std::size_t declared,
                         std::size_t sent, double settle_s) {
  asio::io_context ioc;
  tcp::socket s(ioc);
  beast::error_code ec;
  s.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port), ec);
  if (ec) return false;
  const std::string req = "GET " + target +
                          " HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                          "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";
  asio::write(s, asio::buffer(req), ec);
  if (ec) return false;
  std::string got;
  std::array<char, 4096> buf;
  bool done = false;
  std::function<void()> next = [&] {
    s.async_read_some(asio::buffer(buf), [&](beast::error_code e, std::size_t n) {
      got.append(buf.data(), n);
      if (e) {
        done = true;
        return;
      }
      next();
    });
  };
  next();
  run_until(ioc, 3, [&] { return got.find("\r\n\r\n") != std::string::npos || done; });
  if (got.rfind("HTTP/1.1 101", 0) != 0) return false;
  asio::write(s, asio::buffer(ws_frame_header(1, text.size()) + text), ec);
  if (ec) return false;
  run_until(ioc, settle_s, [&] { return done; });
  const std::string partial = ws_frame_header(2, declared) + std::string(sent, '\0');
  asio::write(s, asio::buffer(partial), ec);
  if (ec) return false;
  s.set_option(asio::socket_base::linger(true, 0), ec);  // close with a reset, as a dying peer
  s.close(ec);
  ioc.restart();
  ioc.run_for(std::chrono::milliseconds(20));
  return true;
}

bool silent_connection_closed_within(std::uint16_t port, double timeout_s) {
  asio::io_context ioc;
  tcp::socket s(ioc);
  beast::error_code ec;
  s.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port), ec);
  if (ec) return false;
  char c;
  bool done = false;
  s.async_read_some(asio::buffer(&c, 1), [&](beast::error_code e, std::size_t) {
    ec = e;
    done = true;
  });
  const bool ok = run_until(ioc, timeout_s, [&] { return done; });
  if (!ok) {
    s.close(ec);
    ioc.restart();
    ioc.run_for(std::chrono::milliseconds(100));
  }
  return ok;
}

struct WsClient::Impl {
  asio::io_context ioc;
  websocket::stream<beast::tcp_stream> ws{ioc};
  beast::flat_buffer rbuf;
  std::deque<std::string> inbox;
  bool reading = false, ended = false, connected = false;
  int close_code = 0, refused = 0;
  std::string error;

  void start_read() {
    if (reading || ended || !connected) return;
    reading = true;
    ws.async_read(rbuf, [this](beast::error_code ec, std::size_t) {
      reading = false;
      if (ec) {
        ended = true;
        if (ec == websocket::error::closed) close_code = ws.reason().code;
        error = ec.message();
        return;
      }
      inbox.push_back(beast::buffers_to_string(rbuf.data()));
      rbuf.consume(rbuf.size());
      start_read();
    });
  }

  bool write(const void* data, std::size_t n, bool text, double timeout_s) {
    if (ended || !connected) return false;
    ws.text(text);
    bool done = false;
    beast::error_code ec;
    ws.async_write(asio::buffer(data, n), [&](beast::error_code e, std::size_t) {
      ec = e;
      done = true;
    });
    start_read();
    if (!run_until(ioc, timeout_s, [&] { return done; })) {
      error = "write timeout";
      // The write is still pending and refers to `done`/`ec` on this frame: cut the connection and
      // let it complete before returning.
      beast::get_lowest_layer(ws).close();
      ioc.restart();
      run_until(ioc, 5, [&] { return done; });
      ended = true;
      return false;
    }
    if (ec) {
      error = ec.message();
      return false;
    }
    return true;
  }
};

WsClient::WsClient() : impl_(std::make_unique<Impl>()) {}

WsClient::~WsClient() {
  auto& i = *impl_;
  beast::error_code ec;
  beast::get_lowest_layer(i.ws).socket().close(ec);
  i.ioc.restart();
  i.ioc.run_for(std::chrono::milliseconds(200));
}

bool WsClient::connect(std::uint16_t port, const std::string& target, const Headers& headers, double timeout_s,
                       int rcvbuf) {
  auto& i = *impl_;
  beast::error_code ec;
  auto& sock = beast::get_lowest_layer(i.ws).socket();
  sock.open(tcp::v4(), ec);
  if (rcvbuf > 0) sock.set_option(asio::socket_base::receive_buffer_size(rcvbuf), ec);
  bool done = false;
  beast::get_lowest_layer(i.ws).expires_after(secs(timeout_s));
  beast::get_lowest_layer(i.ws).async_connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port),
                                              [&](beast::error_code e) {
                                                ec = e;
                                                done = true;
                                              });
  if (!run_until(i.ioc, timeout_s, [&] { return done; }) || ec) {
    i.error = "connect: " + (ec ? ec.message() : std::string("timeout"));
    return false;
  }
  i.ws.set_option(websocket::stream_base::decorator([headers](websocket::request_type& req) {
    for (const auto& [k, v] : headers) req.set(k, v);
  }));
  websocket::response_type res;
  done = false;
  i.ws.async_handshake(res, "127.0.0.1:" + std::to_string(port), target, [&](beast::error_code e) {
    ec = e;
    done = true;
  });
  if (!run_until(i.ioc, timeout_s, [&] { return done; }) || ec) {
    i.error = "handshake: " + (ec ? ec.message() : std::string("timeout"));
    i.refused = static_cast<int>(res.result_int());
    return false;
  }
  beast::get_lowest_layer(i.ws).expires_never();
  i.ws.read_message_max(0);
  i.connected = true;
  return true;
}

bool WsClient::send_text(const std::string& s, double timeout_s) { return impl_->write(s.data(), s.size(), true, timeout_s); }

bool WsClient::send_binary(const void* data, std::size_t n, double timeout_s) {
  return impl_->write(data, n, false, timeout_s);
}

std::optional<std::string> WsClient::read(double timeout_s) {
  auto& i = *impl_;
  i.start_read();
  run_until(i.ioc, timeout_s, [&] { return !i.inbox.empty() || i.ended; });
  if (i.inbox.empty()) return std::nullopt;
  std::string m = std::move(i.inbox.front());
  i.inbox.pop_front();
  return m;
}

bool WsClient::wait_closed(double timeout_s) {
  auto& i = *impl_;
  i.start_read();
  return run_until(i.ioc, timeout_s, [&] { return i.ended; });
}

bool WsClient::closed() const { return impl_->ended; }
int WsClient::close_code() const { return impl_->close_code; }
int WsClient::refused_status() const { return impl_->refused; }
const std::string& WsClient::error() const { return impl_->error; }

void WsClient::close() {
  auto& i = *impl_;
  if (!i.connected || i.ended) return;
  bool done = false;
  i.ws.async_close(websocket::close_code::normal, [&](beast::error_code) { done = true; });
  i.start_read();
  if (!run_until(i.ioc, 2, [&] { return done; })) {
    beast::get_lowest_layer(i.ws).close();
    i.ioc.restart();
    run_until(i.ioc, 2, [&] { return done; });
  }
  i.ended = true;
}

}  // namespace behave::test
