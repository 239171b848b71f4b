#!/usr/bin/python3
"""Trains DriveTok end to end on dt-synth samples with the paper's losses (docs/training.md).

    /usr/bin/python3 tools/train/train.py --init INIT.safetensors --data DIR --out OUT.safetensors \
        [--steps N] [--lr LR] [--warmup W] [--seed S] [--no-mask] [--eval-every K] [--eval-scenes M]
        [--log LOG.jsonl] [--threads T] [--ema DECAY]

INIT is any weights file with a config (dt-init's seeded weights): every tensor the reference
needs is trained, with its name and shape, so the output goes straight into dt-quant. DIR holds
train/ and heldout/ (dt-synth). AdamW (β 0.9/0.999, weight decay 0.01 on matrices), linear
warm-up then cosine decay to 5 % of LR, global gradient-norm clip 35 (the paper's), one sample
(six cameras) per step, samples in a seeded random order. The log has one JSON object per line:
{"step", "lr", "loss", "rgb", "depth", "sem", "occ", "seconds"} and, every K steps and at the
end, {"eval": {metrics on M held-out scenes}}. With --ema DECAY the weights written (and
evaluated) are an exponential moving average of the trained ones (Polyak averaging: it removes
most of the step-to-step noise of one-sample steps; the raw weights only drive the optimiser).
"""
import argparse
import json
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import evaluate as E  # noqa: E402
import losses as L  # noqa: E402
import model as M  # noqa: E402


def to_torch(t):
    return {"images": torch.from_numpy(t["images"]), "depth": torch.from_numpy(t["depth"]),
            "semantics": torch.from_numpy(t["semantics"].astype(np.int64)),
            "occupancy": torch.from_numpy(t["occupancy"].astype(np.int64))}


@torch.no_grad()
def update_ema(ema, W, decay):
    for k, v in W.items():
        ema[k].mul_(decay).add_(v.detach(), alpha=1.0 - decay)


def train(a, log):
    torch.manual_seed(a.seed)
    np.random.seed(a.seed)
    W, cfg = M.load_weights(a.init)
    for t in W.values():
        t.requires_grad_(True)
    train_files = E.sample_files(os.path.join(a.data, "train"))
    held_files = E.sample_files(os.path.join(a.data, "heldout"), a.eval_scenes) if a.eval_scenes else []
    _, meta = E.load_sample(train_files[0])
    g = M.Geometry(cfg, json.loads(meta["rig"]), mask=not a.no_mask)
    opt = torch.optim.AdamW(M.parameter_groups(W, 0.01), lr=a.lr, betas=(0.9, 0.999))
    gen = torch.Generator().manual_seed(a.seed)
    ema = {k: v.detach().clone() for k, v in W.items()} if a.ema else None
    rng = np.random.RandomState(a.seed)
    order = []
    t0 = time.time()
    for step in range(a.steps):
        if not order:
            order = list(rng.permutation(len(train_files)))
        t, _ = E.load_sample(train_files[order.pop()])
        sample = to_torch(t)
        lr = M.cosine_lr(step, a.steps, a.lr, a.warmup)
        for grp in opt.param_groups:
            grp["lr"] = lr
        out = M.forward(W, cfg, g, sample["images"])
        loss, parts = L.total_loss(out, sample, gen)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(list(W.values()), 35.0)
        opt.step()
        if ema is not None:
            update_ema(ema, W, a.ema)
        rec = {"step": step, "lr": lr, "loss": float(loss), **parts, "seconds": round(time.time() - t0, 1)}
        log(rec)
        if a.eval_every and (step + 1) % a.eval_every == 0 and step + 1 < a.steps:
            log({"step": step, "eval": E.evaluate(ema or W, cfg, g, held_files)})
    if ema is not None:
        W = ema
    final = None
    if held_files:
        final = E.evaluate(W, cfg, g, held_files)
        log({"step": a.steps - 1, "eval": final, "seconds": round(time.time() - t0, 1)})
    M.save_weights(a.out, W, cfg, {"trained_steps": str(a.steps), "mask": str(not a.no_mask).lower(),
                                   "seed": str(a.seed), "ema": str(a.ema)})
    return final


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--init", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--warmup", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-mask", action="store_true", help="dense decoder attention (the paper's ablation)")
    ap.add_argument("--eval-every", type=int, default=0)
    ap.add_argument("--eval-scenes", type=int, default=8, help="held-out scenes evaluated (0: none)")
    ap.add_argument("--log", default=None)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--ema", type=float, default=0.0, help="write an EMA of the weights with this decay (0: off)")
    a = ap.parse_args(argv)
    if a.steps < 1 or a.lr <= 0 or a.warmup < 1 or not 0.0 <= a.ema < 1.0:
        print("train: --steps and --warmup must be >= 1, --lr > 0, 0 <= --ema < 1", file=sys.stderr)
        return 2
    torch.set_num_threads(a.threads)
    logf = open(a.log, "w") if a.log else None

    def log(rec):
        line = json.dumps(rec)
        if logf:
            logf.write(line + "\n")
            logf.flush()
        if "eval" in rec:
            e = rec["eval"]
            print(f"train: step {rec['step'] + 1} held-out: PSNR {e['psnr']:.2f} SSIM {e['ssim']:.3f} "
                  f"AbsRel {e['absrel']:.3f} d1 {e['delta1']:.3f} sem mIoU {e['sem_miou']:.2f} "
                  f"occ IoU {e['occ_iou']:.2f} mIoU {e['occ_miou']:.2f}", flush=True)
        elif rec["step"] % 10 == 0:
            print(f"train: step {rec['step']} loss {rec['loss']:.4f} (rgb {rec['rgb']:.3f} depth {rec['depth']:.3f} "
                  f"sem {rec['sem']:.3f} occ {rec['occ']:.3f}) lr {rec['lr']:.2e} {rec['seconds']}s", flush=True)

    try:
        train(a, log)
    except (OSError, ValueError, KeyError) as e:
        print(f"train: error: {e}", file=sys.stderr)
        return 1
    finally:
        if logf:
            logf.close()
    print(f"train: wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
