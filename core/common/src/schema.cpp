#include "behave/core/schema.hpp"

namespace behave::core::schema {

std::string join(const Path& p) {
  std::string s;
  for (const auto& k : p) {
    if (!s.empty()) s += '.';
    s += k;
  }
  return s;
}

std::string show_number(double x) {
  std::ostringstream s;
  s << x;
  return s.str();
}

ojson number_json(double x) {
  if (std::isfinite(x) && std::floor(x) == x && std::abs(x) < 1e15) return static_cast<std::int64_t>(x);
  return x;
}

std::string Paths::of(const Path& rel) const {
  Path p = prefix_;
  p.insert(p.end(), rel.begin(), rel.end());
  return join(p);
}

Paths Paths::sub(const Path& rel) const {
  Path p = prefix_;
  p.insert(p.end(), rel.begin(), rel.end());
  return Paths(std::move(p));
}

}  // namespace behave::core::schema
