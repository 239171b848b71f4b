"""The task drivetok.batch sends to a worker process: make one shard. A worker keeps one
dataset index and one tokenizer (model, arena, thread pool) for its whole life, made on its
first task: planning and the model's SHA-256 are paid once per process, not per shard.
(A module of its own, not drivetok.batch: `python3 -m drivetok.batch` runs that file as
__main__, and a task function must be importable by name in the worker.)"""
import os
from dataclasses import astuple, dataclass

from . import _native


@dataclass(frozen=True)
class Job:
    """What every shard of one run shares (sent with each task: a few hundred bytes)."""
    dataset: str
    model: str
    out: str
    rig: str
    shard_size: int = 64
    dtype: str = "f32"
    threads: int = 1
    table_dir: str = ""
    kernels: str = "auto"


_cached = {}  # astuple(job) -> ShardMaker, in this process


def shard_maker(job):
    key = astuple(job)
    if key not in _cached:
        _cached.clear()  # one run per process at a time: free the previous model and arena
        ds = _native.Dataset(job.dataset, job.table_dir, job.rig)
        _cached[key] = _native.ShardMaker(ds, job.model, job.threads, job.kernels, job.out, job.shard_size, job.dtype)
    return _cached[key]


def make_shard(job, k):
    """Tokenises shard k and writes its file whole (temp + rename); its manifest record,
    with the pid of the process that made it, or None if stopped."""
    rec = shard_maker(job).make(k)
    if rec is not None:
        rec["pid"] = os.getpid()
    return rec
