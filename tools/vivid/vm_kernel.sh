#!/usr/bin/env bash
# Debian's own kernel, for booting camera tests under qemu-system-x86_64: fetches
# linux-image-<ABI>-amd64 with `apt-get download`, unpacks it with `dpkg -x` and runs
# depmod, into BUILD/vm/linux-<ABI>/ (cached). Prints that directory, which holds
# vmlinuz and lib/modules/<ABI>/ (plain .ko files, modules.dep).
#   tools/vivid/vm_kernel.sh [BUILD_DIR]
# The ABI is that of the installed linux-headers-6.1.0-*-amd64 (so that modules built
# out of tree against them, like vimc, load), else linux-image-amd64's; DT_VM_KERNEL=ABI
# overrides.
set -euo pipefail
build=${1:-build}
ver=${DT_VM_KERNEL:-}
if [ -z "$ver" ]; then
  ver=$(dpkg-query -W -f='${Package} ${Status}\n' 'linux-headers-6.1.0-*-amd64' 2>/dev/null |
        sed -n 's/^linux-headers-\(6\.1\.0-[0-9]*-amd64\) install ok installed$/\1/p' | sort -V | tail -n 1 || true)
fi
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
image_abi() {
  apt-cache depends linux-image-amd64 2>/dev/null |
    sed -n 's/.*Depends: linux-image-\(6\.1\.0-[0-9]*-amd64\).*/\1/p' | head -n 1 || true
}
if [ -z "$ver" ]; then
  ver=$(image_abi)
  if [ -z "$ver" ]; then  # a fresh machine without package lists
    $SUDO apt-get update -q >&2 || true
    ver=$(image_abi)
  fi
fi
[ -n "$ver" ] || { echo "vm_kernel: cannot tell which linux-image-6.1.0-*-amd64 to use (apt-get update?)" >&2; exit 1; }
dir="$build/vm/linux-$ver"
if [ ! -f "$dir/vmlinuz" ] || [ ! -f "$dir/lib/modules/$ver/modules.dep" ]; then
  tmp=$(mktemp -d)
  trap 'rm -rf "$tmp"' EXIT
  chmod 777 "$tmp"  # apt's _apt user writes the download there
  echo "vm_kernel: fetching linux-image-$ver" >&2
  (cd "$tmp" && apt-get download -q "linux-image-$ver" >&2) ||
    { $SUDO apt-get update -q >&2 || true; (cd "$tmp" && apt-get download -q "linux-image-$ver" >&2); } ||
    { echo "vm_kernel: apt-get download linux-image-$ver failed" >&2; exit 1; }
  dpkg -x "$tmp"/linux-image-"$ver"_*.deb "$tmp/x"
  depmod -b "$tmp/x" "$ver"
  rm -rf "$dir"
  mkdir -p "$dir/lib/modules"
  mv "$tmp/x/boot/vmlinuz-$ver" "$dir/vmlinuz"
  mv "$tmp/x/lib/modules/$ver" "$dir/lib/modules/$ver"
fi
echo "$dir"
