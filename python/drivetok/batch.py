"""Tokenise a nuScenes-layout dataset into a token dataset on a Dask cluster:

  python3 -m drivetok.batch --dataset ROOT --model M.dtm --out OUT
                            [--scheduler none | local:N | tcp://HOST:PORT] [--shard-size N]
                            [--dtype f32|bf16|int8] [--threads T] [--rig R] [--table-dir v1.0-NAME]
                            [--kernels K] [--connect-timeout S]

Each task is one shard (host/token_dataset.h make_token_shard, the C++ writer: the same bytes
as dt-tokenize-dataset --shard-size); each worker process keeps one tokenizer with T threads
(drivetok/worker.py). This process is the manifest's only writer: it records each shard as
its result arrives, so a crashed worker or driver leaves the manifest listing only whole
shards, and a re-run makes only the missing ones. `--scheduler none` runs the same task
function here, in order. tcp:// needs workers that import drivetok and see ROOT, the model
and OUT at the same paths (a shared file system).

Exit: 0 done, 1 an error, 2 a wrong command line, 3 no sample could be tokenised,
4 interrupted (SIGINT/SIGTERM: run again to resume)."""
import argparse
import os
import re
import signal
import sys
import time

from . import _native
from .worker import Job, make_shard

EXIT_ERROR, EXIT_USAGE, EXIT_NOTHING, EXIT_INTERRUPTED = 1, 2, 3, 4
PROG = "drivetok.batch"


class Interrupted(Exception):
    pass


def default_rig():
    """nuscenes6.json of the data directory, found as the C++ tools find it (host/cli.h)."""
    here = os.path.dirname(os.path.abspath(__file__))
    dirs = [os.environ["DRIVETOK_DATA"]] if os.environ.get("DRIVETOK_DATA") else []
    d = here
    for _ in range(6):  # installed: PREFIX/lib/python3/dist-packages/drivetok -> PREFIX/share/drivetok
        d = os.path.dirname(d)
        dirs += [os.path.join(d, "share", "drivetok"), os.path.join(d, "firmware")]
    for d in dirs:
        if os.path.isfile(os.path.join(d, "rigs", "nuscenes6.json")):
            return os.path.join(d, "rigs", "nuscenes6.json")
    return os.path.join("firmware", "rigs", "nuscenes6.json")


def say(text):
    print(f"{PROG}: {text}", flush=True)


class Progress:
    """One line per shard: how far, what it held, the rate so far."""

    def __init__(self, total, skipped):
        self.total, self.done, self.samples, self.t0 = total, skipped, 0, time.monotonic()

    def shard(self, rec):
        self.done += 1
        self.samples += len(rec["samples"])
        rate = self.samples / max(time.monotonic() - self.t0, 1e-9)
        say(f"[{self.done:>{len(str(self.total))}}/{self.total}] shard {rec['index']}: {len(rec['samples'])} samples, "
            f"{len(rec['bad'])} bad (pid {rec.get('pid', os.getpid())}), {rate:.2f} samples/s")


def open_run(job):
    ds = _native.Dataset(job.dataset, job.table_dir, job.rig)
    info = _native.model_info(job.model)
    return _native.TokenDataset(ds, info["sha256"], info["precision"], job.out, job.shard_size, job.dtype)


def run_inprocess(job, td, progress=None):
    """--scheduler none: the worker's task, here, shard after shard."""
    _native.clear_stop()
    for k in td.pending():
        rec = make_shard(job, k)
        if rec is None:
            raise Interrupted()
        td.record(rec)
        if progress:
            progress(rec)


def start_cluster(spec, connect_timeout):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as e:
        raise RuntimeError(f"Dask is not installed ({e}): apt-get install python3-dask python3-distributed") from None
    if spec.startswith("local:"):
        n = int(spec[6:])
        # Loopback only, no dashboard (it needs bokeh and opens a port), one task at a time
        # per process (a tokenizer is not shared between threads), processes for the GIL-free C++.
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=40)
        client = Client(cluster)
        say(f"local cluster: {n} worker processes, pids {' '.join(str(p) for p in sorted(client.run(os.getpid).values()))}")
        return client, cluster
    client = Client(spec, timeout=f"{connect_timeout}s")
    say(f"scheduler {spec}: {len(client.scheduler_info()['workers'])} workers")
    return client, None


def run_dask(job, td, spec, progress, connect_timeout=20):
    """Every pending shard as one task; each result recorded (here: the one manifest writer)
    as it arrives. A task whose worker died is run again by Dask on another worker."""
    pending = td.pending()
    if not pending:
        return  # a finished run: no cluster to start
    client = cluster = None
    try:
        client, cluster = start_cluster(spec, connect_timeout)
        progress.t0 = time.monotonic()  # the rate is the cluster's work, not its start-up
        from dask.distributed import as_completed
        futures = [client.submit(make_shard, job, k, pure=False, key=f"drivetok-shard-{k}-{os.getpid()}-{time.time_ns()}")
                   for k in pending]
        for fut, rec in as_completed(futures, with_results=True):
            if rec is None:
                continue
            if td.record(rec):  # False: a shard made twice (its task re-run), listed once
                progress.shard(rec)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    return td


def parse_args(argv):
    p = argparse.ArgumentParser(prog=f"python3 -m {PROG}", description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset", required=True, metavar="ROOT", help="nuScenes-layout dataset root")
    p.add_argument("--model", required=True, metavar="M.dtm", help="runtime model file")
    p.add_argument("--out", "-o", required=True, metavar="OUT", help="token dataset directory (resumed if present)")
    p.add_argument("--scheduler", default="local:1", help="none (in this process), local:N (N worker processes here; default local:1) or tcp://HOST:PORT")
    p.add_argument("--shard-size", type=int, default=64, metavar="N", help="samples per shard (1 ... 1000000)")
    p.add_argument("--dtype", choices=["f32", "bf16", "int8"], default="f32", help="tokens in the shards")
    p.add_argument("--threads", type=int, default=1, metavar="T", help="tokenizer threads per worker (1 ... 256)")
    p.add_argument("--rig", default=None, help="camera order: the model rig's names (default nuscenes6.json)")
    p.add_argument("--table-dir", default="", metavar="NAME", help="table directory under ROOT (default: the one v1.0-*)")
    p.add_argument("--kernels", default="auto", help="kernel set (auto, scalar, avx2, avx512, neon)")
    p.add_argument("--connect-timeout", type=float, default=20, metavar="S", help="seconds to reach a tcp:// scheduler")
    a = p.parse_args(argv)
    if not 1 <= a.shard_size <= 1000000:
        p.error(f"--shard-size {a.shard_size}: want 1 ... 1000000")
    if not 1 <= a.threads <= 256:
        p.error(f"--threads {a.threads}: want 1 ... 256")
    m = re.fullmatch(r"local:(\d+)", a.scheduler)
    if not (a.scheduler == "none" or (m and 1 <= int(m.group(1)) <= 256) or re.fullmatch(r"tcp://[^\s:/]+:\d+", a.scheduler)):
        p.error(f"--scheduler {a.scheduler!r}: want none, local:N (N 1 ... 256) or tcp://HOST:PORT")
    return a


def on_signal(signum, frame):
    _native.request_stop()  # --scheduler none: the shard being made stops before its next sample
    raise Interrupted()


def main(argv=None):
    a = parse_args(sys.argv[1:] if argv is None else argv)
    job = Job(dataset=a.dataset, model=a.model, out=a.out, rig=a.rig or default_rig(), shard_size=a.shard_size,
              dtype=a.dtype, threads=a.threads, table_dir=a.table_dir, kernels=a.kernels)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    t0 = time.monotonic()
    td, interrupted, before, samples_before = None, False, 0, 0
    progress = Progress(0, 0)
    try:
        td = open_run(job)  # fails early on a bad dataset, model or OUT, before a cluster starts
        before, samples_before = td.n_shards - len(td.pending()), td.n_samples_listed()
        progress = Progress(td.n_shards, before)
        if a.scheduler == "none":
            run_inprocess(job, td, progress.shard)
        else:
            run_dask(job, td, a.scheduler, progress, a.connect_timeout)
    except Interrupted:
        interrupted = True
    except (_native.Error, ValueError, RuntimeError, OSError) as e:
        say(f"error: {e}")
        return EXIT_ERROR
    except Exception as e:  # noqa: BLE001  Dask's own (a task failing on every worker: KilledWorker, ...)
        say(f"error: {type(e).__name__}: {e}")
        return EXIT_ERROR
    if td is None:
        say("interrupted before the run was opened")
        return EXIT_INTERRUPTED
    td.remove_stale_temporaries()  # a killed worker's half-written temporary; no worker is left
    seconds = time.monotonic() - t0
    bad = td.bad()
    for b in bad:
        print(f"{PROG}: skipped sample {b['token']}: {b['error']}", file=sys.stderr)
    # From the manifest, not the progress lines: a signal may land between recording a
    # shard and printing it.
    written, samples = td.n_shards - len(td.pending()) - before, td.n_samples_listed() - samples_before
    work = time.monotonic() - progress.t0
    say(f"{td.n_shards} shards: {written} written ({samples} samples), {before} finished "
        f"before, {len(bad)} bad samples, {seconds:.2f} s in all, {samples / work:.2f} samples/s "
        f"tokenising ({work:.2f} s)"
        f"{', interrupted: run again to resume' if interrupted else ''} -> {a.out}/manifest.json")
    if interrupted:
        return EXIT_INTERRUPTED
    return 0 if td.n_samples_listed() else EXIT_NOTHING


if __name__ == "__main__":
    sys.exit(main())
