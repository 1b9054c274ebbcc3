#!/bin/sh
# A short fuzzing run of one target (CTest's fuzz_smoke.<name>): SECONDS of libFuzzer on a scratch
# copy of the committed inputs, so that the source tree never changes. Fails, naming the input
# that libFuzzer saved, when the target crashes, leaks, times out or runs out of memory.
# Usage: smoke.sh FUZZER SECONDS SCRATCH_DIR DICT_OR_EMPTY INPUT_DIR...
set -eu
fuzzer=$1 seconds=$2 scratch=$3 dict=$4
shift 4
rm -rf "$scratch"
mkdir -p "$scratch/corpus" "$scratch/artifacts"
for d in "$@"; do
  [ -d "$d" ] && cp -R "$d"/. "$scratch/corpus/"
done
set -- -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
  -artifact_prefix="$scratch/artifacts/"
[ -n "$dict" ] && set -- "$@" -dict="$dict"
if ! "$fuzzer" "$@" "$scratch/corpus" >"$scratch/log" 2>&1; then
  tail -n 60 "$scratch/log"
  echo "fuzz_smoke: $(basename "$fuzzer") failed; the input is in $scratch/artifacts/:"
  ls -l "$scratch/artifacts/"
  echo "copy it to tests/fuzz/regressions/<target>/ once fixed, so that CTest replays it"
  exit 1
fi
grep -E "stat::number_of_executed_units|stat::peak_rss_mb|DONE" "$scratch/log" || true
