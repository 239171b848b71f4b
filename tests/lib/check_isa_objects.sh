#!/usr/bin/env bash
# The per-ISA kernel objects (runtime/kernels/*/*_{avx2,avx512,dotprod,i8mm,bf16}.o, built
# with more than the baseline -march) may define only their own kernels, as strong global
# symbols in their ISA's namespace. A weak or unique symbol there (an inline function or
# template emitted out of line, e.g. from a shared header) could be the copy the linker
# keeps for every caller, and a Cortex-A53 or an AVX2-only CPU would then run Armv8.6 or
# AVX-512 code outside any kernel set: SIGILL. Kernel tables (kernels_*.o) are baseline.
#   tests/lib/check_isa_objects.sh BUILD_DIR      (host and cross builds alike)
#   tests/lib/check_isa_objects.sh --selftest     shows that the check can fail
set -u
if [ "${1:-}" = "--selftest" ]; then
  t=$(mktemp -d); trap 'rm -rf "$t"' EXIT
  mkdir -p "$t/obj/runtime/kernels/x86"
  printf 'inline __attribute__((noinline)) int twice(int x) { return 2 * x; }\nint (*keep)(int) = twice;\n' > "$t/m.cc"
  ${CXX:-g++} -O2 -c "$t/m.cc" -o "$t/obj/runtime/kernels/x86/bad_avx2.o" || exit 1
  if "$0" "$t" > "$t/out" 2>&1; then echo "isa-objects selftest: FAIL (an out-of-line inline function was not caught)"; exit 1; fi
  # Rejected for the planted symbol, not for another reason (no objects found, nm missing).
  grep -q twice "$t/out" || { echo "isa-objects selftest: FAIL (rejected, but not for the weak symbol):"; sed 's/^/  /' "$t/out"; exit 1; }
  echo "isa-objects selftest: PASS (a weak symbol in an ISA object is rejected)"
  exit 0
fi
build=${1:-build}
objs=$(find "$build/obj/runtime/kernels" -name '*_avx2.o' -o -name '*_avx512.o' -o -name '*_dotprod.o' \
         -o -name '*_i8mm.o' -o -name '*_bf16.o' 2>/dev/null | grep -v '/kernels_[a-z0-9]*\.o$' | sort)
[ -n "$objs" ] || { echo "isa-objects: no per-ISA kernel objects under $build/obj"; exit 1; }
bad=0; n=0
for o in $objs; do
  n=$((n + 1))
  isa=$(basename "$o" .o); isa=${isa##*_}
  # Defined global symbols: T/D/R/B strong, W/V weak, u unique, i indirect.
  while read -r type name; do
    case "$type" in
      W|V|u|i) echo "isa-objects: $o defines $type $name (weak/unique: the linker may keep this copy)"; bad=1 ;;
      *) case "$name" in
           "dtrt::kern::$isa::"*) ;;
           *) echo "isa-objects: $o defines $name outside dtrt::kern::$isa"; bad=1 ;;
         esac ;;
    esac
  done < <(nm -C --defined-only --extern-only "$o" | sed -n 's/^[0-9a-f]* \([A-Za-z]\) \(.*\)$/\1 \2/p')
done
[ $bad -eq 0 ] && echo "isa-objects: PASS ($n per-ISA objects define only their own kernels, no weak symbols)"
[ $bad -eq 0 ]
