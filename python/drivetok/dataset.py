"""Token datasets (docs/datasets.md "Token datasets"): reading the shards and manifest
dt-tokenize-dataset and drivetok.batch write, and writing one in this process."""
import json
import os
import struct

import numpy as np

_DTYPES = {"F32": np.float32, "BF16": np.uint16, "I8": np.int8, "I64": np.int64, "U8": np.uint8}
MANIFEST_FORMAT = "drivetok-token-dataset 1"


def _read_safetensors(path):
    with open(path, "rb") as f:
        b = f.read()
    if len(b) < 8:
        raise ValueError(f"{path}: not a safetensors file (truncated)")
    n, = struct.unpack_from("<Q", b, 0)
    if n > len(b) - 8:
        raise ValueError(f"{path}: not a safetensors file (header length {n} past the end)")
    head = json.loads(b[8:8 + n])
    meta = head.pop("__metadata__", {})
    out = {}
    for k, v in head.items():
        a, z = v["data_offsets"]
        out[k] = np.frombuffer(b, dtype=_DTYPES[v["dtype"]], count=(z - a) // np.dtype(_DTYPES[v["dtype"]]).itemsize,
                               offset=8 + n + a).reshape(v["shape"])
    return out, meta


def bf16_to_f32(u16):
    """BF16 stored as uint16 → float32 (exact)."""
    return (np.asarray(u16, dtype=np.uint32) << 16).view(np.float32)


def read_dataset(path, as_float=True):
    """A token dataset directory → dict:
      tokens      [N, 32, 32, C]: float32 when as_float (bf16 widened, int8 times its scale),
                  else as stored (uint16 bits for bf16, int8 with `token_scale`)
      samples     per sample, in dataset order: sample_id, scene, shard, frame_id,
                  capture_timestamp_ns, cameras [{name, timestamp_ns, valid}], rig_sha256, frame_ok
      manifest    the manifest (model_sha256, precision, dtype, bad samples, ...)
    Only shards the manifest lists are read (a shard not yet listed is not finished)."""
    mpath = os.path.join(path, "manifest.json")
    try:
        with open(mpath) as f:
            m = json.load(f)
    except (OSError, ValueError) as e:
        raise ValueError(f"{mpath}: not a token dataset manifest ({e})") from None
    if m.get("format") != MANIFEST_FORMAT:
        raise ValueError(f"{mpath}: format {m.get('format')!r}, want {MANIFEST_FORMAT!r}")
    tokens, scales, samples = [], [], []
    for r in m["shards"]:
        if not r["file"]:
            continue  # every sample of that shard was bad
        t, meta = _read_safetensors(os.path.join(path, r["file"]))
        ids, scenes, rigs = json.loads(meta["samples"]), json.loads(meta["scenes"]), json.loads(meta["rig_sha256"])
        cams = json.loads(meta["cameras"])
        tokens.append(t["tokens"])
        if "token_scale" in t:
            scales.append(t["token_scale"])
        for i, s in enumerate(ids):
            valid = int(t["camera_valid"][i])
            samples.append({"sample_id": s, "scene": scenes[i], "shard": r["index"], "frame_id": int(t["frame_id"][i]),
                            "capture_timestamp_ns": int(t["capture_timestamp_ns"][i]), "rig_sha256": rigs[i],
                            "frame_ok": bool(t["frame_ok"][i]), "model_sha256": meta["model_sha256"],
                            "cameras": [{"name": c, "timestamp_ns": int(t["camera_timestamp_ns"][i][j]),
                                         "valid": bool(valid >> j & 1)} for j, c in enumerate(cams)]})
    c = tokens[0].shape[-1] if tokens else 0
    stored = np.concatenate(tokens) if tokens else np.zeros((0, 32, 32, c), np.float32)
    out = {"samples": samples, "manifest": m}
    if not as_float or m["dtype"] == "f32":
        out["tokens"] = stored
        if scales:
            out["token_scale"] = np.concatenate(scales)
    elif m["dtype"] == "bf16":
        out["tokens"] = bf16_to_f32(stored)
    else:
        out["tokens"] = stored.astype(np.float32) * np.concatenate(scales)[:, None, None, None]
    return out


def write_dataset(dataset, model, out, shard_size=64, dtype="f32", threads=1, rig=None, table_dir="",
                  kernels="auto", progress=None):
    """Tokenises a nuScenes-layout dataset into a token dataset in this process with the C++
    writer (the bytes dt-tokenize-dataset --shard-size writes), resuming a previous run in
    `out`; progress(record) is called per shard made. Returns the manifest (read_dataset's)."""
    from . import batch
    from .worker import Job
    job = Job(dataset=str(dataset), model=str(model), out=str(out), rig=str(rig or batch.default_rig()),
              shard_size=int(shard_size), dtype=dtype, threads=int(threads), table_dir=table_dir, kernels=kernels)
    td = batch.open_run(job)
    batch.run_inprocess(job, td, progress)
    td.remove_stale_temporaries()
    with open(os.path.join(str(out), "manifest.json")) as f:
        return json.load(f)
