#!/usr/bin/env python3
"""The Python package (python/drivetok, docs/datasets.md "Python"), imported from the checkout
(build/python + python) and from `make install-python`:

- Tokenizer on a fixture sample's JPEGs (decoded by OpenCV, RGB, 400x225, with the rig its
  calibration came from) gives dt-tokenize-dataset's tokens bit for bit; on the model input
  (float32 [6, 3, H, W]) dt-run's scene tokens bit for bit, also from a float64 or
  non-contiguous array (converted); 1 and 2 threads the same;
- read_tokens: the tokens and provenance of a .dtt (sample id, camera names and times, model
  SHA-256 = sha256sum of the model); a version-2 file reads with provenance None;
- read_dataset: shards of each dtype back as the .dtt tokens (f32 bit for bit, bf16 widened =
  the f32 value rounded to nearest even, int8 within half a step), per-sample provenance; write_dataset writes
  dt-tokenize-dataset's bytes;
- bad input: a missing model or rig, a wrong image shape, a wrong camera count give
  drivetok.Error / ValueError naming the problem.

  tests/python/test_package.py [BUILD_DIR]"""
import glob, hashlib, json, os, shutil, struct, subprocess, sys, tempfile

import numpy as np

BUILD = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else "build")
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(REPO, "tests", "lib"))
from checks import check, finish  # noqa: E402
from nuscenes_tables import key_frames, table  # noqa: E402

sys.path[:0] = [os.path.join(BUILD, "python"), os.path.join(REPO, "python")]
NAMES = ["CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT"]
NATIVE_RIG = os.path.join(REPO, "firmware", "rigs", "nuscenes6_native.json")


def run(*args, **kw):
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=300, **kw)
    return p.returncode, p.stdout + p.stderr


def tool(name):
    return os.path.join(BUILD, "bin", name)




def read_safetensors(path):
    b = open(path, "rb").read()
    n, = struct.unpack_from("<Q", b, 0)
    head = json.loads(b[8:8 + n])
    head.pop("__metadata__", None)
    return {k: np.frombuffer(b[8 + n + v["data_offsets"][0]:8 + n + v["data_offsets"][1]], np.float32).reshape(v["shape"])
            for k, v in head.items() if v["dtype"] == "F32"}


def check_tokenizer(drivetok, work, root, model, ref):
    import cv2
    sample = table(root, "sample")[0]["token"]  # scene 0: calibrated exactly as nuscenes6_native.json
    frames = key_frames(root)[sample]
    images = [cv2.cvtColor(cv2.imread(os.path.join(root, frames[n]["filename"])), cv2.COLOR_BGR2RGB) for n in NAMES]
    want = np.fromfile(f"{ref}/{sample}.dtt", np.float32, offset=576).reshape(32, 32, -1)
    for threads in (1, 2):
        tok = drivetok.Tokenizer(model, NATIVE_RIG, threads=threads)
        got = tok(images)
        check(f"Tokenizer on the fixture's JPEGs ({threads} thread(s)) = dt-tokenize-dataset's tokens bit for bit",
              got.shape == want.shape and np.array_equal(got.view(np.uint32), want.view(np.uint32)),
              f"max |difference| {float(np.abs(got - want).max()) if got.shape == want.shape else -1:g}")
    check("Tokenizer: model hash = sha256sum of the model, precision fp32",
          tok.model_sha256 == hashlib.sha256(open(model, "rb").read()).hexdigest() and tok.precision == "fp32",
          tok.model_sha256)

    # The model input itself: dt-run on a dt-init frame set.
    subprocess.run([tool("dt-init"), "--preset", "tiny", "--seed", "5", "-o", f"{work}/unused.safetensors",
                    "--inputs-out", f"{work}/in.safetensors"], check=True, capture_output=True)
    rc, text = run(tool("dt-run"), "--model", model, "--inputs", f"{work}/in.safetensors", "-o", f"{work}/stages.safetensors")
    want = read_safetensors(f"{work}/stages.safetensors")["scene_tokens"] if rc == 0 else None
    x = read_safetensors(f"{work}/in.safetensors")["images"]
    tok = drivetok.Tokenizer(model, os.path.join(REPO, "firmware", "rigs", "nuscenes6.json"))
    same = lambda a: want is not None and np.array_equal(a.view(np.uint32), want.view(np.uint32))  # noqa: E731
    check("Tokenizer on float32 [6, 3, H, W] (read in place) = dt-run's scene tokens bit for bit", same(tok(x)),
          text.strip()[-160:])
    nc = np.asfortranarray(x.astype(np.float64))
    check("float64 / non-contiguous input is converted, same tokens", same(tok(nc)))


def expect_error(what, fn, kind, pattern):
    try:
        fn()
        check(what, False, "no error")
    except kind as e:
        check(what, pattern in str(e), str(e)[:160])
    except Exception as e:  # noqa: BLE001
        check(what, False, f"{type(e).__name__}: {e}"[:160])


def check_errors(drivetok, work, model):
    expect_error("a missing model: drivetok.Error naming the file", lambda: drivetok.Tokenizer(f"{work}/no.dtm", NATIVE_RIG),
                 drivetok.Error, f"{work}/no.dtm")
    expect_error("a missing rig: drivetok.Error naming the file", lambda: drivetok.Tokenizer(model, f"{work}/no.json"),
                 drivetok.Error, "no.json")
    tok = drivetok.Tokenizer(model, NATIVE_RIG)
    expect_error("a float input of the wrong shape: ValueError with the shape wanted",
                 lambda: tok(np.zeros((6, 3, 10, 10), np.float32)), ValueError, "[6, 3, 64, 176]")
    expect_error("five images for six cameras: drivetok.Error", lambda: tok([np.zeros((225, 400, 3), np.uint8)] * 5),
                 drivetok.Error, "5 images for a rig of 6 cameras")
    expect_error("a grey image: ValueError", lambda: tok([np.zeros((225, 400), np.uint8)] * 6), ValueError, "[H, W, 3]")
    expect_error("read_tokens of a missing file: drivetok.Error naming it", lambda: drivetok.read_tokens(f"{work}/x.dtt"),
                 drivetok.Error, f"{work}/x.dtt")


def check_read_tokens(drivetok, work, root, model, ref):
    sample = table(root, "sample")[0]["token"]
    path = f"{ref}/{sample}.dtt"
    tokens, info = drivetok.read_tokens(path)
    p = info["provenance"]
    frames = key_frames(root)[sample]
    want_cams = [{"name": n, "timestamp_ns": frames[n]["timestamp"] * 1000, "valid": True} for n in NAMES]
    check("read_tokens: tokens = the payload, version 3, provenance = the tables' (id, cameras, times, model hash)",
          np.array_equal(tokens.reshape(-1), np.fromfile(path, np.float32, offset=576)) and info["version"] == 3 and
          p["sample_id"] == sample and p["cameras"] == want_cams and p["source"] == "dataset" and
          p["model_sha256"] == hashlib.sha256(open(model, "rb").read()).hexdigest(), str(p)[:200])
    b = bytearray(open(path, "rb").read())
    struct.pack_into("<II", b, 8, 2, 64)  # version 2: the 64-byte header, no provenance block
    v2 = b[:64] + b[576:]
    open(f"{work}/v2.dtt", "wb").write(v2)
    t2, i2 = drivetok.read_tokens(f"{work}/v2.dtt")
    check("read_tokens: a version-2 file reads, provenance None", np.array_equal(t2, tokens) and i2["provenance"] is None
          and i2["version"] == 2, str(i2)[:120])


def check_datasets(drivetok, work, root, model, ref):
    dtt = {os.path.basename(p)[:-4]: np.fromfile(p, np.float32, offset=576) for p in glob.glob(f"{ref}/*.dtt")}
    for dtype in ("f32", "bf16", "int8"):
        out = f"{work}/ds_{dtype}"
        rc, text = run(tool("dt-tokenize-dataset"), "--dataset", root, "--model", model, "-o", out, "--shard-size", "4",
                       "--dtype", dtype)
        d = drivetok.read_dataset(out)
        ids = [s["sample_id"] for s in d["samples"]]
        errs = []
        for i, s in enumerate(ids):
            got, want = d["tokens"][i].reshape(-1), dtt[s]
            if dtype == "f32":
                errs.append(0.0 if np.array_equal(got.view(np.uint32), want.view(np.uint32)) else 9.0)
            elif dtype == "bf16":  # widened exactly: equal to the round-to-nearest-even of the f32 value
                u = want.view(np.uint32).astype(np.uint64)
                rne = (((u + 0x7FFF + ((u >> 16) & 1)) >> 16) << 16).astype(np.uint32).view(np.float32)
                errs.append(0.0 if np.array_equal(got.view(np.uint32), rne.view(np.uint32)) else 9.0)
            else:
                errs.append(float(np.abs(got - want).max() / (np.abs(want).max() / 127)))
        bound = {"f32": 0.0, "bf16": 0.0, "int8": 0.5 + 1e-3}[dtype]
        check(f"read_dataset {dtype}: every sample once, tokens as the .dtt's (worst {max(errs):.3g}, bound {bound})",
              rc == 0 and sorted(ids) == sorted(dtt) and len(ids) == len(dtt) and max(errs) <= bound and
              d["tokens"].dtype == np.float32, text.strip()[-120:])
    s0 = d["samples"][0]
    t0, info = drivetok.read_tokens(f"{ref}/{s0['sample_id']}.dtt")
    check("read_dataset: per-sample provenance = the sample's .dtt",
          s0["cameras"] == info["provenance"]["cameras"] and s0["capture_timestamp_ns"] == info["capture_timestamp_ns"]
          and s0["rig_sha256"] == info["provenance"]["rig_sha256"] and s0["model_sha256"] == info["provenance"]["model_sha256"],
          str(s0)[:160])
    m = drivetok.write_dataset(root, model, f"{work}/py_ds", shard_size=4, dtype="int8")
    same = all(open(f, "rb").read() == open(f"{work}/py_ds/{os.path.basename(f)}", "rb").read()
               for f in glob.glob(f"{work}/ds_int8/*"))
    check("write_dataset writes dt-tokenize-dataset's bytes (shards and manifest)", same and len(m["shards"]) == 2, f"{len(m['shards'])} shards")


def check_install(work):
    stage = f"{work}/stage"
    rc, text = run("make", "--no-print-directory", "-s", f"BUILD={BUILD}", f"PREFIX={stage}", "install-python", cwd=REPO)
    site = f"{stage}/lib/python3/dist-packages"
    rc2, text2 = run("/usr/bin/python3", "-c", "import drivetok, sys; print(drivetok.__file__); "
                     "print(drivetok.Tokenizer.__name__)", env={"PYTHONPATH": site, "PATH": os.environ["PATH"]}, cwd=work)
    check("make install-python: the installed package imports on its own", rc == 0 and rc2 == 0 and
          text2.startswith(site), (text + text2).strip()[-200:])


def main():
    work = tempfile.mkdtemp(prefix="dt-py-")
    try:
        import drivetok
        check("import drivetok from the checkout (build/python:python)", hasattr(drivetok, "Tokenizer"))
        model = f"{work}/tiny.dtm"
        subprocess.run([tool("dt-init"), "--preset", "tiny", "--seed", "3", "-o", f"{work}/w.safetensors"], check=True,
                       capture_output=True)
        subprocess.run([tool("dt-quant"), "--precision", "fp32", f"{work}/w.safetensors", "-o", model], check=True,
                       capture_output=True)
        root, ref = f"{work}/nus", f"{work}/ref"
        subprocess.run([tool("dt-make-nuscenes"), "-o", root, "--scenes", "2", "--samples", "3", "--seed", "7"],
                       check=True, capture_output=True)
        rc, text = run(tool("dt-tokenize-dataset"), "--dataset", root, "--model", model, "-o", ref)
        check("reference tokens (dt-tokenize-dataset)", rc == 0, text.strip()[-120:])
        check_tokenizer(drivetok, work, root, model, ref)
        check_read_tokens(drivetok, work, root, model, ref)
        check_datasets(drivetok, work, root, model, ref)
        check_errors(drivetok, work, model)
        check_install(work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return finish("python package")


if __name__ == "__main__":
    sys.exit(main())
