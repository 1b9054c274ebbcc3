// Network addresses in the configuration: hosts, host:port pairs and ZeroMQ endpoints, checked
// as strings before anything binds, with a reason when they are wrong.
// Thread safety: reentrant functions.
#pragma once

#include <string>

#include "behave/core/json_reader.hpp"

namespace behave::config {

// Every configuration error: the JSON path, the value and what is allowed (json_reader.hpp).
using ConfigError = core::JsonError;

// Each check returns an empty string when `text` is valid, else what is wrong with it.

// An IPv4 literal (dotted quad, no leading zeros), an IPv6 literal without brackets, or a host
// name (RFC 1123 labels of [A-Za-z0-9-], ≤ 253 characters; all-numeric names are IPv4).
std::string check_host(const std::string& text);
// "host:port": IPv4, [IPv6] or host name, then a decimal port 1–65535 (0 too if allowed).
std::string check_host_port(const std::string& text, bool allow_port_zero);
// A ZeroMQ TCP endpoint "tcp://host:port": host as check_host_port, or "*" (all interfaces);
// port 1–65535.
std::string check_zmq_tcp_endpoint(const std::string& text);

struct HostPort {
  std::string host;  // without brackets
  int port = 0;
};
// Splits a string that check_host_port accepts (throws ConfigError otherwise).
HostPort split_host_port(const std::string& text);
// Whether a host (as check_host accepts it, or "*") is a loopback address: 127.0.0.0/8, ::1,
// "localhost".
bool is_loopback_host(const std::string& host);

}  // namespace behave::config
