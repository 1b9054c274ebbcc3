// Test clients for the HTTP/WebSocket server: blocking calls with a timeout on every operation
// (a bug fails the test instead of hanging it). Boost stays in ws_client.cpp.
// Thread safety: one object per thread; the free functions are independent.
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace behave::test {

using Headers = std::vector<std::pair<std::string, std::string>>;

struct HttpResult {
  int status = 0;                              // 0: no response (see error)
  std::map<std::string, std::string> headers;  // lower-case names
  std::string body;
  std::string error;
  std::string header(const std::string& lower_name) const {
    const auto it = headers.find(lower_name);
    return it == headers.end() ? std::string() : it->second;
  }
};

// One HTTP/1.1 request on a fresh connection to 127.0.0.1:port; the target is sent as given.
HttpResult http_request(std::uint16_t port, const std::string& method, const std::string& target,
                        const Headers& headers = {}, double timeout_s = 5);
inline HttpResult http_get(std::uint16_t port, const std::string& target, const Headers& headers = {},
                           double timeout_s = 5) {
  return http_request(port, "GET", target, headers, timeout_s);
}
// A GET with WebSocket upgrade headers, read as plain HTTP (101 on success, then dropped).
HttpResult upgrade_request(std::uint16_t port, const std::string& target, const Headers& headers = {},
                           double timeout_s = 5);
// Sends `bytes` as they are on a fresh connection and returns everything the server sends back
// until it closes the connection or timeout_s passes (closed says which).
struct RawResult {
  std::string received;
  bool closed = false;
};
RawResult raw_exchange(std::uint16_t port, const std::string& bytes, double timeout_s = 5);
// A WebSocket client that dies mid-message: the upgrade on `target`, one masked text message
// (`text`), a wait of settle_s for the server's answers, then the header of a binary message
// declaring `declared` payload bytes followed by only `sent` of them, and the socket closed
// (reset). True if every step up to the close succeeded.
bool ws_drop_mid_message(std::uint16_t port, const std::string& target, const std::string& text, std::size_t declared,
                         std::size_t sent, double settle_s = 0.3);
// Connects and sends nothing; true if the server closes the connection within timeout_s.
bool silent_connection_closed_within(std::uint16_t port, double timeout_s);

class WsClient {
 public:
  WsClient();
  ~WsClient();
  WsClient(const WsClient&) = delete;
  WsClient& operator=(const WsClient&) = delete;

  // rcvbuf > 0 sets SO_RCVBUF before connecting (a small window makes a stalled reader stall the
  // server's writes quickly). On an HTTP refusal, refused_status() is the status.
  bool connect(std::uint16_t port, const std::string& target, const Headers& headers = {}, double timeout_s = 5,
               int rcvbuf = 0);
  bool send_text(const std::string& s, double timeout_s = 5);
  bool send_binary(const void* data, std::size_t n, double timeout_s = 5);
  // The next message (text or binary); nullopt on timeout or when the connection ended.
  std::optional<std::string> read(double timeout_s = 5);
  // True once the connection ended within timeout_s (messages still unread are kept).
  bool wait_closed(double timeout_s = 5);
  bool closed() const;
  int close_code() const;  // the peer's close code, 0 if none (e.g. TCP dropped)
  int refused_status() const;
  void close();  // sends close 1000 and waits briefly
  const std::string& error() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace behave::test
