#!/usr/bin/env bash
# vimc (the kernel's media-controller test pipeline) is not built in Debian 12's kernel
# (CONFIG_VIDEO_VIMC unset): build it out of tree from linux-source-6.1 against the
# installed linux-headers-<ABI>, into BUILD/vm/vimc-<ABI>/vimc.ko (cached). Prints the
# path of vimc.ko. The module is unsigned: loading it taints the kernel ("module
# verification failed"), which does not stop it.
#   tools/vivid/build_vimc.sh [BUILD_DIR] ABI
set -euo pipefail
build=${1:-build}
abi=$2
out="$build/vm/vimc-$abi"
if [ ! -f "$out/vimc.ko" ]; then
  headers=/usr/src/linux-headers-$abi
  [ -d "$headers" ] || { echo "build_vimc: $headers missing (Debian: linux-headers-$abi)" >&2; exit 1; }
  tarball=$(ls /usr/src/linux-source-6.1.tar.* 2>/dev/null | head -n 1)
  [ -n "$tarball" ] || { echo "build_vimc: /usr/src/linux-source-6.1.tar.* missing (Debian: linux-source-6.1)" >&2; exit 1; }
  rm -rf "$out" && mkdir -p "$out"
  tar xf "$tarball" -C "$out" --strip-components=5 --wildcards 'linux-source-6.1/drivers/media/test-drivers/vimc/*'
  make -s -C "$headers" M="$(cd "$out" && pwd)" CONFIG_VIDEO_VIMC=m modules >&2
fi
echo "$out/vimc.ko"
