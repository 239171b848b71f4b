#!/usr/bin/python3
"""A few training steps on one synthetic sample lower the paper's loss (tools/train), and the
trained file keeps every weight name and shape (so dt-quant reads it). Seconds, not a training run.
    /usr/bin/python3 tests/train/test_train_steps.py BUILD_DIR
"""
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, os.path.join(ROOT, "tools", "train"))
sys.path.insert(0, os.path.join(ROOT, "tests", "lib"))
import model as M  # noqa: E402
import train as T  # noqa: E402
from checks import check, finish  # noqa: E402


# A few steps on one sample (the paper's heads need a smaller step than 1e-3 to fall steadily).
STEPS = 10


def main():
    build = sys.argv[1] if len(sys.argv) > 1 else "build"
    with tempfile.TemporaryDirectory() as d:
        subprocess.run([f"{build}/bin/dt-synth", "--seed", "3", "--frames", "1", "-o", f"{d}/data",
                        "--vis-scale", "1"], check=True, capture_output=True)
        subprocess.run([f"{build}/bin/dt-init", "--preset", "tiny", "--seed", "2", "-o", f"{d}/init.safetensors"],
                       check=True, capture_output=True)
        rc = T.main(["--init", f"{d}/init.safetensors", "--data", f"{d}/data", "--out", f"{d}/out.safetensors",
                     "--steps", str(STEPS), "--warmup", "1", "--lr", "3e-4", "--eval-scenes", "0", "--log", f"{d}/log.jsonl",
                     "--threads", "2"])
        check(f"train.py: {STEPS} steps run", rc == 0, f"exit {rc}")
        if rc != 0:
            return finish("train")
        recs = [json.loads(line) for line in open(f"{d}/log.jsonl")]
        first, last = recs[0]["loss"], recs[-1]["loss"]
        check(f"the loss goes down by 20 % in {STEPS} steps", last < 0.8 * first,
              f"loss {first:.3f} -> {last:.3f} in {len(recs)} steps: " + ", ".join(f"{r['loss']:.2f}" for r in recs))
        W0, _ = M.load_weights(f"{d}/init.safetensors")
        W1, _ = M.load_weights(f"{d}/out.safetensors")
        same = W0.keys() == W1.keys() and all(W0[k].shape == W1[k].shape for k in W0)
        check("the trained file keeps every weight name and shape", same, f"{len(W0)} vs {len(W1)} tensors")
        changed = sum(int(not (W0[k] == W1[k]).all()) for k in W0 if k in W1)
        check("over 90 % of the tensors are trained", changed > 0.9 * len(W0), f"{changed} of {len(W0)}")
        q = subprocess.run([f"{build}/bin/dt-quant", "--precision", "fp32", f"{d}/out.safetensors", "-o", f"{d}/m.dtm"],
                           capture_output=True, text=True)
        check("dt-quant reads the trained weights", q.returncode == 0, f"exit {q.returncode}: {q.stderr.strip()[-160:]}")
        check_ema(d)
    return finish("train")


def check_ema(d):
    """--ema: the written weights are decay·average + (1 − decay)·new at every step; 1 is refused."""
    import torch
    ema = {"w": torch.tensor([1.0, -2.0])}
    T.update_ema(ema, {"w": torch.tensor([3.0, 2.0])}, 0.75)
    check("EMA update: 0.75·[1, −2] + 0.25·[3, 2] = [1.5, −1]", torch.allclose(ema["w"], torch.tensor([1.5, -1.0])),
          f"{ema['w'].tolist()}")
    rc = T.main(["--init", f"{d}/init.safetensors", "--data", f"{d}/data", "--out", f"{d}/x.safetensors", "--ema", "1"])
    check("--ema 1 is refused (a decay of 1 never learns)", rc == 2 and not os.path.exists(f"{d}/x.safetensors"),
          f"exit {rc}")


if __name__ == "__main__":
    sys.exit(main())
