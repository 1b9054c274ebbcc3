#!/usr/bin/env bash
# Whole-process start-up of the command-line tool (issue 15): each command run RUNS times (default
# 20) after one warm-up run, median and maximum wall time and the peak RSS, for `behave` (no
# LibTorch) and, for comparison, the same commands through behave-torch (what every command paid
# before the split: LibTorch's loading and static initialisation).
# Usage: scripts/bench_startup.sh [RUNS]     (builds behave and behave-torch in build/ first)
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${1:-20}
[[ $RUNS =~ ^[1-9][0-9]*$ ]] || { echo "bench_startup.sh: RUNS must be a positive integer, not '$RUNS'" >&2; exit 2; }
command -v /usr/bin/time >/dev/null || { echo "bench_startup.sh: GNU time is missing: run scripts/setup.sh" >&2; exit 2; }
cmake --build build --target behave --parallel 2 >/dev/null
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

# One row: LABEL CMD...: median and max wall (ms, bash's EPOCHREALTIME) and peak RSS (GNU time).
row() {
  local label=$1
  shift
  "$@" >/dev/null 2>&1 || { echo "bench_startup.sh: '$*' failed" >&2; exit 1; }
  local walls=() rss=0 t0 t1 r
  for _ in $(seq "$RUNS"); do
    t0=$EPOCHREALTIME
    r=$(/usr/bin/time -f '%M' "$@" 2>&1 >/dev/null | tail -1)
    t1=$EPOCHREALTIME
    walls+=("$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", (b - a) * 1000 }')")
    ((r > rss)) && rss=$r
  done
  printf '%s\n' "${walls[@]}" | sort -n | awk -v label="$label" -v rss="$rss" '
    { w[NR] = $1 } END { m = (NR % 2) ? w[(NR + 1) / 2] : (w[NR / 2] + w[NR / 2 + 1]) / 2;
      printf "| %-46s | %8.1f | %8.1f | %7.1f |\n", label, m, w[NR], rss / 1024 }'
}

echo "$(nproc) cores, $RUNS runs per row (GNU time's own start-up included)"
echo "| command | median ms | max ms | RSS MB |"
echo "|---|---:|---:|---:|"
short=tests/data/libri_0880.wav  # 2.99 s of speech
long=tests/data/libri_all.wav    # 24.73 s
row "/bin/true (the harness's own cost)" /bin/true
for half in behave behave-torch; do
  b=build/bin/$half
  row "$half --version" "$b" --version
  row "$half --help" "$b" --help
  row "$half features (3 s file)" "$b" features "$short" -o "$out/f.csv"
  row "$half features (25 s file)" "$b" features "$long" -o "$out/f.csv"
  row "$half rules (3 s file)" "$b" rules "$short" -o "$out/r.csv"
done
