#include "behave/net/addresses.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>

#include <algorithm>
#include <cctype>
#include <stdexcept>
#include <string>

namespace behave::net {

namespace {

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool all_digits(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

std::string check_port(const std::string& p, bool allow_zero) {
  const std::string range = allow_zero ? "0-65535" : "1-65535";
  if (!all_digits(p)) return "the port \"" + p + "\" must be a decimal number " + range;
  if (p.size() > 1 && p[0] == '0') return "the port \"" + p + "\" has a leading zero";
  if (p.size() > 5 || std::stol(p) > 65535) return "the port " + p + " must be " + range;
  if (!allow_zero && std::stol(p) == 0) return "the port must be 1-65535 (0, an ephemeral port, is not allowed here)";
  return "";
}

bool valid_ipv6(const std::string& s) {
  in6_addr a{};
  return inet_pton(AF_INET6, s.c_str(), &a) == 1;
}
}  // namespace

std::string check_host(const std::string& h) {
  if (h.empty()) return "the host is empty";
  if (h.front() == '[') return "write an IPv6 address without brackets here";
  if (h.find(':') != std::string::npos)
    return valid_ipv6(h) ? "" : "\"" + h + "\" is not a valid IPv6 address";
  const bool numeric = std::all_of(h.begin(), h.end(), [](char c) { return (c >= '0' && c <= '9') || c == '.'; });
  if (numeric) {
    in_addr a{};
    return inet_pton(AF_INET, h.c_str(), &a) == 1 ? "" : "\"" + h + "\" is not a valid IPv4 address (a.b.c.d, each 0-255)";
  }
  if (h.size() > 253) return "the host name is longer than 253 characters";
  std::size_t start = 0;
  while (true) {
    const std::size_t dot = h.find('.', start);
    const std::string label = h.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    if (label.empty() || label.size() > 63) return "\"" + h + "\" is not a valid host name (empty or over-long label)";
    for (char c : label)
      if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-')
        return "\"" + h + "\" is not a valid host name (letters, digits, '-' and '.' only)";
    if (label.front() == '-' || label.back() == '-') return "\"" + h + "\" is not a valid host name (a label starts or ends with '-')";
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  return "";
}

std::string check_host_port(const std::string& t, bool allow_port_zero) {
  const std::string form = "expected host:port, e.g. 127.0.0.1:8766, [::1]:8766 or localhost:8766";
  if (t.empty()) return "empty; " + form;
  std::string host, port;
  if (t.front() == '[') {
    const auto close = t.find(']');
    if (close == std::string::npos) return "unclosed '['; " + form;
    host = t.substr(1, close - 1);
    if (!valid_ipv6(host)) return "\"" + host + "\" is not a valid IPv6 address";
    if (close + 1 >= t.size() || t[close + 1] != ':') return "no port after ']'; " + form;
    port = t.substr(close + 2);
  } else {
    const auto colon = t.find(':');
    if (colon == std::string::npos) return "no port; " + form;
    if (t.find(':', colon + 1) != std::string::npos) return "an IPv6 address needs brackets, e.g. [::1]:8766";
    host = t.substr(0, colon);
    port = t.substr(colon + 1);
    const std::string h = check_host(host);
    if (!h.empty()) return h;
  }
  return check_port(port, allow_port_zero);
}

std::string check_zmq_tcp_endpoint(const std::string& t) {
  const std::string scheme = "tcp://";
  if (t.rfind(scheme, 0) != 0) return "must start with tcp:// (e.g. tcp://127.0.0.1:5000, or tcp://*:5000 for all interfaces)";
  const std::string rest = t.substr(scheme.size());
  if (rest.rfind("*:", 0) == 0) return check_port(rest.substr(2), false);
  // host:* asks ZeroMQ for an ephemeral port (tests; the bound endpoint is logged).
  const bool ephemeral = rest.size() > 2 && rest.compare(rest.size() - 2, 2, ":*") == 0;
  const std::string hp = ephemeral ? rest.substr(0, rest.size() - 2) + ":1" : rest;
  if (std::string why = check_host_port(hp, false); !why.empty()) return why;
  // A PUB binds: ZeroMQ resolves no host names there ("localhost" fails at start-up with "No such
  // device"), so the configuration takes what it can bind: an IP address.
  std::string host = hp.substr(0, hp.rfind(':'));
  if (!host.empty() && host.front() == '[') host = host.substr(1, host.size() - 2);
  in_addr a4{};
  if (inet_pton(AF_INET, host.c_str(), &a4) != 1 && !valid_ipv6(host))
    return "\"" + host + "\" is a host name: the PUB binds an IP address (e.g. tcp://127.0.0.1:5000) or * (all interfaces)";
  return "";
}

HostPort split_host_port(const std::string& t) {
  const std::string why = check_host_port(t, true);
  if (!why.empty()) throw std::invalid_argument("\"" + t + "\": " + why);
  HostPort hp;
  const auto colon = t.rfind(':');
  hp.host = t.substr(0, colon);
  if (!hp.host.empty() && hp.host.front() == '[') hp.host = hp.host.substr(1, hp.host.size() - 2);
  hp.port = std::stoi(t.substr(colon + 1));
  return hp;
}

bool is_loopback_host(const std::string& host_in) {
  std::string h = host_in;
  if (h.size() >= 2 && h.front() == '[' && h.back() == ']') h = h.substr(1, h.size() - 2);
  if (lower(h) == "localhost") return true;
  in_addr a4{};
  if (inet_pton(AF_INET, h.c_str(), &a4) == 1) return (ntohl(a4.s_addr) >> 24) == 127;
  in6_addr a6{};
  if (inet_pton(AF_INET6, h.c_str(), &a6) == 1) {
    if (IN6_IS_ADDR_LOOPBACK(&a6)) return true;
    if (IN6_IS_ADDR_V4MAPPED(&a6)) return a6.s6_addr[12] == 127;
  }
  return false;
}

std::string check_ip(const std::string& h) {
  if (h.empty()) return "the host is empty";
  if (h.front() == '[') return "write an IPv6 address without brackets here";
  in_addr a4{};
  in6_addr a6{};
  if (inet_pton(AF_INET, h.c_str(), &a4) == 1 || inet_pton(AF_INET6, h.c_str(), &a6) == 1) return "";
  const std::string why = check_host(h);
  if (!why.empty()) return why;
  return "\"" + h + "\" is a host name: a listener binds an IP address (e.g. 127.0.0.1, ::1, 0.0.0.0, ::)";
}

std::string check_ip_port(const std::string& t) {
  const std::string why = check_host_port(t, true);
  if (!why.empty()) return why;
  std::string host = t.substr(0, t.rfind(':'));
  if (!host.empty() && host.front() == '[') host = host.substr(1, host.size() - 2);
  return check_ip(host);
}

std::string check_target(const std::string& t) { return check_host_port(t, false); }

std::string check_origin(const std::string& o) {
  const std::string form = "expected an Origin like https://example.com or http://host:8080 (scheme, host, optional port; no path)";
  std::string rest;
  if (o.rfind("http://", 0) == 0) rest = o.substr(7);
  else if (o.rfind("https://", 0) == 0) rest = o.substr(8);
  else return "the scheme must be http:// or https://; " + form;
  if (rest.find('/') != std::string::npos) return "no path or trailing '/' allowed; " + form;
  if (rest.empty()) return "no host; " + form;
  // With a port, it is host:port; without, a bare host or [IPv6].
  const bool bracketed = rest.front() == '[';
  const auto last_colon = rest.rfind(':');
  const bool has_port = bracketed ? (rest.find("]:") != std::string::npos) : last_colon != std::string::npos;
  if (has_port) return check_host_port(rest, false);
  if (bracketed) {
    if (rest.back() != ']') return "unclosed '['; " + form;
    return check_host_port(rest + ":1", false);  // validates the bracketed IPv6 address
  }
  return check_host(rest);
}

}  // namespace behave::net
