// The rule-based "visual prosody teacher": from the 27 raw speech features of each 30 fps frame
// (features.md §6) it generates a plausible facial behaviour track — the 28 channels of
// channels.hpp (gaze vectors and angles, head rotation, 17 AU intensities) in OpenFace 2.x units
// (protocols.md §1). Uses: training targets for speech without facial tracking, and a behaviour
// source of its own (offline and live).
//
// What drives what (details, constants and their sources are in core/src/rules.cpp):
//   - pauses/utterances: a causal loudness segmentation (running noise floor and peak level);
//   - eyebrow raises (AU01+AU02) on F0 peaks (pitch accents), with a probability;
//   - head nods/turns/tilts on stressed syllables (loudness peaks with F0 movement), a slow
//     drift, a small F0 coupling and a share of the gaze shifts;
//   - blinks (AU45) at pause onsets, after large gaze shifts, and spontaneously (renewal process);
//   - AU25/AU26 follow the loudness envelope while speaking, closed in pauses;
//   - the other AUs: rectified slow random processes with the real statistics, plus phrase-end
//     mouth closure (AU17/AU23/AU14), smile episodes (AU12+AU06), AU05 with brow raises;
//   - gaze: aversion at utterance starts and while speaking, back to the listener at phrase ends,
//     main-sequence saccades between fixations, fixational drift, slight vergence.
// Only loudness (index 0) and F0 (index 1) drive the rules; the other 25 features are validated
// but unused.
//
// Determinism: everything random comes from RulesOptions::seed through the rules' own
// xoshiro256** generators and Box–Muller normals (no <random> distributions), so a seed gives the
// same output on every standard library. Bit-identical results across machines also need the same
// libm (log, exp, sin, cos, atan2) and no FMA contraction or -ffast-math.
//
// Thread safety: a RulesStreamer is one stream's state and belongs to one thread at a time;
// rules_behaviour() is reentrant.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "behave/core/behaviour.hpp"
#include "behave/core/behaviour_source.hpp"

namespace behave::core {

using RulesInput = FeatureVec;     // raw features, features.md §6 order
using RulesOutput = BehaviourVec;  // channels.hpp order, OpenFace units

struct RulesOptions {
  std::uint64_t seed = 1;
  // Frame rate of the input and output frames, > 0 and ≤ 1000. Every time constant of the rules
  // is in seconds; the defaults were tuned (and tested) at 30 fps.
  double fps = 30;
  // Probability that a detected pitch accent gets an eyebrow raise, before the prominence
  // weighting (0.5× … 1.6×, capped at 0.95); 0 disables raises. [0, 1].
  double brow_raise_probability = 0.3;
  // Spontaneous blink rate while speaking, per minute (pauses run the clock 1.6× faster and add
  // pause-onset blinks). The default gives ~24–28 blinks/min of ≥ 0.1 s on read speech. [0, 120].
  double blink_rate_per_min = 20.0;
  // Rate of smile episodes (AU12+AU06), per minute of time. [0, 60].
  double smile_rate_per_min = 1.5;
  // Amplitude scales, 1 = the statistics-derived defaults. [0, 4] each.
  double head_gain = 1.0;      // all head motion (drift, nods, turns, tilts, couplings)
  double gaze_gain = 1.0;      // gaze aversion and refixation amplitudes (not the vergence)
  double face_gain = 1.0;      // AU events: brow raises, smiles, phrase-end mouth, jaw and lips
};

// Throws std::invalid_argument naming the option and its valid range.
void check_rules_options(const RulesOptions& options);

// The streaming form. The rules look lookahead_frames() frames ahead (0.2 s at 30 fps: 6 frames;
// a pitch peak, a stressed syllable or a pause needs a few future frames to be recognised), so
// push() number n (from 0) returns the output of input frame n − lookahead_frames(); the first
// lookahead_frames() calls return the neutral frame (protocols.md §1.1), which stands for the time
// before the stream and is not an output of any input frame. finish() pads the look-ahead with
// digital silence (behave::features::silence_features()) and returns the outputs of the frames
// still pending, so that push outputs (after the warm-up) + finish() = rules_behaviour().
class RulesStreamer {
 public:
  explicit RulesStreamer(RulesOptions options = {});  // throws as check_rules_options
  ~RulesStreamer();
  RulesStreamer(RulesStreamer&&) noexcept;
  RulesStreamer& operator=(RulesStreamer&&) noexcept;
  RulesStreamer(const RulesStreamer&) = delete;
  RulesStreamer& operator=(const RulesStreamer&) = delete;

  // Throws std::invalid_argument if a value is NaN or infinite (the message names the frame
  // number n and the feature index and name; the state is unchanged), std::logic_error after
  // finish().
  RulesOutput push(const RulesInput& x);
  // End of input: the outputs of the last min(lookahead, frames pushed) frames. Once only.
  std::vector<RulesOutput> finish();

  int lookahead_frames() const;
  double lookahead_seconds() const;   // lookahead_frames() / fps
  std::uint64_t frames_pushed() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Offline: one output frame per input frame (empty in → empty out). Runs a RulesStreamer over the
// sequence and finish(), so it equals the streamer's output shifted by lookahead_frames().
// Throws std::invalid_argument for bad options or a non-finite feature (frame and index named).
std::vector<RulesOutput> rules_behaviour(const std::vector<RulesInput>& features,
                                         const RulesOptions& options = {});

// The teacher as a behaviour source for core::Stream (behaviour_source.hpp): one RulesStreamer
// per stream, every stream with the same seed. Its look-ahead is the streamer's; its AU45 already
// holds blinks, so the stream's blink rule leaves it alone.
class RulesSource final : public BehaviourSource {
 public:
  explicit RulesSource(RulesOptions options = {});  // throws as check_rules_options
  std::string name() const override { return "rules"; }
  std::unique_ptr<SourceStream> open() const override;
  int lookahead_frames() const override;
  bool needs_blink_rule() const override { return false; }
  const RulesOptions& options() const { return options_; }

 private:
  RulesOptions options_;
};

}  // namespace behave::core
