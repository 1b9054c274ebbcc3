// The conversation layer's cost per frame (core/conversation): what every agent stream adds on
// top of its behaviour source, 30 times a second. One thread. Frames of the rules teacher over
// the sample speech are the source; the partner is the same speech shifted, so the modes change.
#include <benchmark/benchmark.h>

#include <vector>

#include "behave/core/conversation.hpp"
#include "behave/core/rules.hpp"
#include "behave/core/style.hpp"
#include "behave/features/audio.hpp"

namespace {

using namespace behave::core;

struct Input {
  std::vector<FeatureVec> agent, partner;
  std::vector<BehaviourFrame> source;
};

const Input& input() {
  static const Input in = [] {
    Input r;
    const auto speech = behave::features::load_audio(BEHAVE_SAMPLE_WAV);
    r.agent = partner_feature_frames(speech, 16000);
    r.partner.assign(r.agent.begin() + 150, r.agent.end());  // 5 s later: turns overlap and alternate
    r.partner.resize(r.agent.size(), r.agent.back());
    r.source = run_offline(RulesSource{}, StreamOptions{}, speech, 16000);
    return r;
  }();
  return in;
}

void BM_ConversationFrames(benchmark::State& state, bool partner, bool styled) {
  const Input& in = input();
  ConversationOptions o;
  if (styled) {
    o.style.spc = 0.3;
    o.style.fld = 0.5;
    o.style.tmp = -0.2;
    o.style.pwr = 0.2;
  }
  std::vector<ConversationFrame> out;
  for (auto _ : state) {
    ConversationStage stage(o);
    if (partner) {
      stage.link_partner(0);
      stage.partner_features(in.partner);
      stage.partner_ended();
    }
    stage.agent_features(in.agent);
    stage.source_frames(in.source);
    out.clear();
    stage.pull(out);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(in.source.size()));
  state.counters["frames"] = static_cast<double>(in.source.size());
}

BENCHMARK_CAPTURE(BM_ConversationFrames, agent_alone_neutral_style, false, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ConversationFrames, with_partner_neutral_style, true, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ConversationFrames, with_partner_styled, true, true)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
