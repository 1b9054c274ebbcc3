// Parity with openSMILE 3.0.1 eGeMAPSv02 on the reference speech: every §8.1 criterion of
// features.md (the thresholds of compare_lld.py --check), at 100 Hz and at 30 fps.
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "parity_common.hpp"

using namespace behave::test;

namespace {

const Produced& produced(const std::string& name) {
  static std::map<std::string, Produced> cache;
  auto it = cache.find(name);
  if (it == cache.end()) it = cache.emplace(name, produce(name)).first;
  return it->second;
}

void check(const std::vector<std::string>& names, bool lld) {
  std::vector<std::pair<Table, Table>> pairs;
  for (const auto& n : names) {
    const Table ref = reference(n, lld);
    const Table& test = lld ? produced(n).lld : produced(n).fps30;
    // The implementation emits at least every reference row (the common prefix is compared).
    EXPECT_GE(test.begin()->second.size(), ref.begin()->second.size()) << n;
    pairs.emplace_back(ref, test);
  }
  const Comparison c = compare_tables(pairs);
  std::printf("%s", c.report().c_str());
  for (const auto& r : c.criteria) EXPECT_TRUE(r.pass) << r.key << " = " << r.value << ", needs " << r.op << " " << r.threshold;
}

// Floors of the bit-faithful tier (§8.2): the spec's values; H1-A3 raised to 98.5 %, just under
// the 99.07 % measured (every row but the F3-sensitive ones of §4.5 is within 0.01 dB).
constexpr double kTierVoicing = 99.9, kTierF0 = 99.9, kTierLoudness = 100.0, kTierMfcc = 99.9, kTierShimmer = 99.5,
                 kTierH1H2 = 99.5, kTierH1A3 = 98.5;

const std::vector<std::string> kShortLibri = {"libri_0870", "libri_0880", "libri_0890", "libri_0920", "libri_0930"};

}  // namespace

TEST(Parity, LibriAllLld) { check({"libri_all"}, true); }
TEST(Parity, LibriAll30fps) { check({"libri_all"}, false); }
TEST(Parity, EspeakSetLld) { check({"espeak_set"}, true); }
TEST(Parity, EspeakSet30fps) { check({"espeak_set"}, false); }
TEST(Parity, ShortLibriPooledLld) { check(kShortLibri, true); }
TEST(Parity, ShortLibriPooled30fps) { check(kShortLibri, false); }

// The "bit-faithful" tier of features.md §8.2, measured on the 100 Hz rows of the real speech.
// Each line is asserted at the level this implementation reaches (a regression guard).
TEST(Parity, BitFaithfulTier) {
  std::size_t rows = 0, agree = 0, bv = 0, f0_ok = 0, loud_ok = 0, mfcc_ok = 0, shim_ok = 0, h12_ok = 0, h13_ok = 0;
  for (const std::string n : {"libri_all", "espeak_set"}) {
    const Table r = reference(n, true);
    const Table& t = produced(n).lld;
    const std::size_t m = std::min(r.begin()->second.size(), t.begin()->second.size());
    for (std::size_t i = 0; i < m; ++i) {
      ++rows;
      const double fr = r.at("F0semitoneFrom27.5Hz_sma3nz")[i], ft = t.at("F0semitoneFrom27.5Hz_sma3nz")[i];
      agree += (fr > 0) == (ft > 0);
      const double lr = r.at("Loudness_sma3")[i], lt = t.at("Loudness_sma3")[i];
      loud_ok += std::abs(lr - lt) <= 1e-4 * std::max(std::abs(lr), 1e-3);
      bool m_ok = true;
      for (int k = 1; k <= 4; ++k) {
        const std::string c = "mfcc" + std::to_string(k) + "_sma3";
        m_ok = m_ok && std::abs(r.at(c)[i] - t.at(c)[i]) <= 0.01;
      }
      mfcc_ok += m_ok;
      if (fr > 0 && ft > 0) {
        ++bv;
        f0_ok += std::abs(fr - ft) <= 1e-3;
        shim_ok += std::abs(r.at("shimmerLocaldB_sma3nz")[i] - t.at("shimmerLocaldB_sma3nz")[i]) <= 1e-3;
        h12_ok += std::abs(r.at("logRelF0-H1-H2_sma3nz")[i] - t.at("logRelF0-H1-H2_sma3nz")[i]) <= 0.01;
        h13_ok += std::abs(r.at("logRelF0-H1-A3_sma3nz")[i] - t.at("logRelF0-H1-A3_sma3nz")[i]) <= 0.01;
      }
    }
  }
  auto pct = [](std::size_t a, std::size_t b) { return 100.0 * double(a) / double(b); };
  std::printf("bit-faithful tier over %zu rows (%zu both voiced):\n", rows, bv);
  std::printf("  voicing agreement        %8.3f %%  (spec >= 99.9)\n", pct(agree, rows));
  std::printf("  F0 |d| <= 1e-3 ST        %8.3f %%  (spec >= 99.9 of bv)\n", pct(f0_ok, bv));
  std::printf("  loudness rel <= 1e-4     %8.3f %%  (spec 100)\n", pct(loud_ok, rows));
  std::printf("  MFCC1-4 |d| <= 0.01      %8.3f %%  (spec >= 99.9)\n", pct(mfcc_ok, rows));
  std::printf("  shimmer |d| <= 1e-3 dB   %8.3f %%  (spec >= 99.5 of bv)\n", pct(shim_ok, bv));
  std::printf("  H1-H2 |d| <= 0.01 dB     %8.3f %%  (spec >= 99.5 of bv)\n", pct(h12_ok, bv));
  std::printf("  H1-A3 |d| <= 0.01 dB     %8.3f %%  (spec >= 90-95 of bv)\n", pct(h13_ok, bv));
  RecordProperty("voicing_agreement_pct", std::to_string(pct(agree, rows)));
  // Regression floors: set from the measured values (see the issue note), a little below them.
  EXPECT_GE(pct(agree, rows), kTierVoicing);
  EXPECT_GE(pct(f0_ok, bv), kTierF0);
  EXPECT_GE(pct(loud_ok, rows), kTierLoudness);
  EXPECT_GE(pct(mfcc_ok, rows), kTierMfcc);
  EXPECT_GE(pct(shim_ok, bv), kTierShimmer);
  EXPECT_GE(pct(h12_ok, bv), kTierH1H2);
  EXPECT_GE(pct(h13_ok, bv), kTierH1A3);
}
