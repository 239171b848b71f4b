#!/usr/bin/env python3
"""dt-bench's JSON report (tools/dt_bench_main.cc), on small models: one timed frame, no
warm-up. Nothing about speed is asserted (the machine is shared); only the report's shape
and the relations every run must keep:

- the keys scripts read (tools/bench.sh, dt-cost): frame_s, frame_gops, peak.vnni_gops,
  peak.fma_gflops, stages.*.s, int8_gemm.gops_1t / frac_of_vnni_peak_1t, msda_ca_pass_s;
- the new ones beside them: the peak probe's instructions (IPC, GOP/s at 1 and N threads)
  and clock, probe_suspect, per stage and frame min_s ≤ median_s ≤ p90_s ≤ p99_s ≤ max_s
  and a roofline fraction;
- every roofline fraction of a figure that does work is in (0, 1] unless probe_suspect is
  set (then the figures above the peak are reported, not failed: the probe under-read on a
  loaded machine), and a fraction above 1 always sets probe_suspect;
- --seconds times at least one frame; --gemm-rows sets the GEMM benchmark's rows per call
  (int8_gemm.rows_per_call, default 64, the ViT block's row chunk); int8_gemm.packed holds the
  same GEMM with the weights packed once, as the ViT block runs it;
- `mode` is "tokenize" by default; --mode full (on the first model, which must hold the
  decoder's tensors: tiny, one frame) adds per-stage rows for the decoder blocks and every
  head, each doing work (GOP/s > 0) with its spread, and `parts` (tokenize, decoder, heads)
  whose medians add up to about the frame.

  tests/cli/test_bench_json.py BUILD_DIR MODEL.dtm [MODEL.dtm ...]"""
import json, os, subprocess, sys, tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "lib"))
from checks import check, finish  # noqa: E402

BUILD, MODELS = sys.argv[1], sys.argv[2:]
SPREAD = ["min_s", "median_s", "p90_s", "p99_s", "max_s"]


def bench(model, out, *extra):
    args = [os.path.join(BUILD, "bin", "dt-bench"), "--model", model, "--threads", "2", "--json", out, *extra]
    p = subprocess.run(args, capture_output=True, text=True, timeout=600)
    try:
        return p.returncode, json.load(open(out)), p.stderr
    except (OSError, ValueError) as ex:
        return p.returncode, None, f"{p.stderr} {ex}"


def spread_ok(fig):
    v = [fig.get(k) for k in SPREAD]
    return all(isinstance(x, (int, float)) for x in v) and all(a <= b for a, b in zip(v, v[1:])) and v[0] > 0


def old_keys_ok(d):
    return (all(isinstance(d.get(k), (int, float)) for k in ("frame_s", "frame_gops", "msda_ca_pass_s"))
            and all(isinstance(d["peak"].get(k), (int, float)) for k in ("vnni_gops", "fma_gflops", "vnni_gops_1t"))
            and all(isinstance(s.get("s"), (int, float)) for s in d["stages"].values())
            and all(k in d["int8_gemm"] for k in ("gops_1t", "gops", "frac_of_vnni_peak_1t", "frac_of_vnni_peak")))


def probe_ok(d):
    p = d["peak"]
    ins = p.get("instructions", [])
    fields = ("instruction", "precision", "ops_per_instruction", "ipc_1t", "gops_1t", "ipc", "gops")
    return (len(ins) > 0 and all(all(k in i for k in fields) and i["gops_1t"] > 0 and i["gops"] > 0 for i in ins)
            and p["clock_ghz"] > 0 and isinstance(p["plausible"], bool))


def fractions(d):
    """(name, fraction) of every figure that does work."""
    out = [("frame", d["frame"]["roofline"])]
    out += [(f"stage {k}", s["roofline"]) for k, s in d["stages"].items() if s["gops"] > 0]
    g = d["int8_gemm"]
    out += [("int8 GEMM 1 thread", g["frac_of_vnni_peak_1t"]), ("int8 GEMM", g["frac_of_vnni_peak"])]
    p = g.get("packed", {})
    out += [("int8 GEMM packed once, 1 thread", p.get("frac_of_vnni_peak_1t", 0)),
            ("int8 GEMM packed once", p.get("frac_of_vnni_peak", 0))]
    return out


with tempfile.TemporaryDirectory() as work:
    for model in MODELS:
        name = os.path.basename(model)
        rc, d, err = bench(model, f"{work}/b.json", "--frames", "1", "--warmup", "0")
        check(f"{name}: dt-bench --frames 1 --warmup 0 writes its JSON", rc == 0 and d is not None,
              f"exit {rc}: {err.strip()[-300:]}")
        if rc != 0 or d is None:
            continue
        check(f"{name}: the keys scripts read", old_keys_ok(d))
        check(f"{name}: the peak probe's figures", probe_ok(d), json.dumps(d["peak"])[:300])
        check(f"{name}: one timed frame, no warm-up", d.get("frames") == 1 and d.get("warmup") == 0)
        check(f"{name}: tokenize mode by default", d.get("mode") == "tokenize" and "parts" not in d)
        stages_ok = all(spread_ok(s) and s["s"] == s["median_s"] for s in d["stages"].values())
        check(f"{name}: min <= median <= p90 <= p99 <= max, per stage and frame",
              stages_ok and spread_ok(d["frame"]) and d["frame_s"] == d["frame"]["median_s"])
        suspect = d.get("probe_suspect")
        above = [(n, f) for n, f in fractions(d) if f > 1]
        check(f"{name}: probe_suspect counts the figures above the peak", isinstance(suspect, int) and
              suspect == len(d.get("probe_suspect_figures", [])) and (suspect > 0 or not above), f"{suspect} {above}")
        if suspect:
            print(f"NOTE {name}: probe_suspect = {suspect}: {d['probe_suspect_figures']} (not a failure: a loaded "
                  "machine can slow the probe more than the kernel)")
        bad = [(n, f) for n, f in fractions(d) if not 0 < f <= 1 and not (suspect and f > 1)]
        check(f"{name}: roofline fractions in (0, 1]", not bad, str(bad))
    name = os.path.basename(MODELS[0])
    rc, d, err = bench(MODELS[0], f"{work}/f.json", "--mode", "full", "--frames", "1", "--warmup", "0")
    check(f"{name}: dt-bench --mode full writes its JSON", rc == 0 and d is not None, f"exit {rc}: {err.strip()[-300:]}")
    if rc == 0 and d is not None:
        want = ["decoder_block", "occ_head", "rgb_head", "depth_head", "sem_head"]
        st = d["stages"]
        check(f"{name}: full mode, the keys scripts read", old_keys_ok(d) and d.get("mode") == "full")
        check(f"{name}: full mode has the tokenizer's stages and the decoder's and heads' rows, doing work",
              "vit_block" in st and all(k in st and st[k]["gops"] > 0 and spread_ok(st[k]) for k in want),
              str(sorted(st)))
        parts = d.get("parts", {})
        total = sum(parts[p]["s"] for p in ("tokenize", "decoder", "heads")) if len(parts) == 3 else 0
        check(f"{name}: full mode parts tokenize + decoder + heads ≈ the frame",
              len(parts) == 3 and all(spread_ok(p) for p in parts.values()) and 0.8 * d["frame_s"] <= total <= d["frame_s"],
              f"{total} vs {d['frame_s']}")
        check(f"{name}: full mode counts more work than tokenize mode alone",
              d["frame_gops"] * d["frame_s"] > sum(s["gops"] * s["s"] for k, s in st.items() if k not in want))
        suspect = d.get("probe_suspect")
        bad = [(n, f) for n, f in fractions(d) if not 0 < f <= 1 and not (suspect and f > 1)]
        check(f"{name}: full mode roofline fractions in (0, 1]", not bad, str(bad))
    rc, d, err = bench(MODELS[0], f"{work}/s.json", "--seconds", "0.001", "--warmup", "0")
    check("--seconds 0.001 times at least one frame", rc == 0 and d is not None and d["frames"] >= 1,
          f"exit {rc}: {err.strip()[-300:]}")
    if d is not None:
        check("the int8 GEMM's rows per call default to 64", d["int8_gemm"].get("rows_per_call") == 64,
              str(d["int8_gemm"]))
        packed = d["int8_gemm"].get("packed", {})
        check("the int8 GEMM packed once is reported", all(packed.get(k, 0) > 0 for k in ("gops_1t", "gops")),
              str(d["int8_gemm"]))
    rc, d, err = bench(MODELS[0], f"{work}/g.json", "--frames", "1", "--warmup", "0", "--gemm-rows", "128")
    check("--gemm-rows 128: the int8 GEMM runs 128 rows per call",
          rc == 0 and d is not None and d["int8_gemm"].get("rows_per_call") == 128 and d["int8_gemm"]["gops_1t"] > 0,
          f"exit {rc}: {err.strip()[-300:]}")
sys.exit(finish("dt-bench JSON"))
