#!/usr/bin/env bash
# Frame pacing benchmark (issue 13): starts behaved with the given model on free ports, with the
# Greta ZeroMQ publisher and the VMC sender on, and measures the inter-frame intervals of one
# stream at a WebSocket subscriber, a Greta subscriber and a VMC receiver (bench/pacing.cpp), for
#   1. the file source (the bundled sample speech, paced in real time, looped), stream "mic";
#   2. the same speech ingested over /v1/ingest 8x faster than real time, stream "fast".
# Usage: scripts/bench_pacing.sh [MODEL=models/default] [SECONDS=20]
# BEHAVED=path runs another build of the daemon (e.g. an older checkout's, to compare).
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL=${1:-models/default}
SECONDS_=${2:-20}
BEHAVED=${BEHAVED:-build/bin/behaved}
cmake --build build --target behaved pacing >/dev/null
run() {  # $1 = label, $2 = source JSON, $3 = outputs.source, $4 = stream, $5 = ingest speed (or "")
  local HTTP=$((20000 + RANDOM % 20000)); local ZMQ=$((HTTP + 1)); local VMC=$((HTTP + 2))
  local CFG; CFG=$(mktemp)
  cat > "$CFG" <<JSON
{"model": "$MODEL", "http": {"port": $HTTP}, "greta": {"zmq": {"endpoint": "tcp://127.0.0.1:$ZMQ"}},
 "vmc": {"enabled": true, "target": "127.0.0.1:$VMC"}, "source": $2, "outputs": {"source": "$3"},
 "log": {"level": "warn"}}
JSON
  "$BEHAVED" --config "$CFG" 2>/dev/null & local PID=$!
  for _ in $(seq 100); do curl -sf "http://127.0.0.1:$HTTP/healthz" >/dev/null && break; sleep 0.1; done
  echo "== $1 ($MODEL, $SECONDS_ s, $(nproc) cores)"
  local rc=0
  build/bin/pacing "$HTTP" "$ZMQ" "$VMC" "$4" "$SECONDS_" $5 || rc=$?
  kill "$PID"; wait "$PID" || true
  rm -f "$CFG"
  return $rc
}
run "file source, paced" '{"mode": "file", "file": {"path": "models/samples/libri_sense_and_sensibility.wav"}}' mic mic ""
run "WebSocket ingest at 8x real time" '{"mode": "none"}' fast fast 8
