#!/usr/bin/env bash
# Fuzzing campaigns: builds the fuzz preset (clang-14, libFuzzer, ASan + UBSan) and runs every
# target of tests/fuzz/ (or those named) for SECONDS each (default 60), or for N executions each
# with --runs N. Each target's corpus grows in build-fuzz/campaign/<target>/corpus, seeded from
# tests/fuzz/corpus/<target> and tests/fuzz/regressions/<target>; crashes, leaks, timeouts and
# out-of-memory inputs land in build-fuzz/campaign/<target>/artifacts. At the end a table of
# executions, speed, coverage and findings per target is printed and written to
# build-fuzz/campaign/report.md (or $FUZZ_REPORT). Exits 1 if any target found something.
#
# Usage: scripts/fuzz.sh [SECONDS] [TARGET...]  |  scripts/fuzz.sh --runs N [TARGET...]
#   scripts/fuzz.sh                 # 60 s per target
#   scripts/fuzz.sh 600 udp pcm     # 10 minutes each for two targets
#   scripts/fuzz.sh --runs 10000000 # the long campaign (every target, or those named after N)
#
# A finding, once fixed, goes to tests/fuzz/regressions/<target>/ so that every build's CTest
# replays it (fuzz_replay.<target>).
set -euo pipefail
cd "$(dirname "$0")/.."

runs=""
if [[ ${1:-} == --runs ]]; then
  runs=${2:?--runs needs a count}
  shift 2
fi
seconds=60
if [[ -z $runs && $# -gt 0 ]]; then
  seconds=$1
  shift
fi
if [[ -n $runs ]] && ! [[ $runs =~ ^[1-9][0-9]*$ ]]; then
  echo "fuzz.sh: --runs needs a positive integer, not '$runs'" >&2
  exit 2
fi
if ! [[ $seconds =~ ^[0-9]+$ ]] || [[ $seconds -eq 0 ]]; then
  echo "fuzz.sh: SECONDS must be a positive integer, not '$seconds'" >&2
  exit 2
fi
all=$(sed -n 's/^set(_fuzz_targets \(.*\)/\1/p; s/^ \+\([a-z_ ]*\))$/\1/p' tests/fuzz/CMakeLists.txt | tr -s ' \n' ' ')
targets=("$@")
[[ ${#targets[@]} -eq 0 ]] && read -r -a targets <<<"$all"
for t in "${targets[@]}"; do
  [[ " $all " == *" $t "* ]] || { echo "fuzz.sh: unknown target '$t' (targets: $all)" >&2; exit 2; }
done

if ! command -v clang++-14 >/dev/null; then
  echo "fuzz.sh: clang++-14 is missing; run scripts/setup.sh first" >&2
  exit 2
fi
cmake --preset fuzz >/dev/null
cmake --build --preset fuzz --parallel "$(nproc)"

base=build-fuzz/campaign
mkdir -p "$base"
report=${FUZZ_REPORT:-$base/report.md}
limit=${runs:+-runs=$runs}
limit=${limit:--max_total_time=$seconds}
{
  echo "| target | executions | exec/s | seconds | coverage (edges) | features | corpus | findings |"
  echo "|---|---:|---:|---:|---:|---:|---:|---|"
} >"$report.tmp"
found=0
for t in "${targets[@]}"; do
  dir=$base/$t
  mkdir -p "$dir/corpus" "$dir/artifacts"
  for src in tests/fuzz/corpus/$t tests/fuzz/regressions/$t; do
    [[ -d $src ]] && cp -R "$src"/. "$dir/corpus/"
  done
  dict=tests/fuzz/dict/$t.dict
  args=("$limit" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$dir/artifacts/")
  [[ -f $dict ]] && args+=(-dict="$dict")
  if [[ -n $runs ]]; then echo "== $t: $runs executions"; else echo "== $t: $seconds s"; fi
  start=$(date +%s)
  status=0
  "build-fuzz/bin/fuzz_$t" "${args[@]}" "$dir/corpus" >"$dir/log" 2>&1 || status=$?
  took=$(( $(date +%s) - start ))
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$dir/log" | tail -1)
  speed=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$dir/log" | tail -1)
  cov=$(grep -oE 'cov: [0-9]+' "$dir/log" | tail -1 | cut -d' ' -f2)
  ft=$(grep -oE 'ft: [0-9]+' "$dir/log" | tail -1 | cut -d' ' -f2)
  corp=$(find "$dir/corpus" -type f | wc -l)
  findings=$(find "$dir/artifacts" -type f | wc -l)
  what="none"
  if [[ $status -ne 0 || $findings -ne 0 ]]; then
    found=1
    what="$findings input(s) in $dir/artifacts: $(grep -m1 -oE 'ERROR: [A-Za-z]+: [^ ]+( [^ ]+)?|invariant failed: .*|deadly signal|out-of-memory|timeout' "$dir/log" || echo "exit $status")"
  fi
  echo "   ${execs:-?} executions, ${speed:-?}/s, cov ${cov:-?}, ft ${ft:-?}, corpus $corp; findings: $what"
  echo "| $t | ${execs:-?} | ${speed:-?} | $took | ${cov:-?} | ${ft:-?} | $corp | $what |" >>"$report.tmp"
done
mv "$report.tmp" "$report"
echo
cat "$report"
echo "(table in $report; logs in $base/<target>/log)"
exit $found
