// The conversation layer (conversation.hpp).
//
// Constants and their sources:
//   - Voice activity: the teacher's loudness trackers (rules.cpp: floor, level, 20 % / 12 % of the
//     range); 2 frames to start (the teacher confirms an onset within 2 frames), 3 frames (100 ms)
//     to stop (chosen: shorter than a syllable, so stop closures may end it; the modes' holds
//     below bridge them). Unlike the teacher's, the floor never rises above a quarter of the
//     level, so speech without pauses (half a minute of it) stays active.
//   - Turn taking: between-speaker gaps are mostly a few hundred ms, median ~200 ms, within-
//     speaker pauses mostly under a second (Heldner & Edlund 2010, J. Phonetics 38:555-568). So a
//     pause of the agent under 0.7 s keeps it speaking unless the partner takes the turn; the
//     agent yields once it has been silent 0.1 s while the partner has spoken 0.1 s (listening
//     then starts ≤ 0.3 s after the partner's onset, conversation.md); the partner's pauses
//     under 1.0 s keep the agent listening (chosen: longer than the agent's own, since the
//     listener cannot know the speaker is done).
//   - Transitions: 300 ms (conversation.md), smoothstep crossfades of the modes' frames.
#include "behave/core/conversation.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>

namespace behave::core {
namespace {

constexpr double kFloorInit = 0.05, kFloorDoublingS = 4.0, kLevelInit = 0.8, kLevelAttackS = 0.05, kLevelHalfLifeS = 6.0;
constexpr double kLevelMinOverFloor = 6.0, kLevelMin = 0.15, kOnFraction = 0.20, kOffFraction = 0.12;
constexpr double kFloorMaxOfLevel = 0.25;
constexpr int kOnFrames = 2, kOffFrames = 3;

constexpr double kAgentHoldS = 0.7, kYieldS = 0.1, kPartnerOnsetS = 0.1, kPartnerHoldS = 1.0;
constexpr double kTransitionS = 0.3;

std::uint64_t frames_of(double s) { return static_cast<std::uint64_t>(std::lround(s * kFps)); }
double smoothstep(double u) { return u * u * (3.0 - 2.0 * u); }

}  // namespace

bool VoiceActivity::push(float loudness) {
  const double l = std::max(0.0, static_cast<double>(loudness)), dt = 1.0 / kFps;
  if (l > peak_) peak_ += (l - peak_) * (1.0 - std::exp(-dt / kLevelAttackS));
  else peak_ *= std::exp2(-dt / kLevelHalfLifeS);
  floor_ = std::max(std::min(l, floor_ * std::exp2(dt / kFloorDoublingS)), 1e-6);
  // Long speech without a pause must not lift the floor into the speech: at most a quarter of
  // the peak level (chosen: speech stands ≥ 12 dB in loudness above the noise it is heard in).
  floor_ = std::min(floor_, kFloorMaxOfLevel * std::max(peak_, kLevelMin));
  level_ = std::max({peak_, kLevelMinOverFloor * floor_, kLevelMin});
  const double on = floor_ + kOnFraction * (level_ - floor_), off = floor_ + kOffFraction * (level_ - floor_);
  above_ = l > on ? above_ + 1 : 0;
  below_ = l < off ? below_ + 1 : 0;
  if (!active_ && above_ >= kOnFrames) active_ = true;
  else if (active_ && below_ >= kOffFrames) active_ = false;
  return active_;
}

Mode ModeTracker::push(bool agent, bool partner) {
  agent_quiet_ = agent ? 0 : agent_quiet_ + 1;
  partner_quiet_ = partner ? 0 : partner_quiet_ + 1;
  partner_run_ = partner ? partner_run_ + 1 : 0;
  const bool partner_took = partner && agent_quiet_ >= frames_of(kYieldS) && partner_run_ >= frames_of(kPartnerOnsetS);
  switch (mode_) {
    case Mode::speaking:
      if (agent) break;
      if (partner_took) mode_ = Mode::listening;
      else if (agent_quiet_ >= frames_of(kAgentHoldS)) mode_ = partner ? Mode::listening : Mode::idle;
      break;
    case Mode::listening:
      if (agent) mode_ = Mode::speaking;
      else if (partner_quiet_ >= frames_of(kPartnerHoldS)) mode_ = Mode::idle;
      break;
    case Mode::idle:
      if (agent) mode_ = Mode::speaking;
      else if (partner_took) mode_ = Mode::listening;
      break;
  }
  return mode_;
}

struct ConversationStage::Impl {
  explicit Impl(const ConversationOptions& o) : opt(o), listener(o.seed), style(o.style, o.seed) {}

  ConversationOptions opt;
  ListenerRules listener;
  StyleFilter style;
  VoiceActivity agent_vad, partner_vad;
  ModeTracker modes;
  std::deque<float> agent_loudness;           // agent feature frames [next, …)
  std::deque<BehaviourFrame> source;          // source frames [next, …)
  bool partner = false, ended = false;
  std::int64_t offset = 0;
  std::deque<PartnerVoice> pvoice;            // partner frames [pbase, …)
  std::uint64_t pbase = 0, pnext = 0;         // pnext: partner frames received
  std::uint64_t next = 0;
  bool style_changed = true;
  std::array<double, 3> w{0, 0, 1};           // crossfade weights: speaking, listening, idle

  bool partner_voice(std::int64_t p, PartnerVoice& v, bool force) {
    if (!partner || p < 0) {
      v = {};
      return true;
    }
    const auto up = static_cast<std::uint64_t>(p);
    if (up < pnext) {
      v = up >= pbase ? pvoice[static_cast<std::size_t>(up - pbase)] : PartnerVoice{};
      return true;
    }
    v = {};
    return ended || force;
  }

  bool produce(std::vector<ConversationFrame>& out, std::uint64_t force_up_to, bool force_any) {
    if (agent_loudness.empty() || source.empty()) return false;
    const std::int64_t p = static_cast<std::int64_t>(next) + offset;
    PartnerVoice pv;
    const bool forcing = force_any && next <= force_up_to;
    const bool have = partner_voice(p, pv, false);
    if (!have && !forcing) return false;
    ConversationFrame f;
    f.partner_missing = !have;
    const bool a = agent_vad.push(agent_loudness.front());
    agent_loudness.pop_front();
    const BehaviourFrame src = source.front();
    source.pop_front();
    f.frame.seq = src.seq;
    if (!opt.modes) {
      f.mode = Mode::speaking;
      f.frame.v = style.apply(src.v, true);
    } else {
      const Mode m = modes.push(a, pv.active);
      f.mode = m;
      const Style& cur = style.current();
      EventStyle es{cur.oac, cur.tmp, cur.rep, style.target().blink};
      const BehaviourVec lr = listener.step(m, pv, es);
      // Crossfade weights move 1/(0.3 s) per second towards the mode's one-hot.
      const double step = 1.0 / (kTransitionS * kFps);
      for (int i = 0; i < 3; ++i) {
        const double goal = static_cast<int>(m) == i ? 1.0 : 0.0;
        w[std::size_t(i)] = goal > w[std::size_t(i)] ? std::min(goal, w[std::size_t(i)] + step) : std::max(goal, w[std::size_t(i)] - step);
      }
      BehaviourVec v;
      if (w[0] == 1.0) {
        v = src.v;
      } else if (w[0] == 0.0) {
        v = lr;  // listening and idle share the generator; its own state makes the difference
      } else {
        const double s = smoothstep(w[0]);
        for (int c = 0; c < kNumOutputs; ++c)
          v[std::size_t(c)] = static_cast<float>(s * src.v[std::size_t(c)] + (1.0 - s) * lr[std::size_t(c)]);
      }
      f.frame.v = style.apply(v, w[0] >= 0.5);
    }
    f.style_changed = style_changed;
    style_changed = false;
    ++next;
    // Partner frames no later frame reads.
    const std::int64_t keep = static_cast<std::int64_t>(next) + offset;
    while (!pvoice.empty() && static_cast<std::int64_t>(pbase) < keep) {
      pvoice.pop_front();
      ++pbase;
    }
    out.push_back(f);
    return true;
  }
};

ConversationStage::ConversationStage(const ConversationOptions& o) : impl_(std::make_unique<Impl>(o)) {}
ConversationStage::~ConversationStage() = default;

void ConversationStage::agent_features(const std::vector<FeatureVec>& f) {
  for (const auto& x : f) impl_->agent_loudness.push_back(x[0]);
}
void ConversationStage::source_frames(const std::vector<BehaviourFrame>& f) {
  for (const auto& x : f) impl_->source.push_back(x);
}
void ConversationStage::link_partner(std::int64_t offset, std::uint64_t first) {
  Impl& m = *impl_;
  m.partner = true;
  m.ended = false;
  m.offset = offset;
  m.pvoice.clear();
  m.pbase = m.pnext = first;
  m.partner_vad = VoiceActivity{};
}
bool ConversationStage::has_partner() const { return impl_->partner; }
std::int64_t ConversationStage::partner_offset() const { return impl_->offset; }
void ConversationStage::partner_features(const std::vector<FeatureVec>& f) {
  Impl& m = *impl_;
  for (const auto& x : f) {
    const bool a = m.partner_vad.push(x[0]);
    const std::int64_t need = static_cast<std::int64_t>(m.next) + m.offset;
    if (static_cast<std::int64_t>(m.pnext) >= need) {
      m.pvoice.push_back({x[0], x[1], a});
    } else {
      ++m.pbase;  // a frame before any the agent will read
    }
    ++m.pnext;
  }
}
void ConversationStage::partner_ended() { impl_->ended = true; }
void ConversationStage::set_style(const Style& s) {
  if (s == impl_->style.target()) return;
  impl_->style.set(s);
  impl_->style_changed = true;
}
const Style& ConversationStage::style() const { return impl_->style.target(); }

std::size_t ConversationStage::pull(std::vector<ConversationFrame>& out) {
  std::size_t n = 0;
  while (impl_->produce(out, 0, false)) ++n;
  return n;
}
std::size_t ConversationStage::pull_forced(std::uint64_t last, std::vector<ConversationFrame>& out) {
  std::size_t n = 0;
  while (impl_->produce(out, last, true)) ++n;
  return n;
}
std::uint64_t ConversationStage::next_seq() const { return impl_->next; }
std::size_t ConversationStage::waiting() const { return std::min(impl_->source.size(), impl_->agent_loudness.size()); }
const ListenerRules& ConversationStage::listener() const { return impl_->listener; }

std::vector<FeatureVec> partner_feature_frames(const std::vector<float>& samples, std::uint32_t rate) {
  static const FeaturesOnlySource none;
  StreamOptions o;
  o.causal_post = false;
  o.tap_features = true;
  Stream s(none, o, rate);
  s.push_audio(samples.data(), samples.size());
  s.finish();
  std::vector<FeatureVec> f;
  s.pull_features(f);
  std::vector<BehaviourFrame> drop;
  s.pull(drop);
  return f;
}

DialogueResult run_dialogue(const BehaviourSource& source, const StreamOptions& options, const std::vector<float>& agent,
                            std::uint32_t agent_rate, const std::vector<float>* partner, std::uint32_t partner_rate,
                            std::int64_t offset, const ConversationOptions& conv, int batch,
                            const std::function<void(double)>& progress) {
  if (batch < 1) throw std::invalid_argument("run_dialogue: batch must be at least 1");
  ConversationStage stage(conv);
  if (partner) {
    stage.link_partner(offset);
    stage.partner_features(partner_feature_frames(*partner, partner_rate));
    stage.partner_ended();
  }
  StreamOptions o = options;
  o.tap_features = true;
  Stream s(source, o, agent_rate);
  s.push_audio(agent.data(), agent.size());
  s.finish();
  std::vector<BehaviourFrame> frames;
  std::vector<FeatureVec> feats;
  DialogueResult r;
  auto drain = [&] {
    frames.clear();
    feats.clear();
    s.pull_features(feats);
    s.pull(frames);
    stage.agent_features(feats);
    stage.source_frames(frames);
    stage.pull(r.frames);
  };
  drain();
  if (source.window_frames() > 0) {
    const auto n = static_cast<std::int64_t>(agent.size() * static_cast<std::uint64_t>(kFps) / agent_rate);
    const std::int64_t H = source.hop_frames(), L = source.lookahead_frames();
    const std::int64_t total = n == 0 ? 0 : std::max<std::int64_t>(0, (n - 1 + L - (H - 1) + H - 1) / H) + 1;
    std::int64_t done = 0;
    run_due_windows(s, source, batch, [&](std::size_t nb) {
      drain();
      done += static_cast<std::int64_t>(nb);
      if (progress && total > 0) progress(std::min(1.0, double(done) / double(total)));
    });
  }
  drain();
  if (!s.done() || stage.waiting() != 0) throw std::logic_error("run_dialogue: the stream did not finish");
  r.backchannels = stage.listener().backchannels();
  return r;
}

}  // namespace behave::core
