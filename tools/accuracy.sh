#!/usr/bin/env bash
# `make accuracy`: task metrics (docs/accuracy.md) of the trained tiny model in fp32, bf16 and
# int8 (whole model: what dt-quant quantises), run in full mode by the C++ runtime, beside the
# PyTorch reference's fp32 row, the no-mask ablation (PyTorch) and the trivial baselines; then
# the same for the outlier-stressed model with today's int8 scheme and with --smooth.
#   tools/accuracy.sh BUILD_DIR
# WEIGHTS (default models/tiny_trained.safetensors, else BUILD/train/tiny.safetensors),
# NOMASK_WEIGHTS (models/tiny_nomask_trained.safetensors, else BUILD/train/tiny_nomask.safetensors), ACC_SCENES (40 held-out scenes),
# ACC_DATA (BUILD/train/data, made by dt-synth when missing).
# Writes BUILD/accuracy/tasks.json, BUILD/accuracy/tasks.md and the table in docs/accuracy.md.
set -euo pipefail
build=${1:-build}
out="$build/accuracy"; mkdir -p "$out"
weights=${WEIGHTS:-}
if [ -z "$weights" ]; then
  weights=models/tiny_trained.safetensors
  [ -f "$weights" ] || weights="$build/train/tiny.safetensors"
fi
[ -f "$weights" ] || { echo "accuracy: no trained weights ($weights): run 'make train' first (docs/training.md)"; exit 1; }
nomask=${NOMASK_WEIGHTS:-}
if [ -z "$nomask" ]; then
  nomask=models/tiny_nomask_trained.safetensors
  [ -f "$nomask" ] || nomask="$build/train/tiny_nomask.safetensors"
fi
scenes=${ACC_SCENES:-40}
data=${ACC_DATA:-$build/train/data}
if [ ! -d "$data/heldout" ]; then
  echo "accuracy: writing synthetic drives to $data (dt-synth)"
  mkdir -p "$(dirname "$data")"  # dt-synth makes its output directory, not the parents
  "$build/bin/dt-synth" --seed 1 --scenes 400 --frames 1 -o "$data"
fi
# The first 8 training samples (a glob, not `ls | head`: under pipefail head's early exit
# can kill ls with SIGPIPE and the script with it).
train_files=("$data"/train/*.safetensors)
calib=$(IFS=,; echo "${train_files[*]:0:8}")
q() { "$build/bin/dt-quant" --inputs "$calib" "$@" > /dev/null; }
echo "accuracy: $weights on $scenes held-out scenes of $data"
q --precision fp32 "$weights" -o "$out/fp32.dtm"
q --precision bf16 "$weights" -o "$out/bf16.dtm"
q --precision int8 "$weights" -o "$out/int8.dtm"
q --precision int8 --smooth 0.5 "$weights" -o "$out/int8_smooth.dtm"
q --precision fp32 --stress-outliers 1 "$weights" -o "$out/stressed_fp32.dtm"
q --precision int8 --stress-outliers 1 "$weights" -o "$out/stressed_int8.dtm"
q --precision int8 --stress-outliers 1 --smooth 0.5 "$weights" -o "$out/stressed_int8_smooth.dtm"
rows=(--rows "$out/pytorch.json")
/usr/bin/python3 tools/train/evaluate.py --weights "$weights" --data "$data/heldout" --scenes "$scenes" \
  --name "pytorch fp32" --out "$out/pytorch.json"
if [ -f "$nomask" ]; then
  /usr/bin/python3 tools/train/evaluate.py --weights "$nomask" --data "$data/heldout" --scenes "$scenes" --no-mask \
    --name "pytorch fp32, no mask (ablation)" --out "$out/pytorch_nomask.json"
  rows+=(--rows "$out/pytorch_nomask.json")
fi
"$build/bin/dt-accuracy" --tasks --data "$data" --scenes "$scenes" \
  --model "$out/fp32.dtm" --name "fp32" --model "$out/bf16.dtm" --name "bf16" \
  --model "$out/int8.dtm" --name "int8 (per-tensor inputs)" --model "$out/int8_smooth.dtm" --name "int8 + smoothing" \
  --model "$out/stressed_fp32.dtm" --name "stressed fp32" --model "$out/stressed_int8.dtm" --name "stressed int8 (per-tensor inputs)" \
  --model "$out/stressed_int8_smooth.dtm" --name "stressed int8 + smoothing" \
  "${rows[@]}" --json "$out/tasks.json"
/usr/bin/python3 tools/train/accuracy_report.py "$out/tasks.json" --md "$out/tasks.md" --doc docs/accuracy.md \
  --command "make accuracy (WEIGHTS=$weights, $scenes held-out scenes)"
echo "accuracy: $out/tasks.json, $out/tasks.md (also in docs/accuracy.md)"
