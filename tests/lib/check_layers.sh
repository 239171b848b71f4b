#!/usr/bin/env bash
# The layering rule, checked over every project #include line:
#   runtime/  includes only runtime/                 (the allocation-free library)
#   host/     includes runtime/ and host/            (what the host programs share)
#   quant/    includes runtime/, host/, quant/
#   firmware/ includes runtime/, host/, firmware/
#   tools/    includes runtime/, host/, quant/, tools/ (dt-accuracy quantises on the fly)
#   python/   includes runtime/, host/, python/      (the bindings of python/drivetok)
# tests/ and examples/ may include anything. An include of a top-level folder that a file's
# layer may not see is an upward (or sideways) include and fails the check.
#   tests/lib/check_layers.sh [ROOT]     check a tree (default: the checkout)
#   tests/lib/check_layers.sh --selftest a scratch tree with one bad include must fail
set -u

allowed() {  # allowed LAYER: the folders that LAYER may include
  case $1 in
    runtime) echo "runtime" ;;
    host) echo "runtime host" ;;
    quant) echo "runtime host quant" ;;
    firmware) echo "runtime host firmware" ;;
    tools) echo "runtime host quant tools" ;;
    python) echo "runtime host python" ;;
  esac
}

check_tree() {  # check_tree ROOT: prints each bad include, returns 1 if any
  local root=$1 bad=0 layer file line target
  for layer in runtime host quant firmware tools python; do
    [ -d "$root/$layer" ] || continue
    local ok; ok=" $(allowed $layer) "
    while IFS= read -r hit; do
      file=${hit%%:*}
      line=${hit#*:}; line=${line#*:}
      target=$(sed -n 's/^[[:space:]]*#[[:space:]]*include[[:space:]]*"\([a-z_]*\)\/.*/\1/p' <<<"$line")
      case $target in runtime | host | quant | firmware | tools) ;; *) continue ;; esac
      if [[ $ok != *" $target "* ]]; then
        echo "upward include: ${file#"$root"/} includes $target/ (a $layer/ file may include: $(allowed $layer))"
        bad=1
      fi
    done < <(grep -rnE '^[[:space:]]*#[[:space:]]*include[[:space:]]*"' "$root/$layer" --include='*.h' --include='*.cc' \
               --include='*.c' --include='*.S' 2>/dev/null)
  done
  return $bad
}

if [ "${1:-}" = "--selftest" ]; then
  scratch=$(mktemp -d); trap 'rm -rf "$scratch"' EXIT
  mkdir -p "$scratch/runtime/core" "$scratch/host"
  echo '#include "runtime/core/status.h"' > "$scratch/host/ok.h"
  check_tree "$scratch" > /dev/null || { echo "selftest: a clean tree was rejected"; exit 1; }
  echo '#include "firmware/camera_source.h"' > "$scratch/host/bad.h"
  out=$(check_tree "$scratch") && { echo "selftest: an upward include in host/ passed"; exit 1; }
  grep -q 'host/bad.h includes firmware/' <<<"$out" || { echo "selftest: wrong report: $out"; exit 1; }
  echo '#include "host/json.h"' > "$scratch/runtime/core/bad.h"
  rm "$scratch/host/bad.h"
  check_tree "$scratch" > /dev/null && { echo "selftest: runtime/ including host/ passed"; exit 1; }
  echo "layer check selftest: a bad include in host/ and in runtime/ each fail"
  exit 0
fi

root=${1:-$(cd "$(dirname "$0")/../.." && pwd)}
if check_tree "$root"; then
  echo "layers: no upward include in runtime/ host/ quant/ firmware/ tools/ python/"
else
  exit 1
fi
