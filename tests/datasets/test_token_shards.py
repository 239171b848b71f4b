#!/usr/bin/env python3
"""Token datasets (docs/datasets.md "Token datasets"): dt-tokenize-dataset --shard-size on a
generated nuScenes-layout fixture, read back with plain numpy (safetensors parsed here):

- f32 shards hold exactly the tokens and provenance of the per-sample .dtt files; bf16 is
  their round-to-nearest-even, int8 within half a step of its per-sample scale;
- the manifest lists every sample exactly once, each shard's size and SHA-256, bad samples;
- a re-run does no work; a run killed with SIGKILL mid-way leaves no half shard and the next
  run finishes it with exactly the bytes of an uninterrupted run; SIGINT stops it (exit 4)
  and the next run resumes; a damaged shard is made again; another dtype in the same
  directory is refused.

  tests/datasets/test_token_shards.py [BUILD_DIR]"""
import glob, hashlib, json, os, re, shutil, signal, struct, subprocess, sys, tempfile, time

import numpy as np

BUILD = sys.argv[1] if len(sys.argv) > 1 else "build"
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "lib"))
from checks import check, finish  # noqa: E402

TOOL = os.path.join(BUILD, "bin", "dt-tokenize-dataset")
NP = {"F32": np.float32, "BF16": np.uint16, "I8": np.int8, "I64": np.int64, "U8": np.uint8}


def run(*args, timeout=300):
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout + p.stderr


def read_safetensors(path):
    b = open(path, "rb").read()
    n, = struct.unpack_from("<Q", b, 0)
    head = json.loads(b[8:8 + n])
    meta = head.pop("__metadata__", {})
    out = {k: np.frombuffer(b[8 + n + v["data_offsets"][0]:8 + n + v["data_offsets"][1]],
                            dtype=NP[v["dtype"]]).reshape(v["shape"]) for k, v in head.items()}
    return out, meta


def read_dtt(path):
    b = open(path, "rb").read()
    frame_id, ts, valid = struct.unpack_from("<QQI", b, 16)
    cam_ts = [struct.unpack_from("<Q", b, 64 + 176 + 40 * c)[0] for c in range(6)]
    return np.frombuffer(b[576:], dtype=np.float32), frame_id, ts, valid, cam_ts


def bf16_rne(x):
    u = x.view(np.uint32).astype(np.uint64)
    return ((u + 0x7FFF + ((u >> 16) & 1)) >> 16).astype(np.uint16)


def shards(root, model, out, size, *extra):
    return run(TOOL, "--dataset", root, "--model", model, "-o", out, "--shard-size", size, *extra)


def manifest(out):
    return json.load(open(f"{out}/manifest.json"))


def shard_hashes(out):
    return {os.path.basename(p): hashlib.sha256(open(p, "rb").read()).hexdigest()
            for p in sorted(glob.glob(f"{out}/shard_*.safetensors"))}


def check_contents(root, model, work):
    ref = f"{work}/dtt"
    rc, text = run(TOOL, "--dataset", root, "--model", model, "-o", ref)
    check("reference: one .dtt per sample", rc == 0 and len(glob.glob(f"{ref}/*.dtt")) == 12, text.strip()[-120:])
    dtt = {os.path.basename(p)[:-4]: read_dtt(p) for p in glob.glob(f"{ref}/*.dtt")}
    f32 = {}
    for dtype in ("f32", "bf16", "int8"):
        out = f"{work}/{dtype}"
        rc, text = shards(root, model, out, 5, "--dtype", dtype)
        m = manifest(out) if rc == 0 else {"shards": []}
        listed = [s for r in m["shards"] for s in r["samples"]]
        ok_files = all(hashlib.sha256(open(f"{out}/{r['file']}", "rb").read()).hexdigest() == r["sha256"] and
                       os.path.getsize(f"{out}/{r['file']}") == r["bytes"] for r in m["shards"])
        check(f"{dtype}: 3 shards of 5, 5, 2; every sample once; sizes and SHA-256 as listed",
              rc == 0 and [len(r["samples"]) for r in m["shards"]] == [5, 5, 2] and sorted(listed) == sorted(dtt)
              and ok_files and m["dtype"] == dtype, text.strip().splitlines()[-1][:160])
        worst, prov_ok = 0.0, True
        for r in m["shards"]:
            t, meta = read_safetensors(f"{out}/{r['file']}")
            prov_ok &= json.loads(meta["samples"]) == r["samples"] and meta["format"] == "drivetok-token-shard 1"
            for i, s in enumerate(r["samples"]):
                want, frame_id, ts, valid, cam_ts = dtt[s]
                prov_ok &= (int(t["frame_id"][i]) == frame_id and int(t["capture_timestamp_ns"][i]) == ts and
                            int(t["camera_valid"][i]) == valid and list(t["camera_timestamp_ns"][i]) == cam_ts and
                            int(t["frame_ok"][i]) == 1)
                got = t["tokens"][i].reshape(-1)
                if dtype == "f32":
                    worst = max(worst, float(np.abs(got - want).max()))
                    f32[s] = got
                elif dtype == "bf16":
                    worst = max(worst, float((got != bf16_rne(want)).sum()))
                else:
                    scale = float(t["token_scale"][i])
                    err = np.abs(got.astype(np.float64) * scale - want).max()
                    worst = max(worst, float(err / scale) if abs(scale - np.abs(want).max() / 127) < 1e-6 * scale else 9.0)
        what = {"f32": "bit-identical to the .dtt tokens", "bf16": "= round-to-nearest-even of the f32 tokens",
                "int8": "within half a step of scale = absmax/127"}[dtype]
        bound = 0.5 + 1e-3 if dtype == "int8" else 0.0
        check(f"{dtype}: tokens {what}; provenance arrays = the .dtt's", m["shards"] and worst <= bound and prov_ok,
              f"worst {worst:g} (bound {bound:g})")


def run_until(args, out, shards_listed, sig):
    """Starts a run and sends `sig` once the manifest lists `shards_listed` shards: (rc, text, listed when hit)."""
    p = subprocess.Popen([str(a) for a in args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    t_end, listed = time.monotonic() + 120, 0
    while p.poll() is None and time.monotonic() < t_end:
        try:
            listed = len(manifest(out)["shards"])
        except (OSError, ValueError, KeyError):
            listed = 0
        if listed >= shards_listed:
            p.send_signal(sig)
            break
        time.sleep(0.002)
    text, _ = p.communicate(timeout=120)
    return p.returncode, text, listed


def check_resume(root, model, work):
    clean = f"{work}/clean"
    shards(root, model, clean, 1)
    want = shard_hashes(clean)
    rc, text = shards(root, model, clean, 1)
    check("a re-run over a finished dataset does no work", rc == 0 and "0 written (0 samples), 12 finished before" in text
          and shard_hashes(clean) == want, text.strip().splitlines()[-1][:160])

    killed = f"{work}/killed"
    rc, text, listed = run_until([TOOL, "--dataset", root, "--model", model, "-o", killed, "--shard-size", 1], killed, 3,
                                 signal.SIGKILL)
    files = glob.glob(f"{killed}/shard_*.safetensors")
    whole = all(read_safetensors(f)[0]["tokens"].shape[0] == 1 for f in files)
    check("SIGKILL mid-run: killed before the end, every shard file on disk whole", rc == -signal.SIGKILL and
          3 <= len(manifest(killed)["shards"]) < 12 and whole, f"exit {rc}, {len(files)} shard files, {listed} listed")
    rc, text = shards(root, model, killed, 1)
    found = re.search(r"(\d+) finished before, \d+ bad", text)
    before = int(found.group(1)) if found else -1
    m = manifest(killed)
    listed_samples = [s for r in m["shards"] for s in r["samples"]]
    check("after SIGKILL: the next run finishes only what was missing, each sample once, bytes = an uninterrupted run",
          rc == 0 and before >= 3 and len(listed_samples) == 12 == len(set(listed_samples)) and
          shard_hashes(killed) == want and not [f for f in os.listdir(killed) if ".tmp." in f],
          f"{before} shards kept; {text.strip().splitlines()[-1][:120]}")

    stopped = f"{work}/sigint"
    rc, text, listed = run_until([TOOL, "--dataset", root, "--model", model, "-o", stopped, "--shard-size", 1], stopped, 2,
                                 signal.SIGINT)
    n_after = len(manifest(stopped)["shards"])
    check("SIGINT: stops (exit 4), says how to resume", rc == 4 and "interrupted: run again to resume" in text and
          2 <= n_after < 12, f"exit {rc}, {n_after} shards listed")
    rc, text = shards(root, model, stopped, 1)
    check("after SIGINT: the next run resumes where it stopped", rc == 0 and f"{n_after} finished before" in text and
          shard_hashes(stopped) == want, text.strip().splitlines()[-1][:160])

    with open(f"{clean}/shard_000004.safetensors", "r+b") as f:
        f.seek(-1, 2)
        f.write(b"\x7f")
    rc, text = shards(root, model, clean, 1)
    check("a damaged shard is made again, the others kept", rc == 0 and "1 written (1 samples), 11 finished before" in text
          and shard_hashes(clean) == want, text.strip().splitlines()[-1][:160])
    m = manifest(clean)
    m["shards"][3]["file"] = "../" + m["shards"][3]["file"]  # a manifest pointing outside: not trusted
    m["shards"].append(dict(m["shards"][5]))                 # a record listed twice: counted once
    json.dump(m, open(f"{clean}/manifest.json", "w"))
    rc, text = shards(root, model, clean, 1)
    listed = [s for r in manifest(clean)["shards"] for s in r["samples"]]
    check("an edited manifest: a shard named outside is made again, a repeated record counted once",
          rc == 0 and "1 written (1 samples), 11 finished before" in text and len(listed) == 12 == len(set(listed))
          and shard_hashes(clean) == want, text.strip().splitlines()[-1][:160])
    rc, text = shards(root, model, clean, 1, "--dtype", "int8")
    check("another dtype in the same directory is refused", rc == 1 and "another token dtype" in text, text.strip()[-160:])


def check_bad_sample(root, model, work):
    bad_root = f"{work}/bad_root"
    shutil.copytree(root, bad_root)
    sd = json.load(open(f"{bad_root}/v1.0-synth/sample_data.json"))
    victim = next(x for x in sd if x["is_key_frame"] and "CAM_BACK_RIGHT" in x["filename"])
    os.remove(f"{bad_root}/{victim['filename']}")
    out = f"{work}/bad_out"
    rc, text = shards(bad_root, model, out, 5)
    m = manifest(out) if os.path.exists(f"{out}/manifest.json") else {"shards": []}
    bad = [b for r in m["shards"] for b in r["bad"]]
    listed = [s for r in m["shards"] for s in r["samples"]]
    check("a bad sample is listed in the manifest with the file named, the other 11 tokenised",
          rc == 0 and len(bad) == 1 and bad[0]["token"] == victim["sample_token"] and victim["filename"] in bad[0]["error"]
          and len(listed) == 11 and victim["sample_token"] not in listed, bad[0]["error"][-120:] if bad else text[-160:])


def main():
    work = tempfile.mkdtemp(prefix="dt-shards-")
    try:
        w, model = f"{work}/w.safetensors", f"{work}/tiny.dtm"
        subprocess.run([os.path.join(BUILD, "bin", "dt-init"), "--preset", "tiny", "--seed", "4", "-o", w], check=True,
                       capture_output=True)
        subprocess.run([os.path.join(BUILD, "bin", "dt-quant"), "--precision", "fp32", w, "-o", model], check=True,
                       capture_output=True)
        root = f"{work}/nus"
        rc, text = run(os.path.join(BUILD, "bin", "dt-make-nuscenes"), "-o", root, "--scenes", "3", "--samples", "4")
        check("fixture: 3 scenes x 4 samples", rc == 0, text.strip()[-160:])
        check_contents(root, model, work)
        check_resume(root, model, work)
        check_bad_sample(root, model, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return finish("token shards")


if __name__ == "__main__":
    sys.exit(main())
