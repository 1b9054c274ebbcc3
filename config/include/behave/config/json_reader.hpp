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

// Parses JSON text; a syntax error names `source`, the line and the column.
nlohmann::json parse_json(const std::string& text, const std::string& source);
// Reads and parses a file; errors name the file.
nlohmann::json parse_json_file(const std::string& path);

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
  void read_enum(const std::string& key, std::string& out, const std::vector<std::string>& allowed);
  // A nested object, or nullptr-like empty object if absent.
  ObjectReader child(const std::string& key);
  bool has(const std::string& key) const;

  // Throws for any key that no read() asked for.
  void finish() const;

  std::string path_of(const std::string& key) const;

 private:
  const nlohmann::json* find(const std::string& key);
  const nlohmann::json& obj_;
  std::string path_;
  std::set<std::string> used_;
};

}  // namespace behave::config
