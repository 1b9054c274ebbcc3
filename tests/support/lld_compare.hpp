// The acceptance criteria of features.md §8.1, in C++: the same metrics and thresholds as the
// reference's compare_lld.py --check, over pooled (REF, TEST) pairs of feature tables.
#pragma once

#include <map>
#include <string>
#include <vector>

namespace behave::test {

// Columns by name (header row; ',' or ';' separated). Non-numeric cells are NaN.
using Table = std::map<std::string, std::vector<double>>;
Table load_table(const std::string& path);

struct CriterionResult {
  std::string key;
  std::string op;  // ">=" or "<="
  double threshold;
  double value;    // NaN fails
  bool pass;
};

struct Comparison {
  std::size_t frames = 0;
  std::map<std::string, double> metrics;  // flat keys, e.g. "Loudness_sma3.pearson"
  std::vector<CriterionResult> criteria;  // the 20 of §8.1, in order
  bool all_pass() const;
  std::string report() const;             // one line per criterion, like compare_lld.py
};

// Pools the pairs (each truncated to its common length) and evaluates every criterion.
Comparison compare_tables(const std::vector<std::pair<Table, Table>>& pairs);

}  // namespace behave::test
