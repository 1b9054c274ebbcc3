#!/usr/bin/env bash
# Daemon benchmarks (issue 6): starts behaved with the given model on free ports, drives it with
# bench/load_streams (N paced UDP ingest streams, a WebSocket subscriber each), prints latency,
# completeness, drops and RSS, stops it.
# Usage: scripts/bench_daemon.sh [MODEL=models/default] [STREAMS=1] [SECONDS=20]
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL=${1:-models/default}
STREAMS=${2:-1}
SECONDS_=${3:-20}
cmake --build build --target behaved load_streams >/dev/null
HTTP=$((20000 + RANDOM % 20000)); UDP=$((HTTP + 1)); ZMQ=$((HTTP + 2))
CFG=$(mktemp)
cat > "$CFG" <<JSON
{"model": "$MODEL", "http": {"port": $HTTP}, "greta": {"zmq": {"endpoint": "tcp://127.0.0.1:$ZMQ"}},
 "source": {"mode": "none"}, "udp_in": {"enabled": true, "bind": "127.0.0.1:$UDP", "max_streams": 256},
 "ws": {"max_clients": 1024, "send_queue": 600}, "inference": {"batch_max": 64}, "log": {"level": "warn"}}
JSON
build/bin/behaved --config "$CFG" & PID=$!
trap 'kill $PID 2>/dev/null; rm -f "$CFG"' EXIT
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$HTTP/healthz" >/dev/null && break; sleep 0.1; done
echo "bench_daemon: model $MODEL, $STREAMS stream(s), $SECONDS_ s, $(nproc) cores"
build/bin/load_streams "$HTTP" "$UDP" "$PID" "$STREAMS" "$SECONDS_"
