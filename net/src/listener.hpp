// The accept loop (as listener in Beast's chat-multi example): owns the listening socket, puts every
// accepted connection on a strand of its own and hands it to a new HttpSession (the WebSocket
// connection limits are applied there, at the upgrade). An accept error (e.g. EMFILE) is logged and
// retried after 100 ms; nothing is accepted once the server is stopping.
// Thread safety: constructed and run() by the controlling thread before the I/O threads start;
// close() from any thread (it posts to the acceptor's strand, where the accept loop runs).
#pragma once

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>

#include "hub.hpp"
#include "server_context.hpp"

namespace behave::net::detail {

class Listener {
 public:
  // Opens, binds and listens on `ep`; throws std::runtime_error naming the address and the system
  // error ("http: cannot bind 127.0.0.1:8765: Address already in use").
  Listener(asio::io_context& ioc, ServerContext& ctx, Hub& hub, const tcp::endpoint& ep);
  Listener(const Listener&) = delete;
  Listener& operator=(const Listener&) = delete;

  tcp::endpoint local_endpoint() const;
  void run();    // starts accepting
  void close();  // stops accepting

 private:
  void do_accept();

  asio::io_context& ioc_;
  ServerContext& ctx_;
  Hub& hub_;
  tcp::acceptor acceptor_;
  asio::steady_timer retry_;
};

}  // namespace behave::net::detail
