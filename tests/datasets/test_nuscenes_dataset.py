#!/usr/bin/env python3
"""The nuScenes-layout reader and the token files' provenance (docs/datasets.md), through the
real tools on a fixture generated from the synthetic world (dt-make-nuscenes), never
downloaded:

- the fixture has exactly the devkit's layout (six tables, samples/CAM_*/*.jpg, 32-hex
  tokens, microsecond timestamps);
- dt-tokenize-dataset reads it back: every sample once, each .dtt's sample id, per-camera
  names and capture times, camera_valid, model hash (= sha256sum of the model) and rig hash
  (= sha256sum of the rig file it names) equal the source's; a new rig per scene;
- the rig the reader builds from a 1600x900 sample equals firmware/rigs/nuscenes6.json
  (K moved by the same resize and crop as the pixels), and a sample's tokens equal drivetok's
  on the same decoded frames replayed, bit for bit;
- hostile datasets: a missing or malformed table fails with the file named; a missing
  image, an image that is not a JPEG, a truncated JPEG, a camera without a key frame, a
  non-unit quaternion and an implausible camera_intrinsic skip the samples concerned
  (listed, file named) and the rest is tokenised;
- old token files (versions 1 and 2) still read; a damaged provenance block is refused.

  tests/datasets/test_nuscenes_dataset.py [BUILD_DIR]"""
import glob, hashlib, json, os, re, shutil, struct, subprocess, sys, tempfile

BUILD = sys.argv[1] if len(sys.argv) > 1 else "build"
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "lib"))
from checks import check, finish  # noqa: E402
from nuscenes_tables import key_frames, table  # noqa: E402

RIG = json.load(open("firmware/rigs/nuscenes6.json"))
NAMES = [c["name"] for c in RIG["cameras"]]


def run(*args, timeout=300):
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout + p.stderr


def tool(name):
    return os.path.join(BUILD, "bin", name)



def save_table(root, name, rows):
    json.dump(rows, open(os.path.join(root, "v1.0-synth", name + ".json"), "w"))


def read_dtt(path):
    """Header fields and the version-3 provenance of a token file (docs/formats.md)."""
    b = open(path, "rb").read()
    version, header_bytes, frame_id, ts, valid, dtype = struct.unpack_from("<IIQQII", b, 8)
    d = {"version": version, "header_bytes": header_bytes, "frame_id": frame_id, "ts": ts, "valid": valid,
         "size": len(b), "payload": b[header_bytes:]}
    if version >= 3:
        p = b[64:576]
        d["source"], d["n_cams"], d["precision"], d["clock"] = struct.unpack_from("<IIII", p, 0)
        d["sample_id"] = p[16:80].split(b"\0")[0].decode()
        d["model_sha256"], d["rig_sha256"] = p[80:112].hex(), p[112:144].hex()
        d["cams"] = [(p[144 + 40 * c:176 + 40 * c].split(b"\0")[0].decode(),
                      struct.unpack_from("<Q", p, 176 + 40 * c)[0]) for c in range(d["n_cams"])]
    return d



def tokenize(root, model, out, *extra):
    rc, text = run(tool("dt-tokenize-dataset"), "--dataset", root, "--model", model, "-o", out, "--json",
                   out + ".json", *extra)
    report = json.load(open(out + ".json")) if os.path.exists(out + ".json") else {}
    return rc, text, report


def check_layout(root):
    names = sorted(os.path.basename(p) for p in glob.glob(f"{root}/v1.0-synth/*.json"))
    need = ["calibrated_sensor.json", "ego_pose.json", "sample.json", "sample_data.json", "scene.json", "sensor.json"]
    check("fixture: the six tables", all(n in names for n in need), " ".join(names))
    jpgs = glob.glob(f"{root}/samples/CAM_*/*.jpg")
    check("fixture: 2 scenes x 3 samples x 6 JPEGs", len(jpgs) == 36 and
          all(open(j, "rb").read(3) == b"\xff\xd8\xff" for j in jpgs), f"{len(jpgs)} files")
    samples = table(root, "sample")
    hexes = all(re.fullmatch(r"[0-9a-f]{32}", s["token"]) for s in samples)
    times = all(isinstance(s["timestamp"], int) and 1.4e15 < s["timestamp"] < 2e15 for s in samples)
    check("fixture: 32-hex tokens, microsecond timestamps", hexes and times and len(samples) == 6,
          f"{samples[0]['token']} {samples[0]['timestamp']}")


def check_provenance(root, model, out, report):
    frames, sha_model = key_frames(root), hashlib.sha256(open(model, "rb").read()).hexdigest()
    files = sorted(glob.glob(f"{out}/*.dtt"))
    order = [s["token"] for s in report.get("samples", [])]
    check("every sample tokenised once", len(files) == 6 and len(set(order)) == 6 and
          set(order) == {s["token"] for s in table(root, "sample")}, f"{len(files)} files")
    bad = []
    for i, tok in enumerate(order):
        d = read_dtt(f"{out}/{tok}.dtt")
        kf = frames[tok]
        want_cams = [(n, kf[n]["timestamp"] * 1000) for n in NAMES]
        rig_file = f"{out}/rigs/{d.get('rig_sha256')}.json"
        ok = (d["version"] == 3 and d["header_bytes"] == 576 and d["sample_id"] == tok and d["cams"] == want_cams
              and d["valid"] == 0x3F and d["model_sha256"] == sha_model and d["frame_id"] == i
              and d["ts"] == min(t for _, t in want_cams) and d["source"] == 2 and d["clock"] == 1
              and d["precision"] == 0 and os.path.exists(rig_file)
              and hashlib.sha256(open(rig_file, "rb").read()).hexdigest() == d["rig_sha256"]
              and d["size"] == 576 + 32 * 32 * 128 * 4)
        if not ok:
            bad.append(tok)
    check("provenance round-trips: sample id, camera names and times, camera_valid, model and rig hash", not bad,
          f"{len(order) - len(bad)}/{len(order)} samples" + (f", wrong: {bad[:2]}" if bad else ""))
    rigs = glob.glob(f"{out}/rigs/*.json")
    check("a new rig (and Pipeline init) per scene", len(rigs) == 2 and report.get("rig_inits") == 2,
          f"{len(rigs)} rigs, {report.get('rig_inits')} inits")
    rc, text = run(tool("dt-inspect"), "--tokens", f"{out}/{order[0]}.dtt")
    check("dt-inspect prints the provenance", rc == 0 and f"sample {order[0]}" in text and sha_model in text
          and "CAM_BACK_RIGHT" in text and f"timestamp_ns {frames[order[0]]['CAM_FRONT']['timestamp'] * 1000}" in text,
          text.splitlines()[1] if rc == 0 else text[-200:])


def check_geometry(work, model):
    """At nuScenes' 1600x900 the reader's rig must be nuscenes6.json (K x 0.44, cy x 0.44 - 140
    for 704x256) as the tokenizer sees it at the tiny model's 176x64 input: a pure resize by
    1/4 of that rig, i.e. K x 0.11, cy x 0.11 - 35, straight from the 1600x900 calibration."""
    root, out = f"{work}/native", f"{work}/native_out"
    rc, text = run(tool("dt-make-nuscenes"), "-o", root, "--scenes", "1", "--samples", "1", "--size", "1600x900")
    rc2, text2, _ = tokenize(root, model, out) if rc == 0 else (rc, text, {})
    rigs = glob.glob(f"{out}/rigs/*.json")
    err = 1.0
    if rc2 == 0 and len(rigs) == 1:
        got = json.load(open(rigs[0]))["cameras"]

        def at_tiny(K):  # the tokenizer's K' = diag(176/704, 64/256, 1)·K
            return [K[0][0] / 4, K[0][1] / 4, K[0][2] / 4, K[1][0] / 4, K[1][1] / 4, K[1][2] / 4] + K[2]
        err = max(abs(a - b) / max(1.0, abs(b)) for g, w in zip(got, RIG["cameras"])
                  for a, b in zip(sum(g["K"], []) + g["translation"] + g["rotation"],
                                  at_tiny(w["K"]) + w["translation"] + w["rotation"]))
        err = err if [g["name"] for g in got] == NAMES and all(g["image_size"] == [176, 64] for g in got) else 1.0
    check("1600x900 sample -> the nuscenes6.json rig (K, extrinsics)", rc2 == 0 and err < 1e-9,
          f"max relative difference {err:.2e}" if rc2 == 0 else text2[-300:])


def check_same_as_drivetok(work, root, model, out):
    """The dataset path is the vehicle path: the first sample's JPEGs, decoded (by OpenCV's
    libjpeg-turbo) into PPMs and replayed through drivetok with the rig its calibration came
    from (scene 0 is nuscenes6_native.json exactly), give the same tokens bit for bit: same
    pixels, same resize and crop, same K."""
    import cv2
    import numpy as np
    sample = table(root, "sample")[0]["token"]
    frames, cams = key_frames(root)[sample], []
    for n in NAMES:
        img = cv2.imread(os.path.join(root, frames[n]["filename"]), cv2.IMREAD_COLOR)
        d = f"{work}/ppm/{n}"
        os.makedirs(d)
        with open(f"{d}/f0.ppm", "wb") as f:
            f.write(b"P6\n%d %d\n255\n" % (img.shape[1], img.shape[0]) + cv2.cvtColor(img, cv2.COLOR_BGR2RGB).tobytes())
        cams += ["--cam", f"replay:{d}"]
    rc, text = run(tool("drivetok"), "--model", model, "--rig", "firmware/rigs/nuscenes6_native.json", "--frames", "1",
                   "--threads", "1", "-o", f"{work}/drivetok.dtt", *cams)
    a = read_dtt(f"{work}/drivetok.dtt")["payload"] if rc == 0 else b""
    b = read_dtt(f"{out}/{sample}.dtt")["payload"]
    diff = float(np.abs(np.frombuffer(a, np.float32) - np.frombuffer(b, np.float32)).max()) if len(a) == len(b) else -1
    check("tokens = drivetok's on the same frames replayed (bit for bit)", rc == 0 and a == b,
          f"max |difference| {diff:g}" if rc == 0 else text.strip()[-200:])


def variant(work, base, name):
    root = f"{work}/{name}"
    shutil.copytree(base, root)
    return root


def check_hostile(work, base, model):
    samples, frames = table(base, "sample"), key_frames(base)
    s0, s4 = samples[0]["token"], samples[4]["token"]

    root = variant(work, base, "no_table")
    os.remove(f"{root}/v1.0-synth/ego_pose.json")
    rc, text, _ = tokenize(root, model, f"{work}/o_no_table")
    check("missing table: exit 1, the file named", rc == 1 and "ego_pose.json" in text and
          not os.path.exists(f"{work}/o_no_table"), text.strip()[-160:])

    root = variant(work, base, "bad_json")
    with open(f"{root}/v1.0-synth/sensor.json", "a") as f:
        f.write(",")
    rc, text, _ = tokenize(root, model, f"{work}/o_bad_json")
    check("malformed table: exit 1, file and line named", rc == 1 and "sensor.json" in text and "line" in text,
          text.strip()[-160:])

    def one_bad(name, edit, pattern, skipped):
        r = variant(work, base, name)
        edit(r)
        out = f"{work}/o_{name}"
        rc_, text_, rep = tokenize(r, model, out)
        listed = {b["token"]: b["error"] for b in rep.get("bad", [])}
        ok = (rc_ == 0 and set(listed) == set(skipped) and all(re.search(pattern, e) for e in listed.values())
              and len(glob.glob(f"{out}/*.dtt")) == 6 - len(skipped) and not any(
                  os.path.exists(f"{out}/{t}.dtt") for t in skipped) and re.search(pattern, text_))
        check(f"{name}: sample skipped and listed, the rest tokenised", ok,
              next(iter(listed.values()), text_.strip()[-200:])[:200])

    img = frames[s0]["CAM_BACK"]["filename"]
    one_bad("image_missing", lambda r: os.remove(f"{r}/{img}"), re.escape(img) + ".*No such file", [s0])
    png = b"\x89PNG\r\n\x1a\n" + bytes(100)
    one_bad("image_not_jpeg", lambda r: open(f"{r}/{img}", "wb").write(png), re.escape(img) + ": not a JPEG", [s0])

    def truncate(r):
        data = open(f"{r}/{img}", "rb").read()
        open(f"{r}/{img}", "wb").write(data[:len(data) // 2])
    one_bad("image_truncated", truncate, re.escape(img) + ": corrupt JPEG", [s0])

    sd_token = frames[s0]["CAM_FRONT_LEFT"]["token"]
    one_bad("camera_missing", lambda r: save_table(r, "sample_data", [
        x for x in table(r, "sample_data") if x["token"] != sd_token]), "no key-frame CAM_FRONT_LEFT image", [s0])

    # A calibration of scene 2 (samples 3..5) scaled off the unit sphere: every sample of that scene.
    cs_token = frames[s4]["CAM_BACK_LEFT"]["calibrated_sensor_token"]

    def bad_quaternion(r):
        rows = table(r, "calibrated_sensor")
        for c in rows:
            if c["token"] == cs_token:
                c["rotation"] = [x * 1.1 for x in c["rotation"]]
        save_table(r, "calibrated_sensor", rows)
    one_bad("bad_quaternion", bad_quaternion, r"calibrated_sensor\.json: calibrated_sensor " + cs_token +
            r": rotation is not a unit quaternion", [s["token"] for s in samples[3:]])

    # A camera_intrinsic for another image size: fx = fy = 3 px on a 400-px-wide image is a
    # 177-degree field of view. Only the scene of that calibration is lost.
    def wrong_size_k(r):
        rows = table(r, "calibrated_sensor")
        for c in rows:
            if c["token"] == cs_token:
                c["camera_intrinsic"][0][0] = c["camera_intrinsic"][1][1] = 3.0
        save_table(r, "calibrated_sensor", rows)
    one_bad("implausible_intrinsics", wrong_size_k, r"calibrated_sensor\.json: calibrated_sensor " + cs_token +
            r": .*field of view outside 1\.\.170 degrees", [s["token"] for s in samples[3:]])

    root = variant(work, base, "all_bad")
    for j in glob.glob(f"{root}/samples/CAM_FRONT/*.jpg"):
        os.remove(j)
    rc, text, _ = tokenize(root, model, f"{work}/o_all_bad")
    check("no usable sample: exit 3", rc == 3 and "6 skipped" in text, text.strip().splitlines()[-1][:160])


def check_old_versions(work, out):
    """Versions 1 and 2 (64-byte header, no provenance) still read; a damaged block does not."""
    v3 = open(sorted(glob.glob(f"{out}/*.dtt"))[0], "rb").read()
    payload = v3[576:]
    for version in (1, 2):
        head = bytearray(v3[:64])
        struct.pack_into("<II", head, 8, version, 64)
        struct.pack_into("<I", head, 56, 0 if version == 1 else 1)
        path = f"{work}/old_v{version}.dtt"
        open(path, "wb").write(bytes(head) + payload)
        rc, text = run(tool("dt-inspect"), "--tokens", path)
        check(f"a version-{version} token file still reads", rc == 0 and f"version {version}," in text and
              f"provenance: none (a version-{version} file)" in text, text.strip()[-160:])
    bad = bytearray(v3)
    bad[64 + 16] = 0  # empty sample id
    open(f"{work}/bad_prov.dtt", "wb").write(bytes(bad))
    rc, text = run(tool("dt-inspect"), "--tokens", f"{work}/bad_prov.dtt")
    check("a damaged provenance block is refused", rc == 1 and "sample_id" in text, text.strip()[-160:])


def main():
    work = tempfile.mkdtemp(prefix="dt-nus-")
    try:
        w, model = f"{work}/w.safetensors", f"{work}/tiny.dtm"
        subprocess.run([tool("dt-init"), "--preset", "tiny", "--seed", "3", "-o", w], check=True, capture_output=True)
        subprocess.run([tool("dt-quant"), "--precision", "fp32", w, "-o", model], check=True, capture_output=True)
        root = f"{work}/nus"
        rc, text = run(tool("dt-make-nuscenes"), "-o", root, "--scenes", "2", "--samples", "3", "--seed", "7")
        check("dt-make-nuscenes writes the fixture", rc == 0, text.strip()[-200:])
        if rc != 0:
            return finish("nuscenes dataset")
        check_layout(root)
        rc, text = run(tool("dt-tokenize-dataset"), "--dataset", root, "--model", model, "--check")
        check("--check reads every sample", rc == 0 and "6 samples read, 0 skipped" in text, text.strip()[-160:])
        out = f"{work}/out"
        rc, text, report = tokenize(root, model, out)
        check("dt-tokenize-dataset tokenises the fixture", rc == 0 and "6 samples tokenised, 0 skipped" in text,
              text.strip()[-200:])
        check_provenance(root, model, out, report)
        out2 = f"{work}/out2"
        tokenize(root, model, out2, "--threads", "2")
        same = all(open(f, "rb").read() == open(f"{out2}/{os.path.basename(f)}", "rb").read()
                   for f in glob.glob(f"{out}/*.dtt"))
        check("tokens are deterministic (1 vs 2 threads: same bytes)", same and len(glob.glob(f"{out2}/*.dtt")) == 6)
        check_same_as_drivetok(work, root, model, out)
        check_geometry(work, model)
        check_hostile(work, root, model)
        check_old_versions(work, out)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return finish("nuscenes dataset")


if __name__ == "__main__":
    sys.exit(main())
