#!/usr/bin/env bash
# The README's run command: installs what is missing, builds (Release), and runs the daemon on
# its defaults: the bundled model (models/default), the microphone if there is one and otherwise
# the bundled sample speech looped, the viewer and the WebSocket on 127.0.0.1:8765, Greta's
# ZeroMQ stream on tcp://127.0.0.1:5000. Stop it with Ctrl-C. Extra arguments go to behaved
# (e.g. --config FILE).
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh
cmake --preset release >/dev/null
cmake --build --preset release --parallel "$(nproc)"

echo
echo "behaved is starting. Watch the frames:"
echo "  the viewer:   open http://127.0.0.1:8765/ in a browser"
echo "  a WebSocket:  ws://127.0.0.1:8765/v1/frames   (JSON hello, then one frame per 1/30 s)"
echo "  health:       curl http://127.0.0.1:8765/healthz ; metrics: curl http://127.0.0.1:8765/metrics"
echo "  Greta:        the OpenFace2 Output Stream Reader on tcp://127.0.0.1:5000"
echo
exec build/bin/behaved "$@"
