#!/usr/bin/python3
"""The PyTorch peer of dt-bench: times the reference model (tools/reference/drivetok_ref.py,
fp32) on the same weights, rig, inputs and thread count, and writes JSON.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE /usr/bin/python3 tools/bench_peer.py \
        --weights W.safetensors --rig RIG.json --inputs IN.safetensors --threads 2 --repeat 3 --json OUT.json

Timed (median of --repeat runs, after one warm-up): `forward` (the whole tokenizer, as
run_reference.py runs it), `vit` (the image encoder alone) and `msda_ca` (one spatial
cross-attention sampling pass at the model's shape: every camera's visible cells through
mmcv's grid_sample version, as encoder_layer does it).

`forward` and `vit` are timed on four PyTorch CPU paths, each reported under `paths`:
  eager_fp32          the reference as written (OpenBLAS/oneDNN GEMMs through F.linear)
  torchscript_onednn  torch.jit.trace → freeze → optimize_for_inference (oneDNN fusions)
  bf16_autocast       torch.autocast("cpu", bfloat16) around the eager code
  int8_dynamic        every F.linear as quantized.linear_dynamic on per-channel int8 weights
                      prepacked once (what quantize_dynamic does to nn.Linear; fbgemm/oneDNN)
A path that fails to build (a trace that does not go through) is reported with its error.
The top-level `forward_s` and `vit_s` are the FASTEST path's (dt-bench divides by them:
the peer is the strongest PyTorch path, not the reference as written); `forward_path` and
`vit_path` name it.
"""
import argparse
import contextlib
import json
import os
import statistics
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "reference"))
import drivetok_ref as ref  # noqa: E402
import safetensors_io  # noqa: E402
from msda_mmcv import multi_scale_deformable_attn_pytorch as msda  # noqa: E402


def timed(fn, repeat):
    fn()  # warm-up
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


class Int8DynamicLinear:
    """A stand-in for torch.nn.functional inside drivetok_ref whose `linear` runs PyTorch's
    dynamic int8 Linear (activations quantised per call, weights per output channel, packed
    once per weight tensor); every other function is torch.nn.functional's."""

    def __init__(self):
        self.packed = {}

    def __getattr__(self, name):
        return getattr(F, name)

    def linear(self, x, w, b=None):
        key = (w.data_ptr(), None if b is None else b.data_ptr())
        if key not in self.packed:
            scale = w.abs().amax(dim=1).clamp(min=1e-8) / 127.0
            qw = torch.quantize_per_channel(w, scale, torch.zeros_like(scale, dtype=torch.int64), 0, torch.qint8)
            self.packed[key] = torch.ops.quantized.linear_prepack(qw, b)
        shape = x.shape
        y = torch.ops.quantized.linear_dynamic(x.reshape(-1, shape[-1]).contiguous(), self.packed[key])
        return y.reshape(*shape[:-1], y.shape[-1])


@contextlib.contextmanager
def int8_linears():
    saved = ref.F
    ref.F = Int8DynamicLinear()
    try:
        yield
    finally:
        ref.F = saved


class Traced(torch.nn.Module):
    def __init__(self, fn):
        super().__init__()
        self.fn = fn

    def forward(self, x):
        return self.fn(x)


def torchscript(fn, example):
    m = torch.jit.trace(Traced(fn).eval(), (example,), check_trace=False, strict=False)
    return torch.jit.optimize_for_inference(torch.jit.freeze(m))


def flat(out):
    """Every tensor of an output (tensor, dict, list or tuple) as one fp32 vector."""
    if isinstance(out, torch.Tensor):
        return out.detach().float().reshape(-1)
    items = out.values() if isinstance(out, dict) else out
    return torch.cat([flat(o) for o in items if isinstance(o, (torch.Tensor, dict, list, tuple))])


def time_paths(fwd, vit, images, repeat):
    """{path: {"forward_s", "vit_s"} or {"error"}} for the four paths."""
    paths = {}

    want = {}

    def run(name, make):
        try:
            f, v = make()
            got = {"forward": flat(f(images)), "vit": flat(v(images))}
            want.update(want or got)  # the eager path runs first: the others are compared with it
            paths[name] = {"forward_s": timed(lambda: f(images), repeat), "vit_s": timed(lambda: v(images), repeat)}
            for k in got:  # a fast path that computes something else is no peer: its error is reported
                paths[name][k + "_rel_err"] = float((got[k] - want[k]).norm() / want[k].norm().clamp(min=1e-30))
        except Exception as e:  # a path that cannot be built is reported, not fatal
            paths[name] = {"error": f"{type(e).__name__}: {str(e).splitlines()[0][:200] if str(e) else ''}"}

    run("eager_fp32", lambda: (fwd, vit))
    run("torchscript_onednn", lambda: (torchscript(fwd, images), torchscript(vit, images)))

    def bf16(fn):
        def go(x):
            with torch.autocast("cpu", dtype=torch.bfloat16):
                return fn(x)
        return go
    run("bf16_autocast", lambda: (bf16(fwd), bf16(vit)))

    def int8(fn):
        def go(x):
            with int8_linears():
                return fn(x)
        return go
    run("int8_dynamic", lambda: (int8(fwd), int8(vit)))
    return paths


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", required=True)
    ap.add_argument("--rig", required=True)
    ap.add_argument("--inputs", required=True)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", required=True)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    wts, meta = safetensors_io.load(a.weights)
    cfg = ref.config_from_metadata(meta)
    W = {k: torch.from_numpy(np.ascontiguousarray(wts[k], dtype=np.float32)) for k in ref.weight_shapes(cfg)}
    cams = ref.load_rig(a.rig, cfg)
    images = torch.from_numpy(safetensors_io.load(a.inputs)[0]["images"])
    geom = ref.compute_geometry(cfg, cams)
    res = {"threads": a.threads, "torch": torch.__version__, "preset": cfg["preset"],
           "libblas": os.path.realpath("/usr/lib/x86_64-linux-gnu/libblas.so.3"),
           "env_OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
           "env_OPENBLAS_L2_SIZE": os.environ.get("OPENBLAS_L2_SIZE")}
    with torch.no_grad():
        paths = time_paths(lambda x: ref.forward(W, cfg, geom, x), lambda x: ref.vit(x, W, cfg), images, a.repeat)
        res["paths"] = paths
        ok = {k: v for k, v in paths.items() if "error" not in v}
        if "eager_fp32" not in ok:
            sys.exit(f"bench_peer: the reference itself failed: {paths['eager_fp32']['error']}")
        for key in ("forward", "vit"):
            best = min(ok, key=lambda k: ok[k][key + "_s"])
            res[key + "_s"], res[key + "_path"] = ok[best][key + "_s"], best
        # One cross-attention sampling pass with the model's shapes.
        C, ch, cl, cp, Z = cfg["c_bev"], cfg["ca_heads"], cfg["ca_levels"], cfg["ca_points"], cfg["z_anchors"]
        N = cfg["bev_h"] * cfg["bev_w"]
        lv = torch.tensor(ref.derived(cfg)["levels"], dtype=torch.int64)
        K = int((lv[:, 0] * lv[:, 1]).sum())
        g = torch.Generator().manual_seed(1)
        V = torch.randn(cfg["n_cams"], K, ch, C // ch, generator=g)
        off = torch.randn(N, ch, cl, cp, 2, generator=g)
        aw = torch.softmax(torch.randn(N, ch, cl * cp, generator=g), -1).view(N, ch, cl, cp)
        norm = lv.flip(-1).to(torch.float32)
        ref_cam = torch.from_numpy(geom["ref_cam"])
        anchor = torch.arange(cp) % Z

        def ca_pass():
            slots = torch.zeros(N, C)
            for c in range(cfg["n_cams"]):
                idx = torch.from_numpy(np.nonzero(geom["visible_any"][c])[0])
                loc = ref_cam[c, idx][:, anchor].view(-1, 1, 1, cp, 2) + off[idx] / norm.view(1, 1, cl, 1, 2)
                slots.index_add_(0, idx, msda(V[c:c + 1], lv, loc.clamp(-1.0, 2.0)[None], aw[idx][None])[0])
            return slots
        res["msda_ca_s"] = timed(ca_pass, a.repeat)
        res["msda_ca_pairs"] = int(geom["visible_any"].sum())
    with open(a.json, "w") as f:
        json.dump(res, f, indent=1)
    print(json.dumps(res))


if __name__ == "__main__":
    main()
