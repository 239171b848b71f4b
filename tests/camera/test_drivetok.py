#!/usr/bin/env python3
"""The drivetok frame loop through the real binary (docs/cameras.md):

- one camera stalled: frame sets keep coming, each closed at the deadline, with that
  camera's camera_valid bit clear in the published tokens;
- every camera stalled: the loop reports it, never blocks past the deadline, exits 3;
- malformed source specs, too many --cam, a rig that does not fit: clear error, exit != 0;
- SIGINT / SIGTERM: a clean stop that releases every camera, exit 0;
- the shared-memory ring read by dt-token-reader in another process;
- record then replay: the replayed run gives bit-identical tokens;
- no heap calls in the loop after start-up (dt-test-loop-alloc: fake V4L2 devices,
  synthetic, replay, every sink, a stalled camera).

  tests/camera/test_drivetok.py [BUILD_DIR]"""
import glob, hashlib, os, re, shutil, signal, struct, subprocess, sys, tempfile, time

BUILD = sys.argv[1] if len(sys.argv) > 1 else "build"
RIG = "firmware/rigs/nuscenes6.json"
DT = f"{BUILD}/bin/drivetok"
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "lib"))
from checks import check, finish  # noqa: E402


def run(args, timeout=120):
    t0 = time.monotonic()
    p = subprocess.run(args, capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout + p.stderr, time.monotonic() - t0


def wait_for_line(p, pattern, limit_s):
    """Reads p's output (unbuffered, from its pipe) until a line matches pattern: (text so
    far, matched). limit_s only bounds a hung program: the match ends the wait, so it is no
    timing guess."""
    import select
    fd, buf, t_end = p.stdout.fileno(), b"", time.monotonic() + limit_s
    while time.monotonic() < t_end:
        r, _, _ = select.select([fd], [], [], max(0.0, t_end - time.monotonic()))
        chunk = os.read(fd, 65536) if r else b""
        if not chunk:
            break
        buf += chunk
        if any(re.search(pattern, ln) for ln in buf.decode(errors="replace").splitlines()):
            return buf.decode(errors="replace"), True
    return buf.decode(errors="replace"), False


def dtt(path):
    """(frame_id, camera_valid, payload bytes) of a .dtt file."""
    b = open(path, "rb").read()
    assert b[:8] == b"DTTOKEN\0", path
    header_bytes, = struct.unpack_from("<I", b, 12)  # 64, or 576 with provenance (version 3)
    frame_id, ts, valid = struct.unpack_from("<QQI", b, 16)
    return frame_id, valid, b[header_bytes:]


def provenance(path):
    """(version, frame_id, capture ns, source, sample id, model sha256, [(camera, timestamp ns)]) of a .dtt."""
    b = open(path, "rb").read()
    version, = struct.unpack_from("<I", b, 8)
    frame_id, ts = struct.unpack_from("<QQ", b, 16)
    if version < 3:
        return version, frame_id, ts, None, None, None, []
    p = b[64:576]
    source, n = struct.unpack_from("<II", p, 0)
    cams = [(p[144 + 40 * c:176 + 40 * c].split(b"\0")[0].decode(), struct.unpack_from("<Q", p, 176 + 40 * c)[0])
            for c in range(n)]
    return version, frame_id, ts, source, p[16:80].split(b"\0")[0].decode(), p[80:112].hex(), cams


def main():
    work = tempfile.mkdtemp(prefix="dt-cam-")
    try:
        w, m = f"{work}/w.safetensors", f"{work}/m.dtm"
        subprocess.run([f"{BUILD}/bin/dt-init", "--preset", "tiny", "--seed", "5", "-o", w], check=True)
        subprocess.run([f"{BUILD}/bin/dt-quant", "--precision", "fp32", w, "-o", m], check=True, capture_output=True)
        base = [DT, "--model", m, "--rig", RIG, "--log-every", "1"]

        # One camera stalled after 2 frames.
        od = f"{work}/stall1"; os.mkdir(od)
        rc, out, secs = run(base + ["--frames", "6", "--deadline-ms", "80", "--out-dir", od,
                                    "--cam", "synthetic", "--cam", "synthetic,stall_after=2"])
        files = sorted(glob.glob(f"{od}/tokens_*.dtt"))
        valids = [dtt(f)[1] for f in files]
        waits = [float(x) for x in re.findall(r"wait ([0-9.]+)", out)]
        check("one camera stalled: every set still published", rc == 0 and len(files) == 6, f"exit {rc}, {len(files)} files")
        check("one camera stalled: its camera_valid bit is clear", valids == [0x3f, 0x3f] + [0x3d] * 4,
              " ".join(hex(v) for v in valids))
        check("one camera stalled: sets close at the deadline, not later",
              len(waits) == 6 and all(75 <= x < 400 for x in waits[2:]), f"wait ms {waits}")
        check("one camera stalled: the log names it", "camera 1 CAM_FRONT_RIGHT missed the deadline" in out)

        # Every camera stalled.
        od = f"{work}/stall_all"; os.mkdir(od)
        stalled = sum((["--cam", "synthetic,stall_after=0"] for _ in range(6)), [])
        rc, out, secs = run(base + ["--frames", "4", "--deadline-ms", "100", "--out-dir", od] + stalled)
        check("all cameras stalled: reported, exit 3, no tokens",
              rc == 3 and "no camera delivered a frame within 100.0 ms" in out and not os.listdir(od),
              f"exit {rc}, {len(os.listdir(od))} files")
        check("all cameras stalled: never blocks past the deadline", 0.35 < secs < 3.0, f"{secs:.2f} s for 4 sets of 100 ms")

        # Bad specs and rigs.
        for spec, pat in [("v4l2", r"missing the argument"), ("webcam:/dev/video0", r"unknown kind"),
                          ("synthetic,fmt=MJPG", r"fmt=MJPG"), ("v4l2:/dev/video0,fps=abc", r"fps"),
                          ("v4l2:/nonexistent/video0", r"cannot open"), ("replay:/nonexistent", r"cannot open"),
                          ("v4l2:/dev/null", r"QUERYCAP")]:
            rc, out, _ = run(base + ["--cam", spec, "--out", f"{work}/x.dtt"], timeout=30)
            check(f"bad source {spec!r}: clear error", rc not in (0, 3) and rc > 0 and re.search(pat, out),
                  f"exit {rc}: {out.strip().splitlines()[-1] if out.strip() else ''}")
        rc, out, _ = run(base + sum((["--cam", "synthetic"] for _ in range(7)), []), timeout=30)
        check("seven --cam for six cameras: clear error", rc == 1 and "7 --cam options" in out, f"exit {rc}")
        rc, out, _ = run(base + ["--deadline-ms", "-5"], timeout=30)
        check("negative deadline: usage error", rc == 2 and "deadline" in out, f"exit {rc}")
        bad_rig = f"{work}/rig5.json"
        txt = open(RIG).read()
        import json
        r = json.loads(txt); r["cameras"].pop(); json.dump(r, open(bad_rig, "w"))
        rc, out, _ = run([DT, "--model", m, "--rig", bad_rig], timeout=30)
        check("rig with 5 cameras for a 6-camera model: clear error", rc == 1 and "5 cameras" in out, f"exit {rc}")
        r = json.loads(txt); r["cameras"][2]["source"] = "v4l2:"; json.dump(r, open(bad_rig, "w"))
        rc, out, _ = run([DT, "--model", m, "--rig", bad_rig], timeout=30)
        check("rig with a malformed source field: clear error", rc == 1 and "camera 2 (CAM_FRONT_LEFT)" in out, f"exit {rc}")

        # SIGINT / SIGTERM, sent once the loop runs: after its first "drivetok: set N" line, not
        # after a guessed sleep. (Not after "running until SIGINT/SIGTERM": drivetok prints that
        # at the end of set-up, before the loop installs its signal handlers, so a signal right
        # after it could still take the default action.) The 2 s bound on the stop is the
        # behaviour under test (the loop wakes at least every frame, 50 ms at 20 fps: 40x margin).
        for sig, name in [(signal.SIGINT, "SIGINT"), (signal.SIGTERM, "SIGTERM")]:
            p = subprocess.Popen(base + ["--frames", "0", "--log-every", "1", "--out", f"{work}/sig.dtt"] +
                                 sum((["--cam", "synthetic,fps=20"] for _ in range(6)), []),
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            head, ready = wait_for_line(p, r"^drivetok: set \d+ ", 60.0)
            check(f"{name}: the loop ran before the signal", ready,
                  "first set line seen" if ready else "no 'drivetok: set' line: " + head[-300:])
            t0 = time.monotonic()
            p.send_signal(sig)
            try:
                out, _ = p.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill(); out, _ = p.communicate()
            took = time.monotonic() - t0
            out = head + out
            check(f"{name}: clean stop, every camera released",
                  p.returncode == 0 and f"stopped by {name}" in out and "stopped every camera" in out and took < 2.0,
                  f"exit {p.returncode} after {took:.2f} s")

        # Shared-memory ring, read by another process.
        shm = f"/dt-test-{os.getpid()}"
        reader = subprocess.Popen([f"{BUILD}/bin/dt-token-reader", "--shm", shm, "--count", "6", "--timeout-ms", "20000"],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        rc, out, _ = run(base + ["--frames", "12", "--shm", shm, "--log-every", "0"] +
                         sum((["--cam", "synthetic,fps=15"] for _ in range(6)), []))
        rout, _ = reader.communicate(timeout=30)
        # Consistent: whole sets, in order, each with a camera mask (a loaded machine may drop a
        # synthetic camera at the deadline: the mask says so, and that is not a torn set).
        sets = re.findall(r"set (\d+) cameras (0x[0-9a-f]{2}) ", rout)
        got = [int(n) for n, _ in sets]
        check("shm ring: a reader in another process gets consistent frame sets",
              rc == 0 and reader.returncode == 0 and len(got) >= 6 and got == sorted(set(got)) and
              all(int(m, 16) != 0 for _, m in sets),
              f"drivetok {rc}, reader {reader.returncode}: {rout.strip().splitlines()[-1] if rout.strip() else ''}")
        check("shm ring: unlinked at exit", not os.path.exists(f"/dev/shm{shm}"))

        # Record, then replay the recording: identical tokens.
        rec, a_dir, b_dir = f"{work}/rec", f"{work}/a", f"{work}/b"
        for d in (rec, a_dir, b_dir):
            os.mkdir(d)
        fmts = ["YUYV", "NV12", "RGB24", "UYVY", "BGR24", "NV12"]
        rc, out, _ = run(base + ["--frames", "3", "--seed", "7", "--record", rec, "--out-dir", a_dir] +
                         sum((["--cam", f"synthetic,fmt={f}"] for f in fmts), []))
        names = json.loads(txt)["cameras"]
        rc2, out2, _ = run(base + ["--frames", "0", "--out-dir", b_dir] +
                           sum((["--cam", f"replay:{rec}/{c['name']}.dtraw"] for c in names), []))
        a = [dtt(f) for f in sorted(glob.glob(f"{a_dir}/*.dtt"))]
        b = [dtt(f) for f in sorted(glob.glob(f"{b_dir}/*.dtt"))]
        check("record + replay: replayed tokens are bit-identical",
              rc == 0 and rc2 == 0 and len(a) == 3 and [(x[1], x[2]) for x in a] == [(x[1], x[2]) for x in b[:3]],
              f"exit {rc}/{rc2}, {len(a)} vs {len(b)} sets")
        # Provenance: the replay keeps the recording's frame ids and capture times (not "now"),
        # names the same cameras and model; the recording run says synthetic, the replay recording.
        pa = [provenance(f) for f in sorted(glob.glob(f"{a_dir}/*.dtt"))]
        pb = [provenance(f) for f in sorted(glob.glob(f"{b_dir}/*.dtt"))]
        sha = hashlib.sha256(open(m, "rb").read()).hexdigest()
        same = [(x[1], x[2], x[4], x[5], x[6]) for x in pa] == [(x[1], x[2], x[4], x[5], x[6]) for x in pb[:3]]
        check("record + replay: frame ids, capture times, cameras and model hash carried over",
              len(pa) == 3 and same and all(x[0] == 3 and x[5] == sha for x in pa) and [x[1] for x in pa] == [0, 1, 2]
              and [x[3] for x in pa] == [3] * 3 and [x[3] for x in pb] == [1] * len(pb)
              and [c for c, _ in pa[0][6]] == [c["name"] for c in names] and all(t > 0 for _, t in pa[0][6]),
              f"recorded {pa[:1]}, replayed {pb[:1]}")
        check("replay: the loop ends when every stream has ended", "every stream has ended" in out2 and len(b) == 3,
              f"{len(b)} sets")

        # No heap calls per frame: every source kind and sink, a stalled camera included.
        # (Not under sanitizers: ASan owns malloc.)
        if os.environ.get("SAN"):
            return finish("drivetok-camera")
        od, shm2 = f"{work}/alloc", f"/dt-alloc-{os.getpid()}"
        os.mkdir(od); os.mkdir(f"{work}/rec2")
        rc, out, _ = run([f"{BUILD}/test/dt-test-loop-alloc", "--model", m, "--rig", RIG, "--frames", "12",
                          "--log-every", "3", "--deadline-ms", "60", "--out-dir", od, "--shm", shm2,
                          "--record", f"{work}/rec2",
                          "--cam", "v4l2:/fake/video0", "--cam", "v4l2:/fake/video1,fmt=NV12",
                          "--cam", "synthetic,fmt=YUYV", "--cam", "synthetic,fps=30",
                          "--cam", f"replay:{rec}/CAM_BACK_LEFT.dtraw,loop=1", "--cam", "synthetic,stall_after=5"])
        line = [l for l in out.splitlines() if l.startswith("loop-alloc:")]
        check("no heap calls in the frame loop after start-up", rc == 0 and "after start-up: 0" in out,
              line[-1] if line else f"exit {rc}: {out[-300:]}")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return finish("drivetok-camera")


if __name__ == "__main__":
    sys.exit(main())
