// Helpers shared by the metric sources (not installed, not API): argument checks that throw
// std::invalid_argument naming the function, number formatting for their messages, valid runs,
// and the channel and time constants.
// Thread safety: pure functions and constants.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "behave/core/metrics/statistics.hpp"

namespace behave::core::metrics::detail {

// The frame rate as a double, for the time arithmetic of the metrics (core::kFps is the integer 30).
inline constexpr double kFps = core::kFps;

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr std::size_t kAu01 = kNumGaze + kNumHead;  // first AU channel (11)
inline constexpr std::size_t kAu02 = kAu01 + 1;
inline constexpr std::size_t kAu45 = kNumOutputs - 1;  // last channel (27)

[[noreturn]] inline void fail(const std::string& msg) { throw std::invalid_argument(msg); }

inline std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

inline std::string sz(std::size_t v) { return std::to_string(v); }

inline const char* nonfinite_word(double v) { return std::isnan(v) ? "NaN" : "infinite"; }

inline void check_sequence(const Sequence& s, std::size_t index, const char* who) {
  if (!s.valid.empty() && s.valid.size() != s.y.size())
    fail(std::string(who) + ": sequence " + sz(index) + " has " + sz(s.valid.size()) + " validity flags for " +
         sz(s.y.size()) + " frames");
  for (std::size_t t = 0; t < s.y.size(); ++t) {
    if (!s.is_valid(t)) continue;
    for (std::size_t c = 0; c < kNumOutputs; ++c)
      if (!std::isfinite(s.y[t][c]))
        fail(std::string(who) + ": sequence " + sz(index) + " frame " + sz(t) + " channel " + sz(c) + " (" +
             std::string(output_channels()[c].name) + ") is " + nonfinite_word(s.y[t][c]));
  }
}

inline void check_rows(const std::vector<const float*>& rows, int d, const char* who, const char* what) {
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (rows[i] == nullptr) fail(std::string(who) + ": " + what + " row " + sz(i) + " is null");
    for (int k = 0; k < d; ++k)
      if (!std::isfinite(rows[i][k]))
        fail(std::string(who) + ": " + what + " row " + sz(i) + " is " + nonfinite_word(rows[i][k]) + " at dimension " +
             std::to_string(k));
  }
}

inline void check_dim(int d, const char* who, const char* name = "d") {
  if (d < 1) fail(std::string(who) + ": " + name + " = " + std::to_string(d) + ", must be >= 1");
}

inline void check_finite_vector(const std::vector<double>& x, const char* who, const char* what) {
  for (std::size_t i = 0; i < x.size(); ++i)
    if (!std::isfinite(x[i])) fail(std::string(who) + ": " + what + "[" + sz(i) + "] is " + nonfinite_word(x[i]));
}

// Maximal runs [begin, end) of valid frames.
inline std::vector<std::pair<std::size_t, std::size_t>> valid_runs(const Sequence& s) {
  std::vector<std::pair<std::size_t, std::size_t>> runs;
  std::size_t t = 0;
  const std::size_t n = s.y.size();
  while (t < n) {
    while (t < n && !s.is_valid(t)) ++t;
    const std::size_t b = t;
    while (t < n && s.is_valid(t)) ++t;
    if (t > b) runs.emplace_back(b, t);
  }
  return runs;
}

}  // namespace behave::core::metrics::detail
