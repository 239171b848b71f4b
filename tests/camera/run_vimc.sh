#!/usr/bin/env bash
# `make test-vimc`: the project's libcamera source against Debian's libcamera 0.0.3 and the
# kernel's vimc pipeline, in Debian's kernel under qemu-system-x86_64. vimc is built out
# of tree (tools/vivid/build_vimc.sh); the guest (tests/camera/guest_vimc.sh) runs
# drivetok with camera 0 on libcamera and prints "DTVIMC: RESULT PASS|FAIL".
#   tests/camera/run_vimc.sh [BUILD_DIR]
set -uo pipefail
build=${1:-build}
vm="$build/vm"
mkdir -p "$vm"
[ -x "$build/bin/drivetok" ] || { echo "vimc: $build/bin/drivetok is not built"; exit 1; }
# grep reads all of ldd's output: with -q it may exit first, ldd then dies of SIGPIPE and pipefail
# fails the pipeline although libcamera is there (seen once in a full suite run).
ldd "$build/bin/drivetok" | grep libcamera > /dev/null ||
  { echo "vimc: drivetok was built without libcamera (install libcamera-dev and rebuild)"; exit 1; }
kdir=$(tools/vivid/vm_kernel.sh "$build") || { echo "vimc: no kernel"; exit 1; }
abi=$(basename "$kdir"); abi=${abi#linux-}
vimc=$(tools/vivid/build_vimc.sh "$build" "$abi") || { echo "vimc: could not build vimc.ko for $abi"; exit 1; }
if [ ! -f "$vm/tiny.dtm" ] || [ "$build/bin/dt-quant" -nt "$vm/tiny.dtm" ]; then  # remade after a format change
  "$build/bin/dt-init" --preset tiny --seed 3 -o "$vm/tiny.safetensors" > /dev/null &&
    "$build/bin/dt-quant" --precision fp32 "$vm/tiny.safetensors" -o "$vm/tiny.dtm" > /dev/null ||
    { echo "vimc: cannot make the tiny model"; exit 1; }
fi
# Where libcamera looks for its IPA modules (the real path: /lib is a link to /usr/lib on Debian, not in the VM).
lcdir=$(realpath "$(pkg-config --variable=libdir libcamera 2>/dev/null || echo /usr/lib/x86_64-linux-gnu)/libcamera")
[ -f "$lcdir/ipa_vimc.so" ] || { echo "vimc: $lcdir/ipa_vimc.so missing (Debian: libcamera-ipa)"; exit 1; }
extra=()
for f in "$lcdir"/*; do [ -x "$f" ] && extra+=(--libs-of "$f"); done
tools/vivid/make_initramfs.sh --out "$vm/vimc.cpio.gz" --kernel-dir "$kdir" --init tests/camera/guest_vimc.sh \
  --ko "$vimc" --bin "$build/bin/drivetok" "${extra[@]}" --tree "$lcdir:$lcdir" \
  --tree /usr/share/libcamera:/usr/share/libcamera \
  --file "$vm/tiny.dtm:/tiny.dtm" --file tests/vivid/rig_vivid6.json:/rig.json || exit 1
# A fresh log and a per-run nonce the guest must echo in its RESULT line: an old log (or a
# qemu that did not run) can never pass.
nonce=$(od -An -N8 -tx1 /dev/urandom | tr -d ' \n')
rm -f "$vm/vimc.log"
t0=$SECONDS
tools/vivid/run_vm.sh "$kdir/vmlinuz" "$vm/vimc.cpio.gz" "$vm/vimc.log" "${DT_VM_TIMEOUT:-240}" "dtnonce=$nonce"
vm_rc=$?
secs=$((SECONDS - t0))
[ -f "$vm/vimc.log" ] || { echo "vimc: FAIL: no VM log (qemu exit $vm_rc)"; exit 1; }
grep '^DTVIMC:' "$vm/vimc.log" | sed 's/^DTVIMC: //' | tail -n 40
[ "$vm_rc" -eq 0 ] || { echo "vimc: FAIL: qemu exited $vm_rc (VM ${secs} s, log $vm/vimc.log)"; exit 1; }
if grep -q "^DTVIMC: RESULT PASS nonce=$nonce\$" "$vm/vimc.log"; then
  echo "vimc: PASS: libcamera 0.0.3 camera (vimc Sensor B) captured by drivetok's libcamera source and tokenised with five synthetic cameras (VM ${secs} s, log $vm/vimc.log)"
  exit 0
fi
echo "vimc: FAIL: no 'RESULT PASS nonce=$nonce' from the guest of this run (VM ${secs} s, log $vm/vimc.log)"
exit 1
