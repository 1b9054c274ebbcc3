#!/usr/bin/env bash
# The README's test command: installs what is missing, builds, and runs every test with CTest:
# first the Release build (FFTW), then everything but the training runs (label "train", slow
# under sanitizers) and the microphone tests (label "mic", see tests/CMakeLists.txt) again under
# ASan + UBSan with the other FFT backend (KissFFT), then the fuzz targets (clang-14, libFuzzer):
# every committed input replayed and a few seconds of fuzzing per target. Exits non-zero if any
# test fails. (The ThreadSanitizer suite is scripts/tsan.sh: see docs/reliability.md for why it is
# not run here.)
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=$(nproc)

bash scripts/setup.sh

echo "== Release build and the whole suite"
cmake --preset release >/dev/null
cmake --build --preset release --parallel "$jobs"
ctest --preset release --parallel "$jobs"

echo "== ASan + UBSan build (KissFFT): the suite again, without the training runs"
cmake --preset asan >/dev/null
cmake --build --preset asan --parallel "$jobs"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --preset asan --parallel "$jobs"

echo "== Fuzz targets (clang-14, libFuzzer, ASan + UBSan): committed inputs, then a short run each"
cmake --preset fuzz >/dev/null
cmake --build --preset fuzz --parallel "$jobs"
ctest --preset fuzz --parallel "$jobs"
