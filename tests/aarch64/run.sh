#!/usr/bin/env bash
# The ONE aarch64 build (baseline armv8-a, kernel sets chosen at run time) under qemu-user on
# five CPU models, the cores of today's vehicle computers (docs/deployment.md):
#   cortex-a53, cortex-a72 → arm-neon     (Armv8.0: no dotprod; NXP S32G / i.MX 8, TI TDA4VM)
#   cortex-a76, neoverse-n1 → arm-dotprod (Armv8.2 + SDOT; Renesas R-Car V4H, Orin's A78AE)
#   max                     → arm-bf16    (Armv8.6: SDOT, SMMLA, BFDOT; the best set)
# On each: the set it chose (asserted), the golden tiny fp32 stage outputs against the
# PyTorch reference run on the host, the heap-call counter, and the fp32 / int8 / bf16
# outputs, which must be bit-identical across every set that shares their definition
# (fp32: all four arm sets; int8 and bf16 models: all but arm-bf16, whose BFDOT rounds the
# activations of the bf16 Linears to bf16 — the int8 model keeps a few bf16 Linears — and
# whose difference must stay below half the quantisation noise, as on x86). The unit suite (but its host-only suites) runs under max
# (every arm set is tested there against the references, forced by name); the kernel-set
# tests under cortex-a53 and cortex-a76, one per set those models choose (the golden, heap and bit-identity checks cover their
# sets on the whole model). Checks run AARCH64_JOBS (default 2) at a time,
# one per core. Full mode (decoder and heads) against the host reference under cortex-a53 and
# max, and its heap calls under max. Then the static ECU image under cortex-a53, and the examples cross-built
# against a sysroot install (tests/embed/run_examples.sh) under max.
#   tests/aarch64/run.sh AARCH64_BUILD_DIR HOST_BUILD_DIR
set -u
abuild=${1:-build/aarch64}; hbuild=${2:-build}
py=/usr/bin/python3
jobs_max=${AARCH64_JOBS:-2}
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
rig=firmware/rigs/nuscenes6.json
cpus=(max cortex-a53 cortex-a72 cortex-a76 neoverse-n1)
declare -A expect=([cortex-a53]=arm-neon [cortex-a72]=arm-neon [cortex-a76]=arm-dotprod [neoverse-n1]=arm-dotprod
                   [max]=arm-bf16)
kernel_tests='KernelTable.*:GemmSimd.*:MsdaSimd.*:KernelBranches.*:Preprocess.*:CApi.*'
q() { local cpu=$1; shift; qemu-aarch64 -cpu "$cpu" -L /usr/aarch64-linux-gnu "$@"; }
file "$abuild/bin/dt-run" | grep -q aarch64 || { echo "not an aarch64 build: $abuild"; exit 1; }
t_start=$SECONDS

# --- Host side: weights, inputs, the three model files, the PyTorch reference -------------
"$hbuild/bin/dt-init" --preset tiny --seed 7 -o "$work/w.safetensors" --inputs-out "$work/in.safetensors" \
  --rig "$rig" --frame-seed 107 > /dev/null &&
  "$hbuild/bin/dt-quant" --precision fp32 "$work/w.safetensors" -o "$work/fp32.dtm" > /dev/null &&
  "$hbuild/bin/dt-quant" --precision int8 --calib 2 --rig "$rig" "$work/w.safetensors" -o "$work/int8.dtm" > /dev/null &&
  "$hbuild/bin/dt-quant" --precision bf16 "$work/w.safetensors" -o "$work/bf16.dtm" > /dev/null &&
  "$py" tools/reference/run_reference.py --weights "$work/w.safetensors" --rig "$rig" \
    --inputs "$work/in.safetensors" --out "$work/ref.safetensors" > /dev/null &&
  "$py" tools/reference/run_reference.py --mode full --weights "$work/w.safetensors" --rig "$rig" \
    --inputs "$work/in.safetensors" --out "$work/ref_full.safetensors" > /dev/null ||
  { echo "aarch64: could not make the test models or the reference"; exit 1; }

# --- The checks, as jobs -----------------------------------------------------------------
names=(); cmds=()
add() { names+=("$1"); shift; cmds+=("$(printf '%q ' "$@")"); }

kernel_set() {  # CPU: the set auto picks (dt-run --version: "kernel sets: … (auto: NAME)") must be the expected one
  local got auto; got=$(q "$1" "$abuild/bin/dt-run" --version) || return 1
  auto=$(printf '%s\n' "$got" | sed -n 's/^kernel sets: .*(auto: \([^)]*\))$/\1/p')
  printf '%s\n' "$got" | tail -n 2; echo "auto: $auto"; [ "$auto" = "${expect[$1]}" ]
}
run_model() {  # CPU PRECISION [KERNELS]: stage outputs → $work/out.CPU.PRECISION[.KERNELS].safetensors
  local tag=$1.$2${3:+.$3}
  q "$1" "$abuild/bin/dt-run" --model "$work/$2.dtm" --rig "$rig" --inputs "$work/in.safetensors" \
    --out "$work/out.$tag.safetensors" ${3:+--kernels "$3"}
}
golden() {  # CPU: fp32 against PyTorch, plus the int8 and bf16 runs compared afterwards
  run_model "$1" fp32 && run_model "$1" int8 && run_model "$1" bf16 &&
    "$py" tests/golden/compare_stages.py --ours "$work/out.$1.fp32.safetensors" --ref "$work/ref.safetensors"
}
full_golden() {  # CPU: full mode (the decoder and the heads) against the host reference
  q "$1" "$abuild/bin/dt-vis" --model "$work/fp32.dtm" --rig "$rig" --inputs "$work/in.safetensors" --keep-stages \
    --out "$work/full.$1.safetensors" > /dev/null &&
  "$py" tests/golden/compare_stages.py --ours "$work/full.$1.safetensors" --ref "$work/ref_full.safetensors" \
    --require scene_tokens,decoder.view_tokens,heads.occupancy,heads.rgb,heads.depth,heads.depth_affine,heads.semantics
}
every_set_on_max() {  # each arm set forced by name on max, every precision
  local k p
  for k in neon dotprod i8mm; do for p in fp32 int8 bf16; do run_model max "$p" "$k" || return 1; done; done
  echo "max: fp32, int8 and bf16 on arm-neon, arm-dotprod and arm-i8mm"
}

# All but four suites that test host-side algorithms with no kernel-set or architecture
# dependence, about 6 min under qemu together (the x86 run makes them): the dropped-camera
# equivalence (three whole tiny runs of graph code), the outlier-stress quantisation study
# (a host dt-quant algorithm; the int8 kernels it runs are tested by QuantModel.*), and the
# synthetic world and its ground truth (host data generation, never on an ECU). Also left
# to the x86 run: the pooled full-mode bit-identity (three whole full-mode runs, ~1 min under
# qemu): how the decoder splits its tasks is graph code, the same on every architecture, and
# the arm kernels' full mode is checked against PyTorch below.
host_only='VisibilityBorder.DroppedCamera*:QuantOutliers.*:SyntheticTruth.*:SyntheticScene.*:ThreadPool.PooledFullModeIsBitIdentical'
# In two gtest shards (each test in exactly one): the whole suite under max was the critical
# path of this script (884 s of a 968 s run), the two halves run beside the other checks.
for shard in 0 1; do
  add "max: unit tests (all but host-only), shard $((shard + 1))/2" \
    GTEST_TOTAL_SHARDS=2 GTEST_SHARD_INDEX=$shard q max "$abuild/test/dt-unit-tests" --gtest_filter="-$host_only"
done
# The kernel-set tests once per set the other models choose: cortex-a53 for arm-neon (a72
# picks the same set), cortex-a76 for arm-dotprod (as neoverse-n1). Every model still runs the
# set check, the golden, the heap counter and the bit-identity comparison below.
for cpu in cortex-a53 cortex-a76; do
  add "$cpu: kernel-set unit tests" q "$cpu" "$abuild/test/dt-unit-tests" --gtest_filter="$kernel_tests"
done
add "max: every arm set by name" every_set_on_max
for cpu in "${cpus[@]}"; do
  add "$cpu: chooses ${expect[$cpu]}" kernel_set "$cpu"
  add "$cpu: golden tiny vs host PyTorch" golden "$cpu"
  add "$cpu: no heap calls (int8, 2 threads)" q "$cpu" "$abuild/test/dt-test-no-alloc" "$work/int8.dtm" "$rig" 2 2
done
for cpu in cortex-a53 max; do add "$cpu: golden tiny full mode vs host PyTorch" full_golden "$cpu"; done
add "max: no heap calls, full mode (int8)" q max "$abuild/test/dt-test-no-alloc-full" "$work/int8.dtm" "$rig"
add "max: no heap calls through the C API" q max "$abuild/test/dt-test-capi-no-alloc" "$work/int8.dtm" "$rig" 2 2
# dt-bench's aarch64 peak probe (SMMLA, SDOT, BFMMLA, BFDOT on max; FMLA alone on
# cortex-a53) runs to the end; its timings are the emulator's (it says so), not checked.
for cpu in max cortex-a53; do
  add "$cpu: dt-bench runs (peak probe)" q "$cpu" "$abuild/bin/dt-bench" --model "$work/int8.dtm" --rig "$rig" \
    --frames 1 --warmup 0 --threads 2
done
add "runtime symbols (nm -u)" tests/lib/check_runtime_symbols.sh "$abuild/lib/libdtrt.a"
add "per-ISA objects: no weak symbols" tests/lib/check_isa_objects.sh "$abuild"

for i in "${!names[@]}"; do
  while [ "$(jobs -rp | wc -l)" -ge "$jobs_max" ]; do wait -n; done
  ( t0=$SECONDS; rc=0; eval "${cmds[$i]}" > "$work/job$i.out" 2>&1 || rc=$?
    # times must run in this subshell, not in a pipeline's: only this one waited for the job.
    times > "$work/job$i.times"
    cpu=$(tail -n 1 "$work/job$i.times" | awk '{ split($1, u, /[ms]/); split($2, s, /[ms]/); printf "%d", u[1] * 60 + u[2] + s[1] * 60 + s[2] }')
    echo "$rc $((SECONDS - t0)) $cpu" > "$work/job$i.rc" ) &
done
wait

passed=0; failed=0; cpu_total=0
report() {  # NAME RC TIME OUTFILE
  if [ "$2" -eq 0 ]; then passed=$((passed + 1)); printf 'PASS  %-48s (%s)  %s\n' "$1" "$3" "$(tail -n 1 "$4")"
  else failed=$((failed + 1)); printf 'FAIL  %-48s (%s)\n' "$1" "$3"; tail -n 30 "$4" | sed 's/^/      /'; fi
}
for i in "${!names[@]}"; do
  read -r rc secs cpu < "$work/job$i.rc"
  cpu_total=$((cpu_total + cpu))
  report "${names[$i]}" "$rc" "${secs}s, cpu ${cpu}s" "$work/job$i.out"
done

# --- Bit-identity across kernel sets and cores --------------------------------------------
# fp32: every arm set, on every core model, gives the same bytes; the int8 and bf16 models:
# every set but arm-bf16 (BFDOT), whose difference must stay below half the quantisation noise.
identical() {  # PRECISION FILE...: all files equal to the first
  local p=$1 first=$2 f; shift 2
  for f in "$@"; do cmp -s "$first" "$f" || { echo "$p: $(basename "$f") differs from $(basename "$first")"; return 1; }; done
  echo "$p: $(($# + 1)) runs bit-identical"
}
check_same() {
  local name=$1; shift; local t0=$SECONDS
  "$@" > "$work/same.out" 2>&1; report "$name" $? "$((SECONDS - t0))s" "$work/same.out"
}
check_same "fp32 outputs identical on all sets and cores" identical fp32 "$work/out.cortex-a53.fp32.safetensors" \
  "$work"/out.{cortex-a72,cortex-a76,neoverse-n1,max}.fp32.safetensors "$work"/out.max.fp32.{neon,dotprod,i8mm}.safetensors
for p in int8 bf16; do
  check_same "$p outputs identical on the non-BFDOT sets" identical "$p" "$work/out.cortex-a53.$p.safetensors" \
    "$work"/out.{cortex-a72,cortex-a76,neoverse-n1}."$p".safetensors "$work"/out.max."$p".{neon,dotprod,i8mm}.safetensors
  check_same "$p on arm-bf16: below half the quantisation noise" "$py" tests/aarch64/compare_kernel_sets.py \
    --fp32 "$work/out.cortex-a53.fp32.safetensors" --base "$work/out.cortex-a53.$p.safetensors" \
    --other "$work/out.max.$p.safetensors" --label "$p arm-bf16 vs arm-neon"
done

# --- The ECU image: model and rig linked in, static arena; on the oldest core, from an
# empty directory so that no model file can be on disk beside it.
embedded_run() {
  file "$abuild/bin/drivetok-embedded" | grep -q 'statically linked' || { echo "not a static image"; return 1; }
  NM=aarch64-linux-gnu-nm tests/lib/check_embedded_image.sh "$abuild/bin/drivetok-embedded" || return 1
  mkdir -p "$work/empty" && cd "$work/empty" || return 1
  q cortex-a53 "$OLDPWD/$abuild/bin/drivetok-embedded" 3 out.dtt > log 2>&1; local rc=$?
  cat log; cd - > /dev/null
  [ $rc -eq 0 ] && [ "$(grep -c 'frame [0-9]* tokens' "$work/empty/log")" -eq 3 ] && [ -s "$work/empty/out.dtt" ] &&
    ! ls "$work/empty" | grep -q '\.dtm$' && echo "embedded image ran 3 frames on cortex-a53 with no model file on disk"
}
check_same "embedded firmware image (cortex-a53)" embedded_run
check_same "examples: sysroot install, C and CMake, cross" tests/embed/run_examples.sh "$abuild" "$hbuild"

echo "aarch64: $passed passed, $failed failed ($((SECONDS - t_start)) s wall, $jobs_max at a time; qemu jobs ${cpu_total} s cpu)"
[ "$failed" -eq 0 ]
