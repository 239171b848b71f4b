#!/usr/bin/env bash
# `make train` / `make train-nomask`: synthetic training data (once), seeded initial weights,
# then tools/train/train.py. Outputs in BUILD/train: NAME.safetensors and NAME.log.jsonl with
# NAME = tiny or tiny_nomask (docs/training.md).
#   tools/train/run_train.sh BUILD_DIR mask|nomask
# Environment: TRAIN_STEPS (1000), TRAIN_SCENES (400 drives), TRAIN_THREADS (2), TRAIN_LR (1e-3),
# TRAIN_SEED (0), TRAIN_INIT (start weights; default the seeded tiny initialisation: set it to a
# trained file to continue training it on a new schedule), TRAIN_EMA (0: off; a decay such as
# 0.998 writes the moving average of the weights), TRAIN_EXTRA (0; N more training drives,
# seeds TRAIN_SCENES+1 … TRAIN_SCENES+N, train split only, added to the TRAIN_SCENES drives' train split; the
# held-out split stays the one of the first TRAIN_SCENES drives).
set -euo pipefail
build=${1:-build}; mode=${2:-mask}
steps=${TRAIN_STEPS:-1000}; scenes=${TRAIN_SCENES:-400}; threads=${TRAIN_THREADS:-2}
lr=${TRAIN_LR:-1e-3}; seed=${TRAIN_SEED:-0}; ema=${TRAIN_EMA:-0}; extra=${TRAIN_EXTRA:-0}
out="$build/train"; data="$out/data"
mkdir -p "$out"
if [ ! -f "$data/.complete_$scenes" ]; then
  echo "train: writing $scenes synthetic drives to $data (dt-synth)"
  rm -rf "$data"
  "$build/bin/dt-synth" --seed 1 --scenes "$scenes" --frames 1 -o "$data" --threads "$threads"
  touch "$data/.complete_$scenes"
fi
if [ "$extra" != 0 ]; then  # one directory whose train/ links both sets of drives
  more="$out/data_extra_$extra"
  if [ ! -f "$more/.complete" ]; then
    rm -rf "$more"; mkdir -p "$more"
    "$build/bin/dt-synth" --seed $((scenes + 1)) --scenes "$extra" --frames 1 --split train -o "$more" --threads "$threads"
    touch "$more/.complete"
  fi
  mix="$out/data_mix_$extra"; rm -rf "$mix"; mkdir -p "$mix/train"
  ln -s "$(readlink -f "$data/heldout")" "$mix/heldout"
  for f in "$data"/train/* "$more"/train/*; do ln -s "$(readlink -f "$f")" "$mix/train/"; done
  data=$mix
fi
init=${TRAIN_INIT:-$out/init_tiny.safetensors}
if [ -z "${TRAIN_INIT:-}" ] && [ ! -f "$init" ]; then "$build/bin/dt-init" --preset tiny --seed 1 -o "$init"; fi
[ -f "$init" ] || { echo "train: no start weights $init" >&2; exit 1; }
name=tiny; flags=()
if [ "$mode" = nomask ]; then name=tiny_nomask; flags=(--no-mask); fi
echo "train: $name from $init, $steps steps, lr $lr, seed $seed, EMA $ema, $threads thread(s); log $out/$name.log.jsonl"
/usr/bin/python3 tools/train/train.py --init "$init" --data "$data" --out "$out/$name.safetensors" \
  --steps "$steps" --lr "$lr" --seed "$seed" --eval-every $((steps / 4)) --eval-scenes 16 \
  --log "$out/$name.log.jsonl" --threads "$threads" --ema "$ema" "${flags[@]}"
echo "train: weights $out/$name.safetensors (dt-quant reads them; make accuracy evaluates them)"
