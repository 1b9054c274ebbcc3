#include "listener.hpp"

#include <chrono>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>

#include <boost/asio/post.hpp>
#include <boost/asio/strand.hpp>
#include <spdlog/logger.h>

#include "behave/net/bind_error.hpp"
#include "http_session.hpp"

namespace behave::net::detail {

Listener::Listener(asio::io_context& ioc, ServerContext& ctx, Hub& hub, const tcp::endpoint& ep)
    : ioc_(ioc), ctx_(ctx), hub_(hub), acceptor_(asio::make_strand(ioc)), retry_(acceptor_.get_executor()) {
  boost::system::error_code ec;
  const auto fail = [&](const char* what) {
    throw BindError(std::string("http: cannot ") + what + " " + endpoint_string(ep) + ": " + ec.message());
  };
  acceptor_.open(ep.protocol(), ec);
  if (ec) fail("open a socket for");
  acceptor_.set_option(asio::socket_base::reuse_address(true), ec);
  if (ec) fail("set SO_REUSEADDR on");
  acceptor_.bind(ep, ec);
  if (ec) fail("bind");
  acceptor_.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) fail("listen on");
}

tcp::endpoint Listener::local_endpoint() const {
  boost::system::error_code ec;
  return acceptor_.local_endpoint(ec);
}

void Listener::run() { do_accept(); }

void Listener::close() {
  asio::post(acceptor_.get_executor(), [this] {
    boost::system::error_code ec;
    acceptor_.close(ec);
    retry_.cancel();
  });
}

void Listener::do_accept() {
  acceptor_.async_accept(asio::make_strand(ioc_), [this](boost::system::error_code ec, tcp::socket s) {
    if (ctx_.stopping) return;
    if (ec) {
      if (ec == asio::error::operation_aborted) return;
      ctx_.log->warn("accept: {}", ec.message());
      retry_.expires_after(std::chrono::milliseconds(100));  // e.g. EMFILE: do not spin
      retry_.async_wait([this](boost::system::error_code e) {
        if (!e && !ctx_.stopping) do_accept();
      });
      return;
    }
    std::make_shared<HttpSession>(ctx_, hub_, std::move(s))->run();
    do_accept();
  });
}

}  // namespace behave::net::detail
