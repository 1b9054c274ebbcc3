#!/bin/sh
# `behave` links no LibTorch (tools/commands.hpp): no libtorch*/libc10* among its needed
# libraries, while behave-torch, which it executes for the network commands, has them (so that
# this check can fail).
# Usage: behave_links.sh BEHAVE BEHAVE_TORCH
set -eu
behave=$1 torch=$2
needed() { readelf -d "$1" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p'; }
in_front=$(needed "$behave" | grep -cE '^lib(torch|c10)' || true)
in_torch=$(needed "$torch" | grep -cE '^lib(torch|c10)' || true)
echo "LibTorch libraries needed: behave $in_front, behave-torch $in_torch"
if [ "$in_torch" -eq 0 ]; then echo "behave-torch needs no LibTorch: the check is stale"; exit 1; fi
if [ "$in_front" -ne 0 ]; then needed "$behave" | grep -E '^lib(torch|c10)'; echo "behave needs LibTorch"; exit 1; fi
