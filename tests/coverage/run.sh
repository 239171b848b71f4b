#!/usr/bin/env bash
# `make coverage`: line and branch coverage of runtime/ and host/ (gcov from Debian's g++,
# reported by gcovr, Debian package gcovr) for the suite's checks that exercise them.
# Builds an instrumented copy of everything into BUILD/coverage (-O0 --coverage: a full
# build, several minutes on 2 cores), runs the unit tests (every kernel set of this machine
# and the scalar set), the golden runs against PyTorch (tokenize, full, a dropped camera, 2 encoder layers,
# the ecu encoder, the timm checkpoint's learned-position encoder), dt-op against mmcv semantics and the tool and camera checks, then prints
# the per-file table and writes BUILD/coverage/html/index.html, BUILD/coverage/lines.txt and branches.txt,
# and the list of uncovered runtime/ branches, docs/coverage_uncovered.md (tests/coverage/uncovered.py).
#   tests/coverage/run.sh [BUILD_DIR]
set -uo pipefail
build=${1:-build}
cov="$build/coverage"
py=/usr/bin/python3
command -v gcovr > /dev/null || { echo "coverage: gcovr missing (Debian: apt-get install gcovr)"; exit 1; }
# Instrumented build: the flags come in through the environment (the Makefile appends its own).
CXXFLAGS="--coverage" LDFLAGS="--coverage" make --no-print-directory -j"${JOBS:-2}" BUILD="$cov" OPT=-O0 \
  "$cov/test/dt-unit-tests" "$cov/bin/dt-init" "$cov/bin/dt-quant" "$cov/bin/dt-run" "$cov/bin/dt-vis" \
  "$cov/bin/dt-op" "$cov/bin/drivetok" "$cov/bin/dt-inspect" "$cov/bin/dt-accuracy" > "$cov.build.log" 2>&1 ||
  { echo "coverage: the instrumented build failed (see $cov.build.log)"; exit 1; }
find "$cov/obj" -name '*.gcda' -delete
fail=0
run() { echo "coverage: $*"; "$@" > "$cov.run.log" 2>&1 || { echo "coverage: FAIL: $* (see $cov.run.log)"; fail=1; }; }
run "$cov/test/dt-unit-tests"
run tests/golden/run_golden.sh "$cov" tiny 7
run tests/golden/run_golden_full.sh "$cov" tiny 7
run tests/golden/run_golden_dropped.sh "$cov" tiny 7 0x3b
run tests/golden/run_golden_custom.sh "$cov" tiny 7 enc_layers=2
run tests/golden/run_golden_custom.sh "$cov" ecu 7 enc_layers=1 bev_h=64 bev_w=64 tok_patch=2
# The learned-position (timm) encoder and the checkpoint name maps: the one golden of vit_kind 1.
run "$py" tests/checkpoints/test_checkpoint_maps.py "$cov"
run "$py" tests/ops/test_dt_op.py --dt-op "$cov/bin/dt-op"
run "$py" tests/cli/check_vis_png.py "$cov" ecu firmware/rigs/nuscenes6.json
# The scalar set on the whole model too (the unit tests force every set on the kernels).
w=$(mktemp -d); trap 'rm -rf "$w"' EXIT
"$cov/bin/dt-init" --preset tiny --seed 3 -o "$w/w.safetensors" --inputs-out "$w/in.safetensors" > /dev/null &&
  "$cov/bin/dt-quant" --precision int8 --calib 1 "$w/w.safetensors" -o "$w/i8.dtm" > /dev/null &&
  run "$cov/bin/dt-run" --model "$w/i8.dtm" --inputs "$w/in.safetensors" --kernels scalar -o "$w/o.safetensors"
[ $fail -eq 0 ] || echo "coverage: some runs failed: the figures below cover what ran"
mkdir -p "$cov/html"
g=(gcovr --root . --object-directory "$cov/obj" --filter 'runtime/' --filter 'host/' --exclude-unreachable-branches
   --exclude-throw-branches)
"${g[@]}" --html-details "$cov/html/index.html" --print-summary > "$cov/gcovr.out" 2>&1 || { cat "$cov/gcovr.out"; exit 1; }
"${g[@]}" --txt "$cov/lines.txt" && "${g[@]}" -b --txt "$cov/branches.txt" || exit 1
# Every uncovered runtime/ branch, grouped by function (docs/coverage_uncovered.md; the
# reasons are in docs/testing.md §7), and the runtime/-only totals the acceptance is about.
"${g[@]}" --json "$cov/coverage.json" && "$py" tests/coverage/uncovered.py "$cov/coverage.json" \
  docs/coverage_uncovered.md --note "Run of $(date -u +%Y-%m-%d) at commit $(git rev-parse --short HEAD 2>/dev/null)." || exit 1
gcovr --root . --object-directory "$cov/obj" --filter runtime/ --exclude-unreachable-branches --exclude-throw-branches \
  --print-summary --txt "$cov/runtime_lines.txt" > "$cov/gcovr_runtime.out" 2>&1 || { cat "$cov/gcovr_runtime.out"; exit 1; }
echo "coverage: per file, lines ($cov/lines.txt):"; sed 's/^/  /' "$cov/lines.txt"
echo "coverage: per file, branches ($cov/branches.txt):"; sed 's/^/  /' "$cov/branches.txt"
echo "coverage: runtime/ and host/:"; tail -n 3 "$cov/gcovr.out"
echo "coverage: runtime/ alone:"; tail -n 3 "$cov/gcovr_runtime.out"
echo "coverage: HTML report $cov/html/index.html"
exit $fail
