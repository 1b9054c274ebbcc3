// Tests of the rule-based visual prosody teacher (core/rules.hpp).
//
// The statistical bands are derived from the real OpenFace figures of
// shared/docs/behaviour-statistics.md (the design documents) ("BS"): see kBands below. The real speech is the
// reference recording tests/data/libri_all.wav (LibriVox read speech, 24.7 s), the bundled sample
// models/samples/libri_sense_and_sensibility.wav, and tests/data/espeak_set.wav (synthetic
// speech, 21.8 s) as a differently voiced third input.
#include "behave/core/rules.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "behave/core/channels.hpp"
#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"

namespace {

using behave::core::RulesInput;
using behave::core::RulesOptions;
using behave::core::RulesOutput;
using behave::core::RulesStreamer;
using behave::core::rules_behaviour;
using Track = std::vector<RulesOutput>;
using Features = std::vector<RulesInput>;

constexpr double kFps = 30.0;
constexpr double kRad2Deg = 180.0 / 3.14159265358979323846;
constexpr int kAU01 = 11, kAU25 = 25, kAU26 = 26, kAU45 = 27;
#ifndef RULES_TEST_SEEDS
#define RULES_TEST_SEEDS 5
#endif
#ifndef RULES_TEST_SEED0
#define RULES_TEST_SEED0 0
#endif
// Seeds SEED0 + 1 … SEED0 + SEEDS for the statistics tests (a scratch build may vary them).
constexpr std::uint64_t kSeeds = RULES_TEST_SEEDS, kSeed0 = RULES_TEST_SEED0;

std::string data_dir() {
#ifdef BEHAVE_TEST_DATA_DIR
  return BEHAVE_TEST_DATA_DIR;
#else
  return "tests/data";
#endif
}
std::string sample_path() {
#ifdef BEHAVE_SOURCE_DIR
  return std::string(BEHAVE_SOURCE_DIR) + "/models/samples/libri_sense_and_sensibility.wav";
#else
  return data_dir() + "/../../models/samples/libri_sense_and_sensibility.wav";
#endif
}

// Features of a WAV, cached per path (extraction takes ~50 ms per file).
const Features& features_of(const std::string& path) {
  static std::map<std::string, Features> cache;
  auto it = cache.find(path);
  if (it != cache.end()) return it->second;
  const auto fr = behave::features::extract(behave::features::load_audio(path)).frames;
  Features x;
  x.reserve(fr.size());
  for (const auto& f : fr) x.push_back(f.v);
  return cache.emplace(path, std::move(x)).first->second;
}

std::vector<double> channel(const Track& y, int c, double scale = 1.0) {
  std::vector<double> v;
  v.reserve(y.size());
  for (const auto& f : y) v.push_back(f[static_cast<std::size_t>(c)] * scale);
  return v;
}
double mean(const std::vector<double>& x) {
  double s = 0;
  for (double v : x) s += v;
  return x.empty() ? 0.0 : s / static_cast<double>(x.size());
}
double stdev(const std::vector<double>& x) {
  const double m = mean(x);
  double s = 0;
  for (double v : x) s += (v - m) * (v - m);
  return x.size() > 1 ? std::sqrt(s / static_cast<double>(x.size() - 1)) : 0.0;
}
double acf(const std::vector<double>& x, std::size_t k) {
  const double m = mean(x);
  double num = 0, den = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    den += (x[i] - m) * (x[i] - m);
    if (i + k < x.size()) num += (x[i] - m) * (x[i + k] - m);
  }
  return den > 0 ? num / den : 1.0;
}
// BS definition: first lag below 0.5, linearly interpolated, in seconds; NaN if not reached.
double acf_half_s(const std::vector<double>& x) {
  double prev = 1.0;
  for (std::size_t k = 1; k < x.size() / 2; ++k) {
    const double r = acf(x, k);
    if (r < 0.5) return (static_cast<double>(k - 1) + (prev - 0.5) / (prev - r)) / kFps;
    prev = r;
  }
  return std::numeric_limits<double>::quiet_NaN();
}
double percentile(std::vector<double> x, double p) {
  std::sort(x.begin(), x.end());
  const double h = static_cast<double>(x.size() - 1) * p;
  const auto i = static_cast<std::size_t>(h);
  const double f = h - static_cast<double>(i);
  return i + 1 < x.size() ? x[i] * (1 - f) + x[i + 1] * f : x[i];
}
double pearson(const std::vector<double>& a, const std::vector<double>& b) {
  const double ma = mean(a), mb = mean(b);
  double sab = 0, saa = 0, sbb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return sab / std::sqrt(saa * sbb);
}

// BS blink definition: maximal runs of AU45 > 1.0; onset frame and length.
struct Run {
  std::size_t start, len;
};
std::vector<Run> blink_runs(const Track& y) {
  std::vector<Run> runs;
  std::size_t i = 0;
  while (i < y.size()) {
    if (y[i][kAU45] > 1.0f) {
      std::size_t j = i;
      while (j < y.size() && y[j][kAU45] > 1.0f) ++j;
      runs.push_back({i, j - i});
      i = j;
    } else {
      ++i;
    }
  }
  return runs;
}

// The test's own (offline, whole-file) pause segmentation, independent of the rules' causal one:
// threshold p10 + 0.15·(p95 − p10) of the file's loudness; a pause is a run of ≥ 7 frames
// (0.23 s) below it.
std::vector<bool> pause_frames(const Features& x) {
  std::vector<double> l;
  for (const auto& f : x) l.push_back(f[0]);
  const double p10 = percentile(l, 0.10), p95 = percentile(l, 0.95);
  const double thr = p10 + 0.15 * (p95 - p10);
  std::vector<bool> pause(x.size(), false);
  std::size_t i = 0;
  while (i < x.size()) {
    if (l[i] < thr) {
      std::size_t j = i;
      while (j < x.size() && l[j] < thr) ++j;
      if (j - i >= 7)
        for (std::size_t k = i; k < j; ++k) pause[k] = true;
      i = j;
    } else {
      ++i;
    }
  }
  return pause;
}

// The test's own F0 peak detector: a voiced frame (and voiced neighbours) that is the maximum
// of the voiced frames within ±3 and rises ≥ 1.5 st above the lowest voiced frame of the 9
// before it.
std::vector<std::size_t> f0_peaks(const std::vector<double>& f0) {
  std::vector<std::size_t> peaks;
  const std::size_t n = f0.size();
  auto voiced = [&](std::size_t k) { return k > 0 && k + 1 < n && f0[k] > 0 && f0[k - 1] > 0 && f0[k + 1] > 0; };
  for (std::size_t p = 10; p + 4 < n; ++p) {
    if (!voiced(p)) continue;
    bool peak = true;
    for (std::size_t k = p - 3; k <= p + 3 && peak; ++k)
      if (k != p && voiced(k) && f0[k] > f0[p]) peak = false;
    double low = std::numeric_limits<double>::infinity();
    for (std::size_t k = p - 9; k < p; ++k)
      if (voiced(k)) low = std::min(low, f0[k]);
    if (peak && f0[p] - low >= 1.5 && f0[p] - low <= 12.0) peaks.push_back(p);
  }
  return peaks;
}

// ---- Bands ------------------------------------------------------------------------------------
// Per channel: std, velocity std and mean bands (AU units; head and gaze in degrees and °/s).
//   AU std, velocity: [0.5, 2] × the BS pooled figure. Exceptions, where the BS says people differ
//     by more than 2× (AU12 > 1.0 in 86 % of G-MODIFF's frames, < 0.3 % of OFR-LARA/TEDDY's; AU06
//     mean 0.70 vs 0.14–0.19): AU06 and AU12 std use the per-source range of the three long
//     recordings, [0.5 × min, 2 × max] (AU06 0.16–0.58, AU12 0.13–0.82).
//   AU mean: [0.3, 2] × pooled (AU06, AU12: [0.5 × min, 2 × max] of the per-source means).
//     AU25/AU26 read speech is ~90 % voiced, so their means sit above the pooled figure (which
//     includes listening/silent time); 2× still bounds them.
//   Head and gaze angle std: the BS per-source motion range (the pooled std mixes postures), over
//     the long recordings with the channel: [0.5 × min, 2 × max] — Rx 2.0–5.8°, Ry 2.1–13.1°,
//     Rz 2.1–6.8°, gaze x 2.0–5.8°, gaze y 2.4–5.2° (OFR-LARA/TEDDY; G-MODIFF has no gaze).
//   Head and gaze velocity std: [0.5, 2] × pooled (Rx 0.367, Ry 0.409, Rz 0.215, gaze x 0.569,
//     gaze y 0.612 rad/s).
struct Band {
  int ch;
  double std_lo, std_hi, vel_lo, vel_hi, mean_lo, mean_hi;
  double pooled_std, pooled_vel, pooled_mean;  // for the printout
};
constexpr double D = 180.0 / 3.14159265358979323846;
Band au_band(int ch, double mean, double sd, double vel) {
  return {ch, 0.5 * sd, 2 * sd, 0.5 * vel, 2 * vel, 0.3 * mean, 2 * mean, sd, vel, mean};
}
const std::vector<Band>& bands() {
  static const std::vector<Band> b = {
      {6, 0.5 * 2.0, 2 * 5.8, 0.5 * 0.569 * D, 2 * 0.569 * D, -15, 15, 0.096 * D, 0.569 * D, -0.056 * D},
      {7, 0.5 * 2.4, 2 * 5.2, 0.5 * 0.612 * D, 2 * 0.612 * D, -15, 15, 0.076 * D, 0.612 * D, 0.045 * D},
      {8, 0.5 * 2.0, 2 * 5.8, 0.5 * 0.367 * D, 2 * 0.367 * D, -15, 15, 0.158 * D, 0.367 * D, -0.128 * D},
      {9, 0.5 * 2.1, 2 * 13.1, 0.5 * 0.409 * D, 2 * 0.409 * D, -15, 15, 0.129 * D, 0.409 * D, 0.075 * D},
      {10, 0.5 * 2.1, 2 * 6.8, 0.5 * 0.215 * D, 2 * 0.215 * D, -15, 15, 0.059 * D, 0.215 * D, -0.002 * D},
      au_band(11, 0.29, 0.55, 2.46),  // AU01
      au_band(12, 0.13, 0.34, 2.02),  // AU02
      au_band(13, 0.36, 0.41, 2.17),  // AU04
      au_band(14, 0.08, 0.22, 1.72),  // AU05
      {15, 0.5 * 0.16, 2 * 0.58, 0.5 * 1.56, 2 * 1.56, 0.5 * 0.14, 2 * 0.70, 0.32, 1.56, 0.23},  // AU06
      au_band(16, 0.94, 0.80, 3.96),  // AU07
      au_band(17, 0.10, 0.23, 1.26),  // AU09
      au_band(18, 0.23, 0.41, 2.26),  // AU10
      {19, 0.5 * 0.13, 2 * 0.82, 0.5 * 1.36, 2 * 1.36, 0.5 * 0.05, 2 * 2.04, 0.69, 1.36, 0.28},  // AU12
      au_band(20, 0.11, 0.31, 1.75),  // AU14
      au_band(21, 0.23, 0.39, 3.13),  // AU15
      au_band(22, 0.61, 0.61, 4.75),  // AU17
      au_band(23, 0.14, 0.27, 2.46),  // AU20
      au_band(24, 0.18, 0.36, 2.82),  // AU23
      au_band(25, 0.73, 0.70, 6.85),  // AU25
      au_band(26, 0.62, 0.64, 6.18),  // AU26
      au_band(27, 0.30, 0.51, 4.47),  // AU45
  };
  return b;
}
// BS pooled fraction of frames > 1.0 per AU (AU01 … AU45), for the "not too often" check.
constexpr double kPooledFracAbove1[17] = {0.094, 0.032, 0.084, 0.016, 0.040, 0.471, 0.018, 0.055, 0.097,
                                          0.035, 0.048, 0.214, 0.016, 0.049, 0.333, 0.247, 0.108};
// BS acf_half ranges (min, max over the sources) per channel 6..27.
constexpr double kAcfHalfRange[22][2] = {
    {0.45, 0.61}, {0.15, 0.81}, {0.38, 1.17}, {0.47, 1.43}, {0.38, 1.35},  // gaze x, y, Rx, Ry, Rz
    {0.23, 1.44}, {0.17, 0.60}, {0.23, 0.94}, {0.12, 0.52}, {0.22, 2.34}, {0.26, 0.42}, {0.25, 0.93},
    {0.15, 0.60}, {0.20, 1.85}, {0.16, 0.35}, {0.11, 0.43}, {0.17, 0.34}, {0.17, 0.19}, {0.13, 0.55},
    {0.12, 0.23}, {0.13, 0.20}, {0.13, 0.35}};

// Statistics of one channel over several tracks (seeds) of the same input, computed like the BS
// pooled figures: std, mean, fraction > 1 and p95 over all frames; velocities within each track,
// pooled; acf1 and acf_half per track, averaged.
struct Measured {
  double sd, vel, mean, acf1, acf_half, frac1, p95;
};
Measured measure(const std::vector<Track>& ys, int ch) {
  const bool angle = ch >= 6 && ch <= 10;
  std::vector<double> all, vel;
  double a1 = 0, ah = 0;
  for (const Track& y : ys) {
    const auto v = channel(y, ch, angle ? kRad2Deg : 1.0);
    all.insert(all.end(), v.begin(), v.end());
    for (std::size_t i = 1; i < v.size(); ++i) vel.push_back((v[i] - v[i - 1]) * kFps);
    a1 += acf(v, 1) / static_cast<double>(ys.size());
    ah += acf_half_s(v) / static_cast<double>(ys.size());
  }
  int above = 0;
  for (double q : all) above += q > 1.0;
  return {stdev(all), stdev(vel), mean(all), a1, ah, double(above) / double(all.size()), percentile(all, 0.95)};
}

struct BlinkStats {
  double rate_min_0_1s, rate_all, median_s;
};
BlinkStats blink_stats(const Track& y) {
  const auto runs = blink_runs(y);
  std::vector<double> durs;
  int longer = 0;
  for (const auto& r : runs) {
    durs.push_back(static_cast<double>(r.len) / kFps);
    longer += r.len >= 3;  // ≥ 0.1 s at 30 fps
  }
  const double minutes = static_cast<double>(y.size()) / kFps / 60.0;
  return {longer / minutes, static_cast<double>(runs.size()) / minutes, durs.empty() ? 0.0 : percentile(durs, 0.5)};
}

// ---- Statistics on real speech -----------------------------------------------------------------

struct SpeechCase {
  const char* label;
  std::string (*path)();
};
std::string libri_path() { return data_dir() + "/libri_all.wav"; }
std::string espeak_path() { return data_dir() + "/espeak_set.wav"; }

class RulesStatistics : public ::testing::TestWithParam<SpeechCase> {};

TEST_P(RulesStatistics, MatchRealBehaviourStatistics) {
  const Features& x = features_of(GetParam().path());
  ASSERT_GT(x.size(), 600u);
  const auto names = behave::core::output_channels();
  std::vector<Track> ys;
  for (std::uint64_t seed = kSeed0 + 1; seed <= kSeed0 + kSeeds; ++seed) {
    RulesOptions o;
    o.seed = seed;
    ys.push_back(rules_behaviour(x, o));
    ASSERT_EQ(ys.back().size(), x.size());
  }
  std::printf("[%s, %d seeds] channel: std (BS pooled) | vel std (pooled) | mean (pooled) | acf1 | acf_half\n",
              GetParam().label, static_cast<int>(kSeeds));
  for (const Band& b : bands()) {
    const Measured m = measure(ys, b.ch);
    const std::string what(names[static_cast<std::size_t>(b.ch)].name);
    std::printf("  %-13s %6.2f (%5.2f) | %6.2f (%5.2f) | %6.2f (%5.2f) | %.3f | %.2f\n", what.c_str(), m.sd,
                b.pooled_std, m.vel, b.pooled_vel, m.mean, b.pooled_mean, m.acf1, m.acf_half);
    EXPECT_GE(m.sd, b.std_lo) << what;
    EXPECT_LE(m.sd, b.std_hi) << what;
    EXPECT_GE(m.vel, b.vel_lo) << what;
    EXPECT_LE(m.vel, b.vel_hi) << what;
    EXPECT_GE(m.mean, b.mean_lo) << what;
    EXPECT_LE(m.mean, b.mean_hi) << what;
    // BS: at 30 fps every channel has acf1 0.89–0.99; below 0.85 would be frame jitter.
    EXPECT_GE(m.acf1, 0.85) << what;
    // Neither frozen nor jittery: acf_half within [0.5 × min, 2 × max] of the BS source range.
    const auto& r = kAcfHalfRange[b.ch - 6];
    EXPECT_GE(m.acf_half, 0.5 * r[0]) << what;
    EXPECT_LE(m.acf_half, 2.0 * r[1]) << what;
    if (b.ch >= 11) {
      // BS: "an output where many AUs sit above 1.0 most of the time, or where any AU often goes
      // past 3, is out of character": frames > 1.0 at most 2 × pooled + 0.1, p95 ≤ 3.
      EXPECT_LE(m.frac1, 2.0 * kPooledFracAbove1[b.ch - 11] + 0.1) << what;
      EXPECT_LE(m.p95, 3.0) << what;
    }
  }
  // Blinks, per seed (each file is ~25 s, ~10 blinks). BS blinks: runs ≥ 0.1 s at 17.6–36.0/min
  // per source (25.6 pooled): band 15–45/min. Median duration 0.10–0.18 s per source (0.133
  // pooled): band 0.07–0.35 s.
  for (std::uint64_t k = 0; k < kSeeds; ++k) {
    const std::uint64_t seed = kSeed0 + k + 1;
    const BlinkStats bs = blink_stats(ys[k]);
    std::printf("  seed %d blinks: %.1f/min (>= 0.1 s; BS pooled 25.6), %.1f/min all runs (35.2), median %.3f s (0.133)\n",
                static_cast<int>(seed), bs.rate_min_0_1s, bs.rate_all, bs.median_s);
    EXPECT_GE(bs.rate_min_0_1s, 15.0) << "seed " << seed;
    EXPECT_LE(bs.rate_min_0_1s, 45.0) << "seed " << seed;
    EXPECT_GE(bs.median_s, 0.07) << "seed " << seed;
    EXPECT_LE(bs.median_s, 0.35) << "seed " << seed;
  }
}

INSTANTIATE_TEST_SUITE_P(RealSpeech, RulesStatistics,
                         ::testing::Values(SpeechCase{"libri_all", &libri_path},
                                           SpeechCase{"libri_sense_and_sensibility", &sample_path},
                                           SpeechCase{"espeak_set", &espeak_path}),
                         [](const ::testing::TestParamInfo<SpeechCase>& p) { return std::string(p.param.label); });

// ---- Coupling --------------------------------------------------------------------------------------

// Mean distance (s) from each brow-raise onset (AU01 crossing 0.8 upwards) to the nearest peak.
double mean_nearest(const std::vector<std::size_t>& onsets, const std::vector<std::size_t>& peaks) {
  double s = 0;
  for (auto o : onsets) {
    double best = 1e9;
    for (auto p : peaks) best = std::min(best, std::fabs(double(o) - double(p)));
    s += best;
  }
  return s / static_cast<double>(onsets.size()) / kFps;
}

TEST(RulesCoupling, BrowRaisesFollowF0Peaks) {
  const Features& x = features_of(libri_path());
  std::vector<double> f0;
  for (const auto& f : x) f0.push_back(f[1]);
  const auto peaks = f0_peaks(f0);
  ASSERT_GT(peaks.size(), 15u);
  std::vector<std::size_t> onsets;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    RulesOptions o;
    o.seed = seed;
    const auto a = channel(rules_behaviour(x, o), kAU01);
    for (std::size_t i = 1; i < a.size(); ++i)
      if (a[i - 1] < 0.8 && a[i] >= 0.8) onsets.push_back(i);
  }
  ASSERT_GT(onsets.size(), 20u);
  const double actual = mean_nearest(onsets, peaks);
  // Chance: the same onsets against the F0 track circularly shifted by k/8 of its length.
  double chance = 0;
  for (int k = 1; k < 8; ++k) {
    std::vector<double> shifted(f0.size());
    const std::size_t s = f0.size() * static_cast<std::size_t>(k) / 8;
    for (std::size_t i = 0; i < f0.size(); ++i) shifted[(i + s) % f0.size()] = f0[i];
    chance += mean_nearest(onsets, f0_peaks(shifted)) / 7.0;
  }
  std::printf("brow onsets: %zu, mean distance to nearest F0 peak %.3f s, shifted-F0 chance %.3f s\n",
              onsets.size(), actual, chance);
  EXPECT_LT(actual, 0.6 * chance);
}

TEST(RulesCoupling, MouthFollowsLoudness) {
  for (auto path : {libri_path(), espeak_path()}) {
    const Features& x = features_of(path);
    std::vector<double> l;
    for (const auto& f : x) l.push_back(f[0]);
    for (std::uint64_t seed = 1; seed <= 3; ++seed) {
      RulesOptions o;
      o.seed = seed;
      const Track y = rules_behaviour(x, o);
      const double r25 = pearson(channel(y, kAU25), l), r26 = pearson(channel(y, kAU26), l);
      if (seed == 1) std::printf("%s: r(AU25, loudness) %.2f, r(AU26, loudness) %.2f\n", path.c_str(), r25, r26);
      EXPECT_GT(r25, 0.3) << path;
      EXPECT_GT(r26, 0.3) << path;
    }
  }
}

TEST(RulesCoupling, MouthClosedInSilence) {
  // Digital silence only, and speech followed by 3 s of silence: closed after ~0.5 s.
  const Features silence(300, behave::features::silence_features());
  const Track y = rules_behaviour(silence, {});
  for (const auto& f : y) {
    EXPECT_LT(f[kAU25], 0.05f);
    EXPECT_LT(f[kAU26], 0.05f);
  }
  Features x = features_of(libri_path());
  const std::size_t speech = x.size();
  x.insert(x.end(), 90, behave::features::silence_features());
  const Track z = rules_behaviour(x, {});
  for (std::size_t i = speech + 15; i < z.size(); ++i) {
    EXPECT_LT(z[i][kAU25], 0.05f) << i;
    EXPECT_LT(z[i][kAU26], 0.05f) << i;
  }
}

TEST(RulesCoupling, BlinksMoreFrequentInPauses) {
  // Real speech (few, short pauses, pooled over seeds) and speech with 1 s pauses inserted every
  // 3 s. Rates per unit time of blink onsets (runs of AU45 > 1.0) in pause and speech frames, with
  // the test's own segmentation.
  Features gapped;
  const Features& x = features_of(libri_path());
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (i % 90 == 89) gapped.insert(gapped.end(), 30, behave::features::silence_features());
    gapped.push_back(x[i]);
  }
  for (const Features* in : std::vector<const Features*>{&x, &gapped}) {
    const auto pause = pause_frames(*in);
    double n_pause = 0, n_speech = 0, t_pause = 0, t_speech = 0;
    for (std::uint64_t seed = 1; seed <= 10; ++seed) {
      RulesOptions o;
      o.seed = seed;
      const Track y = rules_behaviour(*in, o);
      for (const auto& r : blink_runs(y)) (pause[r.start] ? n_pause : n_speech) += 1;
      for (bool p : pause) (p ? t_pause : t_speech) += 1.0 / kFps / 60.0;
    }
    const double rp = n_pause / t_pause, rs = n_speech / t_speech;
    std::printf("blink onsets: %.1f/min in pauses (%.0f), %.1f/min in speech (%.0f)\n", rp, n_pause, rs, n_speech);
    EXPECT_GT(rp, 1.5 * rs);
  }
}

TEST(RulesCoupling, GazeAvertedAtUtteranceStartsBackAtEnds) {
  // Kendon 1967: the fraction of frames with the gaze averted (> 6° from the camera) in the 1.5 s
  // after an utterance start (speech after a pause of the test's segmentation) is well above
  // that of the pauses, where the speaker looks back at the listener. Speech with 1 s pauses
  // inserted every 4 s, 10 seeds.
  Features gapped;
  const Features& x = features_of(libri_path());
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (i % 120 == 119) gapped.insert(gapped.end(), 30, behave::features::silence_features());
    gapped.push_back(x[i]);
  }
  const auto pause = pause_frames(gapped);
  const double averted = 6.0 / kRad2Deg;
  double a_start = 0, n_start = 0, a_pause = 0, n_pause = 0;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    RulesOptions o;
    o.seed = seed;
    const Track y = rules_behaviour(gapped, o);
    for (std::size_t i = 1; i < y.size(); ++i) {
      if (pause[i]) {
        a_pause += std::hypot(y[i][6], y[i][7]) > averted;
        ++n_pause;
      } else if (pause[i - 1]) {
        for (std::size_t k = i; k < std::min(y.size(), i + 45) && !pause[k]; ++k) {
          a_start += std::hypot(y[k][6], y[k][7]) > averted;
          ++n_start;
        }
      }
    }
  }
  std::printf("gaze averted (> 6 deg): %.0f %% of frames after utterance starts, %.0f %% in pauses\n",
              100 * a_start / n_start, 100 * a_pause / n_pause);
  EXPECT_GT(a_start / n_start, 2.0 * a_pause / n_pause);
  EXPECT_GT(a_start / n_start, 0.3);
}

TEST(RulesCoupling, HeadMovesMoreWhileSpeaking) {
  // Busso et al. 2007, Hadar et al. 1983: head velocity larger in speech than in pauses.
  Features gapped;
  const Features& x = features_of(libri_path());
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (i % 90 == 89) gapped.insert(gapped.end(), 45, behave::features::silence_features());
    gapped.push_back(x[i]);
  }
  const auto pause = pause_frames(gapped);
  double e_speech = 0, n_speech = 0, e_pause = 0, n_pause = 0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    RulesOptions o;
    o.seed = seed;
    const Track y = rules_behaviour(gapped, o);
    for (std::size_t i = 1; i < y.size(); ++i) {
      const double v = std::pow((y[i][8] - y[i - 1][8]) * kFps, 2);
      (pause[i] ? e_pause : e_speech) += v;
      (pause[i] ? n_pause : n_speech) += 1;
    }
  }
  EXPECT_GT(std::sqrt(e_speech / n_speech), 1.3 * std::sqrt(e_pause / n_pause));
}

// ---- Determinism and streaming ---------------------------------------------------------------------

bool identical(const Track& a, const Track& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(RulesOutput)) == 0);
}

TEST(RulesDeterminism, SameSeedSameOutputDifferentSeedDifferent) {
  const Features& x = features_of(libri_path());
  RulesOptions o;
  o.seed = 42;
  const Track a = rules_behaviour(x, o), b = rules_behaviour(x, o);
  EXPECT_TRUE(identical(a, b));
  o.seed = 43;
  const Track c = rules_behaviour(x, o);
  ASSERT_EQ(c.size(), a.size());
  // Every channel group differs (not only one of them).
  for (int ch : {6, 8, 9, 10, 11, 13, 25, 27}) EXPECT_NE(channel(a, ch), channel(c, ch)) << ch;
}

TEST(RulesDeterminism, OfflineEqualsStreamerShiftedByLookahead) {
  const Features& x = features_of(libri_path());
  for (double fps : {30.0, 25.0}) {
    RulesOptions o;
    o.seed = 7;
    o.fps = fps;
    const Track off = rules_behaviour(x, o);
    RulesStreamer s(o);
    const auto d = static_cast<std::size_t>(s.lookahead_frames());
    if (fps == 30.0) {
      EXPECT_EQ(d, 6u);  // 0.2 s
      EXPECT_NEAR(s.lookahead_seconds(), 0.2, 1e-12);
    }
    Track live;
    for (std::size_t i = 0; i < x.size(); ++i) {
      const RulesOutput y = s.push(x[i]);
      if (i < d) {
        // Warm-up: the neutral frame.
        for (std::size_t c = 0; c < y.size(); ++c) EXPECT_EQ(y[c], (c == 2 || c == 5) ? -1.0f : 0.0f);
      } else {
        live.push_back(y);
      }
    }
    ASSERT_EQ(live.size(), x.size() - d);
    EXPECT_TRUE(identical(live, Track(off.begin(), off.end() - static_cast<std::ptrdiff_t>(d)))) << fps;
    const Track tail = s.finish();
    EXPECT_TRUE(identical(tail, Track(off.end() - static_cast<std::ptrdiff_t>(d), off.end()))) << fps;
    EXPECT_EQ(s.frames_pushed(), x.size());
    EXPECT_THROW(s.push(x[0]), std::logic_error);
  }
  // Shorter than the look-ahead, and empty.
  const Features shortx(x.begin(), x.begin() + 3);
  const Track off = rules_behaviour(shortx, {});
  ASSERT_EQ(off.size(), 3u);
  RulesStreamer s;
  for (const auto& f : shortx) s.push(f);
  EXPECT_TRUE(identical(s.finish(), off));
  EXPECT_TRUE(rules_behaviour({}, {}).empty());
  RulesStreamer e;
  EXPECT_TRUE(e.finish().empty());
}

// ---- Validity ------------------------------------------------------------------------------------------

void expect_valid(const Track& y, const std::string& what) {
  for (std::size_t i = 0; i < y.size(); ++i) {
    const auto& f = y[i];
    for (float v : f) ASSERT_TRUE(std::isfinite(v)) << what << " frame " << i;
    for (int c = 11; c < 28; ++c) {
      ASSERT_GE(f[static_cast<std::size_t>(c)], 0.0f) << what << " frame " << i << " ch " << c;
      ASSERT_LE(f[static_cast<std::size_t>(c)], 5.0f) << what << " frame " << i << " ch " << c;
    }
    for (int c = 8; c <= 10; ++c) ASSERT_LE(std::fabs(f[static_cast<std::size_t>(c)]), 3.14159265f);
    double m[3] = {0, 0, 0};
    for (int eye = 0; eye < 2; ++eye) {
      const double x = f[static_cast<std::size_t>(3 * eye)], y1 = f[static_cast<std::size_t>(3 * eye + 1)],
                   z = f[static_cast<std::size_t>(3 * eye + 2)];
      ASSERT_NEAR(std::sqrt(x * x + y1 * y1 + z * z), 1.0, 1e-5) << what << " frame " << i;
      ASSERT_LT(z, 0.0) << what << " frame " << i;  // looking towards the camera
      m[0] += x;
      m[1] += y1;
      m[2] += z;
    }
    ASSERT_NEAR(f[6], std::atan2(m[0], -m[2]), 1e-5) << what << " frame " << i;
    ASSERT_NEAR(f[7], std::atan2(m[1], -m[2]), 1e-5) << what << " frame " << i;
    // Slight convergence: the face's right eye (gaze_0, image left) points further to +x.
    ASSERT_GT(f[0], f[3]) << what << " frame " << i;
  }
}

TEST(RulesValidity, FiniteInRangeUnitGazeConsistentAngles) {
  expect_valid(rules_behaviour(features_of(libri_path()), {}), "libri");
  RulesOptions loud;
  loud.head_gain = loud.gaze_gain = loud.face_gain = 4.0;
  loud.blink_rate_per_min = 120;
  loud.smile_rate_per_min = 60;
  loud.brow_raise_probability = 1.0;
  expect_valid(rules_behaviour(features_of(espeak_path()), loud), "espeak, maximal options");
  // Odd but finite input: huge, negative, alternating values, zeros.
  Features odd;
  std::uint64_t z = 12345;
  for (int i = 0; i < 900; ++i) {
    RulesInput f{};
    for (auto& v : f) {
      z = z * 6364136223846793005ull + 1442695040888963407ull;
      const double u = static_cast<double>(z >> 11) * 0x1.0p-53;
      v = static_cast<float>(i < 300 ? (u - 0.3) * 1e30 : (i < 600 ? (i % 2 ? 60.0 * u : 0.0) : 0.0));
    }
    odd.push_back(f);
  }
  expect_valid(rules_behaviour(odd, {}), "odd input");
  // Other frame rates (time constants are in seconds; the look-ahead scales: 0.2 s).
  for (double fps : {1.0, 10.0, 25.0, 60.0, 120.0}) {
    RulesOptions o;
    o.fps = fps;
    expect_valid(rules_behaviour(features_of(libri_path()), o), "fps " + std::to_string(fps));
    EXPECT_GE(RulesStreamer(o).lookahead_frames(), 2);
  }
}

// ---- Errors -----------------------------------------------------------------------------------------

TEST(RulesErrors, NonFiniteFeatureNamesFrameAndIndex) {
  Features x(20, behave::features::silence_features());
  x[7][3] = std::numeric_limits<float>::quiet_NaN();
  try {
    rules_behaviour(x, {});
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("frame 7"), std::string::npos) << m;
    EXPECT_NE(m.find("index 3"), std::string::npos) << m;
    EXPECT_NE(m.find("logRelF0-H1-H2_sma3nz"), std::string::npos) << m;
  }
  x[7][3] = 0;
  x[12][26] = -std::numeric_limits<float>::infinity();
  try {
    rules_behaviour(x, {});
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("frame 12"), std::string::npos) << m;
    EXPECT_NE(m.find("index 26"), std::string::npos) << m;
  }
  // The streamer rejects the frame and stays usable.
  RulesStreamer s;
  s.push(x[0]);
  EXPECT_THROW(s.push(x[12]), std::invalid_argument);
  EXPECT_EQ(s.frames_pushed(), 1u);
  EXPECT_NO_THROW(s.push(x[1]));
}

TEST(RulesErrors, BadOptions) {
  const Features x(10, behave::features::silence_features());
  for (double fps : {0.0, -30.0, std::nan(""), std::numeric_limits<double>::infinity(), 5000.0}) {
    RulesOptions o;
    o.fps = fps;
    EXPECT_THROW(rules_behaviour(x, o), std::invalid_argument) << fps;
    EXPECT_THROW(RulesStreamer{o}, std::invalid_argument) << fps;
    EXPECT_THROW(rules_behaviour({}, o), std::invalid_argument) << fps;
  }
  RulesOptions o;
  o.brow_raise_probability = 1.5;
  EXPECT_THROW(rules_behaviour(x, o), std::invalid_argument);
  o = {};
  o.head_gain = -1;
  try {
    rules_behaviour(x, o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("head_gain"), std::string::npos);
  }
}

}  // namespace
