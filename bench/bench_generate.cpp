// `behave generate`'s work on 10 minutes of speech with the paper-size AED, one thread: the
// stream library over the whole file (feature extraction, sliding windows with hop 9 in batches
// of 16, stitching) and the paper's post-processing. The model is a freshly initialised paper-size bundle (speed does not
// depend on the weights). Run: build/bin/bench_generate
// "x_realtime" = seconds of audio per second of wall time.
#include <benchmark/benchmark.h>

#include <filesystem>

#include "behave/core/manifest.hpp"
#include "behave/core/model.hpp"
#include "behave/core/postprocess.hpp"
#include "behave/core/stream.hpp"
#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"
#include "bundle_io.hpp"
#include "nets.hpp"

#ifndef BEHAVE_SAMPLE_WAV
#error "BEHAVE_SAMPLE_WAV must be defined by the build"
#endif

namespace {

constexpr double kSeconds = 600.0;

const std::vector<float>& speech() {
  static const std::vector<float> x = [] {
    const auto one = behave::features::load_audio(BEHAVE_SAMPLE_WAV);
    std::vector<float> out;
    while (out.size() < std::size_t(kSeconds * 16000)) out.insert(out.end(), one.begin(), one.end());
    out.resize(std::size_t(kSeconds * 16000));
    return out;
  }();
  return x;
}

const behave::core::Model& model() {
  static const behave::core::Model m = [] {
    namespace core = behave::core;
    const auto dir = (std::filesystem::temp_directory_path() / "behave-bench-aed64.behave").string();
    core::Architecture a;  // the paper's widths
    auto g = core::nets::make_generator(a);
    g->eval();
    core::Manifest mf = core::new_manifest(a);
    for (auto& c : mf.inputs) { c.min = -60; c.max = 60; }
    mf.created = "bench";
    mf.git_revision = "bench";
    core::save_bundle(dir, mf, *g, nullptr);
    core::nets::set_compute_threads(1);
    return core::Model::load(dir);
  }();
  return m;
}

void BM_Generate10min(benchmark::State& state) {
  const auto& x = speech();
  const auto& m = model();
  for (auto _ : state) {
    namespace core = behave::core;
    const core::ModelSource source(m, {});
    core::StreamOptions raw;
    raw.causal_post = false;  // the paper's offline post-processing below, as `behave generate` does
    const auto frames = core::run_offline(source, raw, x, 16000, 16);
    std::vector<core::BehaviourVec> seq;
    seq.reserve(frames.size());
    for (const auto& f : frames) seq.push_back(f.v);
    core::BlinkRule blink;
    core::postprocess_offline(seq, {}, blink);
    benchmark::DoNotOptimize(seq.data());
  }
  state.counters["x_realtime"] = benchmark::Counter(kSeconds * double(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Generate10min)->Unit(benchmark::kSecond)->UseRealTime()->Iterations(2);

}  // namespace

BENCHMARK_MAIN();
