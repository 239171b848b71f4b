#!/usr/bin/env bash
# The whole suite, as `make test` runs it. Each entry is one named check; the last line
# is "N passed, M failed". Exits non-zero when any check fails.
#   tests/run_all.sh [BUILD_DIR]
# Checks run TEST_JOBS at a time (default: the number of cores; TEST_JOBS=1 runs them one by
# one), each with its own log, and are reported in the order they are listed. A check whose
# verdict depends on the wall clock or on a quiet machine (camera deadlines, the soak's
# schedule, VM boot timeouts, dt-bench's measured peaks) is listed with check_alone: it
# starts when every check before it has finished and nothing runs beside it.
set -u
build=${1:-build}
py=/usr/bin/python3   # Debian's python3 with torch and numpy
log=$(mktemp -d)
trap 'rm -rf "$log"' EXIT
passed=0; failed=0; skipped=0; failed_names=()
jobs_max=${TEST_JOBS:-$(nproc)}; [ "$jobs_max" -ge 1 ] 2>/dev/null || jobs_max=1
names=(); cmds=(); modes=()   # the checks in order; mode: together | alone | skip (cmds holds the reason)

check() {  # check NAME COMMAND...
  names+=("$1"); modes+=(together); shift; cmds+=("$(printf '%q ' "$@")")
}
check_alone() {  # check_alone NAME COMMAND...: runs with nothing beside it
  names+=("$1"); modes+=(alone); shift; cmds+=("$(printf '%q ' "$@")")
}
skip() {  # skip NAME WHY: counted and shown, never as passed
  names+=("$1"); modes+=(skip); cmds+=("$2")
}
# Under sanitizers (SAN=address,...) the heap-counting programs cannot run: ASan owns malloc.
no_san() {  # no_san NAME COMMAND...
  if [ -n "${SAN:-}" ]; then skip "$1" "(heap hooks cannot coexist with SAN=$SAN)"; else check "$@"; fi
}
no_san_alone() {  # no_san_alone NAME COMMAND...
  if [ -n "${SAN:-}" ]; then skip "$1" "(heap hooks cannot coexist with SAN=$SAN)"; else check_alone "$@"; fi
}
plain_only() {  # plain_only NAME COMMAND...: build checks that the plain run already makes
  if [ -n "${SAN:-}" ]; then skip "$1" "(a plain-build check; the run without SAN makes it)"; else check "$@"; fi
}
plain_only_alone() {  # plain_only_alone NAME COMMAND...
  if [ -n "${SAN:-}" ]; then skip "$1" "(a plain-build check; the run without SAN makes it)"; else check_alone "$@"; fi
}

run_one() {  # I: runs check I; its output in $log/I.out, "STATUS SECONDS" in $log/I.rc (written last)
  local t0=$SECONDS rc=0
  eval "${cmds[$1]}" > "$log/$1.out" 2>&1 < /dev/null || rc=$?
  echo "$rc $((SECONDS - t0))" > "$log/$1.rc.tmp" && mv "$log/$1.rc.tmp" "$log/$1.rc"
}
report() {  # I: prints check I's verdict; counts it
  local i=$1 name=${names[$1]} rc secs
  if [ "${modes[$i]}" = skip ]; then
    skipped=$((skipped + 1)); printf 'SKIP  %-34s %s\n' "$name" "${cmds[$i]}"; return
  fi
  read -r rc secs < "$log/$i.rc"
  if [ "$rc" -eq 0 ]; then
    passed=$((passed + 1)); printf 'PASS  %-34s (%ds)  %s\n' "$name" "$secs" "$(tail -n 1 "$log/$i.out")"
  else
    failed=$((failed + 1)); failed_names+=("$name")
    printf 'FAIL  %-34s (%ds)\n' "$name" "$secs"
    # The failing lines first (a CI log may keep only the start of a long report), then the end.
    grep -E -m 20 '\.(cc|cpp|h|py|sh):[0-9]+.*([Ff]ailure|[Ee]rror)|^\[  FAILED|^FAIL|Error|error:' "$log/$i.out" | sed 's/^/    ! /'
    sed 's/^/      /' "$log/$i.out" | tail -n 40
  fi
}
next_report=0
report_finished() {  # prints, in list order, every verdict that is ready
  while [ $next_report -lt ${#names[@]} ] &&
        { [ "${modes[$next_report]}" = skip ] || [ -f "$log/$next_report.rc" ]; }; do
    report $next_report; next_report=$((next_report + 1))
  done
}
run_checks() {
  local i
  for i in "${!names[@]}"; do
    [ "${modes[$i]}" = skip ] && continue
    if [ "${modes[$i]}" = alone ]; then wait; report_finished; run_one "$i"; report_finished; continue; fi
    while [ "$(jobs -rp | wc -l)" -ge "$jobs_max" ]; do wait -n; report_finished; done
    run_one "$i" &
  done
  wait; report_finished
}

work=$(mktemp -d); trap 'rm -rf "$log" "$work"' EXIT
"$build/bin/dt-init" --preset tiny --seed 11 -o "$work/w.safetensors" &&
  "$build/bin/dt-quant" --precision fp32 "$work/w.safetensors" -o "$work/tiny.dtm" > /dev/null ||
  { echo "could not make the tiny test model"; exit 1; }
"$build/bin/dt-quant" --precision int8 --calib 2 "$work/w.safetensors" -o "$work/tiny_i8.dtm" > /dev/null &&
  "$build/bin/dt-quant" --precision bf16 "$work/w.safetensors" -o "$work/tiny_bf16.dtm" > /dev/null ||
  { echo "could not make the tiny int8/bf16 test models"; exit 1; }

check "unit tests (gtest)"            "$build/test/dt-unit-tests"
# Two long single-threaded builds early, so that they overlap the checks that follow.
plain_only "install; C and CMake examples on it" tests/embed/run_examples.sh "$build"
plain_only "warning-clean with clang -Werror" make --no-print-directory -s CXX=clang++ BUILD="$build/clang" \
  EXTRA_WARN=-Werror "$build/clang/lib/libdtrt.a" "$build/clang/lib/libdthost.a"
check "golden tiny vs PyTorch"        tests/golden/run_golden.sh "$build" tiny 7
check "golden tiny vs PyTorch, seed 2" tests/golden/run_golden.sh "$build" tiny 2
check "golden tiny, 2 BEV encoder layers" tests/golden/run_golden_custom.sh "$build" tiny 7 enc_layers=2
check "golden ecu encoder (12 blocks), small BEV" tests/golden/run_golden_custom.sh "$build" ecu 7 enc_layers=1 \
  bev_h=64 bev_w=64 tok_patch=2
check "golden paper encoder, first 3 blocks" tests/golden/run_golden_custom.sh "$build" paper 7 vit_depth=3 \
  vit_out_idx=0,1,2 enc_layers=1 bev_h=64 bev_w=64 tok_patch=2
check "golden tiny full mode vs PyTorch" tests/golden/run_golden_full.sh "$build" tiny 7
check "golden tiny full mode, seed 3"  tests/golden/run_golden_full.sh "$build" tiny 3
check "golden tiny, camera 2 dropped (tokenize + full)" tests/golden/run_golden_dropped.sh "$build" tiny 7 0x3b
check "golden tiny full, 3D refinement" tests/golden/run_golden_full.sh "$build" tiny 5 --set occ_refine=1
check "golden ecu-shaped heads (narrow)" tests/golden/run_golden_full.sh "$build" ecu-heads 7
check "dt-op vs mmcv semantics"       "$py" tests/ops/test_dt_op.py --dt-op "$build/bin/dt-op"
check "dt-op masked_attention vs dense" "$py" tests/ops/test_masked_attention.py --dt-op "$build/bin/dt-op"
check "PyTorch reference self-test"   "$py" tools/reference/selftest.py
check "DINOv3 block vs public semantics" "$py" tests/golden/test_dinov3_block.py
check "checkpoints by name (HF, DDP, F16, timm)" "$py" tests/checkpoints/test_checkpoint_maps.py "$build"
check "PyTorch reference heads self-test" "$py" tools/reference/selftest_heads.py
no_san "no heap calls in the runtime"  "$build/test/dt-test-no-alloc" "$work/tiny.dtm" firmware/rigs/nuscenes6.json
no_san "no heap calls, int8, 2 threads" "$build/test/dt-test-no-alloc" "$work/tiny_i8.dtm" firmware/rigs/nuscenes6.json 2
no_san "no heap calls, bf16, 2 threads" "$build/test/dt-test-no-alloc" "$work/tiny_bf16.dtm" firmware/rigs/nuscenes6.json 2
no_san "no heap calls, fp32, 2 threads" "$build/test/dt-test-no-alloc" "$work/tiny.dtm" firmware/rigs/nuscenes6.json 2
check "dt-accuracy tiny int8 (cos 0.999)" "$build/bin/dt-accuracy" --ref "$work/tiny.dtm" --model "$work/tiny_i8.dtm" \
  --frames 2 --min-cosine 0.999 --min-sqnr 30 --sensitivity 3 --json "$work/acc.json"
# Below a threshold: exit status 1 exactly (a crash or a usage error is not a pass), the
# failing figure with its threshold, and the verdict.
check "dt-accuracy fails on a bad model" tests/lib/expect_exit.sh 1 '^scene_tokens: cosine 0\.[0-9]+ \(min 1\.0000\)' \
  '^FAIL$' -- "$build/bin/dt-accuracy" --ref "$work/tiny.dtm" --model "$work/tiny_i8.dtm" --frames 1 --min-cosine 0.999999
no_san "no heap calls through the C API" "$build/test/dt-test-capi-no-alloc" "$work/tiny_i8.dtm" firmware/rigs/nuscenes6.json 2
no_san "no heap calls in full mode"    "$build/test/dt-test-no-alloc-full" "$work/tiny.dtm" firmware/rigs/nuscenes6.json
no_san "no heap calls, full mode, int8" "$build/test/dt-test-no-alloc-full" "$work/tiny_i8.dtm" firmware/rigs/nuscenes6.json
check "dt-accuracy tiny int8, full mode" "$build/bin/dt-accuracy" --ref "$work/tiny.dtm" --model "$work/tiny_i8.dtm" \
  --frames 2 --mode full --min-cosine 0.999 --min-sqnr 28
check "dt-accuracy tiny bf16, full mode" "$build/bin/dt-accuracy" --ref "$work/tiny.dtm" --model "$work/tiny_bf16.dtm" \
  --frames 2 --mode full --min-cosine 0.9999 --min-sqnr 38
check "dt-cost: tiny int8 on orin (JSON)" "$build/bin/dt-cost" --model "$work/tiny_i8.dtm" --json "$work/cost.json"
check "visibility PNG (nuscenes6)"    "$py" tests/cli/check_vis_png.py "$build" ecu firmware/rigs/nuscenes6.json
check "runtime symbols (nm -u)"       tests/lib/check_runtime_symbols.sh "$build/lib/libdtrt.a"
check "runtime symbols check can fail" tests/lib/check_runtime_symbols.sh --selftest
plain_only "per-ISA objects: no weak symbols" tests/lib/check_isa_objects.sh "$build"
check "ISA object check can fail"      tests/lib/check_isa_objects.sh --selftest
check "layers: no upward include"      tests/lib/check_layers.sh
check "layer check fails on a bad include" tests/lib/check_layers.sh --selftest
check "firmware functions within 80 lines" tests/lib/check_function_length.sh 80 firmware
check "function-length check can fail"  tests/lib/check_function_length.sh --selftest
plain_only "ECU image: no exceptions, drivetok's tokens" tests/embedded/run.sh "$build"
check "embedded-image check can fail"  tests/lib/check_embedded_image.sh --selftest
check "tools: --help, --version, one vocabulary" "$py" tests/cli/test_tools.py "$build"
check_alone "dt-bench JSON: keys, spreads, roofline" "$py" tests/cli/test_bench_json.py "$build" "$work/tiny_i8.dtm" \
  "$work/tiny.dtm"
check "bad inputs give clear errors"  "$py" tests/bad_inputs/test_bad_inputs.py "$build"
check "nuScenes layout: fixture, provenance, bad samples" "$py" tests/datasets/test_nuscenes_dataset.py "$build"
check "token shards: dtypes, manifest, resume after kill" "$py" tests/datasets/test_token_shards.py "$build"
plain_only "Python package: Tokenizer, read_tokens, read_dataset" "$py" tests/python/test_package.py "$build"
plain_only "drivetok.batch on Dask: local:2, worker kill, resume" "$py" tests/python/test_batch.py "$build"
plain_only "drivetok.batch on a tcp:// Dask scheduler" "$py" tests/python/test_batch_tcp.py "$build"
check "task metrics: C++ equals numpy"  "$py" tests/metrics/test_task_metrics.py "$build"
check "task metrics end to end: C++ equals PyTorch" "$py" tests/metrics/test_task_eval.py "$build"
check "training: 10 steps lower the loss" "$py" tests/train/test_train_steps.py "$build"
no_san "soak: 100 frames, RSS, heap, bits" "$build/test/dt-soak" "$work/tiny.dtm" firmware/rigs/nuscenes6.json 100
no_san_alone "soak through drivetok: 1000 sets, faults" sh -c '"$0" --drivetok "$1" firmware/rigs/nuscenes6.json 1000 > "$2" 2>&1;
  rc=$?; grep "^soak" "$2"; exit $rc' "$build/test/dt-soak" "$work/tiny_i8.dtm" "$work/soak.log"
check "preprocessing vs OpenCV (1/255)"  "$py" tests/camera/test_preprocess_opencv.py "$build"
check_alone "drivetok cameras: faults, sinks" "$py" tests/camera/test_drivetok.py "$build"
check_alone "hostile streams: recordings, ring, sinks" "$py" tests/camera/test_stream_faults.py "$build"
plain_only_alone "V4L2: six vivid streams in a VM" tests/vivid/run_vivid.sh "$build"
plain_only_alone "libcamera: vimc in a VM"        tests/camera/run_vimc.sh "$build"

run_checks
echo
[ $failed -gt 0 ] && echo "failed: ${failed_names[*]}"
echo "$passed passed, $failed failed, $skipped skipped"
[ $failed -eq 0 ]
