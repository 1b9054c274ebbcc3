#include "lld_compare.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numeric>
#include <sstream>
#include <stdexcept>

namespace behave::test {

namespace {

const std::string kF0 = "F0semitoneFrom27.5Hz_sma3nz";
const std::vector<std::string> kVoicedOnly = {"shimmerLocaldB_sma3nz", "logRelF0-H1-H2_sma3nz",
                                              "logRelF0-H1-A3_sma3nz"};
const std::vector<std::string> kAllFrames = {"Loudness_sma3", "mfcc1_sma3", "mfcc2_sma3", "mfcc3_sma3",
                                             "mfcc4_sma3"};
const std::map<std::string, double> kTol = {{"shimmerLocaldB_sma3nz", 0.1}, {"logRelF0-H1-H2_sma3nz", 0.5},
                                            {"logRelF0-H1-A3_sma3nz", 1.0}, {"mfcc1_sma3", 2.0},
                                            {"mfcc2_sma3", 2.0},           {"mfcc3_sma3", 2.0},
                                            {"mfcc4_sma3", 2.0}};

struct Check {
  const char* key;
  const char* op;
  double thr;
};
const Check kChecks[] = {
    {"voicing_agreement_pct", ">=", 98.5},
    {"f0_median_abs_err_st", "<=", 0.01},
    {"f0_p95_abs_err_st", "<=", 0.05},
    {"f0_gross_err_pct_gt1st", "<=", 0.5},
    {"Loudness_sma3.pearson", ">=", 0.9995},
    {"Loudness_sma3.median_rel_err", "<=", 0.005},
    {"mfcc1_sma3.pearson", ">=", 0.995},
    {"mfcc2_sma3.pearson", ">=", 0.995},
    {"mfcc3_sma3.pearson", ">=", 0.995},
    {"mfcc4_sma3.pearson", ">=", 0.995},
    {"mfcc1_sma3.pct_within_tol_active", ">=", 95.0},
    {"mfcc2_sma3.pct_within_tol_active", ">=", 95.0},
    {"mfcc3_sma3.pct_within_tol_active", ">=", 95.0},
    {"mfcc4_sma3.pct_within_tol_active", ">=", 95.0},
    {"shimmerLocaldB_sma3nz.pct_within_tol", ">=", 85.0},
    {"shimmerLocaldB_sma3nz.pearson_bothvoiced", ">=", 0.85},
    {"logRelF0-H1-H2_sma3nz.pct_within_tol", ">=", 95.0},
    {"logRelF0-H1-H2_sma3nz.spearman_bothvoiced", ">=", 0.97},
    {"logRelF0-H1-A3_sma3nz.pct_within_tol", ">=", 80.0},
    {"logRelF0-H1-A3_sma3nz.spearman_bothvoiced", ">=", 0.95},
};

double mean(const std::vector<double>& v) {
  return v.empty() ? NAN : std::accumulate(v.begin(), v.end(), 0.0) / double(v.size());
}
double pstd(const std::vector<double>& v) {
  const double m = mean(v);
  double s = 0.0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / double(v.size()));
}
// numpy.percentile with linear interpolation.
double percentile(std::vector<double> v, double q) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const double pos = q / 100.0 * double(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - double(lo)) * (v[hi] - v[lo]);
}
double pearson(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() < 3 || pstd(a) == 0.0 || pstd(b) == 0.0) return NAN;
  const double ma = mean(a), mb = mean(b);
  double sab = 0, saa = 0, sbb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return sab / std::sqrt(saa * sbb);
}
// Ranks by a stable sort, ties broken by position (as compare_lld.py does).
std::vector<double> ranks(const std::vector<double>& a) {
  std::vector<std::size_t> idx(a.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::stable_sort(idx.begin(), idx.end(), [&](std::size_t i, std::size_t j) { return a[i] < a[j]; });
  std::vector<double> r(a.size());
  for (std::size_t k = 0; k < idx.size(); ++k) r[idx[k]] = double(k);
  return r;
}
double spearman(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() < 3) return NAN;
  return pearson(ranks(a), ranks(b));
}
double pct(const std::vector<bool>& m) {
  if (m.empty()) return NAN;
  return 100.0 * double(std::count(m.begin(), m.end(), true)) / double(m.size());
}

}  // namespace

Table load_table(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot be read");
  std::vector<std::string> lines;
  for (std::string l; std::getline(in, l);) {
    if (!l.empty() && l.back() == '\r') l.pop_back();
    if (l.find_first_not_of(" \t") == std::string::npos || l[0] == '#') continue;
    lines.push_back(l);
  }
  if (lines.empty()) throw std::runtime_error(path + ": empty file");
  const char sep = std::count(lines[0].begin(), lines[0].end(), ';') > std::count(lines[0].begin(), lines[0].end(), ',') ? ';' : ',';
  auto split = [&](const std::string& l) {
    std::vector<std::string> out;
    std::string cell;
    std::istringstream ss(l);
    while (std::getline(ss, cell, sep)) out.push_back(cell);
    return out;
  };
  std::vector<std::string> head = split(lines[0]);
  for (auto& h : head) {
    h.erase(0, h.find_first_not_of(" \t'\""));
    h.erase(h.find_last_not_of(" \t'\"") + 1);
  }
  Table t;
  for (const auto& h : head) t[h];
  for (std::size_t r = 1; r < lines.size(); ++r) {
    const auto cells = split(lines[r]);
    for (std::size_t c = 0; c < head.size(); ++c) {
      double v = NAN;
      if (c < cells.size()) {
        char* end = nullptr;
        v = std::strtod(cells[c].c_str(), &end);
        if (end == cells[c].c_str()) v = NAN;
      }
      t[head[c]].push_back(v);
    }
  }
  return t;
}

bool Comparison::all_pass() const {
  return std::all_of(criteria.begin(), criteria.end(), [](const CriterionResult& c) { return c.pass; });
}

std::string Comparison::report() const {
  std::ostringstream s;
  int bad = 0;
  for (const auto& c : criteria) {
    char line[160];
    std::snprintf(line, sizeof line, "%-4s %-45s %10.4g %s %g\n", c.pass ? "PASS" : "FAIL", c.key.c_str(), c.value,
                  c.op.c_str(), c.threshold);
    s << line;
    bad += !c.pass;
  }
  s << criteria.size() - bad << " passed, " << bad << " failed (" << frames << " frames)\n";
  return s.str();
}

Comparison compare_tables(const std::vector<std::pair<Table, Table>>& pairs) {
  std::map<std::string, std::vector<double>> R, T;
  std::vector<bool> active;
  for (const auto& [r, t] : pairs) {
    const std::size_t nr = r.begin()->second.size(), nt = t.begin()->second.size();
    const std::size_t n = std::min(nr, nt);
    for (const auto& [k, col] : r) {
      const auto it = t.find(k);
      if (it == t.end()) continue;
      R[k].insert(R[k].end(), col.begin(), col.begin() + long(n));
      T[k].insert(T[k].end(), it->second.begin(), it->second.begin() + long(n));
    }
    if (const auto it = r.find("Loudness_sma3"); it != r.end()) {
      std::vector<double> lr(it->second.begin(), it->second.begin() + long(n));
      const double p95 = percentile(lr, 95);
      for (double v : lr) active.push_back(v >= 0.05 * p95);
    }
  }
  Comparison out;
  out.frames = R.empty() ? 0 : R.begin()->second.size();
  auto& m = out.metrics;
  if (R.count(kF0)) {
    const auto &fr = R[kF0], &ft = T[kF0];
    std::vector<bool> agree, both;
    std::vector<double> d;
    for (std::size_t i = 0; i < fr.size(); ++i) {
      const bool vr = fr[i] > 0, vt = ft[i] > 0;
      agree.push_back(vr == vt);
      both.push_back(vr && vt);
      if (vr && vt) d.push_back(std::abs(ft[i] - fr[i]));
    }
    m["voicing_agreement_pct"] = pct(agree);
    if (!d.empty()) {
      m["f0_median_abs_err_st"] = percentile(d, 50);
      m["f0_p95_abs_err_st"] = percentile(d, 95);
      std::vector<bool> gross;
      for (double x : d) gross.push_back(x > 1.0);
      m["f0_gross_err_pct_gt1st"] = pct(gross);
    }
    for (const auto& c : kVoicedOnly) {
      if (!R.count(c)) continue;
      std::vector<double> x, y;
      std::vector<bool> within;
      for (std::size_t i = 0; i < fr.size(); ++i) {
        if (!both[i]) continue;
        x.push_back(R[c][i]);
        y.push_back(T[c][i]);
        within.push_back(std::abs(R[c][i] - T[c][i]) <= kTol.at(c));
      }
      if (x.empty()) continue;
      m[c + ".pearson_bothvoiced"] = pearson(x, y);
      m[c + ".spearman_bothvoiced"] = spearman(x, y);
      m[c + ".pct_within_tol"] = pct(within);
    }
  }
  for (const auto& c : kAllFrames) {
    if (!R.count(c) || out.frames == 0) continue;
    const auto &x = R[c], &y = T[c];
    m[c + ".pearson"] = pearson(x, y);
    const double tol = kTol.count(c) ? kTol.at(c) : 0.0;
    std::vector<bool> wa;
    for (std::size_t i = 0; i < x.size(); ++i)
      if (i < active.size() && active[i]) wa.push_back(std::abs(x[i] - y[i]) <= tol);
    m[c + ".pct_within_tol_active"] = wa.empty() ? NAN : pct(wa);
    if (c == "Loudness_sma3") {
      std::vector<double> rel;
      for (std::size_t i = 0; i < x.size(); ++i) rel.push_back(std::abs(x[i] - y[i]) / std::max(std::abs(x[i]), 1e-3));
      m[c + ".median_rel_err"] = percentile(rel, 50);
    }
  }
  for (const Check& ck : kChecks) {
    CriterionResult r{ck.key, ck.op, ck.thr, NAN, false};
    if (const auto it = m.find(ck.key); it != m.end()) r.value = it->second;
    r.pass = std::string(ck.op) == ">=" ? r.value >= ck.thr : r.value <= ck.thr;  // NaN fails
    out.criteria.push_back(r);
  }
  return out;
}

}  // namespace behave::test
