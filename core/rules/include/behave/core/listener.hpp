// The agent's face while it does not speak (conversation.md): rules in the style of the speaking
// teacher (rules.hpp), driven by the partner's voice while the agent listens, and by nothing but
// time while both are silent. Every constant and its source is in core/rules/src/listener.cpp.
//
//   listening: back-channel head nods (sometimes with a smile) timed by the Ward & Tsukahara
//     low-pitch cue and by a rising pause (Gravano & Hirschberg); gaze mostly on the speaker
//     with aversions of realistic length (Argyle & Ingham); blinks; a closed, still mouth that
//     never reads the partner's loudness;
//   idle: slow head drift, gaze shifts, blinks at rest rates — never a frozen face.
//
// The generator runs on every frame of an agent stream whatever the mode, so its processes are
// continuous when a mode starts; only listening acts on the partner's cues. Deterministic for a
// seed (rules_kit: the project's own RNG).
//
// Thread safety: one ListenerRules per stream, used by one thread at a time.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "behave/core/behaviour.hpp"

namespace behave::core {

// The partner's voice at one frame, as the conversation layer sees it: loudness and F0 (features
// 0 and 1, features.md §6: openSMILE loudness; semitones from 27.5 Hz, 0 when unvoiced) and the
// conversation layer's causal voice activity.
struct PartnerVoice {
  float loudness = 0;
  float f0_st = 0;
  bool active = false;
};

// The expressivity parameters that act on events (style.hpp has the whole set and the ones that
// act on the tracks), each in [-1, 1], and the blink-rate gain in [0, 2].
struct EventStyle {
  double oac = 0;  // how often: gaze-shift and smile rates ×2^oac, the low-pitch cue kept with p 2^min(oac,0)
  double tmp = 0;  // how fast: nod, smile and glance durations ×2^−tmp
  double rep = 0;  // repetition: the chance of each further nod of a back-channel 0.4·2^rep (cap 0.9)
  double blink = 1;  // blink rate ×blink
};

// One back-channel the listener produced: when its cue was detected and what it did.
struct Backchannel {
  enum class Cue : std::uint8_t { low_pitch, rising_pause } cue = Cue::low_pitch;
  std::uint64_t cue_frame = 0;    // low pitch: the region's first frame; rising pause: the pause's first frame
  std::uint64_t onset_frame = 0;  // the first nod's first frame
  int nods = 1;
  bool smile = false;
};

class ListenerRules {
 public:
  explicit ListenerRules(std::uint64_t seed = 1);
  ~ListenerRules();
  ListenerRules(ListenerRules&&) noexcept;
  ListenerRules& operator=(ListenerRules&&) noexcept;

  // Frame k (k = 0, 1, … in calls): `mode` is the agent's mode at k (speaking: the state runs,
  // no cue is acted on, the output is not shown), `partner` the partner's voice at k (silent when
  // there is none). Returns the frame in OpenFace units.
  BehaviourVec step(Mode mode, const PartnerVoice& partner, const EventStyle& style = {});
  // The back-channels scheduled so far (the newest 1,024), in order.
  const std::vector<Backchannel>& backchannels() const;
  // The partner's pitch level below which a region counts as low: the 26th percentile of its
  // voiced frames so far (semitones; the lower edge of its 0.25-semitone bin), or 0 while fewer
  // than kMinVoicedFrames were seen.
  double low_pitch_threshold() const;
  static constexpr int kMinVoicedFrames = 30;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace behave::core
