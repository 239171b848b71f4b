#!/usr/bin/python3
"""Golden test: compare the runtime's stage outputs with the PyTorch reference's.

    /usr/bin/python3 tests/golden/compare_stages.py --ours A.safetensors --ref B.safetensors \
        [--require name,name,...] [--differ-from C.safetensors --differ-in name,name,...]

Every tensor of REF that OURS also has is compared: shapes must be equal, neither may hold
NaN/Inf, and max|a-b| <= 1e-4 * max|b| + 1e-5 (docs/model.md, "Stage outputs").
Required names must be in both files; the default set is image_features.0..2, fpn.0..3,
bev.layer{i} for every layer REF has (and every i < enc_layers when REF's __metadata__ has the
config, as run_reference.py writes it), and scene_tokens. --require replaces that set.
--differ-from: each --differ-in stage of OURS must also differ from C's by MORE than that
bound: a guard for a golden of an option (dropped cameras: C is the run without it) that
would otherwise pass when both sides ignore the option.
Prints one line per stage and `golden: N passed, M failed`; exits 1 if anything failed.
"""
import argparse
import json
import os
import re
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools", "reference"))
import safetensors_io  # noqa: E402

REL_TOL, ABS_TOL = 1e-4, 1e-5


def default_required(ref_names, ref_meta):
    names = [f"image_features.{k}" for k in range(3)] + [f"fpn.{l}" for l in range(4)]
    layers = {int(m.group(1)) for n in ref_names if (m := re.fullmatch(r"bev\.layer(\d+)", n))}
    try:  # run_reference.py stores the config: then every encoder layer is required
        layers |= set(range(int(json.loads(ref_meta["config"])["enc_layers"])))
    except (KeyError, ValueError, TypeError):
        pass
    return names + [f"bev.layer{i}" for i in sorted(layers)] + ["scene_tokens"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--ours", required=True, help="stage outputs of the runtime")
    ap.add_argument("--ref", required=True, help="stage outputs of tools/reference/run_reference.py")
    ap.add_argument("--require", default=None,
                    help="comma-separated names that must be in both files (replaces the default set)")
    ap.add_argument("--differ-from", default=None, help="stage outputs that OURS must differ from")
    ap.add_argument("--differ-in", default="scene_tokens", help="comma-separated names for --differ-from")
    args = ap.parse_args(argv)

    files, metas = {}, {}
    sources = [("ours", args.ours), ("ref", args.ref)] + ([("differ-from", args.differ_from)] if args.differ_from else [])
    for what, path in sources:
        try:
            files[what], metas[what] = safetensors_io.load(path)
        except (OSError, ValueError) as e:
            print(f"compare_stages: cannot read --{what} {path}: {e}", file=sys.stderr)
            print("golden: 0 passed, 1 failed")
            return 1
    ours, ref = files["ours"], files["ref"]
    required = ([n for n in args.require.split(",") if n] if args.require is not None
                else default_required(ref, metas["ref"]))

    passed = failed = 0
    for name in required:
        where = [w for w, f in (("ours", ours), ("ref", ref)) if name not in f]
        if where:
            print(f"{name:<24} missing from {' and '.join(where)}  FAIL")
            failed += 1

    for name, b in ref.items():
        if name not in ours:
            if name not in required:
                print(f"{name:<24} {str(list(b.shape)):<20} not in ours, skipped")
            continue
        a = ours[name]
        if a.shape != b.shape:
            print(f"{name:<24} shape ours {list(a.shape)} != ref {list(b.shape)}  FAIL")
            failed += 1
            continue
        a64, b64 = a.astype(np.float64), b.astype(np.float64)
        bad = [w for w, x in (("ours", a64), ("ref", b64)) if not np.all(np.isfinite(x))]
        if bad:
            print(f"{name:<24} {str(list(b.shape)):<20} NaN/Inf in {' and '.join(bad)}  FAIL")
            failed += 1
            continue
        maxb = float(np.abs(b64).max()) if b64.size else 0.0
        err = float(np.abs(a64 - b64).max()) if b64.size else 0.0
        bound = REL_TOL * maxb + ABS_TOL
        ok = err <= bound
        print(f"{name:<24} {str(list(b.shape)):<20} max|b|={maxb:.4e} max|a-b|={err:.3e} "
              f"bound={bound:.3e}  {'PASS' if ok else 'FAIL'}")
        passed += ok
        failed += not ok

    if args.differ_from:
        other = files["differ-from"]
        for name in [n for n in args.differ_in.split(",") if n]:
            if name not in ours or name not in other or ours[name].shape != other[name].shape:
                print(f"{name:<24} not in both --ours and --differ-from with one shape  FAIL")
                failed += 1
                continue
            a64, c64 = ours[name].astype(np.float64), other[name].astype(np.float64)
            diff = float(np.abs(a64 - c64).max())
            bound = REL_TOL * float(np.abs(c64).max()) + ABS_TOL
            ok = diff > bound
            print(f"{name:<24} differs from --differ-from: max|a-c|={diff:.3e} must exceed {bound:.3e}  "
                  f"{'PASS' if ok else 'FAIL (the option changed nothing)'}")
            passed += ok
            failed += not ok

    only_ours = [n for n in ours if n not in ref]
    if only_ours:
        print(f"note: {len(only_ours)} tensor(s) only in ours, not compared: {', '.join(only_ours[:8])}"
              + (" ..." if len(only_ours) > 8 else ""))
    if passed + failed == 0:
        print("compare_stages: the two files have no tensor in common")
        failed = 1
    print(f"golden: {passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
