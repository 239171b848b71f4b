#!/usr/bin/env python3
"""drivetok.batch --scheduler tcp://HOST:PORT (docs/datasets.md "Scale-out on Dask"): a Dask
scheduler and two worker processes started here on 127.0.0.1 (dask_scheduler, dask_worker
--nworkers 2), as a cluster of machines would run them, and the run against it writes the
bytes of dt-tokenize-dataset --shard-size 2 (every shard and the manifest), both workers used.

  tests/python/test_batch_tcp.py [BUILD_DIR]"""
import glob, os, re, shutil, socket, subprocess, sys, tempfile, time

BUILD = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else "build")
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(REPO, "tests", "lib"))
from checks import check, finish  # noqa: E402

ENV = dict(os.environ, PYTHONPATH=f"{BUILD}/python:{REPO}/python")
PY = "/usr/bin/python3"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(path, pattern, count, t_max=60):
    t_end = time.monotonic() + t_max
    while time.monotonic() < t_end:
        if len(re.findall(pattern, open(path, errors="replace").read())) >= count:
            return True
        time.sleep(0.1)
    return False


def files(out):
    return {os.path.basename(p): open(p, "rb").read() for p in sorted(glob.glob(f"{out}/*"))}


def main():
    work = tempfile.mkdtemp(prefix="dt-tcp-")
    procs = []
    try:
        model, root = f"{work}/tiny.dtm", f"{work}/nus"
        subprocess.run([f"{BUILD}/bin/dt-init", "--preset", "tiny", "--seed", "3", "-o", f"{work}/w.safetensors"],
                       check=True, capture_output=True)
        subprocess.run([f"{BUILD}/bin/dt-quant", "--precision", "fp32", f"{work}/w.safetensors", "-o", model], check=True,
                       capture_output=True)
        subprocess.run([f"{BUILD}/bin/dt-make-nuscenes", "-o", root, "--scenes", "2", "--samples", "4", "--seed", "7"],
                       check=True, capture_output=True)
        subprocess.run([f"{BUILD}/bin/dt-tokenize-dataset", "--dataset", root, "--model", model, "-o", f"{work}/ref",
                        "--shard-size", "2"], check=True, capture_output=True)
        port = free_port()
        address = f"tcp://127.0.0.1:{port}"
        slog, wlog = open(f"{work}/scheduler.log", "w"), open(f"{work}/worker.log", "w")
        procs.append(subprocess.Popen([PY, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port",
                                       str(port), "--no-dashboard"], stdout=slog, stderr=slog, env=ENV))
        up = wait_for(f"{work}/scheduler.log", r"Scheduler at:", 1)
        procs.append(subprocess.Popen([PY, "-m", "distributed.cli.dask_worker", address, "--nworkers", "2", "--nthreads",
                                       "1", "--host", "127.0.0.1", "--no-dashboard"], stdout=wlog, stderr=wlog, env=ENV))
        up = up and wait_for(f"{work}/worker.log", r"Registered to:", 2)
        check("a Dask scheduler and 2 workers start on 127.0.0.1", up, open(f"{work}/scheduler.log").read()[-200:])
        p = subprocess.run([PY, "-m", "drivetok.batch", "--dataset", root, "--model", model, "--out", f"{work}/out",
                            "--scheduler", address, "--shard-size", "2"], capture_output=True, text=True, timeout=120,
                           env=ENV)
        text = p.stdout + p.stderr
        pids = set(re.findall(r"\(pid (\d+)\)", text))
        check(f"--scheduler {address}: dt-tokenize-dataset's bytes, both workers used",
              p.returncode == 0 and files(f"{work}/out") == files(f"{work}/ref") and len(pids) == 2,
              text.strip().splitlines()[-1][:200] if text.strip() else "")
    finally:
        for q in reversed(procs):
            q.terminate()
            try:
                q.wait(timeout=20)
            except subprocess.TimeoutExpired:
                q.kill()
        shutil.rmtree(work, ignore_errors=True)
    return finish("drivetok.batch tcp")


if __name__ == "__main__":
    sys.exit(main())
