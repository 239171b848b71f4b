#!/usr/bin/env bash
# A check that a command fails the way it should: exactly exit status CODE (a crash, a
# signal or another error status is not a pass) and its output (stdout + stderr) matching
# every extended regex PATTERN given before "--".
#   tests/lib/expect_exit.sh CODE PATTERN... -- COMMAND [ARGS...]
set -u
want=$1; shift
patterns=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do patterns+=("$1"); shift; done
[ $# -gt 1 ] && [ ${#patterns[@]} -gt 0 ] || { echo "usage: expect_exit.sh CODE PATTERN... -- COMMAND [ARGS...]"; exit 2; }
shift
out=$("$@" 2>&1)
rc=$?
if [ "$rc" -ne "$want" ]; then
  [ "$rc" -gt 128 ] && why=" (killed by signal $((rc - 128)))" || why=""
  echo "expect-exit: FAIL: '$1' exited $rc$why, expected $want; the end of its output:"
  printf '%s\n' "$out" | tail -n 10 | sed 's/^/  /'
  exit 1
fi
for p in "${patterns[@]}"; do
  if ! printf '%s\n' "$out" | grep -qE -- "$p"; then
    echo "expect-exit: FAIL: '$1' exited $want but its output does not match /$p/; the end of it:"
    printf '%s\n' "$out" | tail -n 10 | sed 's/^/  /'
    exit 1
  fi
done
echo "expect-exit: PASS: '$(basename "$1")' exited $want, output matching ${patterns[*]/#/\/}"
