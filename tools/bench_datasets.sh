#!/usr/bin/env bash
# The throughput figures of docs/datasets.md "Throughput": a generated nuScenes-layout fixture
# tokenised by dt-tokenize-dataset --shard-size and by drivetok.batch (none, local:1, local:2,
# local:1 --threads 2), REPS times each, alternating; wall and CPU seconds per run, and
# drivetok.batch's own samples/s. Needs `make all python`. Not part of `make test` (minutes).
#   tools/bench_datasets.sh [BUILD_DIR] [SIZE=400x225] [SCENES=4] [SAMPLES=12] [SHARD=8] [REPS=3]
set -euo pipefail
build=$(cd "${1:-build}" && pwd); size=${2:-400x225}; scenes=${3:-4}; samples=${4:-12}; shard=${5:-8}; reps=${6:-3}
repo=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
export PYTHONPATH="$build/python:$repo/python"
"$build/bin/dt-init" --preset tiny --seed 3 -o "$work/w.safetensors" > /dev/null
"$build/bin/dt-quant" --precision fp32 "$work/w.safetensors" -o "$work/tiny.dtm" > /dev/null
"$build/bin/dt-make-nuscenes" -o "$work/nus" --scenes "$scenes" --samples "$samples" --size "$size" --threads 2
common=(--dataset "$work/nus" --model "$work/tiny.dtm")
for r in $(seq "$reps"); do
  for v in dt-tokenize-dataset none local:1 local:2 "local:1 --threads 2"; do
    rm -rf "$work/out"
    if [ "$v" = dt-tokenize-dataset ]; then cmd=("$build/bin/dt-tokenize-dataset" "${common[@]}" -o "$work/out" --shard-size "$shard")
    else read -r -a extra <<< "$v"
      cmd=(/usr/bin/python3 -m drivetok.batch "${common[@]}" --out "$work/out" --shard-size "$shard" --scheduler "${extra[@]}")
    fi
    /usr/bin/time -f "%e %U %S" -o "$work/time" "${cmd[@]}" > "$work/log" 2>&1
    read -r wall user sys < "$work/time"
    rate=$(grep -o '[0-9.]* samples/s tokenising' "$work/log" || true)
    printf '%-24s wall %6.2f s  cpu %6.2f s  %s  (load %s)\n' "$v" "$wall" "$(echo "$user + $sys" | bc)" "$rate" \
      "$(cut -d' ' -f1 /proc/loadavg)"
  done
done
