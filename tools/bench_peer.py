#!/usr/bin/python3
"""The PyTorch peer of dt-bench: times the reference model (tools/reference/drivetok_ref.py,
fp32) on the same weights, rig, inputs and thread count, and writes JSON.

    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE /usr/bin/python3 tools/bench_peer.py \
        --weights W.safetensors --rig RIG.json --inputs IN.safetensors --threads 2 --repeat 3 --json OUT.json

Timed (median of --repeat runs, after one warm-up): `forward` (the whole tokenizer, as
run_reference.py runs it), `vit` (the image encoder alone) and `msda_ca` (one spatial
cross-attention sampling pass at the model's shape: every camera's visible cells through
mmcv's grid_sample version, as encoder_layer does it).
"""
import argparse
import json
import os
import statistics
import sys
import time

import numpy as np
import torch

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
        res["forward_s"] = timed(lambda: ref.forward(W, cfg, geom, images), a.repeat)
        res["vit_s"] = timed(lambda: ref.vit(images, W, cfg), a.repeat)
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
