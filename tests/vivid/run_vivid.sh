#!/usr/bin/env bash
# `make test-vivid`: the project's V4L2 capture against the kernel's vivid driver, six
# instances, in Debian's kernel booted under qemu-system-x86_64 (no KVM needed). The
# guest (tests/vivid/guest_vivid.sh) runs drivetok and dt-test-loop-alloc on the six
# /dev/video nodes and prints "DTVIVID: RESULT PASS|FAIL"; this script builds the image,
# boots it, checks that line and the formats and APIs the run used.
#   tests/vivid/run_vivid.sh [BUILD_DIR]
set -uo pipefail
build=${1:-build}
vm="$build/vm"
mkdir -p "$vm"
for p in bin/drivetok test/dt-test-loop-alloc bin/dt-init bin/dt-quant; do
  [ -x "$build/$p" ] || { echo "vivid: $build/$p is not built"; exit 1; }
done
kdir=$(tools/vivid/vm_kernel.sh "$build") || { echo "vivid: no kernel"; exit 1; }
if [ ! -f "$vm/tiny.dtm" ] || [ "$build/bin/dt-quant" -nt "$vm/tiny.dtm" ]; then  # remade after a format change
  "$build/bin/dt-init" --preset tiny --seed 3 -o "$vm/tiny.safetensors" > /dev/null &&
    "$build/bin/dt-quant" --precision fp32 "$vm/tiny.safetensors" -o "$vm/tiny.dtm" > /dev/null ||
    { echo "vivid: cannot make the tiny model"; exit 1; }
fi
tools/vivid/make_initramfs.sh --out "$vm/vivid.cpio.gz" --kernel-dir "$kdir" --init tests/vivid/guest_vivid.sh \
  --module vivid --bin "$build/bin/drivetok" --bin "$build/test/dt-test-loop-alloc" --bin "$(command -v v4l2-ctl)" \
  --file "$vm/tiny.dtm:/tiny.dtm" --file tests/vivid/rig_vivid6.json:/rig.json || exit 1
# A fresh log and a per-run nonce the guest must echo in its RESULT line: an old log (or a
# qemu that did not run) can never pass.
nonce=$(od -An -N8 -tx1 /dev/urandom | tr -d ' \n')
rm -f "$vm/vivid.log"
t0=$SECONDS
tools/vivid/run_vm.sh "$kdir/vmlinuz" "$vm/vivid.cpio.gz" "$vm/vivid.log" "${DT_VM_TIMEOUT:-300}" "dtnonce=$nonce"
vm_rc=$?
secs=$((SECONDS - t0))
[ -f "$vm/vivid.log" ] || { echo "vivid: FAIL: no VM log (qemu exit $vm_rc)"; exit 1; }
grep '^DTVIVID:' "$vm/vivid.log" | grep -vE 'run[0-9]: drivetok:   ->' | sed 's/^DTVIVID: //' | tail -n 80

fail=0
need() {  # need PATTERN WHAT
  grep -qE "$1" "$vm/vivid.log" || { echo "vivid: FAIL: $2"; fail=1; }
}
[ "$vm_rc" -eq 0 ] || { echo "vivid: FAIL: qemu exited $vm_rc"; fail=1; }
need "^DTVIVID: RESULT PASS nonce=$nonce\$" "the guest's checks of this run (see above; nonce $nonce)"
need 'run1: drivetok: camera 0 .*YUYV .*single-planar' "camera 0: YUYV on the single-planar API"
need 'run1: drivetok: camera 1 .*NV12 .*single-planar' "camera 1: NV12 on the single-planar API"
need 'run1: drivetok: camera 2 .*NM12 .*2 memory planes.*multi-planar' "camera 2: NV12M (two planes) on the multi-planar API"
need 'run1: drivetok: camera 3 .*UYVY' "camera 3: UYVY"
need 'run1: drivetok: camera 4 .*YUYV .*multi-planar' "camera 4: YUYV on the multi-planar API"
need 'run1: drivetok: camera 5 .*RGB3' "camera 5: RGB24"
need 'run2: loop-alloc: .*after start-up: 0' "no heap calls in the loop on the real driver"
if [ $fail -eq 0 ]; then
  echo "vivid: PASS: six vivid streams (YUYV, NV12, NV12M multi-planar, UYVY, YUYV multi-planar, RGB24) captured," \
       "tokenised, a stalled camera dropped at the deadline, SIGTERM clean (VM ${secs} s, log $vm/vivid.log)"
else
  echo "vivid: FAIL (VM ${secs} s, log $vm/vivid.log)"
fi
exit $fail
