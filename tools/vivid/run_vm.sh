#!/usr/bin/env bash
# Boots a kernel and an initramfs under qemu-system-x86_64 with the console on the
# serial port, copies the console to LOG, and powers off when /init does (or after
# TIMEOUT seconds). Software emulation (TCG) by default, as in CI; DT_VM_ACCEL=kvm to
# use KVM where /dev/kvm is usable.
#   tools/vivid/run_vm.sh VMLINUZ INITRD LOG [TIMEOUT_S] [EXTRA KERNEL ARGS...]
set -uo pipefail
kernel=$1 initrd=$2 log=$3 timeout_s=${4:-240}
shift 4 2>/dev/null || shift $#
accel=${DT_VM_ACCEL:-tcg}
cpu=${DT_VM_CPU:-qemu64}  # TCG's "max" (AVX2) measured far slower here: the guest did not finish in 300 s
command -v qemu-system-x86_64 > /dev/null || { echo "run_vm: qemu-system-x86_64 missing (Debian: qemu-system-x86)" >&2; exit 1; }
timeout --foreground -k 5 "$timeout_s" qemu-system-x86_64 -accel "$accel" -cpu "$cpu" -m 1024 -smp 2 -nographic -no-reboot \
  -kernel "$kernel" -initrd "$initrd" -append "console=ttyS0 quiet panic=-1 $*" < /dev/null 2>&1 | tr -d '\r' > "$log"
rc=${PIPESTATUS[0]}
[ "$rc" -eq 124 ] && echo "run_vm: the VM did not power off within ${timeout_s} s" >> "$log"
exit "$rc"
