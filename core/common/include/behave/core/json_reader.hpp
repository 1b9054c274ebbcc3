// The project's one strict JSON reader, for every JSON document a user or a peer hands us (the
// daemon's configuration, bundle manifests, corpus.json, ...): parsing that names the source,
// line and column of a syntax error and refuses duplicate keys, and an ObjectReader that checks
// every value's type and range and names its JSON path, the value and what is allowed.
//
//   behaved.json: ws.max_clients = 0: must be 1-1024
//   behaved.json: ws.max_client: unknown key; did you mean "max_clients"? (allowed here: ...)
//   x.behave/manifest.json: inputs[5].max is NaN (null: NaN and Inf are not JSON)
//
// Errors are JsonError; callers prefix their source and may rethrow as their own error type.
// Thread safety: an ObjectReader is a short-lived local; the free functions are reentrant.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace behave::core {

class JsonError : public std::runtime_error {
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

class ObjectReader {
 public:
  // `path` is the JSON path of obj, e.g. "http" (empty for the root). Throws unless obj is an
  // object.
  ObjectReader(const nlohmann::json& obj, std::string path);

  // ---- Optional keys: each reads `key` if present (leaving `out` at its default otherwise)
  // and validates it; errors read "PATH = VALUE: must be ...".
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
  // at most `max_items` items, no repeats; errors name the element, e.g. udp_out.targets[1].
  void read_string_array(const std::string& key, std::vector<std::string>& out, std::size_t max_items,
                         std::string (*check)(const std::string&) = nullptr);
  // An array of exactly `n` finite numbers in [min, max].
  void read_number_array(const std::string& key, std::vector<double>& out, std::size_t n, double min, double max);
  // A string checked by `check` (empty string = valid, else the reason).
  void read_checked(const std::string& key, std::string& out, std::string (*check)(const std::string&));
  // A nested object (an empty one if absent).
  ObjectReader child(const std::string& key);

  // ---- Required keys: each fails with "PATH is missing" when absent; type errors read
  // "PATH must be ...". For documents written by programs (bundle manifests).
  std::string string_at(const std::string& key);
  std::int64_t integer_at(const std::string& key);
  double number_at(const std::string& key);  // finite; null (how NaN is written) is "is NaN"
  bool boolean_at(const std::string& key);
  const nlohmann::json& array_at(const std::string& key);
  ObjectReader child_at(const std::string& key);

  bool has(const std::string& key) const;
  // The raw value of `key` (nullptr if absent), which counts as read: for values whose shape
  // the caller checks itself.
  const nlohmann::json* get(const std::string& key);

  // Throws for any key that no read asked for, suggesting the closest known key and listing the
  // keys allowed here in the order they were read.
  void finish() const;

  std::string path_of(const std::string& key) const;
  [[noreturn]] void fail(const std::string& what) const { throw JsonError(what); }

 private:
  const nlohmann::json* find(const std::string& key);
  const nlohmann::json& required(const std::string& key);
  const nlohmann::json& obj_;
  std::string path_;
  std::vector<std::string> used_;  // in the order asked for
};

}  // namespace behave::core
