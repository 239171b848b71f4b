#!/usr/bin/env python3
"""drivetok.batch (docs/datasets.md "Scale-out on Dask") on a generated nuScenes-layout
fixture (4 scenes x 6 samples, shards of 2), against dt-tokenize-dataset --shard-size 2:

- --scheduler none and --scheduler local:2 (a Dask LocalCluster on 127.0.0.1) write exactly
  its bytes (every shard and the manifest), every sample exactly once, both workers used;
- a second run does no work (0 written, the files untouched);
- a worker process SIGKILLed mid-run: the job still finishes, every sample once, the same
  bytes, no temporary (half) shard left;
- SIGINT to the driver mid-run (local:2 and none): exit 4 saying how to resume; the next run
  makes only the missing shards and ends with the same bytes;
- a sample with a missing image is listed in the manifest naming the file, the rest tokenised;
- bad command lines exit 2 with a message; a missing table or an unreachable scheduler exits 1
  with the reason (no traceback).

  tests/python/test_batch.py [BUILD_DIR]"""
import glob, json, os, re, shutil, signal, subprocess, sys, tempfile, time

BUILD = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else "build")
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(REPO, "tests", "lib"))
from checks import check, finish  # noqa: E402

ENV = dict(os.environ, PYTHONPATH=f"{BUILD}/python:{REPO}/python")
PY = "/usr/bin/python3"


def run(*args, timeout=120):
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout, env=ENV)
    return p.returncode, p.stdout + p.stderr


def batch(root, model, out, scheduler, *extra):
    return [PY, "-m", "drivetok.batch", "--dataset", root, "--model", model, "--out", out, "--scheduler", scheduler,
            "--shard-size", "2", *extra]


def files(out):
    return {os.path.basename(p): open(p, "rb").read() for p in sorted(glob.glob(f"{out}/*"))}


def listed(out):
    try:
        return json.load(open(f"{out}/manifest.json"))["shards"]
    except (OSError, ValueError, KeyError):
        return []


def once(out, n):
    ids = [s for r in listed(out) for s in r["samples"]]
    return len(ids) == n and len(set(ids)) == n


def temporaries(out):
    return [n for n in os.listdir(out) if ".tmp." in n]


def start(args):
    return subprocess.Popen([str(a) for a in args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV)


def wait_listed(p, out, n, t_max=60):
    t_end = time.monotonic() + t_max
    while p.poll() is None and time.monotonic() < t_end:
        if len(listed(out)) >= n:
            return True
        time.sleep(0.005)
    return False


def check_kill_worker(root, model, work, ref, n):
    out = f"{work}/killed"
    p = start(batch(root, model, out, "local:2"))
    line = p.stdout.readline()  # "local cluster: 2 worker processes, pids A B"
    pids = [int(x) for x in re.findall(r"\d+", line.split("pids")[-1])] if "pids" in line else []
    hit = wait_listed(p, out, 2)
    at_kill = len(listed(out))
    killed = False
    if hit and pids:
        try:
            os.kill(pids[0], signal.SIGKILL)
            killed = True
        except ProcessLookupError:
            pass
    text, _ = p.communicate(timeout=120)
    check("SIGKILL of a worker mid-run: killed while shards were left", killed and at_kill < len(ref) - 1,
          f"pids {pids}, {at_kill} of {len(ref) - 1} shards listed at the kill")
    check("after the kill the job finishes: every sample once, the bytes of dt-tokenize-dataset, no half shard",
          p.returncode == 0 and once(out, n) and files(out) == ref and not temporaries(out),
          (line + text).strip().splitlines()[-1][:200])


def check_sigint(root, model, work, ref, n, scheduler):
    out = f"{work}/sigint_{scheduler.replace(':', '')}"
    p = start(batch(root, model, out, scheduler))
    hit = wait_listed(p, out, 2)
    p.send_signal(signal.SIGINT)
    text, _ = p.communicate(timeout=120)
    got = len(listed(out))
    check(f"SIGINT ({scheduler}): stops with exit 4, says how to resume, no temporary left",
          hit and p.returncode == 4 and "run again to resume" in text and got < len(ref) - 1 and not temporaries(out),
          f"exit {p.returncode}, {got} shards listed; " + text.strip().splitlines()[-1][:160])
    rc, text = run(*batch(root, model, out, scheduler))
    m = re.search(r"(\d+) written .* (\d+) finished before", text)
    check(f"after SIGINT ({scheduler}) the next run resumes: only the missing shards, then the same bytes",
          rc == 0 and m and int(m.group(2)) == got and files(out) == ref and once(out, n), text.strip().splitlines()[-1][:200])


def check_bad_input(root, model, work):
    for args, want in ((["--scheduler", "local:0"], "want none, local:N"), (["--shard-size", "0"], "--shard-size 0"),
                       (["--scheduler", "udp://x:1"], "--scheduler")):
        rc, text = run(PY, "-m", "drivetok.batch", "--dataset", root, "--model", model, "--out", f"{work}/bad", *args)
        check(f"usage error {' '.join(args)}: exit 2 with the reason", rc == 2 and want in text, text.strip()[-120:])
    rc, text = run(*batch(root, model, f"{work}/bad", "tcp://127.0.0.1:1", "--connect-timeout", "2"), timeout=90)
    check("an unreachable scheduler: exit 1 with the reason, no traceback", rc == 1 and "error:" in text and
          "Traceback" not in text, text.strip()[-160:])
    img = f"{work}/no_image"
    shutil.copytree(root, img)
    gone = sorted(glob.glob(f"{img}/samples/CAM_BACK/*.jpg"))[3]
    os.remove(gone)
    rc, text = run(*batch(img, model, f"{work}/img_out", "none"))
    rc2, _ = run(f"{BUILD}/bin/dt-tokenize-dataset", "--dataset", img, "--model", model, "-o", f"{work}/img_ref",
                 "--shard-size", "2")
    bad_listed = [b for r in listed(f"{work}/img_out") for b in r["bad"]]
    check("a missing image: that sample listed in the manifest naming the file, the other 23 tokenised, "
          "dt-tokenize-dataset's bytes", rc == 0 and once(f"{work}/img_out", 23) and len(bad_listed) == 1 and
          os.path.basename(gone) in bad_listed[0]["error"] and files(f"{work}/img_out") == files(f"{work}/img_ref"),
          text.strip().splitlines()[-1][:160])
    bad = f"{work}/no_table"
    shutil.copytree(root, bad)
    os.remove(f"{bad}/v1.0-synth/ego_pose.json")
    rc, text = run(*batch(bad, model, f"{work}/bad_out", "none"))
    check("a missing table: exit 1 naming it, no traceback", rc == 1 and "ego_pose.json" in text and
          "Traceback" not in text, text.strip()[-160:])


def main():
    work = tempfile.mkdtemp(prefix="dt-batch-")
    try:
        model, root, ref_dir = f"{work}/tiny.dtm", f"{work}/nus", f"{work}/ref"
        subprocess.run([f"{BUILD}/bin/dt-init", "--preset", "tiny", "--seed", "3", "-o", f"{work}/w.safetensors"],
                       check=True, capture_output=True)
        subprocess.run([f"{BUILD}/bin/dt-quant", "--precision", "fp32", f"{work}/w.safetensors", "-o", model], check=True,
                       capture_output=True)
        subprocess.run([f"{BUILD}/bin/dt-make-nuscenes", "-o", root, "--scenes", "4", "--samples", "6", "--seed", "7"],
                       check=True, capture_output=True)
        n = 24
        rc, text = run(f"{BUILD}/bin/dt-tokenize-dataset", "--dataset", root, "--model", model, "-o", ref_dir,
                       "--shard-size", "2")
        ref = files(ref_dir)
        check("reference: dt-tokenize-dataset --shard-size 2 (12 shards)", rc == 0 and len(ref) == 13, text.strip()[-120:])
        rc, text = run(*batch(root, model, f"{work}/none", "none"))
        check("--scheduler none: dt-tokenize-dataset's bytes, every sample once",
              rc == 0 and files(f"{work}/none") == ref and once(f"{work}/none", n), text.strip().splitlines()[-1][:200])
        out = f"{work}/local2"
        rc, text = run(*batch(root, model, out, "local:2"))
        pids = set(re.findall(r"\(pid (\d+)\)", text))
        check("--scheduler local:2: dt-tokenize-dataset's bytes (= --scheduler none), every sample once, 2 workers used",
              rc == 0 and files(out) == ref and once(out, n) and len(pids) == 2, text.strip().splitlines()[-1][:200])
        if rc != 0:
            print(text)
        mtimes = {p: os.stat(p).st_mtime_ns for p in glob.glob(f"{out}/shard_*")}
        rc, text = run(*batch(root, model, out, "local:2"))
        check("a second run does no work: 0 written, 12 finished before, shard files untouched",
              rc == 0 and " 0 written (0 samples), 12 finished before" in text and
              mtimes == {p: os.stat(p).st_mtime_ns for p in glob.glob(f"{out}/shard_*")} and files(out) == ref,
              text.strip().splitlines()[-1][:200])
        check_kill_worker(root, model, work, ref, n)
        check_sigint(root, model, work, ref, n, "local:2")
        check_sigint(root, model, work, ref, n, "none")
        check_bad_input(root, model, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return finish("drivetok.batch")


if __name__ == "__main__":
    sys.exit(main())
