// Real-time factor of the whole 27-feature extraction (file already decoded) on 60 s of
// speech, one thread. Run: build/bin/bench_features [--benchmark_repetitions=5]
// The "x_realtime" counter is seconds of audio per second of compute.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <string>

#include "behave/features/audio.hpp"
#include "behave/features/extractor.hpp"

#ifndef BEHAVE_SAMPLE_WAV
#error "BEHAVE_SAMPLE_WAV must be defined by the build"
#endif

namespace {

// 60 s of real speech: the bundled LibriVox sample (24.7 s) repeated.
const std::vector<float>& speech_60s() {
  static const std::vector<float> x = [] {
    const auto one = behave::features::load_audio(BEHAVE_SAMPLE_WAV);
    std::vector<float> out;
    while (out.size() < 60u * 16000u) out.insert(out.end(), one.begin(), one.end());
    out.resize(60u * 16000u);
    return out;
  }();
  return x;
}

void BM_Extract60s(benchmark::State& state) {
  const auto& x = speech_60s();
  const auto chunk = static_cast<std::size_t>(state.range(0));
  std::size_t frames = 0;
  for (auto _ : state) {
    behave::features::Extractor ex;
    std::vector<behave::features::FeatureFrame> out;
    out.reserve(1900);
    for (std::size_t p = 0; p < x.size(); p += chunk) {
      ex.accept(x.data() + p, std::min(chunk, x.size() - p));
      ex.pull(out);
    }
    ex.finish();
    ex.pull(out);
    frames = out.size();
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["x_realtime"] =
      benchmark::Counter(60.0 * double(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["frames"] = double(frames);
}
// Chunk sizes: 10 ms (a live stream's packet) and 1 s.
BENCHMARK(BM_Extract60s)->Arg(160)->Arg(16000)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_LoadAndResample44k(benchmark::State& state) {
  // Resampling cost alone: 60 s at 44.1 kHz to 16 kHz with soxr VHQ.
  std::vector<float> x(60u * 44100u);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = float((i * 7919) % 2000) / 2000.0f - 0.5f;
  for (auto _ : state) {
    behave::features::Resampler rs(44100);
    std::vector<float> out;
    rs.process(x.data(), x.size(), out);
    rs.flush(out);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["x_realtime"] = benchmark::Counter(60.0 * double(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_LoadAndResample44k)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

// What a new stream pays before its first sample: one extractor's construction (every stream of
// the daemon, every file of behave features, has one).
void BM_NewExtractor(benchmark::State& state) {
  for (auto _ : state) {
    behave::features::Extractor ex;
    benchmark::DoNotOptimize(ex);
  }
}
BENCHMARK(BM_NewExtractor)->Unit(benchmark::kMicrosecond);

BENCHMARK_MAIN();
