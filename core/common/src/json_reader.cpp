#include "behave/core/json_reader.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

namespace behave::core {

namespace {
const nlohmann::json& empty_object() {
  static const nlohmann::json e = nlohmann::json::object();
  return e;
}

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Optimal string alignment distance (Levenshtein plus adjacent transpositions).
std::size_t edit_distance(const std::string& a, const std::string& b) {
  const std::size_t n = a.size(), m = b.size();
  std::vector<std::vector<std::size_t>> d(n + 1, std::vector<std::size_t>(m + 1, 0));
  for (std::size_t i = 0; i <= n; ++i) d[i][0] = i;
  for (std::size_t j = 0; j <= m; ++j) d[0][j] = j;
  for (std::size_t i = 1; i <= n; ++i)
    for (std::size_t j = 1; j <= m; ++j) {
      const std::size_t cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1]) d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  return d[n][m];
}

// Bytes that would not print as themselves (control characters, bytes of invalid or non-ASCII
// UTF-8 quoted back from the input) as \xNN.
std::string printable(const std::string& s) {
  std::string out;
  for (const unsigned char c : s) {
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      char b[5];
      std::snprintf(b, sizeof b, "\\x%02x", c);
      out += b;
    }
  }
  return out;
}

std::string did_you_mean(const std::string& word, const std::vector<std::string>& candidates) {
  const std::string best = closest_match(word, candidates);
  return best.empty() ? std::string() : "; did you mean \"" + best + "\"?";
}

// The JSON path of a key inside the object being parsed (for duplicate-key errors).
struct PathFrame {
  bool is_object = true;
  std::set<std::string> keys;
  std::string key;
  std::size_t index = 0;
};

std::string join_path(const std::vector<PathFrame>& stack, std::size_t frames) {
  std::string p;
  for (std::size_t i = 0; i < frames; ++i) {
    if (stack[i].is_object) {
      if (!p.empty()) p += '.';
      p += stack[i].key;
    } else {
      p += '[';
      p += std::to_string(stack[i].index);
      p += ']';
    }
  }
  return p;
}

}  // namespace

std::string show_json(const nlohmann::json& v) {
  std::string s = v.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  if (s.size() > 60) {
    std::size_t cut = 57;
    while (cut > 0 && (static_cast<unsigned char>(s[cut]) & 0xC0) == 0x80) --cut;  // keep UTF-8 whole
    s = s.substr(0, cut) + "...";
  }
  return s;
}

std::string closest_match(const std::string& word, const std::vector<std::string>& candidates) {
  const std::string w = lower(word);
  std::string best;
  std::size_t best_d = std::numeric_limits<std::size_t>::max();
  for (const auto& c : candidates) {
    const std::string lc = lower(c);
    std::size_t d = edit_distance(w, lc);
    // A prefix of at least 3 characters ("max_client" for "max_clients") counts as close.
    if (w.size() >= 3 && lc.size() >= 3 && (lc.rfind(w, 0) == 0 || w.rfind(lc, 0) == 0)) d = std::min<std::size_t>(d, 1);
    if (d < best_d) { best_d = d; best = c; }
  }
  const std::size_t len = std::max<std::size_t>(w.size(), 1);
  const std::size_t limit = len <= 4 ? 1 : len <= 8 ? 2 : 3;
  return best_d <= limit && best_d < len ? best : std::string();
}

nlohmann::json parse_json(const std::string& text, const std::string& source) {
  std::vector<PathFrame> stack;
  const nlohmann::json::parser_callback_t cb = [&](int, nlohmann::json::parse_event_t ev, nlohmann::json& parsed) {
    using E = nlohmann::json::parse_event_t;
    switch (ev) {
      case E::object_start: stack.push_back(PathFrame{true, {}, {}, 0}); break;
      case E::array_start: stack.push_back(PathFrame{false, {}, {}, 0}); break;
      case E::key: {
        auto& top = stack.back();
        const auto k = parsed.get<std::string>();
        if (!top.keys.insert(k).second) {
          std::string p = join_path(stack, stack.size() - 1);
          throw JsonError(source + ": " + (p.empty() ? k : p + "." + k) +
                            ": duplicate key (each key may appear once in an object)");
        }
        top.key = k;
        break;
      }
      case E::object_end:
      case E::array_end:
        stack.pop_back();
        if (!stack.empty() && !stack.back().is_object) ++stack.back().index;
        break;
      case E::value:
        if (!stack.empty() && !stack.back().is_object) ++stack.back().index;
        break;
    }
    return true;
  };
  try {
    return nlohmann::json::parse(text, cb);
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
    throw JsonError(source + ":" + std::to_string(line) + ":" + std::to_string(col) + ": invalid JSON: " + printable(what));
  } catch (const nlohmann::json::exception& e) {
    // e.g. out_of_range 406, "number overflow parsing '1e400'" (no position is reported).
    std::string what = e.what();
    const auto p = what.find("] ");
    if (p != std::string::npos) what = what.substr(p + 2);
    throw JsonError(source + ": invalid JSON: " + what);
  }
}

nlohmann::json parse_json_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw JsonError(path + ": cannot be read");
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_json(ss.str(), path);
}

// ---- ObjectReader --------------------------------------------------------------------------------

ObjectReader::ObjectReader(const nlohmann::json& obj, std::string path) : obj_(obj), path_(std::move(path)) {
  if (!obj_.is_object())
    throw JsonError((path_.empty() ? std::string("(root)") : path_) + " = " + show_json(obj_) + ": must be an object");
}

std::string ObjectReader::path_of(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

bool ObjectReader::has(const std::string& key) const { return obj_.contains(key); }

const nlohmann::json* ObjectReader::find(const std::string& key) {
  if (std::find(used_.begin(), used_.end(), key) == used_.end()) used_.push_back(key);
  const auto it = obj_.find(key);
  return it == obj_.end() ? nullptr : &*it;
}

const nlohmann::json* ObjectReader::get(const std::string& key) { return find(key); }

void ObjectReader::read(const std::string& key, bool& out) {
  const auto* v = find(key);
  if (!v) return;
  if (!v->is_boolean()) throw JsonError(path_of(key) + " = " + show_json(*v) + ": must be true or false");
  out = v->get<bool>();
}

void ObjectReader::read(const std::string& key, std::int64_t& out, std::int64_t min, std::int64_t max) {
  const auto* v = find(key);
  if (!v) return;
  if (!v->is_number_integer())
    throw JsonError(path_of(key) + " = " + show_json(*v) + ": must be an integer " + std::to_string(min) + "-" +
                      std::to_string(max));
  // Integers above INT64_MAX arrive as unsigned; they are out of every range.
  if (v->is_number_unsigned() && v->get<std::uint64_t>() > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()))
    throw JsonError(path_of(key) + " = " + show_json(*v) + ": must be " + std::to_string(min) + "-" + std::to_string(max));
  const auto x = v->get<std::int64_t>();
  if (x < min || x > max)
    throw JsonError(path_of(key) + " = " + std::to_string(x) + ": must be " + std::to_string(min) + "-" +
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
  if (!v->is_number()) throw JsonError(path_of(key) + " = " + show_json(*v) + ": must be a number " + range.str());
  const double x = v->get<double>();
  if (!std::isfinite(x) || x < min || x > max)
    throw JsonError(path_of(key) + " = " + show_json(*v) + ": must be " + range.str());
  out = x;
}

void ObjectReader::read(const std::string& key, std::string& out) {
  const auto* v = find(key);
  if (!v) return;
  if (!v->is_string()) throw JsonError(path_of(key) + " = " + show_json(*v) + ": must be a string");
  out = v->get<std::string>();
}

void ObjectReader::read_text(const std::string& key, std::string& out, std::size_t max_length, bool allow_empty) {
  std::string s = out;
  read(key, s);
  if (!has(key)) return;
  const std::string shown = show_json(nlohmann::json(s));
  if (s.empty() && !allow_empty) throw JsonError(path_of(key) + " = \"\": must not be empty");
  if (s.size() > max_length)
    throw JsonError(path_of(key) + " = " + shown + ": must be at most " + std::to_string(max_length) + " bytes");
  for (char c : s)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f)
      throw JsonError(path_of(key) + " = " + shown + ": must not contain control characters");
  out = s;
}

void ObjectReader::read_enum(const std::string& key, std::string& out, const std::vector<std::string>& allowed) {
  const auto* v = find(key);
  if (!v) return;
  std::string list;
  for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + ("\"" + a + "\"");
  if (!v->is_string()) throw JsonError(path_of(key) + " = " + show_json(*v) + ": must be one of " + list);
  const auto s = v->get<std::string>();
  for (const auto& a : allowed)
    if (a == s) { out = s; return; }
  throw JsonError(path_of(key) + " = " + show_json(*v) + ": must be one of " + list + did_you_mean(s, allowed));
}

void ObjectReader::read_string_array(const std::string& key, std::vector<std::string>& out, std::size_t max_items,
                                     std::string (*check)(const std::string&)) {
  const auto* v = find(key);
  if (!v) return;
  if (!v->is_array()) throw JsonError(path_of(key) + " = " + show_json(*v) + ": must be an array of strings");
  if (v->size() > max_items)
    throw JsonError(path_of(key) + " = " + show_json(*v) + ": must have at most " + std::to_string(max_items) + " items");
  std::vector<std::string> r;
  for (std::size_t i = 0; i < v->size(); ++i) {
    const auto& e = (*v)[i];
    const std::string p = path_of(key) + "[" + std::to_string(i) + "]";
    if (!e.is_string()) throw JsonError(p + " = " + show_json(e) + ": must be a string");
    const auto s = e.get<std::string>();
    if (check) {
      const std::string why = check(s);
      if (!why.empty()) throw JsonError(p + " = " + show_json(e) + ": " + why);
    }
    if (std::find(r.begin(), r.end(), s) != r.end()) throw JsonError(p + " = " + show_json(e) + ": listed twice");
    r.push_back(s);
  }
  out = std::move(r);
}

void ObjectReader::read_number_array(const std::string& key, std::vector<double>& out, std::size_t n, double min,
                                     double max) {
  const auto* v = find(key);
  if (!v) return;
  std::ostringstream range;
  range << min << " to " << max;
  if (!v->is_array() || v->size() != n)
    throw JsonError(path_of(key) + " = " + show_json(*v) + ": must be an array of " + std::to_string(n) + " numbers " +
                      range.str());
  std::vector<double> r;
  for (std::size_t i = 0; i < n; ++i) {
    const auto& e = (*v)[i];
    const std::string p = path_of(key) + "[" + std::to_string(i) + "]";
    if (!e.is_number()) throw JsonError(p + " = " + show_json(e) + ": must be a number " + range.str());
    const double x = e.get<double>();
    if (!std::isfinite(x) || x < min || x > max) throw JsonError(p + " = " + show_json(e) + ": must be " + range.str());
    r.push_back(x);
  }
  out = std::move(r);
}

void ObjectReader::read_checked(const std::string& key, std::string& out, std::string (*check)(const std::string&)) {
  std::string s = out;
  read(key, s);
  if (!has(key)) return;
  const std::string why = check(s);
  if (!why.empty()) throw JsonError(path_of(key) + " = " + show_json(nlohmann::json(s)) + ": " + why);
  out = s;
}

ObjectReader ObjectReader::child(const std::string& key) {
  const auto* v = find(key);
  return ObjectReader(v ? *v : empty_object(), path_of(key));
}

const nlohmann::json& ObjectReader::required(const std::string& key) {
  const auto* v = find(key);
  if (!v) fail(path_of(key) + " is missing");
  return *v;
}

std::string ObjectReader::string_at(const std::string& key) {
  const auto& v = required(key);
  if (!v.is_string()) fail(path_of(key) + " must be a string");
  return v.get<std::string>();
}

std::int64_t ObjectReader::integer_at(const std::string& key) {
  const auto& v = required(key);
  if (!v.is_number_integer() ||
      (v.is_number_unsigned() && v.get<std::uint64_t>() > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())))
    fail(path_of(key) + " must be an integer");
  return v.get<std::int64_t>();
}

double ObjectReader::number_at(const std::string& key) {
  const auto& v = required(key);
  if (v.is_null()) fail(path_of(key) + " is NaN (null: NaN and Inf are not JSON)");
  if (!v.is_number()) fail(path_of(key) + " must be a number");
  const double d = v.get<double>();
  if (std::isnan(d)) fail(path_of(key) + " is NaN");
  if (!std::isfinite(d)) fail(path_of(key) + " is infinite");
  return d;
}

bool ObjectReader::boolean_at(const std::string& key) {
  const auto& v = required(key);
  if (!v.is_boolean()) fail(path_of(key) + " must be true or false");
  return v.get<bool>();
}

const nlohmann::json& ObjectReader::array_at(const std::string& key) {
  const auto& v = required(key);
  if (!v.is_array()) fail(path_of(key) + " must be an array");
  return v;
}

ObjectReader ObjectReader::child_at(const std::string& key) {
  const auto& v = required(key);
  if (!v.is_object()) fail(path_of(key) + " must be an object");
  return ObjectReader(v, path_of(key));
}

void ObjectReader::finish() const {
  for (auto it = obj_.begin(); it != obj_.end(); ++it) {
    if (std::find(used_.begin(), used_.end(), it.key()) != used_.end()) continue;
    std::string list;
    for (const auto& k : used_) list += (list.empty() ? "" : ", ") + k;
    throw JsonError(path_of(it.key()) + ": unknown key" + did_you_mean(it.key(), used_) + " (allowed here: " + list + ")");
  }
}

}  // namespace behave::core
