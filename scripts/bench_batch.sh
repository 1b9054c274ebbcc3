#!/usr/bin/env bash
# `behave features` over a directory of short files, whole processes included (issue 15): N copies
# (default 200) of a 3 s utterance, as one batch on 1 and 2 threads, against one process per file
# with `behave` and with `behave-torch` (what each file paid before behave stopped linking
# LibTorch). Prints the wall time and times real time of each.
# Usage: scripts/bench_batch.sh [N]
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-200}
[[ $N =~ ^[1-9][0-9]*$ ]] || { echo "bench_batch.sh: N must be a positive integer, not '$N'" >&2; exit 2; }
cmake --build build --target behave --parallel 2 >/dev/null
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/in"
src=tests/data/libri_0880.wav  # 2.99 s
for i in $(seq -w 1 "$N"); do cp "$src" "$dir/in/u$i.wav"; done
audio=$(awk -v n="$N" 'BEGIN { printf "%.1f", n * 2.99 }')
row() {  # LABEL SECONDS
  awk -v l="$1" -v s="$2" -v a="$audio" 'BEGIN { printf "| %-44s | %8.2f s | %7.0fx |\n", l, s, a / s }'
}
elapsed() { local t0=$EPOCHREALTIME; "$@" >/dev/null 2>&1; awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.3f", b - a }'; }
echo "$N files of 2.99 s ($audio s of audio), $(nproc) cores"
echo "| how | wall | real time |"
echo "|---|---:|---:|"
row "behave features DIR -o OUT --threads 2" "$(elapsed build/bin/behave features "$dir/in" -o "$dir/o2" --threads 2)"
row "behave features DIR -o OUT --threads 1" "$(elapsed build/bin/behave features "$dir/in" -o "$dir/o1" --threads 1)"
loop() { for f in "$dir"/in/*.wav; do "$1" features "$f" -o "$dir/one.csv" -q; done; }
row "one behave process per file" "$(elapsed loop build/bin/behave)"
row "one behave-torch process per file (before)" "$(elapsed loop build/bin/behave-torch)"
