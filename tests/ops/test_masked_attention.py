#!/usr/bin/python3
"""`dt-op masked_attention` against a dense PyTorch softmax reference (run as a script, no pytest).

    /usr/bin/python3 tests/ops/test_masked_attention.py [--dt-op build/bin/dt-op] [--filter SUBSTR]

Contract (tools/dt_op_main.cc, docs/model.md §6): inputs q, k, v f32 [heads, N, head_dim], mask u8
[Nq, Nk] (1 = may attend), optional tile i64 [2]; outputs out f32 [heads, Nq, head_dim] =
softmax(q k^T / sqrt(head_dim)) v with masked weights exactly 0 and zero rows where nothing is
allowed, and tiles i64 [3] (tile pairs summarised none / all / mixed). The reference runs in
float64; the bound is max|out - ref| <= 1e-5 * max|v| + 1e-6 (outputs are convex combinations
of v rows). Cases: mask densities 0, 0.1, 0.5 and 1, fully masked rows, N not a multiple of the
tile, several tilings, large scores, NaN in keys that every query masks, and malformed inputs
(which must fail with a message, never crash).
Prints one line per case and `masked_attention: N passed, M failed`; exits 1 on any failure.
"""
import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np
import torch

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "tools", "reference"))
import safetensors_io  # noqa: E402

G = torch.Generator().manual_seed(4321)


def reference(q, k, v, mask):
    """Dense float64 masked softmax attention; rows that allow nothing give zeros."""
    q, k, v = q.double(), k.double(), torch.nan_to_num(v.double(), nan=0.0)  # masked weights are exactly 0
    m = mask.bool()
    s = (q @ torch.nan_to_num(k, nan=0.0).transpose(-1, -2)) / np.sqrt(q.shape[-1])
    s = s.masked_fill(~m, float("-inf"))
    a = torch.softmax(s, -1)
    a = torch.where(m.any(-1, keepdim=True), a, torch.zeros_like(a))
    return (a @ v).float()


def problem(heads, nq, nk, hd, density, scale=1.0):
    q = torch.randn(heads, nq, hd, generator=G) * scale
    k = torch.randn(heads, nk, hd, generator=G) * scale
    v = torch.randn(heads, nk, hd, generator=G)
    mask = (torch.rand(nq, nk, generator=G) < density).to(torch.uint8)
    return {"q": q, "k": k, "v": v, "mask": mask}


def with_tile(inp, tq, tk):
    return dict(inp, tile=torch.tensor([tq, tk], dtype=torch.int64))


def empty_rows(inp, rows):
    inp["mask"][rows] = 0
    return inp


def nan_in_dead_keys(inp, keys):
    inp["mask"][:, keys] = 0
    inp["k"][:, keys] = float("nan")
    inp["v"][:, keys] = float("nan")
    return inp


def build_cases():
    cases = {}
    for d in (0.0, 0.1, 0.5, 1.0):
        for heads, nq, nk, hd in ((1, 1, 1, 1), (2, 70, 130, 8), (3, 64, 64, 16), (1, 129, 65, 32), (2, 5, 200, 4)):
            cases[f"density {d}: heads {heads} Nq {nq} Nk {nk} hd {hd}"] = problem(heads, nq, nk, hd, d)
    cases["fully masked rows (first, middle, last; tile 64)"] = empty_rows(problem(2, 130, 90, 8, 0.4), [0, 63, 64, 129])
    cases["fully masked rows, tile 7x5"] = with_tile(empty_rows(problem(1, 40, 33, 8, 0.3), [0, 6, 7, 39]), 7, 5)
    cases["Nq=Nk=1000 (not a multiple of 64), density 0.1"] = problem(1, 1000, 1000, 8, 0.1)
    cases["tile 1x1"] = with_tile(problem(1, 17, 23, 4, 0.5), 1, 1)
    cases["tile 300x300 (one tile)"] = with_tile(problem(2, 70, 130, 8, 0.5), 300, 300)
    cases["tile 13x64"] = with_tile(problem(1, 100, 100, 16, 0.5), 13, 64)
    cases["large scores (|s| ~ 100)"] = problem(1, 50, 300, 16, 0.7, scale=5.0)
    cases["NaN in keys every query masks"] = nan_in_dead_keys(problem(2, 60, 100, 8, 0.6), list(range(20, 45)))
    bad = problem(1, 4, 6, 2, 0.5)
    cases.update({
        "error: missing mask": {k: v for k, v in bad.items() if k != "mask"},
        "error: mask is f32": dict(bad, mask=bad["mask"].float()),
        "error: mask [Nk, Nq]": dict(bad, mask=bad["mask"].T.contiguous()),
        "error: mask value 2": dict(bad, mask=bad["mask"] * 2),
        "error: k heads differ": dict(bad, k=torch.randn(2, 6, 2)),
        "error: v shape differs from k": dict(bad, v=torch.randn(1, 5, 2)),
        "error: q is 2-D": dict(bad, q=torch.randn(4, 2)),
        "error: tile 0": with_tile(bad, 0, 4),
        "error: tile [3]": dict(bad, tile=torch.tensor([1, 2, 3], dtype=torch.int64)),
    })
    return cases


def run(dt_op, inputs, workdir, op="masked_attention"):
    in_path, out_path = os.path.join(workdir, "in.safetensors"), os.path.join(workdir, "out.safetensors")
    safetensors_io.save(in_path, {k: v.numpy() for k, v in inputs.items()})
    if os.path.exists(out_path):
        os.remove(out_path)
    r = subprocess.run([dt_op, op, "--inputs", in_path, "-o", out_path], capture_output=True, text=True, timeout=300)
    return r.returncode, out_path, r.stderr.strip()


def check(dt_op, name, inp, workdir):
    rc, out_path, err = run(dt_op, inp, workdir)
    if rc < 0:
        return False, f"killed by signal {-rc} (crash): {err[:200]}"
    if name.startswith("error:"):
        if rc == 0:
            return False, "exit 0 on invalid input"
        return (True, f"exit {rc}: {err.splitlines()[-1][:100]}") if err else (False, f"exit {rc}, no message")
    if rc != 0:
        return False, f"exit {rc}: {err[:300]}"
    out, _ = safetensors_io.load(out_path)
    got, tiles = torch.from_numpy(out["out"]), out["tiles"].tolist()
    want = reference(inp["q"], inp["k"], inp["v"], inp["mask"])
    if list(got.shape) != list(want.shape):
        return False, f"out shape {list(got.shape)} != {list(want.shape)}"
    if not torch.isfinite(got).all():
        return False, "NaN/Inf in out"
    vmax = float(torch.nan_to_num(inp["v"], nan=0.0).abs().max())
    err_ = float((got - want).abs().max()) if got.numel() else 0.0
    bound = 1e-5 * vmax + 1e-6
    rows = ~inp["mask"].bool().any(-1)
    if rows.any() and float(got[:, rows].abs().max()) != 0.0:
        return False, "a fully masked row is not exactly zero"
    density = float(inp["mask"].float().mean())
    if density == 0.0 and tiles[1] + tiles[2] != 0:
        return False, f"density 0 but tiles {tiles} (none/all/mixed)"
    if density == 1.0 and tiles[0] + tiles[2] != 0:
        return False, f"density 1 but tiles {tiles} (none/all/mixed)"
    return err_ <= bound, f"max err {err_:.2e} bound {bound:.2e} tiles none/all/mixed {tiles}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dt-op", default=os.path.join(ROOT, "build", "bin", "dt-op"))
    ap.add_argument("--filter", default="")
    args = ap.parse_args(argv)
    passed = failed = 0
    with tempfile.TemporaryDirectory() as work:
        for name, inp in build_cases().items():
            if args.filter not in name:
                continue
            ok, detail = check(args.dt_op, name, inp, work)
            print(f"{'PASS' if ok else 'FAIL'}  {name}: {detail}")
            passed += ok
            failed += not ok
    print(f"masked_attention: {passed} passed, {failed} failed")
    return 1 if failed or passed == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
