#!/bin/sh
# behaved links neither the trainer nor the evaluation code (design.md "Module map"): none of
# their symbols is in the daemon's binary, while the command-line tool, which links them, has
# them all (so that this check can fail).
# Usage: daemon_links.sh BEHAVED BEHAVE
set -eu
behaved=$1 behave=$2
# One defined symbol of each library that behaved must not contain.
patterns='behave::core::load_corpus(
behave::core::train(
behave::core::StepRunner::
behave::core::FgdEncoder::
behave::core::metrics::ccc('
status=0
echo "$patterns" | while IFS= read -r p; do
  in_tool=$(nm -C --defined-only "$behave" | grep -cF "$p" || true)
  in_daemon=$(nm -C --defined-only "$behaved" | grep -cF "$p" || true)
  echo "$p  behave: $in_tool  behaved: $in_daemon"
  if [ "$in_tool" -eq 0 ]; then echo "  not found in behave: the check is stale"; exit 1; fi
  if [ "$in_daemon" -ne 0 ]; then echo "  behaved contains it"; exit 1; fi
done || status=1
exit $status
