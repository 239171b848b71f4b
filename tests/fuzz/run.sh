#!/usr/bin/env bash
# Runs every libFuzzer target (build/fuzz/test/fuzz-*, from tests/fuzz/*_fuzz.cc) from seed
# corpora made of valid files, and fails on any crash, leak or hang.
#   tests/fuzz/run.sh FUZZ_BUILD_DIR [SECONDS] [HOST_BUILD_DIR]
# SECONDS (default 240) is the TOTAL wall-clock budget: targets run FUZZ_JOBS at a time (default:
# the number of cores), and the budget is split evenly across the targets found (SECONDS ×
# FUZZ_JOBS / targets each, at least 1 s), so adding a target does not lengthen CI
# (`make fuzz FUZZ_SECONDS=N`). Each libFuzzer process is single-threaded.
# Environment:
#   FUZZ_RUNS=N             each target also stops after N executions
#   FUZZ_PER_TARGET=1       SECONDS is per target instead (make fuzz-long: FUZZ_LONG_SECONDS)
#   FUZZ_JOBS=J             targets run at the same time (default: nproc)
#   FUZZ_TARGETS="a b"      only these targets (names as in tests/fuzz/NAME_fuzz.cc); the
#                           summary then holds only their rows
#   FUZZ_SUMMARY=FILE       where the per-target figures go as JSON (default FUZZ_BUILD_DIR/summary.json):
#                           executions, seconds, cov and ft (libFuzzer's final coverage and
#                           feature counts), crashes (artifacts written), exit status
set -u
fb=${1:-build/fuzz}; secs=${2:-240}; hb=${3:-build}
corpus="$fb/corpus"; summary=${FUZZ_SUMMARY:-$fb/summary.json}
targets=()
for t in tests/fuzz/*_fuzz.cc; do
  t=$(basename "$t" _fuzz.cc)
  [ -n "${FUZZ_TARGETS:-}" ] && [[ " $FUZZ_TARGETS " != *" $t "* ]] && continue
  targets+=("$t"); mkdir -p "$corpus/$t"
done
[ ${#targets[@]} -gt 0 ] || { echo "fuzz: no target matches FUZZ_TARGETS='${FUZZ_TARGETS:-}'"; exit 1; }
mkdir -p "$fb/artifacts"
"$hb/test/dt-fuzz-seeds" "$corpus" || { echo "fuzz: cannot make seeds"; exit 1; }
[ -d "$corpus/rig" ] && cp firmware/rigs/*.json "$corpus/rig/"  # the rig target's seeds, when it runs
n=${#targets[@]}
jobs=${FUZZ_JOBS:-$(nproc)}; [ "$jobs" -ge 1 ] 2>/dev/null || jobs=1; [ "$jobs" -gt "$n" ] && jobs=$n
if [ "${FUZZ_PER_TARGET:-}" = 1 ]; then per=$secs; else per=$((secs * jobs / n)); [ $per -lt 1 ] && per=1; fi
how="total $secs s split evenly, $jobs at a time"; [ "${FUZZ_PER_TARGET:-}" = 1 ] && how="per target, $jobs at a time"
echo "fuzz: $n targets, ${per} s each ($how)${FUZZ_RUNS:+, at most $FUZZ_RUNS executions each}"

fuzz_one() {  # TARGET: one libFuzzer run; its summary row goes to $fb/TARGET.row, its verdict to $fb/TARGET.verdict
  local t=$1 log="$fb/$1.log" runs=() t0 rc ms took execs cov ft crashes
  [ -n "${FUZZ_RUNS:-}" ] && runs=(-runs="$FUZZ_RUNS")
  rm -f "$fb/artifacts/$t-"*
  t0=$(date +%s%N)
  "$fb/test/fuzz-$t" "$corpus/$t" "${runs[@]}" -max_total_time="$per" -timeout=10 -rss_limit_mb=2048 \
    -max_len=262144 -print_final_stats=1 -artifact_prefix="$fb/artifacts/$t-" > "$log" 2>&1
  rc=$?
  ms=$(( ($(date +%s%N) - t0) / 1000000 )); took=$(printf '%d.%01d' $((ms / 1000)) $((ms % 1000 / 100)))
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$')
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -n 1 | grep -o '[0-9]*$')
  ft=$(grep -o 'ft: [0-9]*' "$log" | tail -n 1 | grep -o '[0-9]*$')
  crashes=$(ls "$fb/artifacts/$t-"* 2>/dev/null | wc -l)
  echo "{\"target\": \"$t\", \"executions\": ${execs:-0}, \"seconds\": $took, \"cov\": ${cov:-0}, \"ft\": ${ft:-0}, \"crashes\": $crashes, \"exit\": $rc}" > "$fb/$t.row"
  if [ $rc -eq 0 ]; then echo "PASS  fuzz-$t: ${execs:-?} executions in $took s, cov ${cov:-?} ft ${ft:-?}, no crash, leak or hang"
  else echo "FAIL  fuzz-$t (exit $rc)"; grep -E 'ERROR|SUMMARY|Test unit written' "$log" | head -5; fi > "$fb/$t.verdict"
}

for t in "${targets[@]}"; do
  while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n; done
  rm -f "$fb/$t.row" "$fb/$t.verdict"
  fuzz_one "$t" &
done
wait
failed=0; passed=0; rows=()
for t in "${targets[@]}"; do  # in the targets' order, whatever order they finished in
  if [ -s "$fb/$t.verdict" ]; then cat "$fb/$t.verdict"; else echo "FAIL  fuzz-$t (no verdict: the runner died)" ; fi
  if grep -q '^PASS' "$fb/$t.verdict" 2>/dev/null; then passed=$((passed + 1)); else failed=$((failed + 1)); fi
  rows+=("$(cat "$fb/$t.row" 2>/dev/null || echo "{\"target\": \"$t\", \"exit\": -1}")")
done
{ echo "{\"per_target_seconds\": $per, \"runs_limit\": ${FUZZ_RUNS:-null}, \"targets\": ["
  for i in "${!rows[@]}"; do echo "  ${rows[$i]}$([ $((i + 1)) -lt ${#rows[@]} ] && echo ,)"; done
  echo "]}"; } > "$summary"
echo "fuzz: $passed passed, $failed failed (figures in $summary)"
[ $failed -eq 0 ]
