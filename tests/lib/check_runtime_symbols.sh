#!/usr/bin/env bash
# The runtime library must not reference the heap or exceptions, and must not end the
# process (assert, abort, exit: it returns a Status instead): nm -u lists every symbol
# libdtrt.a needs from outside; any of these is a failure.
set -u
if [ "${1:-}" = "--selftest" ]; then
  # Show that the check can fail: a library that calls malloc must be caught. The bad
  # library must be built (a missing library is "not built", not a caught malloc), the
  # check must reject it and name malloc in its FAIL list.
  t=$(mktemp -d)
  trap 'rm -rf "$t"' EXIT
  printf '#include <cstdlib>\nvoid* leak() { return std::malloc(4); }\n' > "$t/m.cc"
  if ! ${CXX:-g++} -c "$t/m.cc" -o "$t/m.o" || ! ar rcs "$t/libbad.a" "$t/m.o" || [ ! -s "$t/libbad.a" ]; then
    echo "runtime-symbols selftest: FAIL (could not build the bad library with ${CXX:-g++}: nothing was tested)"
    exit 1
  fi
  if "$0" "$t/libbad.a" > "$t/out" 2>&1; then echo "runtime-symbols selftest: FAIL (malloc not caught)"; exit 1; fi
  if ! grep -q 'runtime-symbols: FAIL' "$t/out" || ! grep -qx '  malloc' "$t/out"; then
    echo "runtime-symbols selftest: FAIL (the check failed, but not by naming malloc):"
    sed 's/^/  /' "$t/out"
    exit 1
  fi
  echo "runtime-symbols selftest: PASS (a library calling malloc is rejected, malloc named)"
  exit 0
fi
lib=${1:-build/lib/libdtrt.a}
[ -f "$lib" ] || { echo "runtime-symbols: $lib not built"; exit 1; }
# Undefined in some member and defined in none: what the library takes from outside.
undef=$(comm -23 <(nm -u -C "$lib" | sed -n 's/^ *U //p' | sort -u) \
                 <(nm --defined-only -C "$lib" | sed -n 's/^[0-9a-f]* [A-Za-z] //p' | sort -u))
bad=$(echo "$undef" | grep -E '^(malloc|calloc|realloc|free|aligned_alloc|posix_memalign|memalign|__cxa_throw|__cxa_allocate_exception|__cxa_begin_catch|__cxa_guard_acquire|_Unwind_Resume|__assert_fail|abort|exit|_exit)$|^operator (new|delete)|^std::__throw' || true)
echo "runtime-symbols: $lib takes $(echo "$undef" | wc -l) symbols from outside:"
echo "$undef" | tr '\n' ' ' | fold -s -w 100 | sed 's/^/  /'
echo
if [ -n "$bad" ]; then
  echo "runtime-symbols: FAIL, heap, exception, guarded-static or process-ending symbols referenced:"
  echo "$bad" | sed 's/^/  /'
  exit 1
fi
echo "runtime-symbols: PASS (no malloc/calloc/realloc/free, operator new/delete, __cxa_throw, std::__throw_*, assert/abort/exit)"
