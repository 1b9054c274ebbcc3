// Expressivity (conversation.md, after Hartmann, Mancini & Pelachaud 2005, the parameters of
// Greta): six parameters in [-1, 1], 0 = neutral, and five per-group gains in [0, 2], 1 = as
// generated. They apply to every mode (speaking, listening, idle) and every behaviour source
// (the networks, the teacher, the listener). What each one does, exactly:
//
// On the tracks (StyleFilter, every source and mode; d = the channel's deviation from the neutral
// frame, gaze as angles; AU45 is left to the blink gain):
//   TMP  temporal extent — how fast: TMP < 0 slows the movements (a one-pole low-pass of
//        τ = 0.25·|TMP| s); TMP > 0 quickens them (d + 1.5·TMP·(d − LP_0.1 s(d)), a lead).
//        The listener's nods and smiles also last ×2^−TMP.
//   FLD  fluidity — FLD > 0 smooths (two one-pole stages of τ = 0.05·FLD s: less jerk); FLD < 0
//        makes the motion jerkier (d + 2·|FLD|·(d − LP_1 frame(d))).
//   OAC  overall activation — how much and how often things move: the movement around a slow
//        baseline (LP_1 s) ×2^(OAC/2); the listener's gaze shifts and smiles ×2^OAC as often,
//        and OAC < 0 drops back-channel cues with probability 1 − 2^OAC.
//   PWR  power — sharper peaks: d = θ·sign(d)·(|d|/θ)^(2^(PWR/2)) with θ the group's reference
//        amplitude (head 0.05 rad, gaze 0.07 rad, AUs 1.0): above θ movements grow, below it
//        they shrink (PWR > 0), and the opposite for PWR < 0.
//   SPC  spatial extent — amplitude: d ×2^SPC (×0.5 … ×2).
//   REP  repetition — the listener's nods: the chance of each further nod of a back-channel is
//        0.4·2^REP (the networks and the teacher make no discrete nods to repeat).
// Gains, after SPC: head (pose), gaze (angles and vectors), eyebrows (AU01, AU02, AU04), mouth
// (AU10, AU12, AU14, AU15, AU17, AU20, AU23, AU25, AU26) scale d; 0 holds the group at neutral.
// blink scales the blink rate: the listener's clock runs ×blink; speaking frames keep each blink
// of the source with probability blink (< 1: a dropped blink stops where it was when it crossed
// AU45 1.0, so it stays a sub-threshold lid movement) or add blinks at (blink − 1)·20/min (> 1);
// 0 holds AU45 at 0 in every mode.
// A new style is reached in 0.3 s (every parameter moves linearly), so a live change never jumps.
// With every parameter 0 and every gain 1 the filter returns its input exactly.
//
// Thread safety: values and a per-stream filter.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "behave/core/behaviour.hpp"

namespace behave::core {

struct Style {
  double oac = 0, spc = 0, tmp = 0, fld = 0, pwr = 0, rep = 0;       // [-1, 1]
  double head = 1, gaze = 1, eyebrows = 1, mouth = 1, blink = 1;    // [0, 2]
  bool neutral() const { return *this == Style{}; }
  bool operator==(const Style&) const = default;
};

// The fields in their JSON order, with their ranges and one line of meaning (configuration
// reference, the viewer's sliders, error messages).
struct StyleField {
  const char* name;
  double Style::*member;
  double lo, hi;
  const char* help;
};
const std::vector<StyleField>& style_fields();

// `base` with the members of the JSON object `j` applied (any subset of the fields). Keys in
// `skip` (e.g. "type", "stream") are ignored. Throws std::invalid_argument naming `where`.field,
// the value and the range, or an unknown key with the allowed ones; nothing is applied then.
Style style_from_json(const nlohmann::json& j, const Style& base, const std::string& where,
                      const std::vector<std::string>& skip = {});
// {"oac":0,…,"blink":1}: every field, compact, numbers as JSON numbers (at most 6 decimals).
std::string style_json(const Style& s);

class StyleFilter {
 public:
  explicit StyleFilter(const Style& initial = {}, std::uint64_t seed = 1);
  ~StyleFilter();
  StyleFilter(StyleFilter&&) noexcept;
  StyleFilter& operator=(StyleFilter&&) noexcept;
  // The style to reach (in 0.3 s from the current one).
  void set(const Style& s);
  const Style& target() const;
  // The parameters in effect at the last frame (on the way to target()).
  const Style& current() const;
  // One frame. `speaking`: the frame is (mostly) the source's, whose blinks the blink gain thins
  // or adds to; the listener's blinks have the gain in their rate already.
  BehaviourVec apply(const BehaviourVec& x, bool speaking);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace behave::core
