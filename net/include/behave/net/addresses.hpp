// Network addresses in option tables: hosts, host:port pairs, ZeroMQ endpoints and browser
// Origins, checked as strings before anything binds or connects, with a reason when they are wrong.
// Thread safety: reentrant functions.
#pragma once

#include <string>

namespace behave::net {

// Each check returns an empty string when `text` is valid, else what is wrong with it.

// An IPv4 literal (dotted quad, no leading zeros), an IPv6 literal without brackets, or a host
// name (RFC 1123 labels of [A-Za-z0-9-], ≤ 253 characters; all-numeric names are IPv4).
std::string check_host(const std::string& text);
// "host:port": IPv4, [IPv6] or host name, then a decimal port 1–65535 (0 too if allowed).
std::string check_host_port(const std::string& text, bool allow_port_zero);
// A ZeroMQ TCP endpoint "tcp://host:port": host as check_host_port, or "*" (all interfaces);
// port 1–65535, or "*" after a host: an ephemeral port.
std::string check_zmq_tcp_endpoint(const std::string& text);

struct HostPort {
  std::string host;  // without brackets
  int port = 0;
};
// An IP literal (v4, or v6 without brackets): what a listener can bind.
std::string check_ip(const std::string& text);
// "IP:port", port 0 allowed: a listener's address.
std::string check_ip_port(const std::string& text);
// A browser Origin: "http://host[:port]" or "https://host[:port]", no path.
std::string check_origin(const std::string& text);
// "host:port" with a port 1-65535 (check_host_port(text, false)): a destination.
std::string check_target(const std::string& text);

// Splits a string that check_host_port accepts (throws std::invalid_argument otherwise).
HostPort split_host_port(const std::string& text);
// Whether a host (as check_host accepts it, or "*") is a loopback address: 127.0.0.0/8, ::1,
// "localhost".
bool is_loopback_host(const std::string& host);

}  // namespace behave::net
