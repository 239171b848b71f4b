#!/usr/bin/env python3
"""Bad inputs through the real binaries: each must give a clear error and a non-zero exit,
never a crash (signal), a hang (timeout) or output.

  tests/bad_inputs/test_bad_inputs.py [BUILD_DIR]

Model-file corruptions that the checksum would catch first are also made with the checksum
recomputed, so that the field check itself must catch them."""
import json, os, re, shutil, struct, subprocess, sys, tempfile

BUILD = sys.argv[1] if len(sys.argv) > 1 else "build"
RIG = "firmware/rigs/nuscenes6.json"
HEADER = 64
CONFIG_BYTES = 176
ENTRY = 160
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "lib"))
from checks import check, finish  # noqa: E402


def fnv1a64(data: bytes) -> int:
    h = 0xcbf29ce484222325
    for b in data:
        h = ((h ^ b) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return h


def reseal(buf: bytearray) -> bytearray:
    struct.pack_into("<Q", buf, 56, fnv1a64(bytes(buf[HEADER:])))
    return buf


def run(args, timeout=120):
    p = subprocess.run(args, capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout + p.stderr


def expect_error(name, args, pattern):
    try:
        rc, out = run(args)
    except subprocess.TimeoutExpired:
        check(name, False, "timed out")
        return
    msg = out.strip().splitlines()[-1] if out.strip() else ""
    ok = rc > 0 and re.search(pattern, out, re.I) is not None  # rc < 0 would be a signal
    check(name, ok, f"exit {rc}: {msg}")


def skip(name, why):
    print(f"SKIP {name}: {why}")  # shown, never counted as passed


def file_bytes(path):
    return open(path, "rb").read()


def output_checks(work, w, m):
    """host/output_file.h: an output is never an input, and a failed write keeps the old file."""
    before = file_bytes(w)
    expect_error("dt-quant: -o is the input checkpoint",
                 [f"{BUILD}/bin/dt-quant", "--precision", "fp32", w, "-o", w], r"output .* is the input")
    os.link(w, f"{work}/w_link.safetensors")
    expect_error("dt-quant: -o is a hard link of the input",
                 [f"{BUILD}/bin/dt-quant", "--precision", "fp32", w, "-o", f"{work}/w_link.safetensors"],
                 r"is the input")
    check("the checkpoint is untouched", file_bytes(w) == before)
    expect_error("dt-run: -o is the model", [f"{BUILD}/bin/dt-run", "--model", m, "--inputs", w, "-o", m],
                 r"output .* is the input")
    expect_error("dt-accuracy: --json is the reference model",
                 [f"{BUILD}/bin/dt-accuracy", "--model", m, "--ref", m, "--json", m], r"is the input")
    expect_error("dt-inspect: a directory as the model", [f"{BUILD}/bin/dt-inspect", "--model", work],
                 r"not a regular file \(a directory\)")
    expect_error("dt-quant: a directory as the checkpoint",
                 [f"{BUILD}/bin/dt-quant", "--precision", "fp32", work, "-o", f"{work}/x.dtm"], r"not a regular file")
    fifo = f"{work}/fifo"
    os.mkfifo(fifo)
    expect_error("dt-inspect: a FIFO as the model (no hang)", [f"{BUILD}/bin/dt-inspect", "--model", fifo],
                 r"not a regular file \(a pipe\)")
    full_disk_check(work, w)


def rig_and_reference_checks(work, w, m):
    """A rig whose camera count is not the model's, and an int8 model as dt-accuracy's --ref."""
    rig = json.load(open(RIG))
    rig["cameras"].append(dict(rig["cameras"][0], name="CAM_EXTRA"))
    r7 = f"{work}/r7.json"
    json.dump(rig, open(r7, "w"))
    seven = r"rig 'nuscenes6' has 7 cameras, the tiny model has 6"
    q8 = f"{work}/q8.dtm"
    expect_error("dt-quant int8: a 7-camera rig for a 6-camera model",
                 [f"{BUILD}/bin/dt-quant", "--precision", "int8", "--calib", "1", "--rig", r7, w, "-o", q8], seven)
    expect_error("dt-accuracy: a 7-camera rig for a 6-camera model",
                 [f"{BUILD}/bin/dt-accuracy", "--rig", r7, "--model", m, "--ref", m, "--frames", "1"], seven)
    expect_error("dt-init: a 7-camera rig for the tiny preset",
                 [f"{BUILD}/bin/dt-init", "--rig", r7, "--inputs-out", f"{work}/in7.safetensors", "-o",
                  f"{work}/w7.safetensors"], seven)
    subprocess.run([f"{BUILD}/bin/dt-quant", "--precision", "int8", "--calib", "1", w, "-o", q8], check=True,
                   capture_output=True)
    expect_error("dt-accuracy: an int8 model as --ref", [f"{BUILD}/bin/dt-accuracy", "--ref", q8, "--model", m,
                                                          "--frames", "1"], r"--ref .* is not an fp32 model")


def safetensors_bytes(tensors):
    """{name: (dtype, shape, payload bytes)} as a safetensors file (no torch needed)."""
    header, data = {}, b""
    for name, (dtype, shape, payload) in tensors.items():
        header[name] = {"dtype": dtype, "shape": shape, "data_offsets": [len(data), len(data) + len(payload)]}
        data += payload
    h = json.dumps(header).encode()
    h += b" " * (-len(h) % 8)
    return struct.pack("<Q", len(h)) + h + data


def dt_op_checks(work):
    """dt-op validates every input before sizing a buffer (host/kernel_op.h)."""
    def op_case(name, op, tensors, pattern):
        path = f"{work}/op_{len(os.listdir(work))}.safetensors"
        open(path, "wb").write(safetensors_bytes(tensors))
        expect_error(name, [f"{BUILD}/bin/dt-op", op, "--inputs", path, "-o", f"{work}/op_out.safetensors"], pattern)
    f32 = lambda n: struct.pack(f"<{n}f", *([0.5] * n))
    op_case("dt-op gemm: K = 0 and M*N past 2^64", "gemm",
            {"a": ("F32", [1 << 40, 0], b""), "b": ("F32", [0, 1 << 40], b"")}, r"out \[M, N\] is too large")
    op_case("dt-op gemm: M = 0", "gemm", {"a": ("F32", [0, 2], b""), "b": ("F32", [2, 3], f32(6))},
            r"'a' has an empty dimension")
    op_case("dt-op gemm: M*N over the limit", "gemm",
            {"a": ("F32", [65536, 1], f32(65536)), "b": ("F32", [1, 65536], f32(65536))}, r"out \[M, N\] is too large")
    ln = {"x": ("F32", [2, 4], f32(8)), "weight": ("F32", [4], f32(4)), "bias": ("F32", [4], f32(4))}
    op_case("dt-op layernorm: an empty eps", "layernorm", dict(ln, eps=("F32", [0], b"")),
            r"'eps' has an empty dimension")
    op_case("dt-op layernorm: eps of two numbers", "layernorm", dict(ln, eps=("F32", [2], f32(2))),
            r"eps must be f32 \[1\]")
    op_case("dt-op layernorm: a NaN eps", "layernorm", dict(ln, eps=("F32", [1], struct.pack("<f", float("nan")))),
            r"eps must be a finite number")
    check("dt-op: no output after an error", not os.path.exists(f"{work}/op_out.safetensors"))


def patched_safetensors(src, dst, name, value, index=0):
    """A copy of src with one f32 element of tensor `name` set to value."""
    b = bytearray(open(src, "rb").read())
    n = struct.unpack_from("<Q", b, 0)[0]
    header = json.loads(b[8:8 + n])
    struct.pack_into("<f", b, 8 + n + header[name]["data_offsets"][0] + 4 * index, value)
    open(dst, "wb").write(b)
    return dst


def non_finite_checks(work, w, m, good):
    """docs/reliability.md "Non-finite numbers": refused with the tensor's name, skipped and
    counted in calibration, a failure in dt-accuracy; never a crash or a PASS."""
    quant = [f"{BUILD}/bin/dt-quant", "--precision"]
    ffn = "encoder.layers.0.ffns.0.layers.0.0.weight"
    w_nan = patched_safetensors(w, f"{work}/w_nan.safetensors", ffn, float("nan"))
    expect_error("dt-quant: a NaN weight", quant + ["int8", "--calib", "1", w_nan, "-o", f"{work}/x.dtm"],
                 re.escape(f"tensor '{ffn}' holds NaN or Inf"))
    frames = f"{work}/frames.safetensors"
    subprocess.run([f"{BUILD}/bin/dt-init", "--preset", "tiny", "--inputs-out", frames, "-o", f"{work}/w2.safetensors"],
                   check=True, capture_output=True)
    inf_frames = patched_safetensors(frames, f"{work}/frames_inf.safetensors", "images", float("inf"), 100)
    expect_error("dt-quant: one Inf pixel in the calibration inputs",
                 quant + ["int8", "--inputs", inf_frames, w, "-o", f"{work}/x.dtm"],
                 r"frames_inf\.safetensors: 'images' holds NaN or Inf \(element 100\)")
    expect_error("dt-accuracy: one Inf pixel in --inputs",
                 [f"{BUILD}/bin/dt-accuracy", "--ref", m, "--model", m, "--inputs", inf_frames], r"holds NaN or Inf")
    # Finite weights whose activations overflow: calibration skips and counts them (it used to
    # index a histogram with NaN), and the scales that come out are refused before writing.
    w_big = patched_safetensors(w, f"{work}/w_big.safetensors", "img_backbone.patch_embed.proj.weight", 3e38)
    rc, out = run(quant + ["int8", "--calib", "1", w_big, "-o", f"{work}/big.dtm"])
    check("dt-quant int8: overflowing activations are skipped and counted, no crash",
          rc == 1 and re.search(r"calibration skipped \d+ non-finite", out) and "nothing written" in out
          and not os.path.exists(f"{work}/big.dtm"), f"exit {rc}: {out.strip().splitlines()[-1]}")
    m_big = f"{work}/big_fp32.dtm"
    subprocess.run(quant + ["fp32", w_big, "-o", m_big], check=True, capture_output=True)
    expect_error("dt-accuracy: non-finite outputs FAIL", [f"{BUILD}/bin/dt-accuracy", "--ref", m, "--model", m_big,
                                                         "--frames", "1"], r"non-finite \(NaN/Inf\) values.*FAIL")
    # A NaN weight that the kernels happen to turn finite (the scene tokens stay finite): it
    # used to PASS; the weights themselves are checked.
    n_tensors = struct.unpack_from("<I", good, 28)[0]
    table, data = struct.unpack_from("<Q", good, 32)[0], struct.unpack_from("<Q", good, 40)[0]
    bad = bytearray(good)
    for i in range(n_tensors):
        e = table + i * ENTRY
        if bad[e:e + 96].split(b"\0")[0].decode() == ffn:
            struct.pack_into("<f", bad, data + struct.unpack_from("<Q", bad, e + 120)[0], float("nan"))
    m_nan = f"{work}/nan.dtm"
    open(m_nan, "wb").write(bytes(reseal(bad)))
    expect_error("dt-accuracy: a model with a NaN weight", [f"{BUILD}/bin/dt-accuracy", "--ref", m, "--model", m_nan,
                                                           "--frames", "1"], re.escape(f"tensor '{ffn}' holds NaN or Inf"))


def full_disk_check(work, w):
    """A model bigger than a 64 KB tmpfs written over a small file there: the old file stays
    whole and no temporary file is left. Mounting needs root: otherwise SKIP."""
    mnt = f"{work}/full"
    os.makedirs(mnt)
    name = "dt-quant on a full disk keeps the old file"
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", mnt],
                                           capture_output=True).returncode != 0:
        skip(name, "mounting a 64 KB tmpfs needs root")
        return
    try:
        old = b"a small model file that must survive\n" * 100
        open(f"{mnt}/m.dtm", "wb").write(old)
        expect_error(name + " (error)", [f"{BUILD}/bin/dt-quant", "--precision", "fp32", w, "-o", f"{mnt}/m.dtm"],
                     r"cannot write '.*m\.dtm': No space left on device")
        check(name + " (old file intact)", file_bytes(f"{mnt}/m.dtm") == old)
        check(name + " (no temporary file left)", os.listdir(mnt) == ["m.dtm"], str(os.listdir(mnt)))
    finally:
        subprocess.run(["umount", mnt])


def main():
    work = tempfile.mkdtemp(prefix="dt-bad-")
    try:
        w, m = f"{work}/w.safetensors", f"{work}/m.dtm"
        subprocess.run([f"{BUILD}/bin/dt-init", "--preset", "tiny", "--seed", "3", "-o", w], check=True)
        subprocess.run([f"{BUILD}/bin/dt-quant", "--precision", "fp32", w, "-o", m], check=True, capture_output=True)
        good = bytearray(open(m, "rb").read())
        drivetok = lambda model, rig=RIG, *extra: [f"{BUILD}/bin/drivetok", "--model", model, "--rig", rig,
                                                   "--out", f"{work}/t.dtt", *extra]

        def variant(name, data):
            path = f"{work}/{name}.dtm"
            open(path, "wb").write(bytes(data))
            return path

        rc, out = run(drivetok(m))
        check("valid model runs", rc == 0, out.strip().splitlines()[0] if out else "")

        expect_error("truncated model file", drivetok(variant("trunc", good[:-1])), r"truncated")
        expect_error("model file cut to 10 bytes", drivetok(variant("short", good[:10])), r"too short")
        bad = bytearray(good); bad[0:8] = b"NOTAMODL"
        expect_error("wrong magic", drivetok(variant("magic", bad)), r"magic")
        bad = bytearray(good); bad[len(bad) // 2] ^= 0x40
        expect_error("corrupt payload byte", drivetok(variant("flip", bad)), r"checksum")

        n_tensors = struct.unpack_from("<I", good, 28)[0]
        table = struct.unpack_from("<Q", good, 32)[0]
        names = [good[table + i * ENTRY: table + i * ENTRY + 96].split(b"\0")[0].decode() for i in range(n_tensors)]

        # A config whose c_tok does not match the patchify weights: a shape mismatch.
        bad = bytearray(good)
        # ModelConfig: preset[16], then 4-byte fields; c_tok is the 22nd (after the 4 image-encoder fields)
        c_tok_off = HEADER + 16 + 4 * 21
        assert struct.unpack_from("<I", bad, c_tok_off)[0] == 128
        struct.pack_into("<I", bad, c_tok_off, 96)
        expect_error("tensor shape does not match the config", drivetok(variant("shape", reseal(bad))),
                     r"shape mismatch.*patchify\.proj")

        # Plan only from verified facts: a config whose sizes the weights do not have fails at
        # load, before any camera is set up or any arena sized (it cost gigabytes and seconds).
        cfg_field = lambda i: HEADER + 16 + 4 * i  # ModelConfig: preset[16], then 4-byte fields
        bad = bytearray(good)
        struct.pack_into("<I", bad, cfg_field(15), 2048)  # c_bev
        rc, out = run(drivetok(variant("c_bev", reseal(bad))))
        check("config sizes the weights do not have: fails at load",
              rc == 1 and re.search(r"shape mismatch.*lateral_convs.*needs \[2048", out) and "camera 0" not in out,
              f"exit {rc}: {out.strip().splitlines()[-1] if out.strip() else ''}")
        # Sizes no weight is tied to (the occupancy grid) can ask for more memory than there is.
        bad = bytearray(good)
        for i in (44, 45, 46):
            struct.pack_into("<I", bad, cfg_field(i), 1024)  # occ_grid
        mem_kb = int(re.search(r"MemTotal:\s+(\d+)", open("/proc/meminfo").read()).group(1))
        if mem_kb * 1024 > 64 << 30:  # the grid asks for 77 GB: a bigger machine would really allocate it
            skip("config asks for an arena past the machine's memory", f"this machine has {mem_kb >> 20} GB")
        else:
            expect_error("config asks for an arena past the machine's memory",
                         drivetok(variant("occ", reseal(bad)), RIG, "--mode", "full"), r"more than this machine's .* memory")

        # Drop the last table entry: the runtime must name the missing tensor.
        bad = bytearray(good)
        struct.pack_into("<I", bad, 28, n_tensors - 1)
        expect_error("missing tensor", drivetok(variant("missing", reseal(bad))),
                     r"missing tensor.*" + re.escape(names[-1]))

        # Table entry whose payload runs past the data region.
        bad = bytearray(good)
        struct.pack_into("<Q", bad, table + 120, 1 << 40)
        expect_error("tensor offset outside the file", drivetok(variant("offset", reseal(bad))), r"outside")

        # Malformed rigs.
        rig = json.load(open(RIG))
        def rig_variant(name, mutate):
            r = json.loads(json.dumps(rig)); mutate(r)
            path = f"{work}/{name}.json"; json.dump(r, open(path, "w")); return path
        expect_error("rig: K is 2x3", drivetok(m, rig_variant("k23", lambda r: r["cameras"][1].__setitem__("K", [[1, 0, 2], [0, 1, 2]]))), r"rig.*K")
        expect_error("rig: 5 cameras for a 6-camera model", drivetok(m, rig_variant("five", lambda r: r["cameras"].pop())), r"camera")
        expect_error("rig: missing translation", drivetok(m, rig_variant("notr", lambda r: r["cameras"][0].pop("translation"))), r"translation")
        bad_json = f"{work}/bad.json"; open(bad_json, "w").write('{"name": "x", "cameras": [')
        expect_error("rig: not JSON", drivetok(m, bad_json), r"rig")
        expect_error("rig: file missing", drivetok(m, f"{work}/none.json"), r"cannot|no such")

        # Arena one byte too small. dt-inspect plans for one worker (per-worker scratch grows
        # the arena with the thread count), so drivetok runs on one thread here.
        rc, out = run([f"{BUILD}/bin/dt-inspect", "--preset", "tiny", "--plan"])
        need = int(re.search(r"arena\s+(\d+) B", out).group(1))
        expect_error("arena one byte too small", drivetok(m, RIG, "--threads", "1", "--arena-bytes", str(need - 1)), r"arena too small")
        rc, out = run(drivetok(m, RIG, "--threads", "1", "--arena-bytes", str(need)))
        check("arena of exactly required_arena_bytes runs", rc == 0, f"exit {rc}")

        # dt-quant on bad checkpoints.
        expect_error("dt-quant: not a safetensors file", [f"{BUILD}/bin/dt-quant", "--precision", "fp32", m, "-o", f"{work}/x.dtm"], r"safetensors|header")
        expect_error("dt-quant: unknown precision", [f"{BUILD}/bin/dt-quant", "--precision", "fp8", w, "-o", f"{work}/x.dtm"], r"precision")
        expect_error("dt-quant: wrong preset for the weights", [f"{BUILD}/bin/dt-quant", "--precision", "fp32", "--preset", "ecu", w, "-o", f"{work}/x.dtm"], r"shape")

        # dt-synth and dt-accuracy --tasks (docs/training.md, docs/accuracy.md).
        synth = [f"{BUILD}/bin/dt-synth", "--out", f"{work}/synth"]
        expect_error("dt-synth: malformed rig", synth + ["--rig", m], r"rig|json")
        expect_error("dt-synth: bad --size", synth + ["--size", "704by256"], r"size")
        expect_error("dt-synth: bad --extent", synth + ["--extent", "1,2,3"], r"extent")
        expect_error("dt-synth: empty extent", synth + ["--extent", "0,0,0,0,1,1"], r"extent")
        expect_error("dt-synth: output under a file", [f"{BUILD}/bin/dt-synth", "--out", f"{m}/sub"], r"cannot create")
        expect_error("dt-accuracy --tasks: no samples", [f"{BUILD}/bin/dt-accuracy", "--tasks", "--data", work, "--model", m], r"heldout")
        os.makedirs(f"{work}/d/heldout")
        open(f"{work}/d/heldout/a.safetensors", "wb").write(open(w, "rb").read())
        expect_error("dt-accuracy --tasks: not a sample", [f"{BUILD}/bin/dt-accuracy", "--tasks", "--data", f"{work}/d", "--model", m], r"images")
        output_checks(work, w, m)
        rig_and_reference_checks(work, w, m)
        dt_op_checks(work)
        non_finite_checks(work, w, m, good)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return finish("bad-inputs")


if __name__ == "__main__":
    sys.exit(main())
