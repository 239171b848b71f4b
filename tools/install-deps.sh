#!/usr/bin/env bash
# Installs the Debian 12 packages that the build, the tests and the demo need, only
# when something is missing (so `make test` and `make demo` do their own set-up).
set -euo pipefail
pkgs=(g++ clang make binutils libeigen3-dev libgtest-dev googletest libcli11-dev python3-torch python3-numpy
      libopenblas0-pthread libbenchmark-dev libclang-rt-14-dev crossbuild-essential-arm64 qemu-user file)
# Host tools: CLI11 (header-only) parses every tool's command line (host/cli.h); libpng
# writes the compressed PNGs of dt-vis (host/png.h), found with pkg-config.
# universal-ctags measures function lengths (tests/lib/check_function_length.sh).
pkgs+=(libcli11-dev libpng-dev pkg-config universal-ctags)
# JPEG: libjpeg-turbo's TurboJPEG API decodes nuScenes-layout camera images and encodes the
# generated fixture (host/jpeg.h, docs/datasets.md).
pkgs+=(libturbojpeg0-dev)
# make coverage: gcovr reads gcc's gcov data into the per-file tables and the HTML report.
pkgs+=(gcovr)
# The Python package (python/drivetok, `make python`): a pybind11 extension built against
# Debian's python3 (its headers from python3-dev), and the Dask scale-out (drivetok.batch).
pkgs+=(pybind11-dev python3-pybind11 python3-dev python3-dask python3-distributed)
# Camera tests (tests/camera, tests/vivid): OpenCV as the preprocessing reference, libcamera
# for the libcamera source, and Debian's kernel under qemu with vivid (and vimc, built from
# linux-source against linux-headers) plus what makes the VM image.
pkgs+=(python3-opencv libcamera-dev libcamera-ipa v4l-utils qemu-system-x86 busybox-static cpio kmod
       linux-headers-amd64 linux-source-6.1 xz-utils)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "install-deps: installing ${missing[*]}"
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
