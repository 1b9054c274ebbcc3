// Time per (B, 27, 120) window through the paper-size AED generator (model.md §2: 11.0 M
// parameters, 212.8 M MACs per window), eval mode, no autograd, one thread, batch 1 and 16:
// the training module (Generator::forward under torch::InferenceMode) and the inference path
// (nets::make_inference_net) with each backend. The CGAN generator (§5) is listed for scale.
// Run: build/bin/bench_model [--benchmark_repetitions=5]
// "ms_per_window" is the benchmark thread's CPU time per window (the CPU column divided by B),
// steadier than wall time on a shared machine; the Time column is wall time per batch.
// (Everything runs on the benchmark thread: all pools are set to one thread.)
#include <benchmark/benchmark.h>

#include <ATen/Parallel.h>
#include <time.h>

#include "nets.hpp"

namespace {

using behave::core::Architecture;
using behave::core::ModelKind;
namespace nets = behave::core::nets;

// A paper-size generator with non-trivial BatchNorm statistics, in eval mode.
std::shared_ptr<nets::Generator> generator(ModelKind kind) {
  Architecture a;
  a.kind = kind;
  torch::manual_seed(0);
  auto g = nets::make_generator(a);
  {
    torch::NoGradGuard no_grad;
    g->train();
    const auto noise = g->noise_size() ? torch::randn({16, g->noise_size()}) : torch::Tensor();
    g->forward(torch::rand({16, 27, 120}), noise);
  }
  g->eval();
  return g;
}

double thread_cpu_ms() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return double(t.tv_sec) * 1e3 + double(t.tv_nsec) * 1e-6;
}

// Runs f once per iteration and sets ms_per_window.
template <class F>
void run(benchmark::State& state, std::int64_t batch, F&& f) {
  f();  // warm-up: oneDNN builds its kernels on the first call
  const double start = thread_cpu_ms();
  for (auto _ : state) f();
  const double ms = thread_cpu_ms() - start;
  state.counters["ms_per_window"] = ms / (double(state.iterations()) * double(batch));
}

void BM_AedGeneratorModule(benchmark::State& state) {
  const auto batch = state.range(0);
  const auto g = generator(ModelKind::aed);
  const auto x = torch::rand({batch, 27, 120});
  torch::InferenceMode guard;
  run(state, batch, [&] { benchmark::DoNotOptimize(g->forward(x, {}).data_ptr()); });
}

void BM_Inference(benchmark::State& state, ModelKind kind, nets::InferenceBackend backend) {
  const auto batch = state.range(0);
  const auto g = generator(kind);
  std::shared_ptr<nets::InferenceNet> net;
  try {
    net = nets::make_inference_net(*g, backend);
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  const auto x = torch::rand({batch, 27, 120});
  const auto noise = net->noise_size() ? torch::randn({batch, net->noise_size()}) : torch::Tensor();
  torch::InferenceMode guard;
  run(state, batch, [&] { benchmark::DoNotOptimize(net->run(x, noise).data_ptr()); });
  state.SetLabel(net->backend());
}

BENCHMARK(BM_AedGeneratorModule)->Arg(1)->Arg(16)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Inference, aed_onednn, ModelKind::aed, nets::InferenceBackend::onednn)
    ->Arg(1)
    ->Arg(16)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Inference, aed_aten, ModelKind::aed, nets::InferenceBackend::aten)
    ->Arg(1)
    ->Arg(16)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Inference, cgan_auto, ModelKind::cgan, nets::InferenceBackend::automatic)
    ->Arg(1)
    ->Arg(16)
    ->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  // One thread: LibTorch's intra- and inter-op pools, and OpenBLAS's own pool, which
  // torch::set_num_threads leaves at one thread per core (set_compute_threads sets both).
  torch::set_num_threads(1);
  at::set_num_interop_threads(1);
  nets::set_compute_threads(1);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
