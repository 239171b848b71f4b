#!/usr/bin/env bash
# Runs every libFuzzer target for FUZZ_SECONDS each (default 60) from seed corpora made of
# valid files, and prints the executions each reached. Fails on any crash, leak or hang.
#   tests/fuzz/run.sh FUZZ_BUILD_DIR [SECONDS] [HOST_BUILD_DIR]
# With FUZZ_RUNS=N in the environment each target stops after N executions instead
# (SECONDS then only bounds it).
set -u
fb=${1:-build/fuzz}; secs=${2:-60}; hb=${3:-build}
corpus="$fb/corpus"
mkdir -p "$corpus"/{model_file,safetensors,rig,token_file,kernel_op} "$fb/artifacts"
"$hb/test/dt-fuzz-seeds" "$corpus" || { echo "fuzz: cannot make seeds"; exit 1; }
cp firmware/rigs/*.json "$corpus/rig/"
failed=0; passed=0
for t in model_file safetensors rig token_file kernel_op; do
  log="$fb/$t.log"
  runs=(); [ -n "${FUZZ_RUNS:-}" ] && runs=(-runs="$FUZZ_RUNS")
  "$fb/test/fuzz-$t" "$corpus/$t" "${runs[@]}" -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 \
    -max_len=262144 -print_final_stats=1 -artifact_prefix="$fb/artifacts/$t-" > "$log" 2>&1
  rc=$?
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$')
  if [ $rc -eq 0 ]; then passed=$((passed + 1)); echo "PASS  fuzz-$t: ${execs:-?} executions (limit ${FUZZ_RUNS:-none} runs, ${secs} s), no crash, leak or hang"
  else failed=$((failed + 1)); echo "FAIL  fuzz-$t (exit $rc)"; grep -E 'ERROR|SUMMARY|Test unit written' "$log" | head -5; fi
done
echo "fuzz: $passed passed, $failed failed"
[ $failed -eq 0 ]
