#!/usr/bin/env python3
"""Hostile inputs and faults around drivetok's streams (issue 15, docs/reliability_streams.md),
through the real binaries: each gives a clear message and its documented exit code or
reaction, never a signal.

- recordings: a crafted .dtraw with a huge stride is refused; a recording with a partial
  last frame replays its whole frames with a warning;
- the shm ring: a second drivetok on a live ring's name is refused (the first keeps its
  ring), a stale segment is reclaimed, a /dev/shm too small is a clear error at start-up
  (not SIGBUS) and leaves no segment; a closed stdout is not a SIGPIPE;
- sinks are independent: a file sink that fails is counted, backed off and retried while
  the shm ring gets every set; a sink that never publishes makes the run exit 1;
- non-finite scene tokens (a model whose weights overflow) are a per-frame fault: the
  token file says frame_ok = 0 (version 2 on, at offset 56), the log counts them, and a run where every
  set was faulty exits 1;
- rig plausibility: a camera that sees no BEV cell and an implausible focal length are
  errors, a principal point outside the image a warning; control bytes in a camera name
  never reach the log raw; a name that is not a safe file name is refused for --record;
- numbers in camera specs are read whole and range-checked (size=4294967300x2 is an error);

  tests/camera/test_stream_faults.py [BUILD_DIR]"""
import glob, os, re, shutil, struct, subprocess, sys, tempfile, time

BUILD = sys.argv[1] if len(sys.argv) > 1 else "build"
RIG = "firmware/rigs/nuscenes6.json"
DT = f"{BUILD}/bin/drivetok"
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "lib"))
from checks import check, finish  # noqa: E402


def run(args, timeout=120):
    p = subprocess.run(args, capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout + p.stderr


def last_line(out):
    lines = [l for l in out.strip().splitlines() if l.strip()]
    return lines[-1] if lines else ""


def crafted_dtraw(path):
    """The issue's 448 bytes: RGB24 64x2, stride 2^32 - 64 (plane 0 is 2^32 + 128 bytes,
    which a 32-bit header check saw as 128)."""
    fields = struct.pack("<11I", 1, 64, 3, 64, 2, 0xFFFFFFC0, 0, 0, 0, 192, 128)
    with open(path, "wb") as f:
        f.write(b"DTRAW\0\0\0" + fields + bytes(448 - 8 - len(fields)))


def check_recordings(work, base):
    bad = f"{work}/crafted.dtraw"
    crafted_dtraw(bad)
    rc, out = run(base + ["--frames", "1", "--cam", f"replay:{bad}", "--out", f"{work}/x.dtt"])
    check("crafted .dtraw (huge stride): clear error, exit 1",
          rc == 1 and "crafted.dtraw" in out and "bytes per frame" in out, f"exit {rc}: {last_line(out)}")

    rec, out_dir = f"{work}/rec", f"{work}/tail"
    os.mkdir(rec); os.mkdir(out_dir)
    rc, out = run(base + ["--frames", "3", "--record", rec, "--out", f"{work}/x.dtt"])
    cams = sorted(glob.glob(f"{rec}/*.dtraw"))
    with open(cams[0], "ab") as f:
        f.write(b"\x01" * 1000)  # a recorder killed in the middle of frame 3
    replay = sum((["--cam", f"replay:{rec}/{os.path.basename(c)}"] for c in sorted(cams, key=cam_order)), [])
    rc, out = run(base + ["--frames", "0", "--out-dir", out_dir] + replay)
    n = len(glob.glob(f"{out_dir}/*.dtt"))
    check("recording with a partial last frame: its whole frames replay, with a warning",
          rc == 0 and n == 3 and "partial frame" in out and "replaying the 3 whole frames" in out,
          f"exit {rc}, {n} sets: {[l for l in out.splitlines() if 'partial' in l][:1]}")


def synthetic(fps, n=6):
    return sum((["--cam", f"synthetic,fps={fps}"] for _ in range(n)), [])


def check_ring_ownership(work, base):
    shm = f"/dt-live-{os.getpid()}"
    first = subprocess.Popen(base + ["--frames", "0", "--shm", shm] + synthetic(10),
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for _ in range(100):  # until the first ring exists
        if os.path.exists(f"/dev/shm{shm}"):
            break
        time.sleep(0.05)
    rc, out = run(base + ["--frames", "1", "--shm", shm], timeout=60)
    alive = first.poll() is None and os.path.exists(f"/dev/shm{shm}")
    first.terminate()
    fout, _ = first.communicate(timeout=20)
    check("a second drivetok on a live --shm name: refused, exit 1, the first keeps its ring",
          rc == 1 and "a live ring of that name is in use" in out and alive and first.returncode == 0,
          f"exit {rc}: {last_line(out)}; first alive {alive}, exit {first.returncode}")

    stale = f"/dt-stale-{os.getpid()}"
    with open(f"/dev/shm{stale}", "wb") as f:  # what a drivetok killed with SIGKILL leaves
        f.write(b"DTRING\0\0" + bytes(4096))
    rc, out = run(base + ["--frames", "1", "--shm", stale])
    check("a stale ring of the same name: reclaimed with a message, exit 0, unlinked at exit",
          rc == 0 and "reclaiming a stale ring" in out and not os.path.exists(f"/dev/shm{stale}"),
          f"exit {rc}: {[l for l in out.splitlines() if 'stale' in l][:1]}")

    small = f"/dt-small-{os.getpid()}"
    script = ("mount -t tmpfs -o size=64k tmpfs /dev/shm || exit 99; \"$@\"; rc=$?; "
              f"ls /dev/shm | grep -q dt-small && exit 98; exit $rc")
    p = subprocess.run(["unshare", "-m", "sh", "-c", script, "sh"] + base + ["--frames", "1", "--shm", small],
                       capture_output=True, text=True, timeout=60)
    if p.returncode == 99 or "unshare" in p.stderr and "Operation not permitted" in p.stderr:
        print("note: no mount namespace here: the 64 KB /dev/shm check did not run")
    else:
        out = p.stdout + p.stderr
        check("a /dev/shm too small for the ring: clear error at start-up, exit 1, no segment left",
              p.returncode == 1 and "cannot reserve" in out and "No space left" in out,
              f"exit {p.returncode}: {last_line(out)}")


def check_closed_stdout(work, base):
    p = subprocess.Popen(base + ["--frames", "3", "--log-every", "1", "--out", f"{work}/pipe.dtt"],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    p.stdout.close()  # the log's reader went away
    rc = p.wait(timeout=60)
    check("stdout closed by its reader: no SIGPIPE, the run completes", rc == 0, f"exit {rc}")


def check_sinks_independent(work, base):
    od, shm = f"{work}/sinkfail", f"/dt-sinks-{os.getpid()}"
    os.mkdir(od)
    for k in (5, 6):  # a directory where the sink's temporary file should go: that write fails
        os.mkdir(f"{od}/tokens_{k:06d}.dtt.tmp")
    rc, out = run(base + ["--frames", "10", "--out-dir", od, "--shm", shm])
    files = sorted(int(f[-10:-4]) for f in glob.glob(f"{od}/tokens_*.dtt"))
    ring = re.search(r"sink shared-memory ring \S+ \(.*?\): published (\d+), failed (\d+)", out)
    fsink = re.search(r"sink files .*?: published (\d+), failed (\d+), skipped (\d+)", out)
    check("a failing file sink: counted, backed off, recovered; the ring gets every set; exit 0",
          rc == 0 and files == [0, 1, 2, 3, 4, 8, 9] and ring and ring.groups() == ("10", "0") and
          fsink and fsink.groups() == ("7", "2", "1") and "recovered after 2 failure(s)" in out and
          "the other sinks go on" in out,
          f"exit {rc}, files {files}, ring {ring and ring.groups()}, file sink {fsink and fsink.groups()}")

    os.mkdir(f"{work}/never.dtt.tmp")
    rc, out = run(base + ["--frames", "3", "--out", f"{work}/never.dtt", "--shm", shm])
    check("a sink that never publishes: the run exits 1 and says so",
          rc == 1 and "published nothing in 3 tokenised frame set(s)" in out, f"exit {rc}: {last_line(out)}")


def overflowing_checkpoint(src, dst):
    """The checkpoint with patchify's weights at 3e38: finite, but its outputs overflow."""
    import json
    import numpy as np
    b = bytearray(open(src, "rb").read())
    n = struct.unpack("<Q", b[:8])[0]
    a, e = json.loads(b[8:8 + n])["patchify.proj.weight"]["data_offsets"]
    b[8 + n + a:8 + n + e] = np.full((e - a) // 4, 3e38, dtype="<f4").tobytes()
    open(dst, "wb").write(b)


def check_nonfinite_tokens(work, base, w):
    overflowing_checkpoint(w, f"{work}/inf.safetensors")
    subprocess.run([f"{BUILD}/bin/dt-quant", "--precision", "fp32", f"{work}/inf.safetensors", "-o", f"{work}/inf.dtm"],
                   check=True, capture_output=True)
    cmd = [a if a != base[2] else f"{work}/inf.dtm" for a in base]
    rc, out = run(cmd + ["--frames", "2", "--out", f"{work}/inf.dtt"])
    b = open(f"{work}/inf.dtt", "rb").read()
    version, frame_ok = struct.unpack_from("<I", b, 8)[0], struct.unpack_from("<I", b, 56)[0]
    check("non-finite scene tokens: a frame fault (frame_ok = 0 in the file), counted, exit 1 when every set has it",
          rc == 1 and version == 3 and frame_ok == 0 and "non-finite scene token value(s): a frame fault" in out and
          "frame faults 2 set(s)" in out and "every tokenised frame set (2) had non-finite" in out,
          f"exit {rc}, version {version}, frame_ok {frame_ok}: {last_line(out)}")


def check_rigs(work, m):
    import json
    base = json.load(open(RIG))

    def with_camera(i, **fields):
        r = json.loads(json.dumps(base))
        r["cameras"][i].update(fields)
        path = f"{work}/rig_{len(os.listdir(work))}.json"
        json.dump(r, open(path, "w"))
        return path

    one = [DT, "--model", m, "--frames", "1", "--log-every", "1", "--out", f"{work}/r.dtt"]
    rc, out = run(one + ["--rig", with_camera(3, rotation=[1, 0, 0, 0])])
    check("rig: a camera that sees no BEV cell: clear error, exit 1",
          rc == 1 and "camera 3 (CAM_BACK) sees no BEV cell" in out, f"exit {rc}: {last_line(out)}")
    k = json.loads(json.dumps(base["cameras"][1]["K"])); k[0][0] = 0.5
    rc, out = run(one + ["--rig", with_camera(1, K=k)])
    check("rig: an implausible focal length: clear error, exit 1",
          rc == 1 and "camera 1 (CAM_FRONT_RIGHT)" in out and "field of view" in out, f"exit {rc}: {last_line(out)}")
    k = json.loads(json.dumps(base["cameras"][2]["K"])); k[0][2] = -50.0
    rc, out = run(one + ["--rig", with_camera(2, K=k)])
    check("rig: a principal point outside the image: a warning, the run goes on",
          rc == 0 and "warning" in out and "principal point" in out, f"exit {rc}")
    evil = with_camera(0, name="CAM\u001b[2J/../x")
    rc, out = run(one + ["--rig", evil])
    check("rig: control bytes in a camera name are escaped in the log", rc == 0 and "\x1b" not in out and
          "CAM\\x1b[2J/../x" in out, f"exit {rc}")
    rec = f"{work}/rec_evil"; os.mkdir(rec)
    rc, out = run(one + ["--rig", evil, "--record", rec])
    check("rig: a camera name that is not a safe file name is refused for --record, nothing written",
          rc == 1 and "not a safe file name" in out and not os.listdir(rec) and "\x1b" not in out,
          f"exit {rc}: {last_line(out)}")


def check_spec_numbers(work, base):
    for spec in ["synthetic,size=4294967300x2", "synthetic,fps=1e3", "synthetic,seed=-1"]:
        rc, out = run(base + ["--cam", spec, "--out", f"{work}/n.dtt"])
        check(f"camera spec {spec!r}: clear error quoting it, exit 1, nothing opened",
              rc == 1 and spec in out and "drivetok: camera 0" not in out.replace("drivetok: camera 0 (", ""),
              f"exit {rc}: {last_line(out)}")


ORDER = ["CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT"]


def cam_order(path):
    return ORDER.index(os.path.basename(path)[:-len(".dtraw")])


def main():
    work = tempfile.mkdtemp(prefix="dt-faults-")
    try:
        w, m = f"{work}/w.safetensors", f"{work}/m.dtm"
        subprocess.run([f"{BUILD}/bin/dt-init", "--preset", "tiny", "--seed", "5", "-o", w], check=True)
        subprocess.run([f"{BUILD}/bin/dt-quant", "--precision", "fp32", w, "-o", m], check=True, capture_output=True)
        base = [DT, "--model", m, "--rig", RIG, "--log-every", "0"]
        check_recordings(work, base)
        check_ring_ownership(work, base)
        check_closed_stdout(work, base)
        check_sinks_independent(work, base)
        check_nonfinite_tokens(work, base, w)
        check_rigs(work, m)
        check_spec_numbers(work, base)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return finish("stream-faults")


if __name__ == "__main__":
    sys.exit(main())
