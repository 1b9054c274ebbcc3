// A listener (the HTTP/WebSocket server, the UDP audio ingest, the Greta ZeroMQ PUB) could not
// open or bind its address; the message names the key, the address and the system's reason.
// The daemon exits with its own status for it (behaved --help), so that a service manager can
// tell a busy port from a bad configuration.
#pragma once

#include <stdexcept>

namespace behave::net {

class BindError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace behave::net
