// Strict reading of JSON configuration objects: every value is checked, every error names its
// JSON path, the value and what is allowed, and unknown keys are rejected (style.md pattern 9).
// Thread safety: an ObjectReader is a short-lived local; the free functions are reentrant.
#pragma once

#include <cstdint>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace behave::config {

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Parses JSON text; a syntax error names `source`, the line and the column. A key repeated in
// one object (which JSON parsers otherwise resolve silently, last one wins) is an error naming
// its path; so is a number too large for a double.
nlohmann::json parse_json(const std::string& text, const std::string& source);
// Reads and parses a file; errors name the file.
nlohmann::json parse_json_file(const std::string& path);

// A value as shown in error messages: compact JSON, cut to 60 characters.
std::string show_json(const nlohmann::json& v);

// The candidate closest to `word` (edit distance, case-insensitive), if it is close enough to be
// a plausible typo; empty otherwise.
std::string closest_match(const std::string& word, const std::vector<std::string>& candidates);

// ---- Network addresses -----------------------------------------------------------------------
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

class ObjectReader {
 public:
  // `path` is the JSON path of obj, e.g. "http" (empty for the root).
  ObjectReader(const nlohmann::json& obj, std::string path);

  // Each reads `key` if present (leaving `out` at its default otherwise) and validates it.
  void read(const std::string& key, bool& out);
  void read(const std::string& key, std::int64_t& out, std::int64_t min, std::int64_t max);
  void read(const std::string& key, int& out, int min, int max);
  void read(const std::string& key, double& out, double min, double max);
  void read(const std::string& key, std::string& out);
  // A string of at most `max_length` bytes with no control characters (U+0000–U+001F, U+007F);
  // empty strings only if `allow_empty`.
  void read_text(const std::string& key, std::string& out, std::size_t max_length, bool allow_empty);
  // Enum errors list the allowed values and, for a near miss, suggest one.
  void read_enum(const std::string& key, std::string& out, const std::vector<std::string>& allowed);
  // An array of strings, each checked by `check` (empty string = valid, else the reason), with
  // at most `max_items` items; errors name the element, e.g. udp_out.targets[1].
  void read_string_array(const std::string& key, std::vector<std::string>& out, std::size_t max_items,
                         std::string (*check)(const std::string&) = nullptr);
  // An array of exactly `n` finite numbers in [min, max].
  void read_number_array(const std::string& key, std::vector<double>& out, std::size_t n, double min, double max);
  // "host:port" (check_host_port), a bare host (check_host), a ZeroMQ tcp:// endpoint.
  void read_host_port(const std::string& key, std::string& out, bool allow_port_zero);
  void read_host(const std::string& key, std::string& out);
  void read_zmq_tcp_endpoint(const std::string& key, std::string& out);
  // A nested object, or nullptr-like empty object if absent.
  ObjectReader child(const std::string& key);
  bool has(const std::string& key) const;
  // The raw value of `key` (nullptr if absent), which counts as read: for values whose shape
  // the caller checks itself.
  const nlohmann::json* get(const std::string& key);

  // Throws for any key that no read() asked for, suggesting the closest known key.
  void finish() const;

  std::string path_of(const std::string& key) const;

 private:
  const nlohmann::json* find(const std::string& key);
  const nlohmann::json& obj_;
  std::string path_;
  std::set<std::string> used_;
};

}  // namespace behave::config
