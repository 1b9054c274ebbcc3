// The conversation layer: modes from both voices, listening and idle behaviour, expressivity.
// Signals are made here: a synthetic voiced "speech" (a glottal-like pulse train through two
// formants, syllable-rate loudness modulation) whose F0 contour we plant, so the answers are
// known; behaviour figures are checked against behaviour-statistics.md's real ranges.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <vector>

#include <nlohmann/json.hpp>

#include "behave/core/conversation.hpp"
#include "behave/core/listener.hpp"
#include "behave/core/rules.hpp"
#include "behave/core/stream.hpp"
#include "behave/core/style.hpp"
#include "wav.hpp"

namespace {

using namespace behave::core;
constexpr double kPi = 3.14159265358979323846;
constexpr int kRate = 16000;

// A voiced segment: F0 f0(t) Hz, 14 harmonics with 1/k amplitudes through formants at 700 and
// 1200 Hz (one-pole-pair resonators), loudness modulated at 4 Hz (syllables) between 0.35 and 1.
struct Voice {
  std::vector<float> x;
  double phase = 0;
  double r1a = 0, r1b = 0, r2a = 0, r2b = 0;
  std::uint64_t n = 0;
  void silence(double s) {
    x.insert(x.end(), static_cast<std::size_t>(s * kRate), 0.0f);
    n += static_cast<std::uint64_t>(s * kRate);
  }
  template <class F>
  void speak(double s, F f0_of_t) {
    const auto len = static_cast<std::size_t>(s * kRate);
    auto resonator = [](double in, double f, double& y1, double& y2) {
      const double r = 0.97, th = 2 * kPi * f / kRate;
      const double y = in + 2 * r * std::cos(th) * y1 - r * r * y2;
      y2 = y1;
      y1 = y;
      return y * (1 - r);
    };
    for (std::size_t i = 0; i < len; ++i) {
      const double t = static_cast<double>(i) / kRate;
      const double f0 = f0_of_t(t);
      phase += 2 * kPi * f0 / kRate;
      double src = 0;
      for (int k = 1; k <= 14; ++k) src += std::sin(k * phase) / k;
      const double env = std::min({1.0, t / 0.03, (s - t) / 0.03}) * (0.675 + 0.325 * std::sin(2 * kPi * 4 * t));
      const double y = resonator(src, 700, r1a, r1b) + 0.6 * resonator(src, 1200, r2a, r2b);
      x.push_back(static_cast<float>(0.25 * env * y));
    }
    n += len;
  }
};

// ±1 st of syllable-rate (4 Hz) intonation: its lows below the 26th percentile last 65 ms, under
// the cue's 110 ms, so only planted regions are cues.
double flat150(double t) { return 150.0 * std::exp2(std::sin(2 * kPi * 4.0 * t) / 12.0); }

// Runs the stage with the rules teacher as the agent's source over two equally long recordings.
DialogueResult dialogue(const std::vector<float>& agent, const std::vector<float>& partner, const ConversationOptions& o = {}) {
  static const RulesSource rules;
  return run_dialogue(rules, StreamOptions{}, agent, kRate, &partner, kRate, 0, o);
}

std::vector<float> pad_to(std::vector<float> x, std::size_t n) {
  x.resize(n, 0.0f);
  return x;
}

double std_of(const std::vector<double>& v) {
  const double m = std::accumulate(v.begin(), v.end(), 0.0) / v.size();
  double s = 0;
  for (double a : v) s += (a - m) * (a - m);
  return std::sqrt(s / (v.size() - 1));
}

// ---- Modes ---------------------------------------------------------------------------------------

TEST(ModeTracker, HoldsThroughShortPausesAndTakesTurns) {
  ModeTracker m;
  auto run = [&](int frames, bool a, bool p) {
    Mode last{};
    for (int i = 0; i < frames; ++i) last = m.push(a, p);
    return last;
  };
  EXPECT_EQ(run(30, true, false), Mode::speaking);
  EXPECT_EQ(run(18, false, false), Mode::speaking) << "a 0.6 s pause keeps the agent speaking";
  EXPECT_EQ(run(30, true, false), Mode::speaking);
  EXPECT_EQ(run(21, false, false), Mode::idle) << "0.7 s of silence on both sides is idle";
  EXPECT_EQ(run(2, false, true), Mode::idle) << "67 ms of partner voice is not a turn yet";
  EXPECT_EQ(run(1, false, true), Mode::listening);
  EXPECT_EQ(run(29, false, false), Mode::listening) << "the partner's 0.97 s pause keeps the agent listening";
  EXPECT_EQ(run(1, false, false), Mode::idle);
  // Partner speaks over the agent: the agent keeps speaking; when the agent stops, it yields.
  EXPECT_EQ(run(30, true, true), Mode::speaking);
  EXPECT_EQ(run(2, false, true), Mode::speaking);
  EXPECT_EQ(run(1, false, true), Mode::listening) << "yields once silent 0.1 s while the partner speaks";
  EXPECT_EQ(run(1, true, true), Mode::speaking);
}

struct Turns {
  std::vector<float> agent, partner;
  std::vector<std::pair<double, Mode>> changes;  // turn onsets and the mode that must follow
};

// Agent 0.5-4.0 s, partner 4.2-8.0 s (a 200 ms gap), agent 8.0-11.0 s (no gap), silence to 13.5 s,
// partner 13.5-16 s, then silence to 19 s.
Turns turns() {
  Voice a, p;
  a.silence(0.5);
  a.speak(3.5, flat150);
  a.silence(4.0);
  a.speak(3.0, flat150);
  p.silence(4.2);
  p.speak(3.8, [](double t) { return 110 * std::exp2(std::sin(2 * kPi * 0.5 * t) / 12.0); });
  p.silence(5.5);
  p.speak(2.5, [](double t) { return 110 * std::exp2(std::sin(2 * kPi * 0.5 * t) / 12.0); });
  const std::size_t n = 19 * kRate;
  return {pad_to(a.x, n), pad_to(p.x, n), {{0.5, Mode::speaking}, {4.2, Mode::listening}, {8.0, Mode::speaking}, {13.5, Mode::listening}}};
}

TEST(Conversation, ListeningWithin300msOfATurnChangeAndNoFlicker) {
  const Turns d = turns();
  const auto r = dialogue(d.agent, d.partner);
  ASSERT_EQ(r.frames.size(), 19u * 30u);
  for (const auto& [t, want] : d.changes) {
    const auto k0 = static_cast<std::size_t>(t * 30);
    std::size_t k = k0;
    while (k < r.frames.size() && r.frames[k].mode != want) ++k;
    const double delay = (static_cast<double>(k) - static_cast<double>(k0)) / 30.0;
    EXPECT_LE(delay, 0.300) << "turn at " << t << " s: " << mode_name(want) << " after " << delay << " s";
  }
  // Idle once both are silent (11 s + hold), and idle at the end; modes change only at turns.
  EXPECT_EQ(r.frames[12 * 30].mode, Mode::idle);
  EXPECT_EQ(r.frames.back().mode, Mode::idle);
  int changes = 0;
  for (std::size_t k = 1; k < r.frames.size(); ++k) changes += r.frames[k].mode != r.frames[k - 1].mode;
  // idle → speaking → listening → speaking → idle → listening → idle
  EXPECT_EQ(changes, 6) << "a mode changes only at a turn";
  for (const auto& f : r.frames) EXPECT_FALSE(f.partner_missing);
}

TEST(Conversation, ListeningMouthStaysInTheNeutralBandWhileThePartnerSpeaks) {
  const Turns d = turns();
  const auto r = dialogue(d.agent, d.partner);
  // Mouth AUs AU10, AU14, AU15, AU17, AU20, AU23, AU25, AU26 (channels 18, 20-26): at most 0.5
  // (OpenFace's presence threshold is 1.0) on every listening frame after the 300 ms crossfade.
  int listening = 0;
  for (std::size_t k = 10; k < r.frames.size(); ++k) {
    bool settled = true;
    for (std::size_t j = k - 10; j <= k; ++j) settled = settled && r.frames[j].mode == Mode::listening;
    if (!settled) continue;
    ++listening;
    for (int c : {18, 20, 21, 22, 23, 24, 25, 26}) EXPECT_LE(r.frames[k].frame.v[std::size_t(c)], 0.5f) << "frame " << k << " channel " << c;
  }
  EXPECT_GT(listening, 150);
}

// ---- Back-channels ---------------------------------------------------------------------------------

// One partner utterance of 24 s at ~150 Hz with planted regions at 105 Hz (−6 st, below any
// percentile of the rest): [start s, length s, valid?]. The valid ones follow ≥ 0.7 s of speech
// and come ≥ 0.8 s after the previous back-channel.
struct Region {
  double start, len;
  bool valid;
  const char* why;
};
const std::vector<Region> kRegions = {
    // Each starts at a crest of the 4 Hz intonation (t = k/4 + 1/16), so the region is the
    // planted drop alone.
    {0.3125, 0.20, false, "after only 0.31 s of speech"},
    {3.0625, 0.20, true, "valid"},
    {4.3125, 0.20, false, "0.55 s after the back-channel of 3.06 s (at 3.76 s)"},
    {7.0625, 0.04, false, "40 ms: shorter than 110 ms"},
    {9.0625, 0.25, true, "valid"},
    {12.0625, 0.15, true, "valid"},
    {15.0625, 0.30, true, "valid"},
    {18.0625, 0.04, false, "40 ms: shorter than 110 ms"},
    {20.0625, 0.20, true, "valid"},
};

std::vector<float> planted_partner(double lead_silence) {
  Voice p;
  p.silence(lead_silence);
  p.speak(24.0, [](double t) {
    for (const auto& r : kRegions)
      if (t >= r.start && t < r.start + r.len) return 105.0;
    return flat150(t);
  });
  p.silence(2.0);
  return p.x;
}

TEST(Backchannel, ANodFollowsEachPlantedLowPitchCueAt700msAndNoneFollowsABrokenOne) {
  const double lead = 1.0;
  const auto partner = planted_partner(lead);
  const std::vector<float> agent(partner.size(), 0.0f);
  const auto r = dialogue(agent, partner);
  std::vector<Backchannel> low;
  for (const auto& b : r.backchannels) {
    EXPECT_EQ(b.cue, Backchannel::Cue::low_pitch) << "the utterance has no rising pause";
    if (b.cue == Backchannel::Cue::low_pitch) low.push_back(b);
  }
  std::size_t i = 0;
  for (const auto& reg : kRegions) {
    const double t0 = lead + reg.start;
    const auto near = std::find_if(low.begin(), low.end(), [&](const Backchannel& b) {
      return std::abs(b.cue_frame / 30.0 - t0) < 0.15;
    });
    if (!reg.valid) {
      EXPECT_EQ(near, low.end()) << "region at " << t0 << " s (" << reg.why << ") got a back-channel";
      continue;
    }
    ASSERT_NE(near, low.end()) << "no back-channel for the region at " << t0 << " s";
    // Ward & Tsukahara: ~700 ms after the region starts. Tolerance ±100 ms: the region's first
    // frame in the features may be a frame or two off the planted time (F0 analysis windows).
    const double onset = near->onset_frame / 30.0;
    EXPECT_NEAR(onset - t0, 0.700, 0.100) << "region at " << t0 << " s";
    // The nod shows: pose_Rx goes down (positive) by at least 1° within 0.5 s of the onset.
    const auto k = static_cast<std::size_t>(near->onset_frame);
    double peak = -1e9;
    for (std::size_t j = k; j < k + 15 && j < r.frames.size(); ++j) peak = std::max(peak, double(r.frames[j].frame.v[8]));
    EXPECT_GT(peak - r.frames[k].frame.v[8], 1.0 * kPi / 180) << "the nod at " << onset << " s";
    EXPECT_EQ(r.frames[k].mode, Mode::listening);
    ++i;
  }
  EXPECT_EQ(i, 5u);
  EXPECT_EQ(low.size(), 5u) << "no back-channel without a planted cue";
}

TEST(Backchannel, NoNodWhileTheAgentSpeaks) {
  const auto partner = planted_partner(1.0);
  Voice a;
  a.speak(static_cast<double>(partner.size()) / kRate, flat150);
  const auto r = dialogue(a.x, partner);
  EXPECT_TRUE(r.backchannels.empty());
}

TEST(Backchannel, RepRaisesTheNodsPerBackchannelAndOacBelowZeroDropsCues) {
  // The generator alone, on a partner voice with a low region every 2 s (after 1 s of speech).
  auto run = [](const EventStyle& st) {
    ListenerRules l(7);
    double nods = 0;
    for (int k = 0; k < 30 * 600; ++k) {
      const double t = k / 30.0;
      const double ph = std::fmod(t, 2.0);
      PartnerVoice v{1.0f, static_cast<float>(ph > 1.2 && ph < 1.4 ? 30.0 : 36.0 + std::sin(2 * kPi * 4 * t)), true};
      l.step(Mode::listening, v, st);
    }
    for (const auto& b : l.backchannels()) nods += b.nods;
    return std::pair<double, std::size_t>(nods / std::max<std::size_t>(1, l.backchannels().size()), l.backchannels().size());
  };
  const auto m1 = run({0, 0, -1, 1}), m0 = run({0, 0, 0, 1}), p1 = run({0, 0, 1, 1});
  EXPECT_GT(m0.second, 250u);
  EXPECT_LT(m1.first, m0.first);
  EXPECT_LT(m0.first, p1.first);
  EXPECT_GT(p1.first, 2.0);
  const auto low = run({-1, 0, 0, 1});
  EXPECT_NEAR(static_cast<double>(low.second) / m0.second, 0.5, 0.1) << "OAC −1 keeps half the cues";
}

// Gravano & Hirschberg 2011: a unit that ends in a rise and a pause invites a back-channel. One
// utterance of 2 s at 36 st whose last 0.2 s rise to 39 st (or fall to 33 st), then silence: the
// rising ones get a back-channel with probability 0.5, 0.2-0.4 s into the pause; the falling ones
// never a rising-pause one (their final low pitch is Ward & Tsukahara's cue instead: every one of
// them gets that back-channel, 700 ms after the fall starts). 400 listeners (seeds) each.
TEST(Backchannel, ARisingPauseInvitesABackchannelAboutHalfTheTimeAndAFallingOneNever) {
  auto run = [](double end_st, std::uint64_t seed, Backchannel& got) {
    ListenerRules l(seed);
    const int speech = 60, rise = 6;
    for (int k = 0; k < 120; ++k) {
      PartnerVoice v;
      if (k < speech) {
        v.active = true;
        v.loudness = 1.0f;
        v.f0_st = static_cast<float>(k < speech - rise ? 36.0 : 36.0 + (end_st - 36.0) * (k - (speech - rise) + 1) / rise);
      }
      l.step(Mode::listening, v);
    }
    if (l.backchannels().empty()) return false;
    got = l.backchannels().front();
    return true;
  };
  int rising = 0, falling = 0;
  for (std::uint64_t seed = 1; seed <= 400; ++seed) {
    Backchannel b;
    if (run(39.0, seed, b)) {
      ++rising;
      EXPECT_EQ(b.cue, Backchannel::Cue::rising_pause);
      EXPECT_EQ(b.cue_frame, 60u) << "the pause's first frame";
      const double delay = (static_cast<double>(b.onset_frame) - 60.0) / 30.0;
      EXPECT_GE(delay, 0.2 - 1e-9);
      EXPECT_LE(delay, 0.4 + 1.0 / 30);
    }
    if (run(33.0, seed, b)) {
      ++falling;
      EXPECT_EQ(b.cue, Backchannel::Cue::low_pitch);
      EXPECT_EQ(b.onset_frame, b.cue_frame + 21u) << "700 ms after the region starts";
    }
  }
  EXPECT_NEAR(rising / 400.0, 0.5, 0.08);
  EXPECT_EQ(falling, 400);
}

// ---- Listening gaze, idle behaviour ------------------------------------------------------------

// Fraction of frames whose gaze is within 6° of the partner (a face at conversational distance).
double on_partner(const std::vector<BehaviourVec>& f) {
  std::size_t on = 0;
  for (const auto& v : f) on += std::hypot(double(v[6]), double(v[7])) < 6.0 * kPi / 180;
  return static_cast<double>(on) / f.size();
}

std::vector<BehaviourVec> generate(Mode mode, int seconds, std::uint64_t seed, const EventStyle& st = {}) {
  ListenerRules l(seed);
  std::vector<BehaviourVec> out;
  for (int k = 0; k < 30 * seconds; ++k) {
    const double t = k / 30.0;
    PartnerVoice v{1.0f, static_cast<float>(mode == Mode::listening ? 36.0 + 1.5 * std::sin(t) : 0.0), mode == Mode::listening};
    out.push_back(l.step(mode, v, st));
  }
  return out;
}

TEST(Listener, GazeIsOnTheSpeakerAboutThreeQuartersOfALongDialogue) {
  // Argyle & Ingham 1972: ~75 % while listening, ~61 % overall (idle). Over 10 min of each, for
  // three seeds: within ±10 points.
  for (std::uint64_t seed : {1, 2, 3}) {
    EXPECT_NEAR(on_partner(generate(Mode::listening, 600, seed)), 0.75, 0.10) << "seed " << seed;
    EXPECT_NEAR(on_partner(generate(Mode::idle, 600, seed)), 0.61, 0.10) << "seed " << seed;
  }
}

struct BlinkCount {
  double per_min;
  double median_s;
};
BlinkCount blinks(const std::vector<BehaviourVec>& f) {
  std::vector<double> runs;
  int run = 0;
  for (const auto& v : f) {
    if (v[27] > 1.0f) {
      ++run;
    } else if (run) {
      runs.push_back(run / 30.0);
      run = 0;
    }
  }
  std::vector<double> long_runs;
  for (double r : runs)
    if (r >= 0.1 - 1e-9) long_runs.push_back(r);
  std::sort(long_runs.begin(), long_runs.end());
  return {long_runs.size() / (f.size() / 30.0 / 60.0), long_runs.empty() ? 0 : long_runs[long_runs.size() / 2]};
}

TEST(Listener, IdleAndListeningBlinkAndMoveTheHeadWithinTheRealRanges) {
  for (Mode mode : {Mode::idle, Mode::listening}) {
    const auto f = generate(mode, 600, 11);
    // behaviour-statistics.md, blinks (AU45 > 1.0, runs ≥ 0.1 s): 17.6-36.0 per minute per source,
    // median duration 0.10-0.18 s.
    const auto b = blinks(f);
    EXPECT_GE(b.per_min, 17.6) << mode_name(mode);
    EXPECT_LE(b.per_min, 36.0) << mode_name(mode);
    EXPECT_GE(b.median_s, 0.099) << mode_name(mode);
    EXPECT_LE(b.median_s, 0.181) << mode_name(mode);
    // Head: per-source angle std (degrees) Rx 2.0-5.8, Ry 2.1-13.1, Rz 2.1-6.8 (OFR-TEDDY's 2.1
    // the lowest Rz), velocity std Rx 18.4-29.6, Ry 9.8-52.8, Rz 8.5-18.9 °/s; never frozen.
    const double lo_std[3] = {2.0, 2.1, 2.1}, hi_std[3] = {5.8, 13.1, 6.8};
    const double lo_vel[3] = {18.4, 9.8, 8.5}, hi_vel[3] = {29.6, 52.8, 18.9};
    for (int a = 0; a < 3; ++a) {
      std::vector<double> ang, vel;
      for (std::size_t k = 0; k < f.size(); ++k) {
        ang.push_back(f[k][std::size_t(8 + a)] * 180 / kPi);
        if (k) vel.push_back((f[k][std::size_t(8 + a)] - f[k - 1][std::size_t(8 + a)]) * 30 * 180 / kPi);
      }
      // The drift's std is the calmest source's (OFR-LARA); 10 min of a slow process scatters ±25 %.
      EXPECT_GE(std_of(ang), 0.75 * lo_std[a]) << mode_name(mode) << " axis " << a;
      EXPECT_LE(std_of(ang), hi_std[a]) << mode_name(mode) << " axis " << a;
      EXPECT_GE(std_of(vel), lo_vel[a] * 0.75) << mode_name(mode) << " axis " << a;
      EXPECT_LE(std_of(vel), hi_vel[a]) << mode_name(mode) << " axis " << a;
    }
  }
}

// ---- Expressivity ---------------------------------------------------------------------------------

// The rules teacher over a real recording, the "source" the style is applied to.
std::vector<BehaviourVec> teacher_frames() {
  const auto w = behave::test::read_reference_wav(behave::test::data_path("libri_all.wav"));
  const auto frames = run_offline(RulesSource{}, StreamOptions{}, w, kRate);
  std::vector<BehaviourVec> v;
  for (const auto& f : frames) v.push_back(f.v);
  return v;
}

std::vector<BehaviourVec> styled(const std::vector<BehaviourVec>& in, const Style& s) {
  StyleFilter f(s);
  std::vector<BehaviourVec> out;
  for (const auto& v : in) out.push_back(f.apply(v, true));
  return out;
}

const std::vector<std::pair<const char*, std::vector<int>>> kGroups = {
    {"head", {8, 9, 10}}, {"gaze", {6, 7}}, {"eyebrows", {11, 12, 13}}, {"mouth", {18, 19, 20, 21, 22, 23, 24, 25, 26}}};

double group_std(const std::vector<BehaviourVec>& f, const std::vector<int>& ch) {
  double s = 0;
  for (int c : ch) {
    std::vector<double> x;
    for (const auto& v : f) x.push_back(v[std::size_t(c)]);
    s += std_of(x);
  }
  return s / ch.size();
}

// Mean absolute third difference (jerk, per frame³).
double group_jerk(const std::vector<BehaviourVec>& f, const std::vector<int>& ch) {
  double s = 0;
  std::size_t n = 0;
  for (int c : ch)
    for (std::size_t k = 3; k < f.size(); ++k, ++n)
      s += std::abs(double(f[k][std::size_t(c)]) - 3 * f[k - 1][std::size_t(c)] + 3 * f[k - 2][std::size_t(c)] - f[k - 3][std::size_t(c)]);
  return s / n;
}

double group_speed(const std::vector<BehaviourVec>& f, const std::vector<int>& ch) {
  double s = 0;
  std::size_t n = 0;
  for (int c : ch)
    for (std::size_t k = 1; k < f.size(); ++k, ++n) s += std::abs(double(f[k][std::size_t(c)]) - f[k - 1][std::size_t(c)]);
  return s / n;
}

TEST(Style, AllZeroIsTheInputExactly) {
  const auto src = teacher_frames();
  const auto out = styled(src, Style{});
  ASSERT_EQ(out.size(), src.size());
  for (std::size_t k = 0; k < src.size(); ++k) ASSERT_EQ(out[k], src[k]) << "frame " << k;
}

TEST(Style, SpcChangesEveryGroupsStdMonotonically) {
  const auto src = teacher_frames();
  for (const auto& [name, ch] : kGroups) {
    double prev = -1;
    for (double spc : {-1.0, 0.0, 1.0}) {
      Style s;
      s.spc = spc;
      const double sd = group_std(styled(src, s), ch);
      EXPECT_GT(sd, prev * 1.2) << name << " spc " << spc;
      prev = sd;
    }
  }
}

TEST(Style, FldLowersJerkMonotonically) {
  const auto src = teacher_frames();
  for (const auto& [name, ch] : kGroups) {
    double prev = 1e9;
    for (double fld : {-1.0, -0.5, 0.0, 0.5, 1.0}) {
      Style s;
      s.fld = fld;
      const double j = group_jerk(styled(src, s), ch);
      EXPECT_LT(j, prev) << name << " fld " << fld;
      prev = j;
    }
  }
}

TEST(Style, TmpAndOacRaiseTheQuantityOfMovementMonotonically) {
  const auto src = teacher_frames();
  for (double Style::*p : {&Style::tmp, &Style::oac})
    for (const auto& [name, ch] : kGroups) {
      double prev = 0;
      for (double x : {-1.0, 0.0, 1.0}) {
        Style s;
        s.*p = x;
        const double v = group_speed(styled(src, s), ch);
        EXPECT_GT(v, prev) << name << (p == &Style::tmp ? " tmp " : " oac ") << x;
        prev = v;
      }
    }
}

TEST(Style, PwrSharpensPeaks) {
  // Crest factor (max |d| / rms d) of the head grows with PWR.
  const auto src = teacher_frames();
  double prev = 0;
  for (double pwr : {-1.0, 0.0, 1.0}) {
    Style s;
    s.pwr = pwr;
    const auto f = styled(src, s);
    double mx = 0, ss = 0;
    for (const auto& v : f) {
      mx = std::max(mx, std::abs(double(v[8])));
      ss += double(v[8]) * v[8];
    }
    const double crest = mx / std::sqrt(ss / f.size());
    EXPECT_GT(crest, prev) << "pwr " << pwr;
    prev = crest;
  }
}

TEST(Style, AGainOfZeroHoldsItsGroupAtNeutral) {
  const auto src = teacher_frames();
  const BehaviourVec n = neutral_values();
  for (double Style::*g : {&Style::head, &Style::gaze, &Style::eyebrows, &Style::mouth, &Style::blink}) {
    Style s;
    s.*g = 0;
    const auto f = styled(src, s);
    std::vector<int> ch = g == &Style::head ? std::vector<int>{8, 9, 10}
                          : g == &Style::gaze ? std::vector<int>{0, 1, 2, 3, 4, 5, 6, 7}
                          : g == &Style::eyebrows ? std::vector<int>{11, 12, 13}
                          : g == &Style::mouth ? std::vector<int>{18, 19, 20, 21, 22, 23, 24, 25, 26}
                                               : std::vector<int>{27};
    for (const auto& v : f)
      for (int c : ch) ASSERT_EQ(v[std::size_t(c)], n[std::size_t(c)]) << "channel " << c;
    // The other groups still move.
    EXPECT_GT(group_std(f, {14, 15, 16, 17}), 0.05);
  }
}

TEST(Style, ALiveChangeIsReachedIn300msWithoutAJump) {
  const auto src = teacher_frames();
  StyleFilter f;
  Style head0;
  head0.head = 0;
  std::vector<BehaviourVec> out;
  for (std::size_t k = 0; k < src.size(); ++k) {
    if (k == 300) f.set(head0);
    out.push_back(f.apply(src[k], true));
  }
  for (std::size_t k = 0; k < 300; ++k) ASSERT_EQ(out[k], src[k]);
  for (std::size_t k = 309; k < out.size(); ++k) ASSERT_EQ(out[k][8], 0.0f);
  for (std::size_t k = 300; k < 310; ++k) EXPECT_LT(std::abs(out[k][8] - out[k - 1][8]), 0.02) << "frame " << k;
}

TEST(Style, BadFieldsAreErrorsThatNameTheFieldAndChangeNothing) {
  Style base;
  base.spc = 0.5;
  auto bad = [&](const char* text, const char* want) {
    try {
      (void)style_from_json(nlohmann::json::parse(text), base, "style", {"type"});
      ADD_FAILURE() << text << " was accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(want), std::string::npos) << e.what();
    }
  };
  bad(R"({"spc": 1.5})", "style.spc = 1.5: must be a number -1 to 1");
  bad(R"({"head": -0.1})", "style.head = -0.1: must be a number 0 to 2");
  bad(R"({"spc": "big"})", "style.spc = \"big\"");
  bad(R"({"speed": 1})", "style.speed: unknown style field");
  bad(R"({"fld": 0.2, "oac": 3})", "style.oac = 3");
  bad(R"([1])", "must be an object");
  const Style s = style_from_json(nlohmann::json::parse(R"({"type":"style","fld":-0.25,"mouth":2})"), base, "style", {"type"});
  EXPECT_EQ(s.spc, 0.5);
  EXPECT_EQ(s.fld, -0.25);
  EXPECT_EQ(s.mouth, 2.0);
  EXPECT_EQ(style_json(s), R"({"oac":0,"spc":0.5,"tmp":0,"fld":-0.25,"pwr":0,"rep":0,"head":1,"gaze":1,"eyebrows":1,"mouth":2,"blink":1})");
}

// ---- The stage against today's output -------------------------------------------------------------

TEST(Conversation, WithoutModesAndWithANeutralStyleTheFramesAreTodaysExactly) {
  const auto w = behave::test::read_reference_wav(behave::test::data_path("libri_all.wav"));
  const RulesSource rules;
  const auto today = run_offline(rules, StreamOptions{}, w, kRate);
  ConversationOptions o;
  o.modes = false;
  const auto r = run_dialogue(rules, StreamOptions{}, w, kRate, nullptr, 0, 0, o);
  ASSERT_EQ(r.frames.size(), today.size());
  for (std::size_t k = 0; k < today.size(); ++k) ASSERT_EQ(r.frames[k].frame, today[k]) << k;
  // With modes, every speaking frame after its crossfade is today's frame.
  const auto m = run_dialogue(rules, StreamOptions{}, w, kRate, nullptr, 0, 0, {});
  std::size_t same = 0;
  for (std::size_t k = 9; k < today.size(); ++k) {
    bool settled = true;
    for (std::size_t j = k - 9; j <= k; ++j) settled = settled && m.frames[j].mode == Mode::speaking;
    if (!settled) continue;
    ASSERT_EQ(m.frames[k].frame, today[k]) << k;
    ++same;
  }
  EXPECT_GT(same, today.size() * 8 / 10);
}

}  // namespace
