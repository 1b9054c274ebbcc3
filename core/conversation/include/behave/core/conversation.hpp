// The conversation layer (conversation.md): an agent stream's frames decided from both voices.
//
//   agent stream:   audio → features ─┬→ behaviour source → smoothers → source frame k ─┐
//                                     └→ agent voice activity ──────────────────────────┤
//   partner stream: audio → features → partner voice activity, low-pitch cues ───────────┤
//                                                                                        ↓
//        mode of frame k (speaking / listening / idle) → speaking: the source frame;
//        listening, idle: ListenerRules (listener.hpp) → 300 ms crossfades → style → frame k
//
// Modes are decided causally, frame by frame, from the voice activity of both streams up to frame
// k, with hysteresis (ModeTracker): the agent's short pauses keep it speaking, the partner's keep
// the agent listening, so a mode never flickers on a pause. The partner's frame p pairs with the
// agent's frame k = p − offset (the offset in frames: the partner's audio started that much
// earlier; 0 for a recorded dialogue whose two files start together).
//
// The daemon and `behave generate/rules --partner` run the same ConversationStage over the same
// features (a core::Stream for each voice), so a dialogue gives the same frames live and offline.
//
// Thread safety: one ConversationStage per agent stream, one thread at a time.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "behave/core/behaviour.hpp"
#include "behave/core/behaviour_source.hpp"
#include "behave/core/listener.hpp"
#include "behave/core/stream.hpp"
#include "behave/core/style.hpp"

namespace behave::core {

// Causal voice activity on the loudness feature: a noise floor and a speech level tracked as the
// teacher tracks them (rules.cpp), on above floor + 20 % of the range for 2 frames, off below
// floor + 12 % for 3 frames (100 ms).
class VoiceActivity {
 public:
  bool push(float loudness);  // this frame's state
  bool active() const { return active_; }

 private:
  double floor_ = 0.05, level_ = 0.8, peak_ = 0.8;
  int above_ = 0, below_ = 0;
  bool active_ = false;
};

// The mode of each frame from the two activities (hysteresis, conversation.md "Roles and modes").
// Speaking while the agent's voice is active, and through its pauses shorter than 0.7 s while the
// partner is silent; listening once the agent has been silent 0.1 s and the partner active 0.1 s,
// and through the partner's pauses shorter than 1.0 s; idle otherwise.
class ModeTracker {
 public:
  Mode push(bool agent_active, bool partner_active);
  Mode mode() const { return mode_; }

 private:
  Mode mode_ = Mode::idle;
  std::uint64_t agent_quiet_ = 1u << 20, partner_quiet_ = 1u << 20, partner_run_ = 0;
};

struct ConversationOptions {
  // false: every frame is the source's (speaking), only the style applies.
  bool modes = true;
  std::uint64_t seed = 1;  // the listener's and the style's random draws
  Style style;
};

// The daemon's conversation section (behaved.json "conversation"): whether agent streams get
// modes, which stream is every agent's partner when its start names none, which streams are
// partners (their faces are not published), and the default style.
struct ConversationConfig {
  bool enabled = true;
  std::string partner;                       // "" = none
  std::vector<std::string> partner_streams;  // e.g. {"mic"}: the interlocutor's microphone
  Style style;
  bool operator==(const ConversationConfig&) const = default;
};

struct ConversationFrame {
  BehaviourFrame frame;
  Mode mode = Mode::speaking;
  bool style_changed = false;    // the first frame, and the first after each set_style()
  bool partner_missing = false;  // the partner's voice was not there in time: read as silence
};

class ConversationStage {
 public:
  explicit ConversationStage(const ConversationOptions& options = {});
  ~ConversationStage();
  ConversationStage(const ConversationStage&) = delete;
  ConversationStage& operator=(const ConversationStage&) = delete;

  // The agent's feature frames and its source's frames, each in order from frame 0.
  void agent_features(const std::vector<FeatureVec>& f);
  void source_frames(const std::vector<BehaviourFrame>& f);
  // The partner: from now on frame k waits for the partner's frame k + offset (none is needed
  // for k + offset < 0: silence). Linking again (the partner restarted) starts its frames, its
  // voice activity and its end over. Its feature frames in order from its frame 0; after
  // partner_ended() the frames it never sent read as silence.
  // `first`: the partner's first frame still to come (those before it are gone).
  void link_partner(std::int64_t offset_frames, std::uint64_t first = 0);
  bool has_partner() const;
  std::int64_t partner_offset() const;
  void partner_features(const std::vector<FeatureVec>& f);
  void partner_ended();
  // From the next frame on (reached in 0.3 s).
  void set_style(const Style& s);
  const Style& style() const;

  // Appends the frames whose inputs are all known and returns how many.
  std::size_t pull(std::vector<ConversationFrame>& out);
  // Also the frames up to `last_seq` that wait only for the partner, reading its voice as
  // silence for them (marked partner_missing).
  std::size_t pull_forced(std::uint64_t last_seq, std::vector<ConversationFrame>& out);
  // The next frame to be produced, and how many known source frames wait.
  std::uint64_t next_seq() const;
  std::size_t waiting() const;
  const ListenerRules& listener() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A recorded dialogue, offline, exactly as the daemon computes it: the agent's audio through
// `source` (StreamOptions as the daemon's), the partner's (if any) through the features only, the
// partner's frame p paired with the agent's frame p − offset_frames.
struct DialogueResult {
  std::vector<ConversationFrame> frames;
  std::vector<Backchannel> backchannels;
};
DialogueResult run_dialogue(const BehaviourSource& source, const StreamOptions& options, const std::vector<float>& agent,
                            std::uint32_t agent_rate, const std::vector<float>* partner, std::uint32_t partner_rate,
                            std::int64_t offset_frames, const ConversationOptions& conversation, int batch = 16,
                            const std::function<void(double)>& progress = {});

// The partner's feature frames of a whole recording, as a partner stream computes them.
std::vector<FeatureVec> partner_feature_frames(const std::vector<float>& samples, std::uint32_t rate);

}  // namespace behave::core
