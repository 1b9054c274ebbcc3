// Declarative option schemas: one table per module ({JSON path, member, type, range or choices,
// one-line doc}; the default is the struct's own default member value) from which everything
// else is generated: the strict JSON parser (unknown keys, wrong types and out-of-range values
// get located errors, via json_reader.hpp), validation of a struct built in code, the JSON
// writer (keys in table order), and the reference documentation. A module owns its options
// struct and its table; the daemon's configuration (config/) only mounts tables at their place.
//
//   Schema<WsOptions> s;
//   s.add(integer<WsOptions>({"max_clients"}, &WsOptions::max_clients, 1, 1024, "WebSocket connections"));
//   s.rule([](const WsOptions& o, const Paths& p) { if (o.max_ingest > o.max_clients) throw ...; });
//
// Errors are core::JsonError with the full JSON path: "ws.max_clients = 0: must be 1-1024".
// Thread safety: a Schema is immutable once built; parse/validate/write are reentrant.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <initializer_list>
#include <limits>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "behave/core/json_reader.hpp"

namespace behave::core::schema {

using ojson = nlohmann::ordered_json;
using Path = std::vector<std::string>;

std::string join(const Path& p);  // "ws.max_clients"
std::string show_number(double x);  // 10 rather than 10.0 in messages
// A double as JSON the way a user writes it: integral values as integers.
ojson number_json(double x);

// The full JSON path of a key of the table being read, e.g. p("max_clients") → "ws.max_clients".
class Paths {
 public:
  explicit Paths(Path prefix = {}) : prefix_(std::move(prefix)) {}
  std::string of(const Path& rel) const;
  std::string operator()(std::initializer_list<std::string> rel) const { return of(Path(rel)); }
  std::string operator()(const std::string& key) const { return of(Path{key}); }
  Paths sub(const Path& rel) const;
  const Path& prefix() const { return prefix_; }

 private:
  Path prefix_;
};

// One key. read() reads it (when present) from the ObjectReader of its parent object into S;
// check() validates a value set in code with the same message a bad JSON value gets; write()
// gives its JSON value.
template <class S>
struct Field {
  Path path;             // relative to the table's root
  std::string type;      // for the reference: boolean, integer, number, string, enum, array, object
  std::string allowed;   // for the reference, e.g. "1-1024" or "\"none\", \"dropout\""
  std::string doc;       // one line
  std::function<void(ObjectReader& parent, const std::string& key, S& s, const std::string& path)> read;
  std::function<void(const S& s, const std::string& path)> check;
  std::function<ojson(const S& s)> write;
  bool secret = false;   // never shown in errors, redacted in logs
};

template <class S>
class Schema {
 public:
  using Rule = std::function<void(const S&, const Paths&)>;
  Schema& add(Field<S> f) {
    fields_.push_back(std::move(f));
    return *this;
  }
  // A check between fields, run after every field was read or checked; throws JsonError.
  Schema& rule(Rule r) {
    rules_.push_back(std::move(r));
    return *this;
  }
  // Mounts another table at `at`, on the member `get` returns.
  template <class M, class Get>
  Schema& mount(const Path& at, const Schema<M>& sub, Get get) {
    for (const auto& f : sub.fields()) {
      Field<S> g;
      g.path = at;
      g.path.insert(g.path.end(), f.path.begin(), f.path.end());
      g.type = f.type;
      g.allowed = f.allowed;
      g.doc = f.doc;
      g.secret = f.secret;
      g.read = [f, get](ObjectReader& r, const std::string& key, S& s, const std::string& path) { f.read(r, key, get(s), path); };
      g.check = [f, get](const S& s, const std::string& path) { f.check(get(const_cast<S&>(s)), path); };
      g.write = [f, get](const S& s) { return f.write(get(const_cast<S&>(s))); };
      fields_.push_back(std::move(g));
    }
    for (const auto& r : sub.rules())
      rules_.push_back([r, get, at](const S& s, const Paths& p) { r(get(const_cast<S&>(s)), p.sub(at)); });
    return *this;
  }
  const std::vector<Field<S>>& fields() const { return fields_; }
  const std::vector<Rule>& rules() const { return rules_; }

  // Reads `doc` (an object) over `out` (absent keys keep out's values), every key checked and
  // every unknown key refused, then the rules. Throws JsonError with the key's path.
  void parse(const nlohmann::json& doc, S& out) const;
  // The same checks for a struct built in code.
  void validate(const S& s) const;
  // Every key at its value, in table order.
  ojson write(const S& s) const;

 private:
  std::vector<Field<S>> fields_;
  std::vector<Rule> rules_;
};

// ---- Field builders. `get` is a member pointer or a callable S& → T&. -------------------------

namespace detail {
template <class S, class Get>
decltype(auto) member(S& s, Get get) {
  if constexpr (std::is_member_object_pointer_v<Get>) return (s.*get);
  else return get(s);
}
[[noreturn]] inline void fail(const std::string& path, const nlohmann::json& v, const std::string& why) {
  throw JsonError(path + " = " + show_json(v) + ": " + why);
}
}  // namespace detail

template <class S, class Get>
Field<S> boolean(Path at, Get get, std::string doc) {
  Field<S> f{std::move(at), "boolean", "true, false", std::move(doc), {}, {}, {}};
  f.read = [get](ObjectReader& r, const std::string& key, S& s, const std::string&) { r.read(key, detail::member(s, get)); };
  f.check = [](const S&, const std::string&) {};
  f.write = [get](const S& s) { return ojson(static_cast<bool>(detail::member(const_cast<S&>(s), get))); };
  return f;
}

// An integer in [min, max], stored in any integral member type.
template <class S, class Get>
Field<S> integer(Path at, Get get, std::int64_t min, std::int64_t max, std::string doc) {
  Field<S> f{std::move(at), "integer", std::to_string(min) + "-" + std::to_string(max), std::move(doc), {}, {}, {}};
  f.read = [get, min, max](ObjectReader& r, const std::string& key, S& s, const std::string&) {
    auto& m = detail::member(s, get);
    std::int64_t x = static_cast<std::int64_t>(m);
    r.read(key, x, min, max);
    m = static_cast<std::remove_reference_t<decltype(m)>>(x);
  };
  f.check = [get, min, max](const S& s, const std::string& path) {
    const auto v = detail::member(const_cast<S&>(s), get);
    if (static_cast<long double>(v) < min || static_cast<long double>(v) > max)
      throw JsonError(path + " = " + std::to_string(v) + ": must be " + std::to_string(min) + "-" + std::to_string(max));
  };
  f.write = [get](const S& s) { return ojson(detail::member(const_cast<S&>(s), get)); };
  return f;
}

// A finite number in [min, max].
template <class S, class Get>
Field<S> number(Path at, Get get, double min, double max, std::string doc) {
  Field<S> f{std::move(at), "number", show_number(min) + " to " + show_number(max), std::move(doc), {}, {}, {}};
  f.read = [get, min, max](ObjectReader& r, const std::string& key, S& s, const std::string&) {
    auto& m = detail::member(s, get);
    double x = m;
    r.read(key, x, min, max);
    m = static_cast<std::remove_reference_t<decltype(m)>>(x);
  };
  f.check = [get, min, max](const S& s, const std::string& path) {
    const double x = detail::member(const_cast<S&>(s), get);
    if (!std::isfinite(x) || x < min || x > max)
      detail::fail(path, number_json(x), "must be " + show_number(min) + " to " + show_number(max));
  };
  f.write = [get](const S& s) { return number_json(detail::member(const_cast<S&>(s), get)); };
  return f;
}

// A number strictly between lo and hi; `note` follows the range in errors.
template <class S, class Get>
Field<S> number_open(Path at, Get get, double lo, double hi, std::string note, std::string doc) {
  const std::string why = "must be a number above " + show_number(lo) + " and below " + show_number(hi) + note;
  Field<S> f{std::move(at), "number", "above " + show_number(lo) + ", below " + show_number(hi), std::move(doc), {}, {}, {}};
  f.read = [get, lo, hi, why](ObjectReader& r, const std::string& key, S& s, const std::string& path) {
    const nlohmann::json* v = r.get(key);
    if (!v) return;
    if (!v->is_number()) detail::fail(path, *v, why);
    const double x = v->get<double>();
    if (!std::isfinite(x) || !(x > lo && x < hi)) detail::fail(path, *v, why);
    detail::member(s, get) = x;
  };
  f.check = [get, lo, hi, why](const S& s, const std::string& path) {
    const double x = detail::member(const_cast<S&>(s), get);
    if (!std::isfinite(x) || !(x > lo && x < hi)) detail::fail(path, number_json(x), why);
  };
  f.write = [get](const S& s) { return number_json(detail::member(const_cast<S&>(s), get)); };
  return f;
}

// A string of at most max_length bytes without control characters; empty only if allowed; then
// `check` (empty = valid, else the reason), if given.
template <class S, class Get>
Field<S> text(Path at, Get get, std::size_t max_length, bool allow_empty, std::string doc,
              std::string (*check)(const std::string&) = nullptr, std::string allowed = "") {
  if (allowed.empty())
    allowed = (allow_empty ? "" : "non-empty, ") + std::string("at most ") + std::to_string(max_length) + " bytes";
  Field<S> f{std::move(at), "string", std::move(allowed), std::move(doc), {}, {}, {}};
  f.read = [get, max_length, allow_empty, check](ObjectReader& r, const std::string& key, S& s, const std::string& path) {
    std::string& m = detail::member(s, get);
    r.read_text(key, m, max_length, allow_empty);
    if (check && r.has(key))
      if (const std::string why = check(m); !why.empty()) detail::fail(path, m, why);
  };
  f.check = [get, max_length, allow_empty, check](const S& s, const std::string& path) {
    const std::string& m = detail::member(const_cast<S&>(s), get);
    if (m.empty() && !allow_empty) detail::fail(path, m, "must not be empty");
    if (m.size() > max_length) detail::fail(path, m, "must be at most " + std::to_string(max_length) + " bytes");
    for (char c : m)
      if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) detail::fail(path, m, "must not contain control characters");
    if (check)
      if (const std::string why = check(m); !why.empty()) detail::fail(path, m, why);
  };
  f.write = [get](const S& s) { return ojson(detail::member(const_cast<S&>(s), get)); };
  return f;
}

// One of `names`; the member is an enum whose values index `names`.
template <class S, class Get>
Field<S> choice(Path at, Get get, std::vector<std::string> names, std::string doc) {
  std::string allowed;
  for (const auto& n : names) allowed += (allowed.empty() ? "" : ", ") + ("\"" + n + "\"");
  Field<S> f{std::move(at), "enum", allowed, std::move(doc), {}, {}, {}};
  f.read = [get, names](ObjectReader& r, const std::string& key, S& s, const std::string&) {
    auto& m = detail::member(s, get);
    std::string v = names.at(static_cast<std::size_t>(m));
    r.read_enum(key, v, names);
    for (std::size_t i = 0; i < names.size(); ++i)
      if (names[i] == v) m = static_cast<std::remove_reference_t<decltype(m)>>(i);
  };
  f.check = [get, names, allowed](const S& s, const std::string& path) {
    const auto i = static_cast<std::size_t>(detail::member(const_cast<S&>(s), get));
    if (i >= names.size()) throw JsonError(path + " = " + std::to_string(i) + ": must be one of " + allowed);
  };
  f.write = [get, names](const S& s) { return ojson(names.at(static_cast<std::size_t>(detail::member(const_cast<S&>(s), get)))); };
  return f;
}

// An array of at most max_items distinct strings, each checked by `check`.
template <class S, class Get>
Field<S> strings(Path at, Get get, std::size_t max_items, std::string (*check)(const std::string&), std::string allowed,
                 std::string doc) {
  Field<S> f{std::move(at), "array", std::move(allowed), std::move(doc), {}, {}, {}};
  f.read = [get, max_items, check](ObjectReader& r, const std::string& key, S& s, const std::string&) {
    r.read_string_array(key, detail::member(s, get), max_items, check);
  };
  f.check = [get, max_items, check](const S& s, const std::string& path) {
    const std::vector<std::string>& v = detail::member(const_cast<S&>(s), get);
    if (v.size() > max_items) detail::fail(path, v, "must have at most " + std::to_string(max_items) + " items");
    for (std::size_t i = 0; i < v.size(); ++i) {
      const std::string p = path + "[" + std::to_string(i) + "]";
      if (check)
        if (const std::string why = check(v[i]); !why.empty()) detail::fail(p, v[i], why);
      for (std::size_t k = 0; k < i; ++k)
        if (v[k] == v[i]) detail::fail(p, v[i], "listed twice");
    }
  };
  f.write = [get](const S& s) { return ojson(detail::member(const_cast<S&>(s), get)); };
  return f;
}

// A key whose reading, checking and writing the module writes itself.
template <class S>
Field<S> custom(Path at, std::string type, std::string allowed, std::string doc,
                std::function<void(ObjectReader&, const std::string&, S&, const std::string&)> read,
                std::function<void(const S&, const std::string&)> check, std::function<ojson(const S&)> write) {
  return Field<S>{std::move(at), std::move(type), std::move(allowed), std::move(doc), std::move(read), std::move(check), std::move(write)};
}

// ---- The reference document -------------------------------------------------------------------

struct KeyDoc {
  std::string path, type, allowed, doc;
  ojson default_value;
};
template <class S>
std::vector<KeyDoc> describe(const Schema<S>& schema, const S& defaults) {
  std::vector<KeyDoc> out;
  for (const auto& f : schema.fields()) out.push_back({join(f.path), f.type, f.allowed, f.doc, f.write(defaults)});
  return out;
}

// ---- Implementation of the generic parts ---------------------------------------------------------

template <class S>
void Schema<S>::parse(const nlohmann::json& doc, S& out) const {
  // One ObjectReader per object on the fields' paths, created in table order (so "allowed here"
  // lists keys in that order); every one of them refuses unknown keys at the end.
  std::vector<std::pair<Path, std::unique_ptr<ObjectReader>>> readers;
  readers.emplace_back(Path{}, std::make_unique<ObjectReader>(doc, ""));
  auto reader = [&](const Path& p) -> ObjectReader& {
    for (std::size_t n = 0; n <= p.size(); ++n) {
      const Path prefix(p.begin(), p.begin() + static_cast<std::ptrdiff_t>(n));
      bool found = false;
      for (auto& [q, r] : readers) found = found || q == prefix;
      if (found) continue;
      const Path parent(prefix.begin(), prefix.end() - 1);
      ObjectReader* pr = nullptr;
      for (auto& [q, r] : readers)
        if (q == parent) pr = r.get();
      readers.emplace_back(prefix, std::make_unique<ObjectReader>(pr->child(prefix.back())));
    }
    for (auto& [q, r] : readers)
      if (q == p) return *r;
    throw JsonError("schema: no reader for " + join(p));  // unreachable
  };
  const Paths paths;
  for (const auto& f : fields_) {
    const Path parent(f.path.begin(), f.path.end() - 1);
    f.read(reader(parent), f.path.back(), out, paths.of(f.path));
  }
  for (const auto& [p, r] : readers) r->finish();
  for (const auto& r : rules_) r(out, paths);
}

template <class S>
void Schema<S>::validate(const S& s) const {
  const Paths paths;
  for (const auto& f : fields_) f.check(s, paths.of(f.path));
  for (const auto& r : rules_) r(s, paths);
}

template <class S>
ojson Schema<S>::write(const S& s) const {
  ojson root = ojson::object();
  for (const auto& f : fields_) {
    ojson* at = &root;
    for (std::size_t i = 0; i + 1 < f.path.size(); ++i) at = &(*at)[f.path[i]];
    (*at)[f.path.back()] = f.write(s);
  }
  return root;
}

}  // namespace behave::core::schema
