#!/usr/bin/env bash
# `make bench`: runs every benchmark program and prints its figures. Benchmarks, not tests:
# the machine is shared and noisy, so each program reports medians and ratios measured in
# the same run; nothing here passes or fails on a time.
#   tools/bench.sh [BUILD_DIR]        (BENCH_REPS=N to change repetitions where supported)
set -euo pipefail
build=${1:-build}
reps=${BENCH_REPS:-5}

bench() {  # bench NAME COMMAND...
  local name=$1; shift
  echo "== $name: $*"
  "$@"
  echo
}

# Masked attention of the decoder (issue 3): the ecu decoder shape with the real nuscenes6
# visibility mask vs every tile treated as mixed vs dense.
bench "masked attention (ecu decoder, nuscenes6 mask)" \
  "$build/bin/dt-bench-masked-attention" --preset ecu --rig firmware/rigs/nuscenes6.json --heads 1 --reps "$reps"
