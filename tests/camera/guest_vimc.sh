#!/bin/busybox sh
# /init of the vimc VM (tests/camera/run_vimc.sh builds the image): loads vimc (built out
# of tree), marks its device nodes as initialised for libudev the way udevd would
# (/run/udev/data/c<major>:<minor>; libcamera ignores devices udev has not initialised),
# then runs drivetok with camera 0 on libcamera (Debian's libcamera 0.0.3, vimc pipeline
# handler, "Sensor B") and the other five synthetic.
# Lines for the host start with "DTVIMC:"; the last is "DTVIMC: RESULT PASS|FAIL".
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
mount -t tmpfs tmp /tmp
mkdir -p /dev/shm /run && mount -t tmpfs shm /dev/shm && mount -t tmpfs run /run
say() { echo "DTVIMC: $*"; }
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
while read -r m; do insmod "/lib/modules/$m" 2>/dev/null || bad "insmod $m"; done < /etc/modules.load
# vimc registers its media graph when its component device binds: wait for the media node
# (registered after every video and subdev node of the graph) and a capture node, polled
# (10 s at most, for a driver that never binds) instead of a guessed sleep.
i=0
until { [ -e /dev/media0 ] && ls /dev | grep -q '^video'; } || [ $i -ge 100 ]; do
  sleep 0.1; i=$((i + 1))
done
[ $i -lt 100 ] || bad "vimc's media and video nodes did not appear within 10 s"
mkdir -p /run/udev/data
for d in /sys/dev/char/*; do : > "/run/udev/data/c$(basename "$d")"; done
say "media devices: $(ls /dev | grep -E '^(media|video|v4l-subdev)' | tr '\n' ' ')"

export LIBCAMERA_LOG_LEVELS='*:WARN'
drivetok --model /tiny.dtm --rig /rig.json --frames 3 --deadline-ms 3000 --sync-window-ms 200 --log-every 1 \
  --out-dir /tmp --cam "libcamera:Sensor B" > /tmp/run1.log 2>&1
rc=$?
sed 's/^/DTVIMC: run1: /' /tmp/run1.log
[ $rc -eq 0 ] || bad "drivetok exit $rc"
grep -q '^drivetok: camera 0 CAM_FRONT: libcamera .*Sensor B' /tmp/run1.log || bad "camera 0 is not the libcamera vimc camera"
used=$(sed -n 's/^drivetok: camera 0 CAM_FRONT *frames \([0-9]*\) used \([0-9]*\).*/\2/p' /tmp/run1.log)
[ "${used:-0}" -ge 2 ] || bad "the libcamera camera went into ${used:-0} frame sets"
grep -q "cams 6/6" /tmp/run1.log || bad "no frame set with the libcamera camera and the five synthetic ones"
finish
