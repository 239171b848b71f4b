#!/usr/bin/env bash
# Golden test of a dropped camera: the C++ runtime run with camera_valid = MASK (dt-run in
# tokenize mode, dt-vis in full mode, both --camera-valid) against the PyTorch reference run
# with the same --camera-valid (tools/reference/drivetok_ref.py drop_cameras: the camera's
# visibility removed, the per-cell count recomputed), on the same seeded weights, rig and
# inputs. Every stage within max|a-b| <= 1e-4*max|b| + 1e-5, as the other goldens. A guard:
# the tokenize run's cross-attention and tokens must differ from an all-valid run by more
# than that bound, so the test cannot pass with the mask ignored on both sides.
#   tests/golden/run_golden_dropped.sh [BUILD_DIR] [PRESET] [SEED] [MASK]   (MASK default 0x3b: camera 2)
set -euo pipefail
build=${1:-build}; preset=${2:-tiny}; seed=${3:-7}; mask=${4:-0x3b}
rig=firmware/rigs/nuscenes6.json
py=/usr/bin/python3   # Debian's python3 has torch; the python3 first on PATH may not
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
"$build/bin/dt-init" --preset "$preset" --seed "$seed" -o "$work/w.safetensors" \
  --inputs-out "$work/in.safetensors" --rig "$rig" --frame-seed "$((seed + 100))"
"$build/bin/dt-quant" --precision fp32 "$work/w.safetensors" -o "$work/m.dtm" > /dev/null
run=("$build/bin/dt-run" --model "$work/m.dtm" --rig "$rig" --inputs "$work/in.safetensors")
"${run[@]}" --camera-valid "$mask" -o "$work/ours.safetensors"
"${run[@]}" -o "$work/all_valid.safetensors" > /dev/null
"$build/bin/dt-vis" --model "$work/m.dtm" --rig "$rig" --inputs "$work/in.safetensors" --keep-stages \
  --camera-valid "$mask" --out "$work/ours_full.safetensors"
# One reference run in full mode: its tokenizer stages are the tokenize-mode golden's too.
"$py" tools/reference/run_reference.py --mode full --camera-valid "$mask" --weights "$work/w.safetensors" \
  --rig "$rig" --inputs "$work/in.safetensors" --out "$work/ref.safetensors"
rc=0   # both comparisons run, so that a failure shows both modes
echo "== tokenize mode (dt-run --camera-valid $mask)"
"$py" tests/golden/compare_stages.py --ours "$work/ours.safetensors" --ref "$work/ref.safetensors" \
  --differ-from "$work/all_valid.safetensors" --differ-in bev.layer0.ca,scene_tokens || rc=1
echo "== full mode (dt-vis --camera-valid $mask)"
names=image_features.0,image_features.1,image_features.2,fpn.0,fpn.1,fpn.2,fpn.3,bev.layer0,scene_tokens
names=$names,decoder.token_vis,decoder.rays,decoder.view_init,decoder.cls,decoder.scene_tokens
names=$names,decoder.view_tokens,heads.occupancy,heads.rgb,heads.depth,heads.depth_affine,heads.semantics
"$py" tests/golden/compare_stages.py --ours "$work/ours_full.safetensors" --ref "$work/ref.safetensors" --require "$names" || rc=1
exit $rc
