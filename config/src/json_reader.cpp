#include "behave/config/json_reader.hpp"

#include <cmath>
#include <fstream>
#include <sstream>

namespace behave::config {

namespace {
const nlohmann::json& empty_object() {
  static const nlohmann::json e = nlohmann::json::object();
  return e;
}
std::string show(const nlohmann::json& v) {
  std::string s = v.dump();
  if (s.size() > 60) s = s.substr(0, 57) + "...";
  return s;
}
}  // namespace

nlohmann::json parse_json(const std::string& text, const std::string& source) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    // Turn the byte offset into a line and column.
    std::size_t line = 1, col = 1;
    const std::size_t end = std::min<std::size_t>(e.byte == 0 ? 0 : e.byte - 1, text.size());
    for (std::size_t i = 0; i < end; ++i) {
      if (text[i] == '\n') { ++line; col = 1; } else { ++col; }
    }
    std::string what = e.what();
    const auto p = what.find("parse error");
    if (p != std::string::npos) what = what.substr(p);
    throw ConfigError(source + ":" + std::to_string(line) + ":" + std::to_string(col) + ": invalid JSON: " + what);
  }
}

nlohmann::json parse_json_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError(path + ": cannot be read");
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_json(ss.str(), path);
}

ObjectReader::ObjectReader(const nlohmann::json& obj, std::string path) : obj_(obj), path_(std::move(path)) {
  if (!obj_.is_object())
    throw ConfigError((path_.empty() ? std::string("(root)") : path_) + " = " + show(obj_) + ": must be an object");
}

std::string ObjectReader::path_of(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

bool ObjectReader::has(const std::string& key) const { return obj_.contains(key); }

const nlohmann::json* ObjectReader::find(const std::string& key) {
  used_.insert(key);
  const auto it = obj_.find(key);
  return it == obj_.end() ? nullptr : &*it;
}

void ObjectReader::read(const std::string& key, bool& out) {
  const auto* v = find(key);
  if (!v) return;
  if (!v->is_boolean()) throw ConfigError(path_of(key) + " = " + show(*v) + ": must be true or false");
  out = v->get<bool>();
}

void ObjectReader::read(const std::string& key, std::int64_t& out, std::int64_t min, std::int64_t max) {
  const auto* v = find(key);
  if (!v) return;
  if (!v->is_number_integer())
    throw ConfigError(path_of(key) + " = " + show(*v) + ": must be an integer " + std::to_string(min) + "-" +
                      std::to_string(max));
  const auto x = v->get<std::int64_t>();
  if (x < min || x > max)
    throw ConfigError(path_of(key) + " = " + std::to_string(x) + ": must be " + std::to_string(min) + "-" +
                      std::to_string(max));
  out = x;
}

void ObjectReader::read(const std::string& key, int& out, int min, int max) {
  std::int64_t x = out;
  read(key, x, min, max);
  out = static_cast<int>(x);
}

void ObjectReader::read(const std::string& key, double& out, double min, double max) {
  const auto* v = find(key);
  if (!v) return;
  std::ostringstream range;
  range << min << " to " << max;
  if (!v->is_number()) throw ConfigError(path_of(key) + " = " + show(*v) + ": must be a number " + range.str());
  const double x = v->get<double>();
  if (!std::isfinite(x) || x < min || x > max)
    throw ConfigError(path_of(key) + " = " + show(*v) + ": must be " + range.str());
  out = x;
}

void ObjectReader::read(const std::string& key, std::string& out) {
  const auto* v = find(key);
  if (!v) return;
  if (!v->is_string()) throw ConfigError(path_of(key) + " = " + show(*v) + ": must be a string");
  out = v->get<std::string>();
}

void ObjectReader::read_enum(const std::string& key, std::string& out, const std::vector<std::string>& allowed) {
  const auto* v = find(key);
  if (!v) return;
  std::string list;
  for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + ("\"" + a + "\"");
  if (!v->is_string()) throw ConfigError(path_of(key) + " = " + show(*v) + ": must be one of " + list);
  const auto s = v->get<std::string>();
  for (const auto& a : allowed)
    if (a == s) { out = s; return; }
  throw ConfigError(path_of(key) + " = " + show(*v) + ": must be one of " + list);
}

ObjectReader ObjectReader::child(const std::string& key) {
  const auto* v = find(key);
  return ObjectReader(v ? *v : empty_object(), path_of(key));
}

void ObjectReader::finish() const {
  for (auto it = obj_.begin(); it != obj_.end(); ++it) {
    if (used_.count(it.key())) continue;
    std::string list;
    for (const auto& k : used_) list += (list.empty() ? "" : ", ") + k;
    throw ConfigError(path_of(it.key()) + ": unknown key (allowed here: " + list + ")");
  }
}

}  // namespace behave::config
