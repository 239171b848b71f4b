#!/usr/bin/env python3
"""dt-vis --mask writes what it claims: the PNG's content, cell by cell, against the PyTorch
reference's token visibility (tools/reference/decoder_ref.py, an independent float64
formulation of the same test), and the per-camera counts dt-vis prints against the same.

  /usr/bin/python3 tests/cli/check_vis_png.py BUILD_DIR [PRESET] [RIG]

The PNG is decoded here (zlib + the five PNG row filters; no libpng, no PIL), so a writer
that emits a valid but wrong picture, or a wrong count, fails. Each 16x16 token cell is
sampled at pixel (+3, +3) of the cell, off the token grid lines (every 16th pixel, dimmed),
or (+3, +12) where (+3, +3) falls in the white ego square in the middle of the picture.
"""
import os
import re
import subprocess
import sys
import tempfile
import zlib

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools", "reference"))
import decoder_ref  # noqa: E402
import drivetok_ref as ref  # noqa: E402


def decode_png(data):
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, hdr = 8, b"", None
    while pos < len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        if zlib.crc32(kind + body) != int.from_bytes(data[pos + 8 + n:pos + 12 + n], "big"):
            raise AssertionError(f"bad CRC in chunk {kind!r}")
        if kind == b"IHDR":
            hdr = body
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    W, H = int.from_bytes(hdr[0:4], "big"), int.from_bytes(hdr[4:8], "big")
    assert hdr[8] == 8 and hdr[9] == 2 and hdr[12] == 0, "expected 8-bit RGB, not interlaced"
    raw, bpp, stride = zlib.decompress(idat), 3, W * 3
    out = np.zeros((H, stride), dtype=np.int32)
    prev = np.zeros(stride, dtype=np.int32)
    for y in range(H):
        f = raw[y * (stride + 1)]
        line = np.frombuffer(raw, dtype=np.uint8, count=stride, offset=y * (stride + 1) + 1).astype(np.int32)
        if f in (0, 1, 2):  # none, sub, up: vectorised
            if f == 2:
                line = line + prev
            elif f == 1:
                line = np.cumsum(line.reshape(W, bpp), axis=0).reshape(-1)
            out[y] = prev = line & 255
            continue
        cur = np.zeros(stride, dtype=np.int32)
        for x in range(stride):
            a = cur[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            if f == 0:
                p = 0
            elif f == 1:
                p = a
            elif f == 2:
                p = b
            elif f == 3:
                p = (a + b) // 2
            elif f == 4:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            else:
                raise AssertionError(f"bad filter {f}")
            cur[x] = (line[x] + p) & 255
        out[y] = cur
        prev = cur
    return out.reshape(H, W, 3)


def main():
    build = sys.argv[1] if len(sys.argv) > 1 else "build"
    preset = sys.argv[2] if len(sys.argv) > 2 else "ecu"
    rig = sys.argv[3] if len(sys.argv) > 3 else "firmware/rigs/nuscenes6.json"
    with tempfile.TemporaryDirectory() as t:
        png = os.path.join(t, "mask.png")
        r = subprocess.run([os.path.join(build, "bin", "dt-vis"), "--preset", preset, "--rig", rig, "--mask", png,
                            "--scale", "16"], capture_output=True, text=True)
        if r.returncode != 0:
            print(f"dt-vis exited {r.returncode}: {r.stderr}")
            return 1
        with open(png, "rb") as f:
            img = decode_png(f.read())
    cfg = ref.preset_config(preset)
    vis = decoder_ref.compute_view_geometry(cfg, ref.load_rig(rig, cfg))["token_vis"].reshape(-1, 32, 32)  # [cam][h][w]
    colours = [tuple(int(v) for v in m.groups()) for m in
               re.finditer(r"colour \(\s*(\d+),\s*(\d+),\s*(\d+)\)", r.stdout)]
    counts = [int(m.group(1)) for m in re.finditer(r"sees\s+(\d+) of 1024", r.stdout)]
    errors = []
    if len(colours) != cfg["n_cams"] or len(counts) != cfg["n_cams"]:
        errors.append(f"dt-vis printed {len(colours)} colours and {len(counts)} counts for {cfg['n_cams']} cameras")
    assert img.shape == (512, 512, 3), img.shape
    for c in range(min(len(counts), cfg["n_cams"])):
        if counts[c] != int(vis[c].sum()):
            errors.append(f"camera {c}: dt-vis says it sees {counts[c]} tokens, the reference {int(vis[c].sum())}")
    bad = 0
    for h in range(32):
        for w in range(32):
            seen = [c for c in range(len(colours)) if vis[c, h, w]]
            want = [sum(colours[c][k] for c in seen) // len(seen) if seen else 0 for k in range(3)]
            r0, q0 = (31 - w) * 16 + 3, (31 - h) * 16 + 3  # rows along x (up = +x), columns along y (left = +y)
            if abs(r0 - 256) < 11 and abs(q0 - 256) < 6:  # the ego square (dt-vis: |r - H/2| < H/50 + 1, |q - W/2| < W/100 + 1)
                q0 += 9
            got = [int(v) for v in img[r0, q0]]
            if got != want:
                bad += 1
                if bad <= 5:
                    errors.append(f"token (h {h}, w {w}): pixel {got}, expected {want} (cameras {seen})")
    if bad:
        errors.append(f"{bad} of 1024 token cells with the wrong colour")
    seen_any = int(vis.any(0).sum())
    if errors:
        print("vis-png: FAIL\n  " + "\n  ".join(errors))
        return 1
    print(f"vis-png: PASS: {preset} on {os.path.basename(rig)}: 1024 token cells' colours and the {cfg['n_cams']} "
          f"per-camera counts ({', '.join(map(str, counts))}) equal the PyTorch reference's visibility "
          f"({seen_any} tokens seen by a camera)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
