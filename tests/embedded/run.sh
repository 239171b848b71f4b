#!/usr/bin/env bash
# The ECU image (firmware/embedded/, `make firmware-embedded`) built for this host: it runs
# from an empty directory (the model, the rig and the feed are inside it), holds no
# exception handling (tests/lib/check_embedded_image.sh), and its scene tokens are
# bit-identical to drivetok's on the same model and the same synthetic frame (frame 0 of
# the feed is drivetok's synthetic frame set 0: the scene of seed 1, RGB24 at the model input).
#   tests/embedded/run.sh [BUILD_DIR]
set -u
build=${1:-build}
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
make --no-print-directory -s BUILD="$build" HOST_BUILD="$build" firmware-embedded > "$work/make.log" 2>&1 ||
  { tail -n 20 "$work/make.log"; echo "embedded: cannot build the image"; exit 1; }
tests/lib/check_embedded_image.sh "$build/bin/drivetok-embedded" || exit 1
mkdir "$work/empty"
image=$(cd "$build/bin" && pwd)/drivetok-embedded
(cd "$work/empty" && "$image" 3 out.dtt) > "$work/run.log" 2>&1 ||
  { cat "$work/run.log"; echo "embedded: the image failed"; exit 1; }
cat "$work/run.log"
[ "$(grep -c 'frame [0-9]* tokens' "$work/run.log")" -eq 3 ] || { echo "embedded: not 3 frames"; exit 1; }
! ls "$work/empty" | grep -q '\.dtm$' || { echo "embedded: a model file on disk"; exit 1; }
# Frame 2 of a 2-set feed is set 0 again: drivetok's first frame set.
"$build/bin/drivetok" --model "$build/embedded/tiny.dtm" --frames 1 -o "$work/drivetok.dtt" > "$work/drivetok.log" 2>&1 ||
  { cat "$work/drivetok.log"; exit 1; }
# The payload starts at header_bytes (offset 12): 64 for the image's version-2 file, 576 for
# drivetok's, which carries provenance (version 3).
payload() { tail -c +$(( $(od -An -tu4 -j12 -N4 "$1") + 1 )) "$1"; }
if cmp -s <(payload "$work/empty/out.dtt") <(payload "$work/drivetok.dtt"); then
  echo "embedded: the image ran 3 frames with no model file on disk; its tokens equal drivetok's, bit for bit"
else
  echo "embedded: FAIL, the image's tokens differ from drivetok's on the same frame"; exit 1
fi
