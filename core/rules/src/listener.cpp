// Listening and idle behaviour (listener.hpp).
//
// Sources. "BS" cites the design documents' behaviour-statistics.md (real OpenFace 2.x
// recordings), as rules.cpp does; the other rows come from the literature named at each constant:
//   Argyle & Ingham 1972, Semiotica 6 (gaze in dyads: a listener looks at the speaker ~75 % of
//     the time, a speaker at the listener ~41 %, ~61 % over the whole conversation; glances
//     average ~3 s); Argyle & Cook 1976, Gaze and Mutual Gaze.
//   Ward & Tsukahara 2000, J. Pragmatics 32:1177-1207 (the back-channel cue: a region of pitch
//     below the speaker's 26th percentile, ≥ 110 ms, after ≥ 700 ms of speech, no back-channel in
//     the preceding 800 ms; the back-channel ~700 ms after the region starts).
//   Gravano & Hirschberg 2011, Computer Speech & Language 25:601-634 (back-channel-inviting cues
//     at the end of an inter-pausal unit: final rising intonation, higher intensity and pitch).
//   Heldner & Edlund 2010, J. Phonetics 38:555-568 (gaps between speakers: most are a few hundred
//     ms; the median is ~200 ms).
//   Hadar, Steiner, Grant & Rose 1983, Human Movement Science 2; Busso et al. 2007, IEEE TASLP
//     15(3) (speakers move the head more than listeners).
//   Bentivoglio et al. 1997, Movement Disorders 12(6) (blink rates: ~17/min at rest, ~26/min in
//     conversation).
//   Freedman & Sparks 1997; Bahill, Clark & Stark 1975; Carpenter 1988; Becker & Fuchs 1988;
//     Evinger et al. 1994; Vatikiotis-Bateson et al. 1998 (as in rules.cpp: eye–head coupling,
//     saccade main sequence, lid follows gaze, blinks with gaze shifts, face scanning).
// A figure marked "chosen" is a design decision where no source gives a number.
#include "behave/core/listener.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "behave/core/rng.hpp"
#include "rules_kit.hpp"

namespace behave::core {
namespace {

using namespace rules_kit;
using namespace rules_kit::ch;

// ---- Back-channel cues ------------------------------------------------------------------------
// Ward & Tsukahara 2000 (rule as published). At 30 fps "at least 110 ms" is 4 frames (133 ms).
constexpr double kLowPitchPercentile = 0.26;
constexpr double kLowRegionMinS = 0.110;
constexpr double kSpeechBeforeS = 0.700;
constexpr double kNoBackchannelBeforeS = 0.800;
constexpr double kBackchannelDelayS = 0.700;  // after the region's start
// The percentile is taken over the partner's voiced frames so far, in 0.25-semitone bins (the
// speaker's own pitch distribution, causally); F0 of the features is in semitones from 27.5 Hz.
constexpr double kPitchBinSt = 0.25;
constexpr int kPitchBins = 320;  // 0-80 st (27.5 Hz-2.8 kHz)
// Gravano & Hirschberg 2011: a pause after an inter-pausal unit ending in a rise invites a
// back-channel. Chosen: the unit lasts ≥ 1 s, the final rise (mean of the last two voiced frames
// against the lowest voiced frame of the 0.33 s before them) is ≥ 2 semitones, the back-channel is
// given with probability 0.5 and comes 0.2-0.4 s into the pause (Heldner & Edlund 2010: gaps of
// ~200 ms and more).
constexpr double kRiseUnitMinS = 1.0;
constexpr double kFinalRiseSt = 2.0;
constexpr int kRiseWindowFrames = 10;
constexpr double kRiseBackchannelP = 0.5;
constexpr double kRiseDelayMinS = 0.2, kRiseDelayMaxS = 0.4;

// ---- Nods and smiles ----------------------------------------------------------------------------
// A nod is a downward pose_Rx lobe (raised cosine down and back) of 0.30-0.50 s, the speaking
// teacher's nod (rules.cpp, tuned to BS pooled velocity std Rx 0.367 rad/s); amplitude median 3°
// × lognormal(0, 0.3) in [1.5°, 6°] (BS per source: pose_Rx std 2.0-5.8°, "a few degrees",
// conversation.md). A back-channel nods once, then again with probability 0.4 each time (chosen;
// 2^rep scales it, capped at 0.9; at most 4 nods), each further nod 0.7× the previous one (a
// damped repetition, chosen). A minority of back-channels get a smile (conversation.md): p 0.25
// (chosen), AU12 median 1.2 × lognormal(0, 0.3) in [0.5, 2.5] with AU06 = 0.45 × AU12 (Duchenne
// ratio of rules.cpp), onset 0.3-0.5 s, hold 0.5-1.5 s, offset 0.5-0.8 s.
constexpr double kNodMinS = 0.30, kNodMaxS = 0.50;
constexpr double kNodAmpMedianDeg = 3.0, kNodAmpMinDeg = 1.5, kNodAmpMaxDeg = 6.0;
constexpr double kMoreNodP = 0.4, kMoreNodMaxP = 0.9, kNodDecay = 0.7;
constexpr int kMaxNods = 4;
constexpr double kSmileP = 0.25, kSmileAmpMedian = 1.2, kSmileAU06Ratio = 0.45;

// ---- Head ------------------------------------------------------------------------------------------
// Listeners move the head less than speakers (Hadar et al. 1983; Busso et al. 2007): the drift
// takes the least moving real source, BS OFR-LARA: angle std 2.0°, 2.1°, 2.5° (Rx, Ry, Rz),
// velocity std 18.4, 9.8, 8.5 °/s, acf_half 0.41, 1.43, 1.35 s. The cascade OU(T1) → low-pass(T2)
// of rules.cpp: T1 = acf_half / ln 2, T2 = 1/(q² T1) with q = velocity/std, in [1/2 frame, T1/2].
constexpr double kHeadStdDeg[3] = {2.0, 2.1, 2.5};
constexpr double kHeadVelDeg[3] = {18.4, 9.8, 8.5};
constexpr double kHeadAcfHalfS[3] = {0.41, 1.43, 1.35};
constexpr double kHeadGazeShare = 0.15, kHeadGazeTauS = 0.3;  // Freedman & Sparks 1997 (rules.cpp)

// ---- Gaze ------------------------------------------------------------------------------------------
// Argyle & Ingham 1972: at the partner 75 % of the time while listening, 61 % over a conversation
// (used when both are silent); glances ~3 s. Glances at the partner last lognormal(σ 0.5) with a
// mean of 3 s; aversions have the mean that gives the proportion, 3·(1 − p)/p s (1.0 s listening,
// 1.9 s idle). Entering listening while averted, the listener looks back at the new speaker within
// 0.1-0.4 s with probability 0.7 (chosen: listeners orient to the speaker, Argyle & Cook 1976).
constexpr double kAtPartnerListening = 0.75, kAtPartnerIdle = 0.61;
constexpr double kGlanceMeanS = 3.0, kGlanceSigma = 0.5;
constexpr double kOrientP = 0.7;
// Aversions: the speaking teacher's directions (sideways 45 %, up-sideways 35 %, down 20 %) at a
// distance of median 9° × lognormal(0, 0.35) in [7°, 16°] from the partner (chosen, within the
// teacher's [4°, 16°], beyond a face's ±6° at conversational distance so that an aversion leaves
// the face); face-scanning saccades every median 0.5 s, N(0, 1.5°) across, N(0, 2.0°) up/down
// (eyes and mouth of a face: Vatikiotis-Bateson et al. 1998; the teacher's across figure, a
// listener's smaller vertical one chosen), N(0, 2°) around an aversion.
constexpr double kAvertMedianDeg = 9.0, kAvertMinDeg = 7.0, kAvertMaxDeg = 16.0;
constexpr double kScanMedianS = 0.5, kScanXDeg = 1.5, kScanYDeg = 2.0, kScanAvertDeg = 2.0;
constexpr double kFixDriftDeg = 0.3, kFixDriftT1S = 0.4, kFixDriftT2S = 0.05;
constexpr double kGazeMaxRad = 0.6;
constexpr double kGazeBlinkMinDeg = 8.0, kGazeBlinkP = 0.2;  // Evinger et al. 1994 (rules.cpp)

// ---- Blinks ------------------------------------------------------------------------------------------
// Bentivoglio et al. 1997: ~17/min at rest, ~26/min in conversation; BS runs ≥ 0.1 s: 17.6-36.0
// per source. A renewal process at 24/min nominal (Gamma(3) intervals after a 0.5 s refractory,
// the teacher's), of which the low-peaked partial blinks leave ~20/min of runs ≥ 0.1 s above 1.0.
// Shape as the teacher's: closing 0.07-0.12 s, opening 0.14-0.26 s, peak 1.7 × lognormal(0, 0.3)
// in [1.1, 3.2], 6 % long (hold 0.15-0.5 s).
constexpr double kBlinkPerMin = 24.0, kBlinkRefractoryS = 0.5, kBlinkMinGapS = 0.35;
constexpr int kBlinkGammaShape = 3;
constexpr double kLidPerRadDown = 3.0;  // Becker & Fuchs 1988 (rules.cpp)

// ---- AU levels -----------------------------------------------------------------------------------------
// Rectified slow processes as in rules.cpp (mean, std, acf_half, velocity std). The upper face
// keeps the teacher's (BS) rows; the lower face is at rest: a closed, still mouth. BS OFR-LARA, the
// calmest source, has p50 0.00 for AU12, AU14, AU20, AU23 and p95 ≤ 0.8 for AU14-AU23; at rest
// (no speech) the lips and jaw are closed, so AU25/AU26 and the other lower-face AUs get mean
// 0.05 and std 0.06 (chosen: below OpenFace's 1.0 presence threshold, inside a 0-0.5 neutral band).
struct AuRow {
  int channel;
  double mean, std, acf_half_s, vel_std;
};
constexpr AuRow kAuRows[] = {
    {kAU01, 0.10, 0.15, 0.40, 1.2},  {kAU02, 0.05, 0.10, 0.26, 1.0}, {kAU04, 0.36, 0.41, 0.93, 2.17},
    {kAU05, 0.08, 0.22, 0.24, 1.72}, {kAU06, 0.16, 0.19, 0.29, 1.45}, {kAU07, 0.94, 0.61, 0.35, 3.96},
    {kAU09, 0.10, 0.23, 0.35, 1.26}, {kAU12, 0.06, 0.10, 0.27, 0.8},
    {kAU10, 0.05, 0.06, 0.22, 0.4},  {kAU14, 0.05, 0.06, 0.17, 0.4}, {kAU15, 0.05, 0.06, 0.33, 0.4},
    {kAU17, 0.05, 0.06, 0.21, 0.4},  {kAU20, 0.05, 0.06, 0.18, 0.4}, {kAU23, 0.05, 0.06, 0.22, 0.4},
    {kAU25, 0.05, 0.06, 0.20, 0.4},  {kAU26, 0.05, 0.06, 0.20, 0.4}, {kAU45, 0.04, 0.08, 0.20, 0.8},
};

enum RngStream : std::uint64_t { kRngCue = 1, kRngHead, kRngGaze, kRngBlink, kRngFace, kRngBase = 100 };

Smooth2 rectified_process(const AuRow& r, double dt, Rng& rng) {
  const Latent lat = solve_rectified(r.mean, r.std);
  const double t1 = r.acf_half_s / std::log(2.0);
  const double q = (r.vel_std / std::sqrt(lat.p_pos)) / lat.sigma;
  return Smooth2(lat.mu, lat.sigma, t1, clampd(1.0 / (q * q * t1), 0.5 * dt, 0.5 * t1), dt, rng);
}

}  // namespace

struct ListenerRules::Impl {
  explicit Impl(std::uint64_t seed);
  BehaviourVec step(Mode mode, const PartnerVoice& p, const EventStyle& st);
  void cues(Mode mode, const PartnerVoice& p, const EventStyle& st);
  void backchannel(Mode mode, const EventStyle& st);
  void gaze(Mode mode, const EventStyle& st);
  void start_saccade(double x, double y);
  double gaze_pos(bool x_axis) const;
  void start_blink();
  void schedule_blink(double at);
  double p26() const;

  const double dt = 1.0 / kFps;
  std::uint64_t k = 0;
  double t = 0;
  Rng rng_cue, rng_head, rng_gaze, rng_blink, rng_face;
  std::vector<Rng> rng_base;
  std::vector<Smooth2> base;
  Smooth2 drift[3], fix_drift[2];
  std::vector<Bump> bumps;  // nods (kRx), smiles (kAU12, kAU06)
  std::vector<Bump> blinks;
  std::vector<Backchannel> log;

  // Cue detection.
  std::array<std::uint32_t, kPitchBins> hist{};
  std::uint32_t voiced = 0;
  std::uint64_t speech_run = 0;  // frames of partner activity up to now
  std::uint64_t low_run = 0, low_start = 0, speech_at_low_start = 0;
  bool low_fired = false;
  std::array<double, kRiseWindowFrames> recent_f0{};  // the last voiced F0 values of this unit
  int recent_n = 0;
  double last_bc_onset_t = -kInf;  // the last back-channel's first nod
  double pending_bc_t = kInf;
  Backchannel pending{};
  bool was_active = false;
  Mode last_mode = Mode::idle;

  // Gaze.
  bool averted = false;
  double episode_until = 0, next_scan = 0, avert_cx = 0, avert_cy = 0;
  Saccade saccade;
  double head_gaze_x = 0, head_gaze_y = 0;
  int side_pref = 1;

  // Blinks.
  double last_blink_t = -kInf, blink_clock = 0, blink_target = 0, pending_blink_t = kInf;
};

ListenerRules::Impl::Impl(std::uint64_t seed)
    : rng_cue(mix_seed(seed, kRngCue)),
      rng_head(mix_seed(seed, kRngHead)),
      rng_gaze(mix_seed(seed, kRngGaze)),
      rng_blink(mix_seed(seed, kRngBlink)),
      rng_face(mix_seed(seed, kRngFace)) {
  std::uint64_t i = 0;
  for (const auto& r : kAuRows) {
    rng_base.emplace_back(mix_seed(seed, kRngBase + i++));
    base.push_back(rectified_process(r, dt, rng_base.back()));
  }
  for (int a = 0; a < 3; ++a) {
    const double sd = kHeadStdDeg[a] * kDeg, t1 = kHeadAcfHalfS[a] / std::log(2.0);
    const double q = kHeadVelDeg[a] / kHeadStdDeg[a];
    drift[a] = Smooth2(0.0, sd, t1, clampd(1.0 / (q * q * t1), 0.5 * dt, 0.5 * t1), dt, rng_head);
  }
  for (auto& f : fix_drift) f = Smooth2(0.0, kFixDriftDeg * kDeg, kFixDriftT1S, kFixDriftT2S, dt, rng_gaze);
  side_pref = rng_gaze.chance(0.5) ? 1 : -1;
  episode_until = rng_gaze.lognormal(kGlanceMeanS * std::exp(-0.5 * kGlanceSigma * kGlanceSigma), kGlanceSigma);
  next_scan = rng_gaze.lognormal(kScanMedianS, 0.5);
  blink_target = rng_blink.uniform(0.0, 2.0);
}

// The lower edge of the bin that holds the 26th percentile: a frame is low when it lies in a bin
// below it, so a steady pitch (every frame in one bin) never makes a region.
double ListenerRules::Impl::p26() const {
  if (voiced < static_cast<std::uint32_t>(kMinVoicedFrames)) return 0.0;
  const double want = kLowPitchPercentile * voiced;
  double acc = 0;
  for (int b = 0; b < kPitchBins; ++b) {
    acc += hist[std::size_t(b)];
    if (acc >= want) return b * kPitchBinSt;
  }
  return kPitchBins * kPitchBinSt;
}

void ListenerRules::Impl::cues(Mode mode, const PartnerVoice& p, const EventStyle& st) {
  const bool voiced_now = p.active && p.f0_st > 0;
  // The low-pitch region is judged against the distribution before this frame.
  const double thr = p26();
  if (voiced_now && thr > 0 && p.f0_st < thr) {
    if (low_run == 0) {
      low_start = k;
      speech_at_low_start = speech_run;  // frames of speech before the region
      low_fired = false;
    }
    ++low_run;
    const auto need = static_cast<std::uint64_t>(std::ceil(kLowRegionMinS * kFps - 1e-9));
    if (!low_fired && low_run >= need) {
      low_fired = true;
      const double start_t = static_cast<double>(low_start) * dt;
      const bool enough_speech = static_cast<double>(speech_at_low_start) * dt >= kSpeechBeforeS - 1e-9;
      const bool quiet_before = start_t - last_bc_onset_t >= kNoBackchannelBeforeS && pending_bc_t == kInf;
      // OAC < 0 keeps a cue with probability 2^oac; the published rule keeps every one.
      const bool keep = st.oac >= 0 || rng_cue.chance(std::exp2(st.oac));
      if (mode == Mode::listening && enough_speech && quiet_before && keep) {
        pending_bc_t = start_t + kBackchannelDelayS;
        pending = {Backchannel::Cue::low_pitch, low_start, 0, 1, false};
      }
    }
  } else {
    low_run = 0;
  }
  if (voiced_now) {
    const int b = std::clamp(static_cast<int>(p.f0_st / kPitchBinSt), 0, kPitchBins - 1);
    ++hist[std::size_t(b)];
    ++voiced;
    if (recent_n < kRiseWindowFrames) {
      recent_f0[std::size_t(recent_n++)] = p.f0_st;
    } else {
      std::rotate(recent_f0.begin(), recent_f0.begin() + 1, recent_f0.end());
      recent_f0.back() = p.f0_st;
    }
  }
  // The end of a unit: a rising pause (Gravano & Hirschberg 2011).
  if (was_active && !p.active) {
    const bool long_unit = static_cast<double>(speech_run) * dt >= kRiseUnitMinS;
    if (long_unit && recent_n >= 4 && mode == Mode::listening && pending_bc_t == kInf &&
        t - last_bc_onset_t >= kNoBackchannelBeforeS) {
      const double last = 0.5 * (recent_f0[std::size_t(recent_n - 1)] + recent_f0[std::size_t(recent_n - 2)]);
      const double low = *std::min_element(recent_f0.begin(), recent_f0.begin() + recent_n - 2);
      if (last - low >= kFinalRiseSt && rng_cue.chance(std::min(1.0, kRiseBackchannelP * std::exp2(st.oac)))) {
        pending_bc_t = t + rng_cue.uniform(kRiseDelayMinS, kRiseDelayMaxS);
        pending = {Backchannel::Cue::rising_pause, k, 0, 1, false};
      }
    }
    recent_n = 0;
  }
  speech_run = p.active ? speech_run + 1 : 0;
  was_active = p.active;
}

void ListenerRules::Impl::backchannel(Mode mode, const EventStyle& st) {
  if (t + 1e-9 < pending_bc_t) return;
  pending_bc_t = kInf;
  if (mode != Mode::listening) return;  // the agent took the turn meanwhile
  Rng& r = rng_face;
  const double more = std::min(kMoreNodMaxP, kMoreNodP * std::exp2(st.rep));
  int n = 1;
  while (n < kMaxNods && r.chance(more)) ++n;
  double amp = clampd(r.lognormal(kNodAmpMedianDeg, 0.3), kNodAmpMinDeg, kNodAmpMaxDeg) * kDeg;
  const double speed = std::exp2(-st.tmp);
  double t0 = t;
  for (int i = 0; i < n; ++i) {
    Bump b;
    b.t0 = t0;
    b.rise = 0.5 * r.uniform(kNodMinS, kNodMaxS) * speed;
    b.fall = b.rise;
    b.amp = amp;
    b.target = kRx;
    bumps.push_back(b);
    t0 = b.end();
    amp *= kNodDecay;
  }
  const bool smile = r.chance(std::min(0.9, kSmileP * std::exp2(st.oac)));
  if (smile) {
    Bump s;
    s.t0 = t;
    s.rise = r.uniform(0.3, 0.5) * speed;
    s.hold = r.uniform(0.5, 1.5) * speed;
    s.fall = r.uniform(0.5, 0.8) * speed;
    s.amp = clampd(r.lognormal(kSmileAmpMedian, 0.3), 0.5, 2.5);
    s.target = kAU12;
    bumps.push_back(s);
    s.amp *= kSmileAU06Ratio;
    s.target = kAU06;
    bumps.push_back(s);
  }
  pending.onset_frame = k;
  pending.nods = n;
  pending.smile = smile;
  log.push_back(pending);
  if (log.size() > 1024) log.erase(log.begin());
  last_bc_onset_t = t;
}

void ListenerRules::Impl::start_saccade(double x, double y) {
  const double amp_deg = saccade.start(t, dt, x, y, rng_gaze);
  if (amp_deg >= kGazeBlinkMinDeg && rng_gaze.chance(kGazeBlinkP)) schedule_blink(t);
}

double ListenerRules::Impl::gaze_pos(bool x_axis) const { return saccade.pos(t, x_axis); }

void ListenerRules::Impl::gaze(Mode mode, const EventStyle& st) {
  Rng& g = rng_gaze;
  const double p_at = mode == Mode::listening ? kAtPartnerListening : kAtPartnerIdle;
  const double rate = std::exp2(st.oac);  // gaze shifts ×2^oac: every glance and aversion shorter
  const double glance_mean = kGlanceMeanS / rate, avert_mean = kGlanceMeanS * (1 - p_at) / p_at / rate;
  auto lognormal_mean = [&](double mean) { return g.lognormal(mean * std::exp(-0.5 * kGlanceSigma * kGlanceSigma), kGlanceSigma); };
  if (mode == Mode::listening && last_mode != Mode::listening && averted && g.chance(kOrientP))
    episode_until = std::min(episode_until, t + g.uniform(0.1, 0.4));
  if (t >= episode_until) {
    averted = !averted;
    if (averted) {
      const double amp = clampd(g.lognormal(kAvertMedianDeg, 0.35), kAvertMinDeg, kAvertMaxDeg) * kDeg;
      const double kind = g.uniform();
      const int side = g.chance(0.65) ? side_pref : -side_pref;
      double dx, dy;
      if (kind < 0.45) {
        dx = side;
        dy = 0.25 * g.normal();
      } else if (kind < 0.80) {
        dx = side * 0.7;
        dy = -0.6;  // up (y < 0)
      } else {
        dx = 0.3 * g.normal();
        dy = 0.7;
      }
      const double n = std::hypot(dx, dy);
      avert_cx = amp * dx / n;
      avert_cy = amp * dy / n;
      episode_until = t + std::max(0.3, lognormal_mean(avert_mean));
      start_saccade(avert_cx, avert_cy);
    } else {
      episode_until = t + std::max(0.5, lognormal_mean(glance_mean));
      start_saccade(kScanXDeg * kDeg * g.normal(), kScanYDeg * kDeg * g.normal());
    }
    next_scan = t + clampd(g.lognormal(kScanMedianS, 0.5), 0.25, 3.0);
  } else if (t >= next_scan) {
    next_scan = t + clampd(g.lognormal(kScanMedianS, 0.5), 0.25, 3.0);
    if (averted)
      start_saccade(avert_cx + kScanAvertDeg * kDeg * g.normal(), avert_cy + kScanAvertDeg * kDeg * g.normal());
    else
      start_saccade(kScanXDeg * kDeg * g.normal(), kScanYDeg * kDeg * g.normal());
  }
}

void ListenerRules::Impl::schedule_blink(double at) {
  if (at - last_blink_t >= kBlinkMinGapS && at < pending_blink_t) pending_blink_t = at;
}

void ListenerRules::Impl::start_blink() {
  blinks.push_back(blink_bump(t, dt, rng_blink));
  last_blink_t = t;
  blink_clock = 0;
  blink_target = gamma_interval(std::max(60.0 / kBlinkPerMin - kBlinkRefractoryS, 0.05), kBlinkGammaShape, rng_blink);
}

BehaviourVec ListenerRules::Impl::step(Mode mode, const PartnerVoice& p, const EventStyle& st) {
  t = static_cast<double>(k) * dt;
  cues(mode, p, st);
  backchannel(mode, st);
  gaze(mode, st);
  last_mode = mode;

  // Blinks: the clock runs at the blink gain (0 stops it).
  if (t - last_blink_t >= kBlinkRefractoryS) blink_clock += std::max(0.0, st.blink) * dt;
  if (blink_clock >= blink_target) schedule_blink(t);
  if (t >= pending_blink_t) {
    pending_blink_t = kInf;
    if (st.blink > 0) start_blink();
  }

  BehaviourVec out{};
  double gx = gaze_pos(true) + fix_drift[0].step(rng_gaze), gy = gaze_pos(false) + fix_drift[1].step(rng_gaze);
  gx = clampd(gx, -kGazeMaxRad, kGazeMaxRad);
  gy = clampd(gy, -kGazeMaxRad, kGazeMaxRad);
  const double hg = one_pole(dt, kHeadGazeTauS);
  head_gaze_x += (gx - head_gaze_x) * hg;
  head_gaze_y += (gy - head_gaze_y) * hg;
  const double rx = drift[0].step(rng_head) + bump_sum(bumps, t, kRx) + kHeadGazeShare * head_gaze_y;
  const double ry = drift[1].step(rng_head) - kHeadGazeShare * head_gaze_x;
  const double rz = drift[2].step(rng_head);

  std::array<double, kNumOutputs> v{};
  for (std::size_t i = 0; i < base.size(); ++i) v[std::size_t(kAuRows[i].channel)] = std::max(0.0, base[i].step(rng_base[i]));
  v[kAU12] += bump_sum(bumps, t, kAU12);
  v[kAU06] += bump_sum(bumps, t, kAU06);
  double blink = 0;
  for (const auto& b : blinks) blink += b.at(t);
  v[kAU45] += blink + kLidPerRadDown * std::max(0.0, gy);
  prune(bumps, t);
  prune(blinks, t);

  for (int c = kAU01; c <= kAU45; ++c) out[std::size_t(c)] = static_cast<float>(clampd(v[std::size_t(c)], 0.0, 5.0));
  out[kRx] = static_cast<float>(rx);
  out[kRy] = static_cast<float>(ry);
  out[kRz] = static_cast<float>(rz);
  set_gaze(out, gx, gy);
  ++k;
  return out;
}

ListenerRules::ListenerRules(std::uint64_t seed) : impl_(std::make_unique<Impl>(seed)) {}
ListenerRules::~ListenerRules() = default;
ListenerRules::ListenerRules(ListenerRules&&) noexcept = default;
ListenerRules& ListenerRules::operator=(ListenerRules&&) noexcept = default;

BehaviourVec ListenerRules::step(Mode mode, const PartnerVoice& partner, const EventStyle& style) {
  return impl_->step(mode, partner, style);
}
const std::vector<Backchannel>& ListenerRules::backchannels() const { return impl_->log; }
double ListenerRules::low_pitch_threshold() const { return impl_->p26(); }

}  // namespace behave::core
