#!/usr/bin/python3
"""Run the PyTorch reference tokenizer and write every stage output (docs/model.md, "Stage outputs").

    /usr/bin/python3 tools/reference/run_reference.py --weights W.safetensors --rig RIG.json \
        --inputs IN.safetensors --out OUT.safetensors [--threads N] [--with-geometry] [--mode full] \
        [--camera-valid MASK]

IN holds `images` float32 [n_cams, 3, img_h, img_w] (already normalised). The config is the
weights file's __metadata__["config"]. OUT holds float32 tensors: image_features.{0,1,2},
fpn.{0..3}, bev.layer{i}.sa / .ca / bev.layer{i}, scene_tokens (channels-last), and with
--with-geometry also geometry.lidar2img [n_cams,4,4], geometry.ref_cam [n_cams,bev_h,bev_w,Z,2],
geometry.visible_any and geometry.count (0/1 and counts as float32) for debugging §3.
With --mode full (docs/model.md §6, §7; tools/reference/decoder_ref.py) OUT also holds the
decoder's and heads' outputs: decoder.token_vis (0/1), decoder.rays, decoder.view_init,
decoder.cls, decoder.scene_tokens, decoder.view_tokens, heads.occupancy, heads.rgb,
heads.depth, heads.depth_affine, heads.semantics.
--camera-valid MASK (decimal or 0x hex, bit c = camera c; default all): the frame as if only
those cameras delivered it (drivetok_ref.drop_cameras: a missing camera's visibility removed,
the per-cell count recomputed); the decoder's mask stays the rig's (docs/decoder.md).
Exits 1 with a message on bad input.
"""
import argparse
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import decoder_ref as dec  # noqa: E402
import drivetok_ref as ref  # noqa: E402
import safetensors_io  # noqa: E402


def fail(msg):
    print(f"run_reference: error: {msg}", file=sys.stderr)
    sys.exit(1)


def camera_mask(text):
    """--camera-valid: decimal digits or 0x and hex digits, as dt-run reads it."""
    hex_ = text[:2] in ("0x", "0X")
    digits = text[2:] if hex_ else text
    ok = digits != "" and all(ch in ("0123456789abcdefABCDEF" if hex_ else "0123456789") for ch in digits)
    if not ok:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a bit mask (decimal or 0x hex)")
    return int(digits, 16 if hex_ else 10)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--weights", required=True, help="weights .safetensors with __metadata__['config']")
    ap.add_argument("--rig", required=True, help="rig JSON (docs/model.md §3)")
    ap.add_argument("--inputs", required=True, help="safetensors with 'images' [n_cams,3,H,W] f32")
    ap.add_argument("--out", required=True, help="output safetensors of stage tensors")
    ap.add_argument("--threads", type=int, default=None, help="torch intra-op threads")
    ap.add_argument("--with-geometry", action="store_true", help="also write geometry.* tensors")
    ap.add_argument("--mode", choices=("tokenize", "full"), default="tokenize",
                    help="full: also run the decoder and heads (docs/model.md §6, §7)")
    ap.add_argument("--camera-valid", type=camera_mask, default=None, metavar="MASK",
                    help="cameras that delivered the frame, bit c = camera c (default: all)")
    args = ap.parse_args(argv)
    if args.threads is not None:
        if args.threads < 1:
            fail(f"--threads must be >= 1, got {args.threads}")
        torch.set_num_threads(args.threads)

    try:
        wts, meta = safetensors_io.load(args.weights)
    except (OSError, ValueError) as e:
        fail(f"cannot read weights: {e}")
    try:
        cfg = ref.config_from_metadata(meta)
        ref.check_weights(wts, cfg)
    except ValueError as e:
        fail(f"{args.weights}: {e}")
    needed = ref.weight_shapes(cfg)  # extra tensors in the file are ignored
    if args.mode == "full":
        try:
            dec.validate_decoder_config(cfg)
            dec.check_decoder_weights(wts, cfg)
        except ValueError as e:
            fail(f"{args.weights}: full mode: {e}")
        needed = {**needed, **dec.decoder_weight_shapes(cfg)}
    for name in needed:
        if wts[name].dtype.kind != "f":
            fail(f"{args.weights}: weight {name} has non-float dtype {wts[name].dtype}")
    W = {k: torch.from_numpy(np.ascontiguousarray(wts[k], dtype=np.float32)) for k in needed}

    try:
        cams = ref.load_rig(args.rig, cfg)
    except OSError as e:
        fail(f"cannot read rig: {e}")
    except ValueError as e:
        fail(f"{args.rig}: {e}")

    try:
        inputs, _ = safetensors_io.load(args.inputs)
    except (OSError, ValueError) as e:
        fail(f"cannot read inputs: {e}")
    if "images" not in inputs:
        names = list(inputs)
        fail(f"{args.inputs}: no tensor 'images' (has {len(names)}: {', '.join(names[:5])}"
             f"{' ...' if len(names) > 5 else ''})")
    images = inputs["images"]
    want = [cfg["n_cams"], 3, cfg["img_h"], cfg["img_w"]]
    if list(images.shape) != want:
        fail(f"{args.inputs}: images has shape {list(images.shape)}, config ({cfg['preset']}) needs {want}")
    if images.dtype != np.float32:
        fail(f"{args.inputs}: images must be float32, got {images.dtype}")
    if not np.all(np.isfinite(images)):
        fail(f"{args.inputs}: images contain NaN or Inf")

    geom = ref.compute_geometry(cfg, cams)
    if args.camera_valid is not None:
        if args.camera_valid >> cfg["n_cams"]:
            fail(f"--camera-valid {args.camera_valid:#x} has bits above camera {cfg['n_cams'] - 1}")
        geom = ref.drop_cameras(geom, args.camera_valid)
    out = ref.forward(W, cfg, geom, torch.from_numpy(images))
    if args.mode == "full":
        vgeom = dec.compute_view_geometry(cfg, cams)
        with torch.no_grad():
            out.update(dec.decoder_forward(W, cfg, vgeom, out["scene_tokens"]))
        out["decoder.token_vis"] = torch.from_numpy(vgeom["token_vis"].reshape(-1, 32, 32).astype(np.float32))
    tensors = {k: v.numpy().astype(np.float32) for k, v in out.items()}
    if args.with_geometry:
        bh, bw = cfg["bev_h"], cfg["bev_w"]
        n = cfg["n_cams"]
        tensors["geometry.lidar2img"] = geom["lidar2img"].astype(np.float32)
        tensors["geometry.ref_cam"] = geom["ref_cam"].reshape(n, bh, bw, cfg["z_anchors"], 2)
        tensors["geometry.visible_any"] = geom["visible_any"].reshape(n, bh, bw).astype(np.float32)
        tensors["geometry.count"] = geom["count"].reshape(bh, bw).astype(np.float32)
    bad = [k for k, v in tensors.items() if not np.all(np.isfinite(v))]
    if bad:
        fail(f"reference produced NaN/Inf in: {', '.join(bad)}")
    try:
        safetensors_io.save(args.out, tensors, metadata={"config": json.dumps(cfg),
                                                         "producer": "tools/reference/run_reference.py"})
    except OSError as e:
        fail(f"cannot write {args.out}: {e}")
    print(f"run_reference: wrote {len(tensors)} tensors to {args.out} "
          f"(preset {cfg['preset']}, cells seen by >=1 camera: {int((geom['count'] > 0).sum())}"
          f"/{geom['count'].size})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
