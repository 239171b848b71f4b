#!/usr/bin/env bash
# Every benchmark, as `make bench` runs them (numbers go to docs/performance.md):
#   1. seeded `ecu` weights → fp32, bf16 and int8 model files (dt-quant, 8 calibration frames);
#   2. the PyTorch reference on the same weights, rig and input, same threads, OpenBLAS
#      (tools/bench_peer.py; OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE unset for the peer alone);
#   3. dt-bench on each model file with the peer's JSON (ratios printed in the same run);
#   4. the Google Benchmark micro benchmarks of the kernels (dt-bench-micro).
#   tools/bench.sh [BUILD_DIR]     PRESET=ecu THREADS=2 FRAMES=3 OUT=BUILD_DIR/bench
set -euo pipefail
build=${1:-build}
preset=${PRESET:-ecu}
threads=${THREADS:-2}
frames=${FRAMES:-3}
out=${OUT:-$build/bench}
rig=firmware/rigs/nuscenes6.json
py=/usr/bin/python3
mkdir -p "$out"
echo "bench: preset $preset, $threads thread(s), $frames frame(s), results in $out"
echo "bench: libblas.so.3 -> $(readlink -f /usr/lib/x86_64-linux-gnu/libblas.so.3 2>/dev/null || echo '?')"
if [ ! -f "$out/$preset.safetensors" ]; then
  "$build/bin/dt-init" --preset "$preset" --seed 1 --weights "$out/$preset.safetensors" \
    --inputs "$out/${preset}_in.safetensors" --rig "$rig" --frame-seed 1
fi
for p in fp32 bf16 int8; do
  [ -f "$out/${preset}_$p.dtm" ] ||
    "$build/bin/dt-quant" --precision "$p" --calib 8 --threads "$threads" "$out/$preset.safetensors" -o "$out/${preset}_$p.dtm"
done
ls -l "$out"/*.dtm | awk '{print "bench: " $5 " bytes " $9}'
echo "bench: PyTorch reference peer"
env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE "$py" tools/bench_peer.py --weights "$out/$preset.safetensors" \
  --rig "$rig" --inputs "$out/${preset}_in.safetensors" --threads "$threads" --repeat "$frames" --json "$out/peer.json"
for p in fp32 bf16 int8; do
  echo
  "$build/bin/dt-bench" --model "$out/${preset}_$p.dtm" --rig "$rig" --threads "$threads" --frames "$frames" \
    --peer-json "$out/peer.json" --json "$out/bench_$p.json"
done
echo
"$build/bin/dt-bench-micro" --benchmark_min_time=0.2 --benchmark_out="$out/micro.json" --benchmark_out_format=json
echo "bench: done; JSON in $out/"
