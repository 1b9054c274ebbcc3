#!/usr/bin/env bash
# Soak and churn (issue 14, item 5): builds behaved and bench/soak, starts build/bin/behaved on free
# loopback ports with a temporary config (models/default, no audio source, high WebSocket limits),
# drives it with build/bin/soak, stops it with SIGTERM and checks that it exits 0.
set -euo pipefail
cd "$(dirname "$0")/.."

usage() {
  cat <<'EOF'
Usage: scripts/soak.sh [--smoke] [AUDIO_HOURS [CYCLES [STREAMS]]]

Builds behaved and soak (cmake --build build), starts build/bin/behaved (models/default,
"source": {"mode": "none"}, ws.max_ingest 256, ws.max_clients 1024, ws.send_queue 600,
inference.batch_max 64, log level warn, HTTP and Greta ZeroMQ on free 127.0.0.1 ports) and runs
build/bin/soak against it:
  1. warm-up: 4 streams x 6 s of speech and 40 churn cycles, then an idle baseline;
  2. AUDIO_HOURS (default 24) hours of the sample speech over WebSocket /v1/ingest by STREAMS
     (default 64) parallel streams, as fast as the daemon takes it (TCP backpressure), in
     utterances of about UTTERANCE_S s, UTTERANCES_PER_CONN per connection; each utterance of n
     samples must give floor(n*30/16000) frames and an end that counts them;
  3. CYCLES (default 100000) connect/disconnect cycles by CHURN_THREADS threads (subscribers,
     0.2 s ingest streams, dropped TCP connections, resets in the middle of a message).
Every SAMPLE_S seconds the daemon's RSS, open fds and threads go to build/soak/series.csv (plot:
build/soak/series.svg); the daemon's stderr goes to build/soak/daemon.log.
Wall time: the audio goes as fast as the daemon computes it (measured on the 2-core development
machine: about 200x real time in all, so 24 h take roughly 7-10 min), the churn about 300 cycles/s
(100000 in roughly 5-6 min), and each idle wait up to a minute (the release clock drains).

Goals (exit status 1 if one fails): every frame accounted for and every utterance completed;
churn failures <= MAX_CHURN_FAILURES; RSS growth after warm-up <= RSS_GROWTH_PCT in each phase
(warm-up: the first max(WARMUP_PCT % of the phase, 2 x UTTERANCE_S) s, 2 s for the churn;
reference: the median of the samples in the next 10 % of the phase; compared: its last sample;
a phase too short for this is reported as not evaluated); no growth of fds or threads between
the idle samples before and after each phase; with UTTERANCE_S <= 60, no frame dropped on the
daemon's release path; behaved exits 0 on SIGTERM. Exit status 2: bad arguments.

  --smoke      a ~1.5 minute run: 2 h at 16 streams (utterances of 3 s), 10000 cycles, a
               sample every 1 s, a 50 % warm-up (the daemon's RSS climbs for the first ~10-15 s
               of load, a large part of so short a phase); RSS growth is reported but only a
               tenfold growth fails (RSS_GROWTH_PCT 1000): the heap is trimmed every 10 s as
               streams end, a sawtooth of up to +-30 % over a 30 s phase, so the 5 % goal is
               judged by the full run; AUDIO_HOURS CYCLES STREAMS given as well override the
               sizes
  -h, --help   this text

Environment (defaults in brackets): SAMPLE_S [10; smoke 1], UTTERANCE_S [30; smoke 3; above 60
the daemon's 60 s release buffer overflows by design when the ingest runs ahead of real time],
UTTERANCES_PER_CONN [6], CHURN_THREADS [4], MAX_CHURN_FAILURES [0], WARMUP_PCT [10; smoke 50],
RSS_GROWTH_PCT [5; smoke 1000], BUILD_DIR [build; the tree whose bin/behaved and bin/soak run, built first
unless NO_BUILD=1], OUT_DIR [BUILD_DIR/soak], MODEL [models/default].
EOF
}

die() { echo "soak.sh: $*" >&2; echo "Try scripts/soak.sh --help" >&2; exit 2; }

SMOKE=0
POS=()
for a in "$@"; do
  case "$a" in
    -h|--help) usage; exit 0 ;;
    --smoke) SMOKE=1 ;;
    -[0-9]*|-.[0-9]*) die "'$a': AUDIO_HOURS, CYCLES and STREAMS cannot be negative" ;;
    -*) die "unknown option '$a'" ;;
    *) POS+=("$a") ;;
  esac
done
[ ${#POS[@]} -le 3 ] || die "too many arguments (expected at most AUDIO_HOURS CYCLES STREAMS)"
if [ $SMOKE = 1 ]; then
  D_HOURS=2; D_CYCLES=10000; D_STREAMS=16; D_SAMPLE=1; D_UTT=3; D_WARM=50; D_RSS=1000
else
  D_HOURS=24; D_CYCLES=100000; D_STREAMS=64; D_SAMPLE=10; D_UTT=30; D_WARM=10; D_RSS=5
fi
AUDIO_HOURS=${POS[0]:-$D_HOURS}
CYCLES=${POS[1]:-$D_CYCLES}
STREAMS=${POS[2]:-$D_STREAMS}
SAMPLE_S=${SAMPLE_S:-$D_SAMPLE}
UTTERANCE_S=${UTTERANCE_S:-$D_UTT}
UTTERANCES_PER_CONN=${UTTERANCES_PER_CONN:-6}
CHURN_THREADS=${CHURN_THREADS:-4}
MAX_CHURN_FAILURES=${MAX_CHURN_FAILURES:-0}
WARMUP_PCT=${WARMUP_PCT:-$D_WARM}
RSS_GROWTH_PCT=${RSS_GROWTH_PCT:-$D_RSS}
BUILD_DIR=${BUILD_DIR:-build}
OUT_DIR=${OUT_DIR:-$BUILD_DIR/soak}
MODEL=${MODEL:-models/default}

is_num() { [[ "$1" =~ ^([0-9]+([.][0-9]*)?|[.][0-9]+)$ ]]; }
is_int() { [[ "$1" =~ ^[0-9]+$ ]]; }
is_num "$AUDIO_HOURS" || die "AUDIO_HOURS must be a non-negative number of hours, got '$AUDIO_HOURS'"
is_int "$CYCLES" || die "CYCLES must be a non-negative integer, got '$CYCLES'"
is_int "$STREAMS" && [ "$STREAMS" -ge 1 ] && [ "$STREAMS" -le 1000 ] ||
  die "STREAMS must be an integer 1-1000, got '$STREAMS'"
is_num "$SAMPLE_S" || die "SAMPLE_S must be a number of seconds, got '$SAMPLE_S'"
is_num "$UTTERANCE_S" || die "UTTERANCE_S must be a number of seconds, got '$UTTERANCE_S'"
is_int "$UTTERANCES_PER_CONN" || die "UTTERANCES_PER_CONN must be a positive integer, got '$UTTERANCES_PER_CONN'"
is_int "$CHURN_THREADS" || die "CHURN_THREADS must be a positive integer, got '$CHURN_THREADS'"
is_int "$MAX_CHURN_FAILURES" || die "MAX_CHURN_FAILURES must be a non-negative integer, got '$MAX_CHURN_FAILURES'"
is_num "$WARMUP_PCT" || die "WARMUP_PCT must be a percentage, got '$WARMUP_PCT'"
is_num "$RSS_GROWTH_PCT" || die "RSS_GROWTH_PCT must be a percentage, got '$RSS_GROWTH_PCT'"
[ -d "$MODEL" ] || die "MODEL: no directory '$MODEL'"
# (the driver checks the ranges again, with its own messages)

[ "${NO_BUILD:-0}" = 1 ] || cmake --build "$BUILD_DIR" --target behaved soak --parallel 2 >/dev/null
for b in behaved soak; do [ -x "$BUILD_DIR/bin/$b" ] || die "no $BUILD_DIR/bin/$b (build it, or set BUILD_DIR)"; done

# A free port: nothing accepts a connection on it (and, if ss is there, nothing listens on it).
port_free() {
  if command -v ss >/dev/null && [ -n "$(ss -Hltn "sport = :$1" 2>/dev/null)" ]; then return 1; fi
  ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null
}
free_port() {
  local p
  for _ in $(seq 200); do
    p=$((20000 + RANDOM % 30000))
    port_free "$p" && { echo "$p"; return 0; }
  done
  echo "soak.sh: no free port found" >&2; return 1
}
HTTP=$(free_port)
ZMQ=$(free_port)
[ "$ZMQ" != "$HTTP" ] || ZMQ=$(free_port)

MAX_INGEST=$(( STREAMS + 16 > 256 ? STREAMS + 16 : 256 ))
MAX_CLIENTS=$(( STREAMS + 64 > 1024 ? STREAMS + 64 : 1024 ))
mkdir -p "$OUT_DIR"
CFG=$(mktemp --suffix=.json)
cat > "$CFG" <<JSON
{"model": "$MODEL", "http": {"port": $HTTP},
 "greta": {"zmq": {"endpoint": "tcp://127.0.0.1:$ZMQ"}},
 "source": {"mode": "none"},
 "ws": {"max_ingest": $MAX_INGEST, "max_clients": $MAX_CLIENTS, "send_queue": 600},
 "inference": {"batch_max": 64}, "log": {"level": "warn"}}
JSON
"$BUILD_DIR/bin/behaved" --check-config "$CFG" >/dev/null || { echo "soak.sh: the generated config is invalid: $CFG" >&2; exit 1; }

LOG="$OUT_DIR/daemon.log"
"$BUILD_DIR/bin/behaved" --config "$CFG" 2>"$LOG" & PID=$!
cleanup() {
  if kill -0 "$PID" 2>/dev/null; then kill -KILL "$PID" 2>/dev/null || true; fi
  rm -f "$CFG"
}
trap cleanup EXIT
trap 'echo "soak.sh: interrupted" >&2; exit 130' INT TERM

up=0
for _ in $(seq 300); do
  if curl -sf "http://127.0.0.1:$HTTP/healthz" >/dev/null; then up=1; break; fi
  kill -0 "$PID" 2>/dev/null || break
  sleep 0.1
done
if [ $up = 0 ]; then
  echo "soak.sh: behaved did not come up on port $HTTP within 30 s; $LOG:" >&2
  tail -20 "$LOG" >&2
  exit 1
fi
echo "soak.sh: behaved pid $PID on 127.0.0.1:$HTTP (Greta ZeroMQ $ZMQ), $(nproc) cores, log $LOG"
echo "soak.sh: AUDIO_HOURS=$AUDIO_HOURS CYCLES=$CYCLES STREAMS=$STREAMS SAMPLE_S=$SAMPLE_S UTTERANCE_S=$UTTERANCE_S WARMUP_PCT=$WARMUP_PCT"

rc=0
"$BUILD_DIR/bin/soak" --port "$HTTP" --pid "$PID" --audio-hours "$AUDIO_HOURS" --cycles "$CYCLES" --streams "$STREAMS" \
  --sample-s "$SAMPLE_S" --utterance-s "$UTTERANCE_S" --utterances-per-conn "$UTTERANCES_PER_CONN" \
  --churn-threads "$CHURN_THREADS" --max-churn-failures "$MAX_CHURN_FAILURES" \
  --warmup-pct "$WARMUP_PCT" --rss-growth-pct "$RSS_GROWTH_PCT" \
  --out "$OUT_DIR/series.csv" --svg "$OUT_DIR/series.svg" || rc=$?

# SIGTERM: behaved ends every stream and must exit 0 (within 30 s).
drc=0
if kill -0 "$PID" 2>/dev/null; then
  kill -TERM "$PID"
  for _ in $(seq 300); do kill -0 "$PID" 2>/dev/null || break; sleep 0.1; done
  if kill -0 "$PID" 2>/dev/null; then
    echo "soak.sh: FAIL: behaved did not exit within 30 s of SIGTERM; killing it" >&2
    kill -KILL "$PID" 2>/dev/null || true
    wait "$PID" 2>/dev/null || true
    drc=124
  else
    wait "$PID" || drc=$?
  fi
else
  wait "$PID" || drc=$?
  echo "soak.sh: FAIL: behaved was not running at the end (exit status $drc)" >&2
  [ $drc != 0 ] || drc=1
fi
if [ $drc = 0 ]; then
  echo "soak.sh: PASS  behaved exited 0 on SIGTERM"
else
  echo "soak.sh: FAIL  behaved exit status $drc; the end of $LOG:" >&2
  tail -20 "$LOG" >&2
fi
if [ -s "$LOG" ]; then echo "soak.sh: $LOG has $(wc -l < "$LOG") line(s) (warnings and errors)"; fi
if [ $rc = 0 ] && [ $drc = 0 ]; then echo "soak.sh: PASS"; exit 0; fi
echo "soak.sh: FAIL (driver exit $rc, daemon exit $drc)"
[ $rc = 2 ] && exit 2
exit 1
