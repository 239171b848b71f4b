#!/usr/bin/env bash
# `make bench`: runs every benchmark program and prints its figures. Benchmarks, not tests:
# the machine is shared and noisy, so each program reports medians and ratios measured in
# the same run; nothing here passes or fails on a time.
#   tools/bench.sh [BUILD_DIR]        (BENCH_REPS=N to change repetitions where supported)
# The tokenizer benchmarks (issue 4; figures in docs/performance.md):
#   1. seeded `ecu` weights → fp32, bf16 and int8 model files (dt-quant, 8 calibration frames);
#   2. the PyTorch reference on the same weights, rig and input, same threads, OpenBLAS
#      (tools/bench_peer.py; OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE unset for the peer alone);
#   3. dt-bench on each model file with the peer's JSON (ratios printed in the same run);
#   4. full mode (tokenize + decoder + heads) in fp32 / bf16 / int8 (FULL=0 skips it);
#   5. the Google Benchmark micro benchmarks of the kernels (dt-bench-micro).
#   PRESET=ecu THREADS=2 OUT=BUILD_DIR/bench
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

# Camera preprocessing (issue 5): scalar vs SIMD per camera frame, nuScenes and tiny sizes.
bench "camera preprocessing (YUYV/UYVY/NV12/RGB24 -> model input)" \
  "$build/test/dt-bench-preprocess" --reps "$((reps * 3))"

# The tokenizer in fp32 / bf16 / int8 against the PyTorch reference, and its kernels.
preset=${PRESET:-ecu}
threads=${THREADS:-2}
frames=$(( reps < 3 ? reps : 3 ))
out=${OUT:-$build/bench}
rig=firmware/rigs/nuscenes6.json
mkdir -p "$out"
echo "== tokenizer: preset $preset, $threads thread(s), $frames frame(s), files in $out"
echo "libblas.so.3 -> $(readlink -f /usr/lib/x86_64-linux-gnu/libblas.so.3 2>/dev/null || echo '?')"
models() {  # models PRESET DIR CALIB: seeded weights, an input, and the fp32/bf16/int8 tokenizer models
  if [ ! -f "$2/$1.safetensors" ]; then
    "$build/bin/dt-init" --preset "$1" --seed 1 -o "$2/$1.safetensors" \
      --inputs-out "$2/${1}_in.safetensors" --rig "$rig" --frame-seed 1
  fi
  for p in fp32 bf16 int8; do
    [ -f "$2/${1}_$p.dtm" ] ||
      "$build/bin/dt-quant" --precision "$p" --calib "$3" --threads "$threads" --no-decoder "$2/$1.safetensors" \
        -o "$2/${1}_$p.dtm"
  done
}
models "$preset" "$out" 8
ls -l "$out"/*.dtm | awk '{print $5 " bytes " $9}'
# The machine is shared and its load swings (PyTorch's forward has measured 7 s and 17 s an
# hour apart): the peer runs before the first and after every dt-bench, dt-bench prints the
# ratio to the peer just before it, and the summary at the end divides by the FASTER of the
# two peers around each run (the conservative ratio). dt-bench also prints its peak probe
# (instructions per cycle and GOP/s per multiply-add instruction), a gauge of the load
# during its run, and the summary is one table with each run's roofline fraction.
peer() {  # peer N: one PyTorch run into peer_N.json
  bench "PyTorch peer $1 (eager fp32, TorchScript+oneDNN, bf16 autocast, int8 dynamic)" \
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE /usr/bin/python3 tools/bench_peer.py --weights "$out/$preset.safetensors" \
    --rig "$rig" --inputs "$out/${preset}_in.safetensors" --threads "$threads" --repeat 2 --json "$out/peer_$1.json"
}
peer 0
i=0
for p in fp32 bf16 int8; do
  bench "dt-bench $p" "$build/bin/dt-bench" --model "$out/${preset}_$p.dtm" --rig "$rig" --threads "$threads" \
    --frames "$frames" --peer-json "$out/peer_$i.json" --json "$out/bench_$p.json"
  i=$((i + 1)); peer $i
done
echo "== summary (ratio = PyTorch time / ours, PyTorch = the faster of the runs just before and after;"
echo "   roofline = GOP/s ÷ the peak probe's instruction peak of the model's precision, same run, $threads thread(s))"
/usr/bin/python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
peers = [json.load(open(f"{out}/peer_{i}.json")) for i in range(4)]
runs = ", ".join("%.2f s" % p["forward_s"] for p in peers)
print(f"  PyTorch tokenize runs (the fastest path each time): {runs}")
for name in peers[0].get("paths", {}):  # the four PyTorch paths, the median over the four peer runs
    got = [p["paths"][name] for p in peers if "error" not in p["paths"].get(name, {"error": 1})]
    if not got:
        print(f"    {name:19s} failed: {peers[0]['paths'][name].get('error', '?')}")
        continue
    med = lambda k: sorted(g[k] for g in got)[len(got) // 2]
    print(f"    {name:19s} tokenize {med('forward_s'):7.3f} s  ViT {med('vit_s'):7.3f} s  "
          f"(error vs eager fp32: {med('forward_rel_err'):.1e} / {med('vit_rel_err'):.1e})")
print(f"  {'model':5s} {'frame s (min-max)':>22s} {'GOP/s':>7s} {'roofline':>8s} {'vs PyTorch':>10s} "
      f"{'MSDA ms':>8s} {'vs PyTorch':>10s} {'int8 GEMM 1t':>13s} {'of peak':>7s} {'packed once':>11s} {'suspect':>7s}")
for i, prec in enumerate(["fp32", "bf16", "int8"]):
    b = json.load(open(f"{out}/bench_{prec}.json"))
    fwd = min(peers[i]["forward_s"], peers[i + 1]["forward_s"])
    ca = min(peers[i]["msda_ca_s"], peers[i + 1]["msda_ca_s"])
    g, f = b["int8_gemm"], b.get("frame", {})
    spread = f"{b['frame_s']:.3f} ({f.get('min_s', 0):.3f}-{f.get('max_s', 0):.3f})"
    print(f"  {prec:5s} {spread:>22s} {b['frame_gops']:7.0f} {100 * f.get('roofline', 0):7.1f}% "
          f"{fwd / b['frame_s']:9.2f}x {b['msda_ca_pass_s'] * 1e3:8.1f} {ca / b['msda_ca_pass_s']:9.1f}x "
          f"{g['gops_1t']:9.0f} GOP/s {100 * g['frac_of_vnni_peak_1t']:6.1f}% "
          f"{100 * g.get('packed', {}).get('frac_of_vnni_peak_1t', 0):10.1f}% {b.get('probe_suspect', 0):7d}")
for prec in ["fp32", "bf16", "int8"]:
    p = json.load(open(f"{out}/bench_{prec}.json"))["peak"]
    ins = ", ".join(f"{i['instruction']} {i['ipc_1t']:.2f}/{i['ipc']:.2f} IPC {i['gops_1t']:.0f}/{i['gops']:.0f} GOP/s"
                    for i in p.get("instructions", []))
    print(f"  probe during the {prec} run: clock {p.get('clock_ghz', 0):.2f} GHz; (1 thread/all) {ins}"
          + ("" if p.get("plausible", True) else f"  NOTE: {p.get('note', '')}"))
PY
# Full mode (issue 13): tokenize + decoder + heads of the same seeded weights in fp32 / bf16 /
# int8 (model files with the decoder; int8 calibrated on 2 frames), per part, and int8 and
# bf16 against fp32 in the same run. FULL=0 skips it. Files in OUT/full_*.
if [ "${FULL:-1}" != 0 ]; then
  for p in fp32 bf16 int8; do
    calib=(); [ "$p" = int8 ] && calib=(--calib 2 --rig "$rig")
    [ -f "$out/${preset}_full_$p.dtm" ] ||
      "$build/bin/dt-quant" --precision "$p" "${calib[@]}" --threads "$threads" "$out/$preset.safetensors" \
        -o "$out/${preset}_full_$p.dtm" > /dev/null
    bench "dt-bench $p, full mode" "$build/bin/dt-bench" --model "$out/${preset}_full_$p.dtm" --rig "$rig" \
      --mode full --threads "$threads" --frames "$frames" --json "$out/bench_full_$p.json"
  done
  echo "== full-mode summary ($preset, $threads thread(s); median s per part; roofline as above; speed-up = fp32 frame / frame)"
  /usr/bin/python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
runs = {p: json.load(open(f"{out}/bench_full_{p}.json")) for p in ("fp32", "bf16", "int8")}
print(f"  {'model':5s} {'frame s (min-max)':>22s} {'roofline':>8s} {'tokenize':>9s} {'decoder':>8s} {'heads':>7s} "
      f"{'speed-up':>8s} {'arena MB':>9s}")
for p, b in runs.items():
    f, parts = b["frame"], b["parts"]
    spread = f"{b['frame_s']:.3f} ({f['min_s']:.3f}-{f['max_s']:.3f})"
    print(f"  {p:5s} {spread:>22s} {100 * f.get('roofline', 0):7.1f}% {parts['tokenize']['s']:9.3f} "
          f"{parts['decoder']['s']:8.3f} {parts['heads']['s']:7.3f} {runs['fp32']['frame_s'] / b['frame_s']:7.2f}x "
          f"{b['arena_bytes'] / 1e6:9.1f}")
PY
  echo
fi
bench "kernel micro benchmarks (Google Benchmark)" "$build/bin/dt-bench-micro" --benchmark_min_time=0.2 \
  --benchmark_out="$out/micro.json" --benchmark_out_format=json

# The paper preset (issue 10): DriveTok-B's sizes (DINOv3 ViT-B/16, 6 BEV layers, 32×32×768
# tokens) in fp32 / bf16 / int8 tokenize mode and the fp32 full mode, next to the paper's
# A800 figures (appendix A.4). Slow (about 15 min here, most of it making and converting
# 0.8 GB of weights); PAPER=0 skips it. Files in OUT/paper.
if [ "${PAPER:-1}" != 0 ]; then
  pout=$out/paper
  mkdir -p "$pout"
  echo "== paper preset: $threads thread(s) tokenize, 1 thread full mode, files in $pout"
  models paper "$pout" 4
  [ -f "$pout/paper_full.dtm" ] ||
    "$build/bin/dt-quant" --precision fp32 "$pout/paper.safetensors" -o "$pout/paper_full.dtm"
  for p in fp32 bf16 int8; do
    bench "dt-bench paper $p" "$build/bin/dt-bench" --model "$pout/paper_$p.dtm" --rig "$rig" --threads "$threads" \
      --frames 2 --json "$pout/bench_$p.json"
  done
  bench "dt-vis paper full mode (fp32)" "$build/bin/dt-vis" --model "$pout/paper_full.dtm" --rig "$rig" \
    --inputs "$pout/paper_in.safetensors" --frames 2 | tee "$pout/full.txt"
  echo "== paper preset summary (the paper: one NVIDIA A800 80GB, appendix A.4 Table)"
  /usr/bin/python3 - "$pout" <<'PY'
import json, re, sys
out = sys.argv[1]
groups = {"image backbone": ("patch_embed", "vit_block", "vit_tap"),
          "FPN": ("upsample", "maxpool", "conv", "upsample_add"),
          "BEV encoder": ("value_input", "value_proj", "query_init", "self_attn", "cross_attn", "ffn", "patchify")}
paper_ms = {"image backbone": 13.56, "FPN": 2.01, "BEV encoder": 72.39}
print(f"  {'':16s} {'A800 (paper)':>13s} " + " ".join(f"{p:>11s}" for p in ("fp32", "bf16", "int8")))
runs = {p: json.load(open(f"{out}/bench_{p}.json")) for p in ("fp32", "bf16", "int8")}
for g, kinds in groups.items():
    cells = " ".join(f"{1e3 * sum(runs[p]['stages'].get(k, {'s': 0})['s'] for k in kinds):9.0f}ms" for p in runs)
    print(f"  {g:16s} {paper_ms[g]:11.2f}ms {cells}")
print(f"  {'tokenization':16s} {87.96:11.2f}ms " + " ".join(f"{1e3 * runs[p]['frame_s']:9.0f}ms" for p in runs))
mem = " ".join(f"{(runs[p]['arena_bytes'] + runs[p]['weight_bytes']) / 1e6:9.0f}MB" for p in runs)
print(f"  {'memory':16s} {4423.73:11.0f}MB {mem}   (peak GPU memory / our arena + weights)")
full = open(f"{out}/full.txt").read()
m = re.search(r"arena (\d+) bytes.*?frame ([0-9.]+) s", full, re.S)
if m:
    print(f"  {'full mode':16s} {671.76:11.2f}ms {1e3 * float(m.group(2)):9.0f}ms (fp32, 1 thread; arena "
          f"{int(m.group(1)) / 1e6:.0f} MB; the paper's peak 8652 MB)")
PY
fi
