#!/bin/busybox sh
# /init of the vivid VM (tests/vivid/run_vivid.sh builds the image): loads vivid as six
# instances (2 and 4 on the multi-planar API), finds their capture nodes, and runs the
# project's V4L2 capture on the real driver:
#   1. drivetok on all six streams, YUYV / NV12 / NV12M (multi-planar) / UYVY / YUYV
#      (multi-planar) / RGB24, tiny model: frames from every camera, frame sets tokenised;
#   2. the same loop under the heap-call counter (dt-test-loop-alloc): zero after start-up;
#   3. a stalled camera (vivid's "Percentage of Dropped Buffers" = 100 on camera 3):
#      sets keep coming with camera 3's valid bit clear;
#   4. SIGTERM in the middle of a run, then a second run on the same devices (they were
#      released).
# Every line for the host starts with "DTVIVID:"; the last is "DTVIVID: RESULT PASS|FAIL".
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
mount -t tmpfs tmp /tmp
mkdir -p /dev/shm && mount -t tmpfs shm /dev/shm
say() { echo "DTVIVID: $*"; }
fail=0
bad() { say "FAIL: $*"; fail=1; }
# The host's per-run nonce (kernel command line dtnonce=…), echoed in the RESULT line so
# that a log left by an earlier run can never pass.
nonce=$(sed -n 's/.*dtnonce=\([0-9a-zA-Z]*\).*/\1/p' /proc/cmdline)
finish() {
  [ $fail -eq 0 ] && say "RESULT PASS nonce=$nonce" || say "RESULT FAIL nonce=$nonce"
  sync
  poweroff -f
}

while read -r m; do
  if [ "$m" = vivid.ko ]; then
    insmod /lib/modules/vivid.ko n_devs=6 multiplanar=1,1,2,1,2,1 || bad "insmod vivid"
  else
    insmod "/lib/modules/$m" || bad "insmod $m"
  fi
done < /etc/modules.load

caps=""
for i in 0 1 2 3 4 5; do
  for n in /sys/class/video4linux/video*; do
    [ "$(cat "$n/name" 2>/dev/null)" = "vivid-00$i-vid-cap" ] && caps="$caps /dev/$(basename "$n")"
  done
done
say "capture nodes:$caps"
set -- $caps
[ $# -eq 6 ] || { bad "expected 6 vivid capture nodes, found $#"; finish; }
CAMS="--cam v4l2:$1,fmt=YUYV,fps=15 --cam v4l2:$2,fmt=NV12,fps=15 --cam v4l2:$3,fmt=NV12,fps=15
      --cam v4l2:$4,fmt=UYVY,fps=15 --cam v4l2:$5,fmt=YUYV,fps=15 --cam v4l2:$6,fmt=RGB24,fps=15"
DT="--model /tiny.dtm --rig /rig.json --sync-window-ms 80 --deadline-ms 500 --log-every 1"
cam3=$4

# 1. Six streams, tokenised.
mkdir -p /tmp/out
drivetok $DT --frames 4 --out-dir /tmp/out $CAMS > /tmp/run1.log 2>&1
rc=$?
sed 's/^/DTVIVID: run1: /' /tmp/run1.log
[ $rc -eq 0 ] || bad "run1: drivetok exit $rc"
tok=$(sed -n 's/.*frame sets  [0-9]*: tokenised \([0-9]*\).*/\1/p' /tmp/run1.log)
[ "${tok:-0}" -ge 3 ] || bad "run1: only ${tok:-0} of 4 frame sets tokenised"
[ "$(ls /tmp/out | wc -l)" -eq "${tok:-0}" ] || bad "run1: $(ls /tmp/out | wc -l) token files for $tok sets"
grep -q "cams 6/6" /tmp/run1.log || bad "run1: no frame set had all six cameras"
for c in 0 1 2 3 4 5; do
  f=$(sed -n "s/^drivetok: camera $c [A-Z_]* *frames \([0-9]*\) used \([0-9]*\).*/\2/p" /tmp/run1.log)
  [ "${f:-0}" -ge 1 ] || bad "run1: camera $c delivered no frame to a set"
done

# 2. No heap calls on the real driver.
dt-test-loop-alloc $DT --frames 3 --out-dir /tmp/out --shm /dtvivid $CAMS > /tmp/run2.log 2>&1
rc=$?
grep -E "loop-alloc|frame sets" /tmp/run2.log | sed 's/^/DTVIVID: run2: /'
[ $rc -eq 0 ] && grep -q "after start-up: 0" /tmp/run2.log || bad "run2: heap calls in the loop (exit $rc)"

# 3. Camera 3 stalls: vivid drops every buffer.
v4l2-ctl -d "$cam3" -c percentage_of_dropped_buffers=100 || bad "run3: cannot set vivid's dropped-buffer control"
drivetok $DT --frames 3 --deadline-ms 300 --out /tmp/stall.dtt $CAMS > /tmp/run3.log 2>&1
rc=$?
grep -E "^drivetok: set|frame sets" /tmp/run3.log | sed 's/^/DTVIVID: run3: /'
v4l2-ctl -d "$cam3" -c percentage_of_dropped_buffers=0
[ $rc -eq 0 ] || bad "run3: drivetok exit $rc"
n_partial=$(grep -c "cams 5/6 \[012-45\]" /tmp/run3.log)
[ "$n_partial" -ge 2 ] || bad "run3: expected sets without camera 3, got $n_partial"
grep -q "camera 3 CAM_BACK missed the deadline" /tmp/run3.log || bad "run3: the stalled camera was not reported"

# 4. SIGTERM mid-run, then the devices are free again.
drivetok $DT --frames 0 --log-every 1 --out /tmp/sig.dtt $CAMS > /tmp/run4.log 2>&1 &
pid=$!
i=0
until grep -q '^drivetok: set ' /tmp/run4.log 2>/dev/null || [ $i -ge 240 ]; do sleep 0.5; i=$((i + 1)); done
kill -TERM $pid
wait $pid
rc=$?
grep -E "frame sets|stopped" /tmp/run4.log | sed 's/^/DTVIVID: run4: /'
[ $rc -eq 0 ] && grep -q "stopped by SIGTERM" /tmp/run4.log && grep -q "stopped every camera" /tmp/run4.log ||
  bad "run4: no clean stop on SIGTERM (exit $rc)"
drivetok $DT --frames 1 --out /tmp/again.dtt $CAMS > /tmp/run5.log 2>&1 || bad "run4: the devices could not be opened again"
grep -E "frame sets" /tmp/run5.log | sed 's/^/DTVIVID: run4 again: /'

finish
