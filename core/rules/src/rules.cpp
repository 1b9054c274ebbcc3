// The rule-based visual prosody teacher (rules.hpp).
//
// Structure. RulesStreamer::Impl keeps a small ring of input frames. Each push() of input frame n
// first updates the causal loudness trackers with frame n, then produces the output of frame
// c = n − D (D = look-ahead) from the frames [c − H, c + D]. Frames before the stream start read as
// digital silence. rules_behaviour() is this streamer run over the sequence plus finish(), so the
// offline and live outputs agree by construction.
//
// Statistics. "BS" below cites shared/docs/behaviour-statistics.md (the design documents) (figures of real
// OpenFace 2.x recordings): "BS pooled <channel>" is a row of the pooled table (mean, std,
// velocity std /s, acf ranges), "BS head/gaze per source" the degrees table, "BS blinks" the
// blink table. acf_half values are the median of the three recordings longer than 20 s
// (G-MODIFF, OFR-LARA, OFR-TEDDY) from behaviour-statistics.json. A figure marked "tuned" was
// adjusted on libri_all.wav (read speech) so that the total output, with all couplings, has the
// statistics of the BS row; tests/unit/test_rules.cpp checks the bands.
//
// Literature (rule sources):
//   Argyle & Cook 1976, Gaze and Mutual Gaze (speakers look at the listener less than listeners do,
//     ~40 % vs ~75 % of the time).
//   Bahill, Clark & Stark 1975, Math. Biosci. 24 (the saccadic main sequence); Carpenter 1988,
//     Movements of the Eyes (duration ≈ 21 ms + 2.2 ms/deg).
//   Becker & Fuchs 1988, Exp. Brain Res. 71 (the upper lid follows vertical gaze).
//   Bentivoglio et al. 1997, Movement Disorders 12(6) (blink rate ~17/min at rest, ~26/min in
//     conversation; blinks cluster at pauses).
//   Busso, Deng, Grimm, Neumann & Narayanan 2007, IEEE TASLP 15(3) (head motion and prosody;
//     more head motion while speaking).
//   Cavé, Guaïtella, Bertrand, Santi, Harlay & Espesser 1996, ICSLP (rapid eyebrow movements
//     accompany F0 rises/peaks, not systematically).
//   Chandrasekaran, Trubanova, Stillittano, Caplier & Ghazanfar 2009, PLoS Comput. Biol. 5(7)
//     (mouth opening follows the acoustic envelope; visual onset leads the audio by 100–300 ms).
//   Chovil 1991, Res. Lang. Soc. Interact. 25 (facial "syntactic displays" mark phrase
//     boundaries); Ekman 1979, in Human Ethology (eyebrow raise as a conversational signal,
//     baton and underliner).
//   Ekman, Davidson & Friesen 1990, J. Pers. Soc. Psychol. 58 (Duchenne smile: AU12 with AU06).
//   Evinger, Manning, Pellegrini, Basso, Powers & Sibony 1994, Exp. Brain Res. 100 (blinks
//     accompany large gaze shifts).
//   Freedman & Sparks 1997, J. Neurophysiol. 77 (eye–head coordination: the head takes a share
//     of a gaze shift, growing with its amplitude).
//   Graf, Cosatto, Strom & Huang 2002, IEEE FG (head motion and prosody; nods on accents).
//   Granström & House 2005, Speech Communication 46 (eyebrow and head movements as prominence
//     cues; brow raises on focal accents).
//   Hadar, Steiner, Grant & Rose 1983, Human Movement Science 2 (head movements during speech are
//     frequent and larger on stressed syllables; linked to vocal effort).
//   Kendon 1967, Acta Psychologica 26 (speakers look away at the start of long utterances and
//     look back at the listener at their end).
//   Munhall, Jones, Callan, Kuratate & Vatikiotis-Bateson 2004, Psychol. Sci. 15(2) (head motion
//     correlates with F0 and amplitude and aids intelligibility).
//   Nakano & Kitazawa 2010, Exp. Brain Res. 205 (blinks synchronise with pauses / ends of
//     utterances).
//   Yehia, Kuratate & Vatikiotis-Bateson 2002, J. Phonetics 30 (head motion linked to F0).

#include "behave/core/rules.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

#include "behave/features/extractor.hpp"
#include "behave/core/rng.hpp"
#include "rules_kit.hpp"

namespace behave::core {
namespace {

using namespace rules_kit;  // kPi, kDeg, kInf, Smooth2, Bump, … (rules_kit.hpp)


// ---- Output channel indices (channels.hpp order) ----------------------------------------------
constexpr int kGaze0 = 0, kGaze1 = 3, kGazeAngleX = 6, kGazeAngleY = 7;
constexpr int kRx = 8, kRy = 9, kRz = 10;
constexpr int kAU01 = 11, kAU02 = 12, kAU04 = 13, kAU05 = 14, kAU06 = 15, kAU07 = 16, kAU09 = 17,
              kAU10 = 18, kAU12 = 19, kAU14 = 20, kAU15 = 21, kAU17 = 22, kAU20 = 23, kAU23 = 24,
              kAU25 = 25, kAU26 = 26, kAU45 = 27;

// ---- Frame timing of the analysis ---------------------------------------------------------------
// A peak (F0 or loudness) at frame p must be the maximum of [p − W, p + W]: ±0.1 s, about a
// syllable nucleus (speech has 4–5 syllables/s).
constexpr double kPeakHalfWindowS = 0.1;
// Events fire this long before the peak they belong to, so that the movement apex falls on or
// just after the accented syllable (brow and head movements start slightly before the F0/loudness
// peak: Cavé et al. 1996; Graf et al. 2002).
constexpr double kEventLeadS = 0.067;
// The look-ahead D = lead + W + 1 frames (the +1: "reliably voiced" needs the next frame):
// 2 + 3 + 1 = 6 frames = 0.2 s at 30 fps. The same window confirms a pause: D + 1 quiet frames.
// Reliable-F0 history for the accent rise: 0.3 s before the peak.
constexpr double kAccentRiseWindowS = 0.3;

// ---- Utterance / pause segmentation --------------------------------------------------------------
// Loudness (Loudness_sma3, openSMILE's loudness ≥ 0) against two running estimates, updated with
// every input frame (causal):
//   noise floor: follows any lower value at once, and may rise by at most a factor 2 every 4 s
//     (a minimum-statistics tracker: speech always has quiet frames within a few seconds);
//   speech level: a peak envelope, up with a 50 ms time constant, down by half every 6 s, never
//     below max(6 × floor, 0.15).
// Speech starts at frame c when L[c] and one of L[c+1], L[c+2] exceed floor + 0.20·(level − floor);
// a pause starts at c when L[c..c+D] (≥ 0.23 s) all stay below floor + 0.12·(level − floor).
// On libri_all.wav this finds the four utterance boundaries (0.23–0.6 s each) and nothing inside
// the sentences. An utterance "starts" (gaze aversion rule) after a pause of ≥ 0.3 s or at the
// stream start.
constexpr double kFloorInit = 0.05;            // openSMILE loudness of quiet room noise (libri ~0.06)
constexpr double kFloorDoublingS = 4.0;
constexpr double kLevelInit = 0.8;             // typical speech peaks: 1.0–1.6 on libri/espeak files
constexpr double kLevelAttackS = 0.05;
constexpr double kLevelHalfLifeS = 6.0;
constexpr double kLevelMinOverFloor = 6.0;
constexpr double kLevelMin = 0.15;
constexpr double kSpeechOnFraction = 0.20;
constexpr double kSpeechOffFraction = 0.12;
constexpr double kOnsetConfirmS = 0.067;       // L must stay up in one of the next 2 frames
constexpr double kTurnPauseS = 0.3;

// Vocal effort e = (L − floor)/(level − floor), clipped to [0, 1.5]: the loudness relative to the
// utterance's own level (drives jaw, lips, nods).
constexpr double kEffortMax = 1.5;

// ---- Pitch accents → eyebrow raises (AU01 + AU02) ---------------------------------------------------
// Cavé et al. 1996; Granström & House 2005; Ekman 1979. An accent is an F0 peak at a reliably
// voiced frame (it and both neighbours voiced: frames at voicing edges are averaged with unvoiced
// zeros, features.md §5) that is the maximum of the reliable frames within ±W and rises at least
// kAccentMinRiseSt above the lowest reliable frame in the 0.3 s before it (English pitch accents
// span ~2–5 st). Rises above kAccentMaxRiseSt are taken as F0 errors (octave jumps).
// Not every accent gets a raise (Cavé et al.: eyebrows mark some F0 peaks only): probability
// brow_raise_probability × clamp(0.6 + 0.2·(rise − 2 st), 0.5, 1.6), capped at 0.95; at least
// kBrowRefractoryS between raise onsets. On libri_all (~1.1 accents/s) the default 0.3 gives ~21
// raises/min.
constexpr double kAccentMinRiseSt = 1.5;
constexpr double kAccentMaxRiseSt = 12.0;
constexpr double kAccentRefractoryS = 0.25;
constexpr double kBrowRefractoryS = 0.7;
// Envelope (raised-cosine rise, hold, raised-cosine fall): rise 0.15–0.25 s, hold 0.05–0.25 s,
// fall 0.35–0.60 s, so a raise lasts ~0.55–1.1 s (brow movements of a few hundred ms: Cavé et
// al. 1996). AU01 peak: (kBrowAmpMedian + kBrowAmpPerSt·(rise − 3 st)) × lognormal(0, 0.25),
// clamped to [0.6, 2.8]. BS pooled AU01: std 0.55, velocity 2.46/s, p95 1.57, 9.4 % of frames
// > 1.0 (OFR-LARA 14 %); tuned to std ~0.5, velocity ~2.6/s, ~14 % > 1.0 on read speech.
// AU02 = kBrowAU02Ratio × the AU01 raise (BS pooled std AU02/AU01 = 0.34/0.55 = 0.62, mean
// 0.13/0.29 = 0.45).
constexpr double kBrowAmpMedian = 1.3;
constexpr double kBrowAmpPerSt = 0.08;
constexpr double kBrowAU02Ratio = 0.5;
// AU05 (upper lid raiser) co-occurs with AU01+AU02 (the "surprise" brow): +0.15 × the raise.
constexpr double kBrowAU05Ratio = 0.15;
// AU04 (brow lowerer) is antagonistic: the raise suppresses it by up to 60 %.
constexpr double kBrowAU04Suppress = 0.6;

// ---- Stressed syllables → head nods, turns, tilts ------------------------------------------------
// Hadar et al. 1983; Graf et al. 2002; Busso et al. 2007; Munhall et al. 2004. A stressed syllable
// is a loudness peak (maximum of ±W) with effort e ≥ kStressMinEffort where the reliable F0 moves
// by ≥ kStressMinF0RangeSt within ±W (F0 movement marks the accent), at least
// kStressRefractoryS after the previous one. Each gets
//   a nod (pose_Rx > 0 = down, single raised-cosine lobe of 0.30–0.50 s) with probability
//     clamp(0.45 + 0.6·(e − 0.45), 0.25, 0.9), amplitude (kNodBaseDeg + kNodGainDeg·(e − 0.45))
//     × lognormal(0, 0.3), clamped to [0.5°, 7°] (bigger with vocal effort: Hadar et al. 1983);
//   a turn (pose_Ry, ±, rise 0.25–0.45 s, hold 0.1–0.6 s, fall 0.5–0.9 s: partly held) with
//     probability kTurnP, kTurnRatio × the nod amplitude;
//   a tilt (pose_Rz, ±, single lobe of 0.4–0.7 s) with probability kTiltP, kTiltRatio × the nod
//     amplitude.
// BS head per source (OFR-LARA/TEDDY, 30 fps): angle std 2.0–5.6°, velocity std 8.5–20.5 °/s; BS
// pooled velocity std Rx 0.367, Ry 0.409, Rz 0.215 rad/s (21, 23, 12 °/s). Amplitudes tuned so
// that drift + events + couplings give ~19 °/s (Rx), ~17 (Ry), ~10 (Rz) on read speech (about
// 1.3 stressed syllables/s on libri_all, ~85 % of them with a nod).
constexpr double kStressMinEffort = 0.45;
constexpr double kStressMinF0RangeSt = 1.0;
constexpr double kStressRefractoryS = 0.3;
constexpr double kNodBaseDeg = 3.0;
constexpr double kNodGainDeg = 3.0;
constexpr double kTurnP = 0.7, kTurnRatio = 1.5;
constexpr double kTiltP = 0.45, kTiltRatio = 0.8;

// Slow head drift: a cascade of an Ornstein–Uhlenbeck process (T1) and a one-pole
// low-pass (T2) per axis (smooth, like a damped random walk of posture). std: BS head per source
// (OFR-LARA/TEDDY 2.0–5.6°) → 3°, 3.5°, 2.5° (Rx, Ry, Rz); T1 from BS acf_half (median 0.49,
// 1.01, 1.00 s) / ln 2; T2 = 0.15 s keeps the drift velocity at ~6–8 °/s, the events add the rest.
constexpr double kDriftStdDeg[3] = {3.0, 3.5, 2.5};
constexpr double kDriftAcfHalfS[3] = {0.49, 1.01, 1.00};
constexpr double kDriftT2S = 0.15;
// F0 → head (Yehia et al. 2002; Munhall et al. 2004): pitch above the speaker's running median
// lifts the head (pose_Rx < 0 is up), kHeadF0DegPerSt per semitone of the low-passed deviation
// (clipped to ±6 st, τ 0.15 s, decaying to 0 in unvoiced frames). The median is tracked by a
// sign step of 2 st/s on reliably voiced frames.
constexpr double kHeadF0DegPerSt = 0.3;
constexpr double kHeadF0ClipSt = 6.0;
constexpr double kHeadF0TauS = 0.15;
constexpr double kF0MedianStepStPerS = 2.0;
// Eye–head coordination (Freedman & Sparks 1997): the head turns with kHeadGazeShare of the gaze
// offset from the listener, low-passed with τ 0.3 s (pose_Ry = −share·gaze_x since gaze_x > 0 is
// towards the face's left and Ry > 0 turns to the face's right; pose_Rx = +share·gaze_y, both
// "down" positive).
constexpr double kHeadGazeShare = 0.15;
constexpr double kHeadGazeTauS = 0.3;

// ---- Blinks (AU45) ---------------------------------------------------------------------------------
// Sources of blinks (Bentivoglio et al. 1997; Nakano & Kitazawa 2010; Evinger et al. 1994):
//   pause onset (silence after speech): probability kPauseBlinkP, 0–0.12 s after the onset;
//   a gaze shift ≥ kGazeBlinkMinDeg: probability kGazeBlinkP;
//   spontaneous: a renewal process — after a refractory kBlinkRefractoryS, a Gamma(3, θ)
//     interval on a clock that runs 1.0× while speaking and kPauseClockSpeed× in pauses, θ set so
//     that the speaking rate is blink_rate_per_min. Every blink restarts the clock. (Shape 3
//     keeps the count over a 25 s file within ~±30 %; a Poisson process would double that.)
// BS blinks: AU45 > 1.0 runs ≥ 0.1 s at 25.6/min pooled (17.6–36.0 per source), median duration
// 0.133 s (0.10–0.18), p95 0.58 s; Bentivoglio et al.: ~26/min in conversation. A pause-onset or
// gaze blink needs only kBlinkMinGapS since the previous one.
constexpr double kPauseBlinkP = 0.8;
constexpr double kPauseBlinkMaxDelayS = 0.12;
constexpr double kGazeBlinkMinDeg = 8.0;
constexpr double kGazeBlinkP = 0.2;
constexpr double kBlinkRefractoryS = 0.5;
constexpr int kBlinkGammaShape = 3;
constexpr double kBlinkMinGapS = 0.35;
constexpr double kPauseClockSpeed = 1.6;
// Blink shape: raised-cosine closing 0.07–0.12 s, opening 0.14–0.26 s (the lid closes faster
// than it opens), peak AU45 median 1.7 × lognormal(0, 0.3) in [1.1, 3.2] (low peaks give the
// short runs and sub-threshold partial blinks of real AU45); with probability kLongBlinkP a hold
// of 0.15–0.5 s (long blinks / lowered lids, BS: 6 % of runs are 0.5–1 s). At threshold 1.0 this
// gives runs of median ~0.13 s (BS pooled 0.133 s) and AU45 velocity std ~5.5/s (BS pooled 4.47,
// G-MODIFF 6.10); ~25–28 blinks/min ≥ 0.1 s on read speech.
// (kBlinkPeakMedian, kLongBlinkP: rules_kit::blink_bump.)
// Lid baseline: a small rectified process (AU45 away from blinks: BS pooled p50 0.00) plus
// the lid following downward gaze (Becker & Fuchs 1988), kLidPerRadDown per radian of gaze_y > 0.
constexpr double kLidPerRadDown = 3.0;

// ---- Jaw and lips (AU26, AU25) -----------------------------------------------------------------------
// Chandrasekaran et al. 2009: mouth opening follows the acoustic envelope and leads it by
// 100–300 ms. Effort e (above) read kLipsLeadS / kJawLeadS ahead, gated by a speaking gate
// (τ 60 ms, opens/closes with the segmentation, so the mouth is closed in pauses), with a slow
// multiplicative articulation noise n (std 0.2, OU τ 0.12 s, independent for jaw and lips), then
// two one-pole smoothing stages (τ 50 ms each; the jaw is a mass, not a step follower):
//   AU26 = gate · kJawGain · e^kJawGamma · (1 + n_jaw),
//   AU25 = gate · (kLipsBase + kLipsGain · e^kLipsGamma) · (1 + n_lips).
// BS pooled AU25 mean 0.73, std 0.70, velocity 6.85/s, acf_half 0.12–0.23 s; AU26 0.62, 0.64,
// 6.18/s, 0.13–0.20 s. Tuned on libri_all: std ~0.55, velocity ~6/s, acf1 ~0.93; the means
// (~1.0/0.87) are above the pooled ones because read speech leaves the mouth little rest.
constexpr double kLipsLeadS = 0.067, kJawLeadS = 0.033;
constexpr double kMouthGateTauS = 0.06;
constexpr double kMouthSmoothS = 0.05;  // two one-pole stages
constexpr double kJawGain = 2.3, kJawGamma = 1.4;
constexpr double kLipsBase = 0.1, kLipsGain = 2.3, kLipsGamma = 1.2;
constexpr double kArticNoise = 0.2, kArticNoiseTauS = 0.12;

// ---- Phrase-end mouth (AU17, AU23, AU14) ------------------------------------------------------------
// The mouth closes and presses at the end of a phrase (articulatory closure; facial syntactic
// displays at boundaries, Chovil 1991): at a pause onset a bump (rise 0.15 s, hold 0.1–0.3 s,
// fall 0.4 s) of AU17 (p 0.7, median 0.8), AU23 (p 0.5, 0.5), AU14 (p 0.4, 0.4), × lognormal(0,0.3).
constexpr double kEndAU17P = 0.7, kEndAU17Amp = 0.8;
constexpr double kEndAU23P = 0.5, kEndAU23Amp = 0.5;
constexpr double kEndAU14P = 0.4, kEndAU14Amp = 0.4;

// ---- Smile episodes (AU12 + AU06) ----------------------------------------------------------------------
// Poisson episodes at smile_rate_per_min, 3× more likely in the 2 s after a phrase end; AU12 peak
// median 1.5 × lognormal(0, 0.3) in [0.5, 3]; onset 0.4–0.7 s, hold 1–3 s, offset 0.6–1.0 s
// (spontaneous smiles: onsets ~0.5 s); AU06 = 0.45 × AU12 (Duchenne smile, Ekman et al. 1990).
// BS: AU12 > 1.0 in 86 % of G-MODIFF's frames and < 0.3 % of OFR-LARA/TEDDY's — people differ; a
// rare episode keeps the teacher between them.
constexpr double kSmileAmpMedian = 1.5;
constexpr double kSmileAU06Ratio = 0.45;
constexpr double kSmileAfterPhraseBoost = 3.0, kSmileAfterPhraseS = 2.0;

// ---- Slow AU processes -------------------------------------------------------------------------------
// Each AU below has a base process: the cascade OU(T1) → low-pass(T2) of a latent Gaussian, then
// rectified at 0 (OpenFace intensities are ≥ 0 and often exactly 0). The latent mean and std are
// solved so that the rectified output has the target mean and std (so p50 = 0 comes out where the
// real p50 is 0); T1 = acf_half / ln 2; T2 = 1/(q² T1) with q the latent velocity/std ratio, the
// latent velocity being the target velocity / sqrt(P(latent > 0)), T2 clamped to [1 frame/2,
// T1/2]. Targets:
struct AuBase {
  int channel;
  double mean, std, acf_half_s, vel_std;
};
// mean, std, vel: BS pooled row unless noted; acf_half: median of the three long sources.
constexpr AuBase kAuBases[] = {
    // AU01/AU02: the residual brow level without raises (OFR-TEDDY-like: mean 0.16/0.08, std
    // 0.33/0.20), tuned so that base + raises ≈ BS pooled AU01 0.29/0.55, AU02 0.13/0.34.
    {kAU01, 0.10, 0.15, 0.40, 1.2},
    {kAU02, 0.05, 0.10, 0.26, 1.0},
    {kAU04, 0.36, 0.41, 0.93, 2.17},
    {kAU05, 0.08, 0.22, 0.24, 1.72},
    // AU06/AU12: OFR-LARA/TEDDY levels (mean 0.14–0.19 / 0.05–0.06, std 0.16–0.22 / 0.13);
    // smile episodes add.
    {kAU06, 0.16, 0.19, 0.29, 1.45},
    // AU07: pooled mean; std the median of the per-source stds (0.62, 0.22, 0.61): the pooled
    // 0.80 mixes people's different means.
    {kAU07, 0.94, 0.61, 0.35, 3.96},
    {kAU09, 0.10, 0.23, 0.35, 1.26},
    {kAU10, 0.23, 0.41, 0.22, 2.26},
    {kAU12, 0.06, 0.15, 0.27, 1.06},
    {kAU14, 0.10, 0.29, 0.17, 1.75},
    {kAU15, 0.23, 0.39, 0.33, 3.13},
    {kAU17, 0.58, 0.60, 0.21, 4.75},
    {kAU20, 0.14, 0.27, 0.18, 2.46},
    {kAU23, 0.17, 0.35, 0.22, 2.82},
    // AU45 lid baseline (no BS row: AU45 without blinks); small so that it rarely crosses 1.0.
    {kAU45, 0.04, 0.08, 0.20, 0.8},
};

// ---- Gaze ---------------------------------------------------------------------------------------------
// Kendon 1967; Argyle & Cook 1976. Two modes, "mutual" (at the listener = the camera, gaze (0,0))
// and "averted":
//   utterance start (after a pause ≥ 0.3 s or at the stream start): aversion with probability
//     kAvertAtStartP, 0–0.3 s after the onset;
//   while speaking in mutual gaze (after ≥ 0.8 s of it): aversion hazard 1/kMutualSpeechMeanS;
//     in pauses 1/kMutualPauseMeanS (the pausing speaker/listener mostly looks at the partner);
//   an aversion lasts median 1.2 s (lognormal σ 0.5, 0.4–4 s) and ends at a phrase end at the
//     latest (0–0.2 s after the pause onset: looking back at the listener at the end);
//   direction: sideways 45 % (to a per-seed preferred side with probability 0.65), up-sideways 35 %,
//     down 20 %; amplitude median 8° × lognormal(0, 0.35) in [4°, 16°] × gaze_gain.
// Refixations within a mode every median 0.5 s (lognormal σ 0.5, 0.25–3 s): N(0, 1.8°) across and
// N(0, 3.0°) up/down around the listener (scanning the eyes and mouth of a face: Vatikiotis-
// Bateson, Eigsti, Yano & Munhall 1998, Percept. Psychophys. 60(6)) or N(0, 2°) around the
// aversion point. Saccades: minimum-jerk profile of
// duration 21 ms + 2.2 ms/deg (main sequence: Bahill et al. 1975; Carpenter 1988), i.e. 30–60 ms,
// peak velocity ~ 300–450 °/s. Fixational drift: cascade OU, std 0.3°, T1 0.4 s, T2 0.05 s.
// BS gaze per source: angle std 2.0–6.5°, velocity std 15.7–38.6 °/s; BS pooled velocity std
// 0.569/0.612 rad/s = 33/35 °/s (x/y), acf_half 0.45–0.61 (x) and 0.15–0.81 s (y). Tuned: std
// ~4°, velocity ~27–35 °/s on read speech.
constexpr double kAvertAtStartP = 0.7;
constexpr double kAvertStartMaxDelayS = 0.3;
constexpr double kMutualMinS = 0.8;
constexpr double kMutualSpeechMeanS = 2.5;
constexpr double kMutualPauseMeanS = 6.0;
constexpr double kAvertMedianS = 1.2;
constexpr double kReturnMaxDelayS = 0.2;
constexpr double kAvertAmpMedianDeg = 8.0;
constexpr double kSidePreferenceP = 0.65;
constexpr double kRefixationMedianS = 0.5;
constexpr double kRefixMutualXDeg = 1.8, kRefixMutualYDeg = 3.0, kRefixAvertDeg = 2.0;
// (kSaccadeBaseS 21 ms, kSaccadePerDegS 2.2 ms/deg: rules_kit::Saccade.)
constexpr double kFixDriftDeg = 0.3, kFixDriftT1S = 0.4, kFixDriftT2S = 0.05;
constexpr double kGazeMaxRad = 0.6;  // |gaze angle| limit (~34°; BS p5–p95 within ±0.33 rad)

// Independent streams per component, so that changing one rule leaves the others' draws alone.
enum Stream : std::uint64_t {
  kStreamBrow = 1, kStreamHead, kStreamBlink, kStreamMouth, kStreamFace, kStreamSmile, kStreamGaze,
  kStreamBase = 100  // + index of the AU base process
};

}  // namespace

void check_rules_options(const RulesOptions& o) {
  auto bad = [](const char* name, double v, const char* range) {
    std::ostringstream m;
    m << "rules: option " << name << " = " << v << " is outside " << range;
    throw std::invalid_argument(m.str());
  };
  if (!(std::isfinite(o.fps) && o.fps > 0 && o.fps <= 1000)) bad("fps", o.fps, "(0, 1000]");
  if (!(o.brow_raise_probability >= 0 && o.brow_raise_probability <= 1))
    bad("brow_raise_probability", o.brow_raise_probability, "[0, 1]");
  if (!(o.blink_rate_per_min >= 0 && o.blink_rate_per_min <= 120))
    bad("blink_rate_per_min", o.blink_rate_per_min, "[0, 120]");
  if (!(o.smile_rate_per_min >= 0 && o.smile_rate_per_min <= 60))
    bad("smile_rate_per_min", o.smile_rate_per_min, "[0, 60]");
  if (!(o.head_gain >= 0 && o.head_gain <= 4)) bad("head_gain", o.head_gain, "[0, 4]");
  if (!(o.gaze_gain >= 0 && o.gaze_gain <= 4)) bad("gaze_gain", o.gaze_gain, "[0, 4]");
  if (!(o.face_gain >= 0 && o.face_gain <= 4)) bad("face_gain", o.face_gain, "[0, 4]");
}

struct RulesStreamer::Impl {
  explicit Impl(const RulesOptions& opt);

  RulesOptions o;
  double dt;
  int W, A, D, H, R;  // peak half window, event lead, look-ahead, history, ring size (frames)
  int rise_win, onset_win, lips_lead, jaw_lead;

  // Input ring (loudness, F0) and counters.
  std::vector<double> ring_l, ring_f;
  std::uint64_t n_in = 0;        // input frames pushed (real ones)
  std::uint64_t n_total = 0;     // frames pushed including finish() padding
  bool finished = false;
  double silence_l;

  // Loudness trackers (updated with the newest input frame).
  double floor_l = kFloorInit, level_l = kLevelInit;

  // Segmentation state (at the output frame).
  bool speaking = false;
  bool ever_spoke = false;
  double pause_s = kInf;  // time since the pause started (stream start counts as a long pause)

  // Accent / stress bookkeeping.
  double last_accent_t = -kInf, last_brow_t = -kInf, last_stress_t = -kInf;

  // F0 baseline and deviation (head coupling).
  bool f0_init = false;
  double f0_median = 0, f0_dev = 0;

  Rng rng_brow, rng_head, rng_blink, rng_mouth, rng_face, rng_smile, rng_gaze;
  std::vector<Rng> rng_base;
  std::vector<Smooth2> base;       // one per kAuBases entry
  Smooth2 drift[3];
  Smooth2 artic, artic_lips;       // mouth articulation noise (multiplicative)
  std::vector<Bump> bumps;         // face and head events, target = output channel
  double head_gaze_x = 0, head_gaze_y = 0;

  // Mouth.
  double mouth_gate = 0, au25_a = 0, au25_s = 0, au26_a = 0, au26_s = 0;

  // Blinks.
  double last_blink_t = -kInf;
  double blink_clock = 0, blink_target = 0;
  double pending_blink_t = kInf;
  std::vector<Bump> blinks;

  // Smiles.
  double last_phrase_end_t = -kInf;

  // Gaze.
  bool averted = false;
  double mutual_since = 0, avert_until = kInf, next_refix = 0;
  double pending_avert_t = kInf, pending_return_t = kInf;
  double avert_cx = 0, avert_cy = 0; // centre of the current aversion
  Saccade saccade;                   // towards the current fixation target (rad)
  int side_pref = 1;
  Smooth2 fix_drift[2];

  // Helpers.
  double l_at(std::int64_t k) const {
    return k < 0 ? silence_l : ring_l[static_cast<std::size_t>(k % R)];
  }
  double f_at(std::int64_t k) const { return k < 0 ? 0.0 : ring_f[static_cast<std::size_t>(k % R)]; }
  bool reliable(std::int64_t k) const { return f_at(k) > 0 && f_at(k - 1) > 0 && f_at(k + 1) > 0; }
  double effort(double l) const {
    return clampd((l - floor_l) / std::max(level_l - floor_l, 1e-9), 0.0, kEffortMax);
  }
  double thr(double fraction) const { return floor_l + fraction * (level_l - floor_l); }
  int frames(double s) const { return static_cast<int>(std::lround(s * o.fps)); }

  void ingest(double l, double f);
  RulesOutput produce(std::int64_t c);
  void schedule_blink(double t);
  void start_blink(double t);
  void gaze_step(double t, bool utter_start, bool pause_onset);
  void start_saccade(double t, double x, double y);
  double gaze_pos(double t, bool x_axis) const;
};

RulesStreamer::Impl::Impl(const RulesOptions& opt)
    : o(opt),
      dt(1.0 / opt.fps),
      rng_brow(mix_seed(opt.seed, kStreamBrow)),
      rng_head(mix_seed(opt.seed, kStreamHead)),
      rng_blink(mix_seed(opt.seed, kStreamBlink)),
      rng_mouth(mix_seed(opt.seed, kStreamMouth)),
      rng_face(mix_seed(opt.seed, kStreamFace)),
      rng_smile(mix_seed(opt.seed, kStreamSmile)),
      rng_gaze(mix_seed(opt.seed, kStreamGaze)) {
  W = std::max(1, frames(kPeakHalfWindowS));
  A = std::max(0, frames(kEventLeadS));
  D = A + W + 1;
  rise_win = std::max(2, frames(kAccentRiseWindowS));
  onset_win = std::max(1, frames(kOnsetConfirmS));
  lips_lead = std::min(D, frames(kLipsLeadS));
  jaw_lead = std::min(D, frames(kJawLeadS));
  H = rise_win + W + 2;
  R = H + D + 2;
  ring_l.assign(static_cast<std::size_t>(R), 0.0);
  ring_f.assign(static_cast<std::size_t>(R), 0.0);
  silence_l = behave::features::silence_features()[0];

  // AU base processes.
  std::uint64_t i = 0;
  for (const auto& b : kAuBases) {
    rng_base.emplace_back(mix_seed(opt.seed, kStreamBase + i++));
    const Latent lat = solve_rectified(b.mean, b.std);
    const double t1 = b.acf_half_s / std::log(2.0);
    const double q = (b.vel_std / std::sqrt(lat.p_pos)) / lat.sigma;
    const double t2 = clampd(1.0 / (q * q * t1), 0.5 * dt, 0.5 * t1);
    base.emplace_back(lat.mu, lat.sigma, t1, t2, dt, rng_base.back());
  }
  for (int a = 0; a < 3; ++a)
    drift[a] = Smooth2(0.0, kDriftStdDeg[a] * kDeg, kDriftAcfHalfS[a] / std::log(2.0), kDriftT2S, dt,
                       rng_head);
  artic = Smooth2(0.0, kArticNoise, kArticNoiseTauS, 0.0, dt, rng_mouth);
  artic_lips = Smooth2(0.0, kArticNoise, kArticNoiseTauS, 0.0, dt, rng_mouth);
  for (auto& f : fix_drift) f = Smooth2(0.0, kFixDriftDeg * kDeg, kFixDriftT1S, kFixDriftT2S, dt, rng_gaze);
  side_pref = rng_gaze.chance(0.5) ? 1 : -1;
  next_refix = rng_gaze.lognormal(kRefixationMedianS, 0.5);
  // Spontaneous blink clock.
  blink_clock = 0;
  blink_target = rng_blink.uniform(0.0, 2.0);  // first blink somewhere in the first seconds
}

void RulesStreamer::Impl::ingest(double l, double f) {
  const auto k = static_cast<std::size_t>(n_total % static_cast<std::uint64_t>(R));
  ring_l[k] = l;
  ring_f[k] = f;
  // Noise floor: follows down at once, rises at most ×2 per kFloorDoublingS.
  floor_l = std::min(l, floor_l * std::exp2(dt / kFloorDoublingS));
  floor_l = std::max(floor_l, 1e-6);
  // Speech level: peak envelope.
  if (l > level_l) level_l += (l - level_l) * one_pole(dt, kLevelAttackS);
  else level_l *= std::exp2(-dt / kLevelHalfLifeS);
  level_l = std::max({level_l, kLevelMinOverFloor * floor_l, kLevelMin});
  ++n_total;
}

void RulesStreamer::Impl::start_blink(double t) {
  blinks.push_back(blink_bump(t, dt, rng_blink));
  last_blink_t = t;
  blink_clock = 0;
  // Next spontaneous interval: Gamma(2, θ), mean = 60/rate − refractory (speaking clock).
  const double rate = o.blink_rate_per_min / 60.0;
  if (rate > 0) {
    blink_target = gamma_interval(std::max(1.0 / rate - kBlinkRefractoryS, 0.05), kBlinkGammaShape, rng_blink);
  } else {
    blink_target = kInf;
  }
}

void RulesStreamer::Impl::schedule_blink(double t) {
  if (t - last_blink_t >= kBlinkMinGapS && t < pending_blink_t) pending_blink_t = t;
}

void RulesStreamer::Impl::start_saccade(double t, double x, double y) {
  const double amp_deg = saccade.start(t, dt, x, y, rng_gaze);
  if (amp_deg >= kGazeBlinkMinDeg && rng_gaze.chance(kGazeBlinkP)) schedule_blink(t);
}

double RulesStreamer::Impl::gaze_pos(double t, bool x_axis) const { return saccade.pos(t, x_axis); }

void RulesStreamer::Impl::gaze_step(double t, bool utter_start, bool pause_onset) {
  Rng& g = rng_gaze;
  if (utter_start && !averted && g.chance(kAvertAtStartP))
    pending_avert_t = std::min(pending_avert_t, t + g.uniform(0.0, kAvertStartMaxDelayS));
  if (pause_onset) {
    pending_avert_t = kInf;
    if (averted) pending_return_t = std::min(pending_return_t, t + g.uniform(0.0, kReturnMaxDelayS));
  }
  if (!averted && pending_avert_t == kInf && t - mutual_since >= kMutualMinS) {
    const double mean = speaking ? kMutualSpeechMeanS : kMutualPauseMeanS;
    if (g.chance(dt / mean)) pending_avert_t = t;
  }
  if (averted && t >= avert_until) pending_return_t = std::min(pending_return_t, t);

  if (!averted && t >= pending_avert_t) {
    pending_avert_t = kInf;
    const double amp = clampd(g.lognormal(kAvertAmpMedianDeg, 0.35), 4.0, 16.0) * kDeg * o.gaze_gain;
    const double kind = g.uniform();
    const int side = g.chance(kSidePreferenceP) ? side_pref : -side_pref;
    if (kind < 0.45) {         // sideways
      avert_cx = side * amp;
      avert_cy = 0.25 * amp * g.normal();
    } else if (kind < 0.80) {  // up and to the side (y < 0 is up)
      avert_cx = side * 0.7 * amp;
      avert_cy = -0.6 * amp;
    } else {                   // down
      avert_cx = 0.3 * amp * g.normal();
      avert_cy = 0.7 * amp;
    }
    averted = true;
    avert_until = t + clampd(g.lognormal(kAvertMedianS, 0.5), 0.4, 4.0);
    next_refix = t + clampd(g.lognormal(kRefixationMedianS, 0.5), 0.25, 3.0);
    start_saccade(t, avert_cx, avert_cy);
  } else if (averted && t >= pending_return_t) {
    pending_return_t = kInf;
    averted = false;
    avert_until = kInf;
    mutual_since = t;
    next_refix = t + clampd(g.lognormal(kRefixationMedianS, 0.5), 0.25, 3.0);
    const double sx = kRefixMutualXDeg * kDeg * o.gaze_gain, sy = kRefixMutualYDeg * kDeg * o.gaze_gain;
    start_saccade(t, sx * g.normal(), sy * g.normal());
  } else if (t >= next_refix) {
    next_refix = t + clampd(g.lognormal(kRefixationMedianS, 0.5), 0.25, 3.0);
    const double sx = (averted ? kRefixAvertDeg : kRefixMutualXDeg) * kDeg * o.gaze_gain;
    const double sy = (averted ? kRefixAvertDeg : kRefixMutualYDeg) * kDeg * o.gaze_gain;
    const double cx = averted ? avert_cx : 0.0, cy = averted ? avert_cy : 0.0;
    start_saccade(t, cx + sx * g.normal(), cy + sy * g.normal());
  }
  if (!averted) pending_return_t = kInf;
}

RulesOutput RulesStreamer::Impl::produce(std::int64_t c) {
  const double t = static_cast<double>(c) * dt;
  RulesOutput out{};

  // ---- Segmentation ----
  bool pause_onset = false, utter_start = false;
  if (speaking) {
    bool quiet = true;
    const double off = thr(kSpeechOffFraction);
    for (int k = 0; k <= D && quiet; ++k) quiet = l_at(c + k) < off;
    if (quiet) {
      speaking = false;
      pause_onset = true;
      pause_s = 0;
    }
  } else {
    const double on = thr(kSpeechOnFraction);
    if (l_at(c) > on) {
      bool confirmed = false;
      for (int k = 1; k <= onset_win; ++k) confirmed = confirmed || l_at(c + k) > on;
      if (confirmed) {
        speaking = true;
        utter_start = pause_s >= kTurnPauseS || !ever_spoke;
        ever_spoke = true;
      }
    }
  }
  if (!speaking) pause_s += dt;

  // ---- F0 baseline / deviation (head coupling) ----
  if (reliable(c)) {
    const double f = f_at(c);
    if (!f0_init) {
      f0_median = f;
      f0_init = true;
    }
    f0_median += (f > f0_median ? 1.0 : -1.0) * kF0MedianStepStPerS * dt;
    f0_dev += (clampd(f - f0_median, -kHeadF0ClipSt, kHeadF0ClipSt) - f0_dev) * one_pole(dt, kHeadF0TauS);
  } else {
    f0_dev -= f0_dev * one_pole(dt, kHeadF0TauS);
  }

  // ---- Pitch accent at p = c + A → eyebrow raise ----
  const std::int64_t p = c + A;
  if (reliable(p) && t - last_accent_t >= kAccentRefractoryS) {
    const double fp = f_at(p);
    bool peak = true;
    for (int k = 1; k <= W && peak; ++k) {
      if (reliable(p - k) && f_at(p - k) >= fp) peak = false;
      if (reliable(p + k) && f_at(p + k) > fp) peak = false;
    }
    double low = kInf;
    int nrel = 0;
    for (int k = 1; k <= rise_win; ++k)
      if (reliable(p - k)) {
        low = std::min(low, f_at(p - k));
        ++nrel;
      }
    const double rise = fp - low;
    if (peak && nrel >= 2 && rise >= kAccentMinRiseSt && rise <= kAccentMaxRiseSt) {
      last_accent_t = t;
      Rng& r = rng_brow;
      const double pr =
          std::min(0.95, o.brow_raise_probability * clampd(0.6 + 0.2 * (rise - 2.0), 0.5, 1.6));
      const double u = r.uniform();
      if (t - last_brow_t >= kBrowRefractoryS && u < pr) {
        last_brow_t = t;
        Bump b;
        b.t0 = t;
        b.rise = r.uniform(0.15, 0.25);
        b.hold = r.uniform(0.05, 0.25);
        b.fall = r.uniform(0.35, 0.60);
        const double amp = (kBrowAmpMedian + kBrowAmpPerSt * (rise - 3.0)) * std::exp(0.25 * r.normal());
        b.amp = clampd(amp, 0.6, 2.8) * o.face_gain;
        b.target = kAU01;
        bumps.push_back(b);
      }
    }
  }

  // ---- Stressed syllable at p → head events ----
  if (t - last_stress_t >= kStressRefractoryS) {
    const double lp = l_at(p);
    bool peak = true;
    for (int k = 1; k <= W && peak; ++k)
      if (l_at(p - k) >= lp || l_at(p + k) > lp) peak = false;
    const double e = effort(lp);
    if (peak && e >= kStressMinEffort) {
      double fmin = kInf, fmax = -kInf;
      int nrel = 0;
      for (int k = -W; k <= W; ++k)
        if (reliable(p + k)) {
          fmin = std::min(fmin, f_at(p + k));
          fmax = std::max(fmax, f_at(p + k));
          ++nrel;
        }
      if (nrel >= 2 && fmax - fmin >= kStressMinF0RangeSt && fmax - fmin <= kAccentMaxRiseSt) {
        last_stress_t = t;
        Rng& r = rng_head;
        const double pnod = clampd(0.45 + 0.6 * (e - kStressMinEffort), 0.25, 0.9);
        const double amp_deg =
            clampd((kNodBaseDeg + kNodGainDeg * (e - kStressMinEffort)) * std::exp(0.3 * r.normal()), 0.5, 7.0);
        const double amp = amp_deg * kDeg * o.head_gain;
        const double u_nod = r.uniform(), u_turn = r.uniform(), u_tilt = r.uniform();
        if (u_nod < pnod) {
          Bump b;
          b.t0 = t;
          b.rise = 0.5 * r.uniform(0.30, 0.50);
          b.fall = b.rise;
          b.amp = amp;
          b.target = kRx;
          bumps.push_back(b);
        }
        if (u_turn < kTurnP) {
          Bump b;
          b.t0 = t;
          b.rise = r.uniform(0.25, 0.45);
          b.hold = r.uniform(0.1, 0.6);
          b.fall = r.uniform(0.5, 0.9);
          b.amp = (r.chance(0.5) ? 1.0 : -1.0) * kTurnRatio * amp;
          b.target = kRy;
          bumps.push_back(b);
        }
        if (u_tilt < kTiltP) {
          Bump b;
          b.t0 = t;
          b.rise = 0.5 * r.uniform(0.4, 0.7);
          b.fall = b.rise;
          b.amp = (r.chance(0.5) ? 1.0 : -1.0) * kTiltRatio * amp;
          b.target = kRz;
          bumps.push_back(b);
        }
      }
    }
  }

  // ---- Phrase end: mouth closure bumps, smile boost, blink ----
  if (pause_onset) {
    last_phrase_end_t = t;
    Rng& r = rng_face;
    struct EndRule { int ch; double p, amp; };
    for (const EndRule& er : {EndRule{kAU17, kEndAU17P, kEndAU17Amp}, EndRule{kAU23, kEndAU23P, kEndAU23Amp},
                              EndRule{kAU14, kEndAU14P, kEndAU14Amp}}) {
      const double u = r.uniform();
      const double a = er.amp * std::exp(0.3 * r.normal()) * o.face_gain;
      if (u < er.p) {
        Bump b;
        b.t0 = t;
        b.rise = 0.15;
        b.hold = r.uniform(0.1, 0.3);
        b.fall = 0.4;
        b.amp = a;
        b.target = er.ch;
        bumps.push_back(b);
      }
    }
    if (rng_blink.chance(kPauseBlinkP)) schedule_blink(t + rng_blink.uniform(0.0, kPauseBlinkMaxDelayS));
  }

  // ---- Smile episodes ----
  {
    Rng& r = rng_smile;
    double rate = o.smile_rate_per_min / 60.0;
    if (t - last_phrase_end_t < kSmileAfterPhraseS) rate *= kSmileAfterPhraseBoost;
    bool smiling = false;
    for (const auto& b : bumps) smiling = smiling || (b.target == kAU12 && b.end() > t);
    if (r.uniform() < rate * dt && !smiling) {
      Bump b;
      b.t0 = t;
      b.rise = r.uniform(0.4, 0.7);
      b.hold = r.uniform(1.0, 3.0);
      b.fall = r.uniform(0.6, 1.0);
      b.amp = clampd(r.lognormal(kSmileAmpMedian, 0.3), 0.5, 3.0) * o.face_gain;
      b.target = kAU12;
      bumps.push_back(b);
      b.amp *= kSmileAU06Ratio;
      b.target = kAU06;
      bumps.push_back(b);
    }
  }

  // ---- Blinks: spontaneous clock, pending, shapes ----
  if (t - last_blink_t >= kBlinkRefractoryS) blink_clock += (speaking ? 1.0 : kPauseClockSpeed) * dt;
  if (blink_clock >= blink_target) schedule_blink(t);
  if (t >= pending_blink_t) {
    pending_blink_t = kInf;
    start_blink(t);
  }

  // ---- Gaze ----
  gaze_step(t, utter_start, pause_onset);
  double gx = gaze_pos(t, true), gy = gaze_pos(t, false);
  gx += fix_drift[0].step(rng_gaze);
  gy += fix_drift[1].step(rng_gaze);
  gx = clampd(gx, -kGazeMaxRad, kGazeMaxRad);
  gy = clampd(gy, -kGazeMaxRad, kGazeMaxRad);

  // ---- Head ----
  const double hg = one_pole(dt, kHeadGazeTauS);
  head_gaze_x += (gx - head_gaze_x) * hg;
  head_gaze_y += (gy - head_gaze_y) * hg;
  double rx = drift[0].step(rng_head) * o.head_gain + bump_sum(bumps, t, kRx) -
              kHeadF0DegPerSt * kDeg * f0_dev * o.head_gain + kHeadGazeShare * head_gaze_y * o.head_gain;
  double ry = drift[1].step(rng_head) * o.head_gain + bump_sum(bumps, t, kRy) -
              kHeadGazeShare * head_gaze_x * o.head_gain;
  double rz = drift[2].step(rng_head) * o.head_gain + bump_sum(bumps, t, kRz);

  // ---- AUs: bases ----
  std::array<double, 28> v{};
  for (std::size_t i = 0; i < base.size(); ++i)
    v[static_cast<std::size_t>(kAuBases[i].channel)] = std::max(0.0, base[i].step(rng_base[i]));

  // Brows.
  const double brow = bump_sum(bumps, t, kAU01);
  v[kAU01] += brow;
  v[kAU02] += kBrowAU02Ratio * brow;
  v[kAU05] += kBrowAU05Ratio * brow;
  v[kAU04] *= 1.0 - kBrowAU04Suppress * std::min(1.0, brow / 1.5);
  // Event AUs.
  for (int ch : {kAU06, kAU12, kAU14, kAU17, kAU23}) v[static_cast<std::size_t>(ch)] += bump_sum(bumps, t, ch);

  // Mouth.
  mouth_gate += ((speaking ? 1.0 : 0.0) - mouth_gate) * one_pole(dt, kMouthGateTauS);
  const double art = 1.0 + artic.step(rng_mouth), art_lips = 1.0 + artic_lips.step(rng_mouth);
  const double e_jaw = std::pow(effort(l_at(c + jaw_lead)), kJawGamma);
  const double e_lip = std::pow(effort(l_at(c + lips_lead)), kLipsGamma);
  const double jaw_t = mouth_gate * kJawGain * e_jaw * art * o.face_gain;
  const double lip_t = mouth_gate * (kLipsBase + kLipsGain * e_lip) * art_lips * o.face_gain;
  const double ms = one_pole(dt, kMouthSmoothS);
  au26_a += (jaw_t - au26_a) * ms;
  au26_s += (au26_a - au26_s) * ms;
  au25_a += (lip_t - au25_a) * ms;
  au25_s += (au25_a - au25_s) * ms;
  v[kAU25] = au25_s;
  v[kAU26] = au26_s;

  // Blink + lid.
  double blink = 0;
  for (const auto& b : blinks) blink += b.at(t);
  v[kAU45] += blink + kLidPerRadDown * std::max(0.0, gy);

  prune(bumps, t);
  prune(blinks, t);

  // ---- Assemble ----
  for (int ch = kAU01; ch <= kAU45; ++ch)
    out[static_cast<std::size_t>(ch)] = static_cast<float>(clampd(v[static_cast<std::size_t>(ch)], 0.0, 5.0));
  out[kRx] = static_cast<float>(clampd(rx, -kPi, kPi));
  out[kRy] = static_cast<float>(clampd(ry, -kPi, kPi));
  out[kRz] = static_cast<float>(clampd(rz, -kPi, kPi));

  set_gaze(out, gx, gy);
  return out;
}

// ---- RulesStreamer ------------------------------------------------------------------------------------

RulesStreamer::RulesStreamer(RulesOptions options) {
  check_rules_options(options);
  impl_ = std::make_unique<Impl>(options);
}
RulesStreamer::~RulesStreamer() = default;
RulesStreamer::RulesStreamer(RulesStreamer&&) noexcept = default;
RulesStreamer& RulesStreamer::operator=(RulesStreamer&&) noexcept = default;

int RulesStreamer::lookahead_frames() const { return impl_->D; }
double RulesStreamer::lookahead_seconds() const { return impl_->D * impl_->dt; }
std::uint64_t RulesStreamer::frames_pushed() const { return impl_->n_in; }

namespace {
RulesOutput neutral_output() {
  RulesOutput v{};
  v[2] = -1.0f;
  v[5] = -1.0f;
  return v;
}
}  // namespace

RulesOutput RulesStreamer::push(const RulesInput& x) {
  Impl& m = *impl_;
  if (m.finished) throw std::logic_error("rules: push() after finish()");
  for (std::size_t i = 0; i < x.size(); ++i)
    if (!std::isfinite(x[i])) {
      std::ostringstream msg;
      msg << "rules: feature frame " << m.n_in << ", index " << i << " ("
          << behave::features::feature_names()[i] << ") is not finite (" << x[i] << ")";
      throw std::invalid_argument(msg.str());
    }
  m.ingest(std::max(0.0, static_cast<double>(x[0])), std::max(0.0, static_cast<double>(x[1])));
  ++m.n_in;
  const auto c = static_cast<std::int64_t>(m.n_total) - 1 - m.D;
  if (c < 0) return neutral_output();
  return m.produce(c);
}

std::vector<RulesOutput> RulesStreamer::finish() {
  Impl& m = *impl_;
  if (m.finished) throw std::logic_error("rules: finish() called twice");
  m.finished = true;
  std::vector<RulesOutput> out;
  const auto sil = behave::features::silence_features();
  // Frames already produced: max(0, n_in − D). Pad with silence until all n_in are.
  const auto n = static_cast<std::int64_t>(m.n_in);
  std::int64_t next = std::max<std::int64_t>(0, n - m.D);
  while (next < n) {
    m.ingest(std::max(0.0, static_cast<double>(sil[0])), std::max(0.0, static_cast<double>(sil[1])));
    const auto c = static_cast<std::int64_t>(m.n_total) - 1 - m.D;
    if (c >= 0) {
      out.push_back(m.produce(c));
      ++next;
    }
  }
  return out;
}

std::vector<RulesOutput> rules_behaviour(const std::vector<RulesInput>& features, const RulesOptions& options) {
  RulesStreamer s(options);
  std::vector<RulesOutput> out;
  out.reserve(features.size());
  const auto d = static_cast<std::size_t>(s.lookahead_frames());
  for (std::size_t i = 0; i < features.size(); ++i) {
    RulesOutput y = s.push(features[i]);
    if (i >= d) out.push_back(y);
  }
  for (auto& y : s.finish()) out.push_back(y);
  return out;
}

namespace {

class RulesSourceStream final : public SourceStream {
 public:
  explicit RulesSourceStream(const RulesOptions& o) : s_(o), la_(static_cast<std::uint64_t>(s_.lookahead_frames())) {}
  void push(const FeatureVec& f) override {
    const RulesOutput y = s_.push(f);
    ++pushed_;
    // The first lookahead_frames() answers are the warm-up's neutral frames (rules.hpp).
    if (pushed_ > la_) ready_.push_back(y);
  }
  void finish() override {
    if (finished_) return;
    finished_ = true;
    for (const auto& y : s_.finish()) ready_.push_back(y);
  }
  std::size_t pull(std::vector<BehaviourVec>& out) override {
    const std::size_t n = ready_.size();
    out.insert(out.end(), ready_.begin(), ready_.end());
    ready_.clear();
    pulled_ += n;
    return n;
  }
  bool done() const override { return finished_ && pulled_ == pushed_; }

 private:
  RulesStreamer s_;
  std::uint64_t la_, pushed_ = 0, pulled_ = 0;
  bool finished_ = false;
  std::vector<BehaviourVec> ready_;
};

}  // namespace

RulesSource::RulesSource(RulesOptions options) : options_(options) { check_rules_options(options_); }

std::unique_ptr<SourceStream> RulesSource::open() const { return std::make_unique<RulesSourceStream>(options_); }

int RulesSource::lookahead_frames() const { return RulesStreamer(options_).lookahead_frames(); }

}  // namespace behave::core
