#!/usr/bin/env bash
# A small initramfs for the camera VMs: static busybox, the given programs with the
# shared libraries they need (from ldd), kernel modules with their dependencies (in load
# order, from modules.dep), extra files, and an /init script.
#   tools/vivid/make_initramfs.sh --out FILE.cpio.gz --kernel-dir DIR --init SCRIPT
#       [--module NAME]... [--ko FILE.ko]... [--bin PROGRAM]... [--libs-of ELF]... [--file SRC:DST]...
#       [--tree SRC:DST]...
# In the image: /bin/<program>, /lib/modules/<name>.ko, /etc/modules.load (one .ko per
# line, dependencies first, the --module ones last; --ko files after their deps), /init.
set -euo pipefail
out= kdir= init=
modules=() kos=() bins=() libs_of=() files=() trees=()
while [ $# -gt 0 ]; do
  case $1 in
    --out) out=$2 ;; --kernel-dir) kdir=$2 ;; --init) init=$2 ;;
    --module) modules+=("$2") ;; --ko) kos+=("$2") ;; --bin) bins+=("$2") ;; --libs-of) libs_of+=("$2") ;;
    --file) files+=("$2") ;; --tree) trees+=("$2") ;;
    *) echo "make_initramfs: unknown option $1" >&2; exit 2 ;;
  esac
  shift 2
done
[ -n "$out" ] && [ -n "$kdir" ] && [ -n "$init" ] || { echo "make_initramfs: --out, --kernel-dir and --init are required" >&2; exit 2; }
busybox=$(command -v busybox || true)
[ -n "$busybox" ] && ! ldd "$busybox" > /dev/null 2>&1 ||
  { echo "make_initramfs: need a static busybox (Debian: busybox-static)" >&2; exit 1; }
moddir=$(ls -d "$kdir"/lib/modules/*/ | head -n 1)
root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
mkdir -p "$root"/{bin,sbin,dev,proc,sys,tmp,run,etc,lib/modules,usr/lib}
cp "$busybox" "$root/bin/busybox"

copy_libs() {  # copy_libs ELF: the shared libraries it needs, at their own paths
  ldd "$1" 2>/dev/null | awk '/=> \// {print $3} /^[[:space:]]*\/.*ld-linux/ {print $1}' | while read -r lib; do
    [ -f "$root$lib" ] || { mkdir -p "$root$(dirname "$lib")"; cp -L "$lib" "$root$lib"; }
  done
}
for b in "${bins[@]}"; do cp -L "$b" "$root/bin/"; copy_libs "$b"; done
for e in "${libs_of[@]}"; do copy_libs "$e"; done

# Modules: modules.dep lists every (transitive) dependency of a module, the deepest last.
: > "$root/etc/modules.load"
add_ko() {  # add_ko RELPATH
  local name; name=$(basename "$1")
  grep -qx "$name" "$root/etc/modules.load" && return 0
  cp "$moddir/$1" "$root/lib/modules/$name"
  echo "$name" >> "$root/etc/modules.load"
}
deps_of() {  # deps_of RELPATH: its dependencies in load order
  sed -n "s|^$1: *||p" "$moddir/modules.dep" | tr ' ' '\n' | sed '/^$/d' | tac
}
for m in "${modules[@]}"; do
  rel=$(sed -n "s|^\(.*/$m\.ko\):.*|\1|p" "$moddir/modules.dep" | head -n 1)
  [ -n "$rel" ] || { echo "make_initramfs: module $m not in $moddir/modules.dep" >&2; exit 1; }
  for d in $(deps_of "$rel"); do add_ko "$d"; done
  add_ko "$rel"
done
for k in "${kos[@]}"; do  # out-of-tree modules: load what they depend on first
  for dep in $(modinfo -F depends "$k" | tr ',' ' '); do
    rel=$(sed -n "s|^\(.*/$dep\.ko\):.*|\1|p" "$moddir/modules.dep" | head -n 1)
    [ -n "$rel" ] || continue
    for d in $(deps_of "$rel"); do add_ko "$d"; done
    add_ko "$rel"
  done
  cp "$k" "$root/lib/modules/"
  echo "$(basename "$k")" >> "$root/etc/modules.load"
done

for f in "${files[@]}"; do
  mkdir -p "$root$(dirname "${f#*:}")"
  cp -L "${f%%:*}" "$root${f#*:}"
done
for t in "${trees[@]}"; do
  mkdir -p "$root${t#*:}"
  cp -a "${t%%:*}/." "$root${t#*:}/"
done
cp "$init" "$root/init"
chmod +x "$root/init"
mkdir -p "$(dirname "$out")"
(cd "$root" && find . | cpio -o -H newc --quiet | gzip -1) > "$out"
echo "make_initramfs: $out ($(du -h "$out" | cut -f1), $(wc -l < "$root/etc/modules.load") modules)" >&2
