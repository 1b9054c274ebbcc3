#!/usr/bin/env bash
# The ThreadSanitizer suite (docs/reliability.md): builds the tsan preset and runs the unit, net,
# e2e, microphone and fuzz-replay tests under it. LibTorch and OpenMP are not instrumented, so the
# tests run with OMP_NUM_THREADS=1 (the daemon's own default, inference.torch_threads 1) and the
# suppressions of tests/tsan.supp, each of which says why. Not part of the README's test command:
# it adds about as much time as the ASan stage, and CI's 90 minutes do not hold both.
# Usage: scripts/tsan.sh [CTEST_ARGS...]   e.g. scripts/tsan.sh -R Daemon
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cmake --preset tsan >/dev/null
cmake --build --preset tsan --parallel "$(nproc)"
# Some kernels randomise mmap more than TSan's shadow layout allows ("unexpected memory
# mapping"): run without address randomisation there.
run=()
if ! build-tsan/bin/fuzz_pcm_replay tests/fuzz/corpus/pcm >/dev/null 2>&1; then
  run=(setarch "$(uname -m)" -R)
  echo "tsan: running without ASLR (setarch -R): this kernel's mmap layout does not suit TSan"
fi
"${run[@]}" ctest --preset tsan --parallel "$(nproc)" "$@"
