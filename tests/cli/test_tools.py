#!/usr/bin/env python3
"""Every user tool speaks one language (host/cli.h), through the real binaries:

- `--help` and `--version` of every program in BUILD/bin exit 0 with their text on stdout;
- one flag vocabulary: -o/--out, --model, --rig, --inputs, --threads, --kernels, --json,
  and none of the retired spellings (--weights, --in, --frame-files, --calib-files, --impl);
- a wrong command line exits 2 with the reason on stderr;
- a tool's second mode (`dt-accuracy --tasks`) has --help and the same vocabulary;
- numbers are read whole and in range (issue 15: `--arena-bytes 1e9` must not become 1,
  `--seed 1e3` not 1, `--seed abc` no abort, `--calib 12abc` rejected, `size=4294967300x2`);
- JSON reports parse for any file name (a model named q"x.dtm);
- installed (`make install PREFIX=…`), a tool finds its rigs beside itself, from any
  working directory: `dt-quant --precision int8` without --rig.

  tests/cli/test_tools.py [BUILD_DIR]"""
import json, os, re, shutil, subprocess, sys, tempfile

BUILD = sys.argv[1] if len(sys.argv) > 1 else "build"
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
NOT_TOOLS = {"drivetok-embedded"}  # the ECU image: no command line beyond [FRAMES [OUT]]
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "lib"))
from checks import check, finish  # noqa: E402
RETIRED = ["--weights", "--in", "--frame-files", "--calib-files", "--impl"]
OUTPUT_TOOLS = ["dt-init", "dt-quant", "dt-run", "dt-op", "dt-vis", "drivetok", "dt-preprocess", "dt-embed", "dt-synth",
                "dt-make-nuscenes", "dt-tokenize-dataset"]
MODEL_TOOLS = ["dt-run", "dt-accuracy", "dt-bench", "dt-vis", "drivetok", "dt-inspect", "dt-embed", "dt-tokenize-dataset"]

def run(args, cwd=None, env=None, timeout=300):
    p = subprocess.run(args, capture_output=True, text=True, timeout=timeout, cwd=cwd, env=env)
    return p.returncode, p.stdout, p.stderr


def last(text):
    lines = text.strip().splitlines()
    return lines[-1][:160] if lines else ""


def tools():
    b = os.path.join(BUILD, "bin")
    return sorted(t for t in os.listdir(b) if os.access(os.path.join(b, t), os.X_OK) and t not in NOT_TOOLS)


def help_and_version(names):
    helps = {}
    for t in names:
        exe = os.path.join(BUILD, "bin", t)
        rc, out, err = run([exe, "--help"])
        check(f"{t} --help", rc == 0 and "Usage:" in out and out.strip() and not err.strip(),
              f"exit {rc}, {len(out)} bytes on stdout, {len(err)} on stderr")
        helps[t] = out
        rc, out, err = run([exe, "--version"])
        check(f"{t} --version", rc == 0 and out.startswith(f"{t} 0.") and "git " in out and "kernel sets:" in out,
              f"exit {rc}: {out.splitlines()[0] if out else err.strip()}")
        rc, out, err = run([exe, "--no-such-option"])
        check(f"{t}: an unknown option is a usage error", rc == 2 and "--help" in err and not out.strip(), f"exit {rc}")
    return helps


def vocabulary(helps):
    for t, h in helps.items():
        flags = set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", h))
        bad = [f for f in RETIRED if f in flags]
        check(f"{t}: no retired flag spelling", not bad, " ".join(bad))
    for t in OUTPUT_TOOLS:
        check(f"{t}: writes with -o/--out", "-o,--out" in helps.get(t, ""))
    for t in MODEL_TOOLS:
        check(f"{t}: reads the model with --model", "--model" in helps.get(t, ""))


def modes(work):
    """A tool's second mode speaks the same language: `dt-accuracy --tasks` (its own options)."""
    acc = os.path.join(BUILD, "bin", "dt-accuracy")
    rc, out, err = run([acc, "--help"])
    check("dt-accuracy --help lists --tasks", rc == 0 and "--tasks" in out, f"exit {rc}")
    rc, out, err = run([acc, "--tasks", "--help"])
    flags = set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", out))
    check("dt-accuracy --tasks --help", rc == 0 and "Usage:" in out and {"--data", "--model", "--rig", "--json"} <= flags
          and not err.strip(), f"exit {rc}: {' '.join(sorted(flags))}")
    bad = [f for f in RETIRED if f in flags]
    check("dt-accuracy --tasks: no retired flag spelling", not bad, " ".join(bad))
    rc, out, err = run([acc, "--tasks", "--model", "m.dtm"])
    check("dt-accuracy --tasks without --data is a usage error", rc == 2 and "--data" in err and not out.strip(),
          f"exit {rc}: {last(err)}")
    rc, out, err = run([acc, "--tasks", "--data", work, "--scenes", "1e3"])
    check("dt-accuracy --tasks --scenes 1e3 is rejected", rc == 2 and re.search(r"--scenes.*1e3", err),
          f"exit {rc}: {last(err)}")


def numbers(work, model, weights):
    dt = lambda *a: [os.path.join(BUILD, "bin", "drivetok"), "--model", model, "--out", f"{work}/n.dtt", *a]
    for name, args, pat in [
        ("--arena-bytes 1e9 is not 1 byte", dt("--arena-bytes", "1e9"), r"--arena-bytes.*1e9.*integer"),
        ("--seed 1e3 is not 1", dt("--seed", "1e3"), r"--seed.*1e3.*integer"),
        ("--seed abc is a clear error", dt("--seed", "abc"), r"--seed.*abc"),
        ("--threads 17 is out of range", dt("--threads", "17"), r"--threads.*\[0, 16\]"),
        ("dt-quant --calib 12abc is rejected",
         [os.path.join(BUILD, "bin", "dt-quant"), "--precision", "int8", "--calib", "12abc", weights, "-o", f"{work}/x.dtm"],
         r"--calib.*12abc"),
        ("dt-init --seed -1 is rejected", [os.path.join(BUILD, "bin", "dt-init"), "--seed", "-1", "-o", f"{work}/x"],
         r"--seed"),
        ("dt-synth --frames 1e3 is not 1",
         [os.path.join(BUILD, "bin", "dt-synth"), "--frames", "1e3", "-o", f"{work}/s"], r"--frames.*1e3.*integer"),
        ("dt-synth --grid 200,200,16x is rejected",
         [os.path.join(BUILD, "bin", "dt-synth"), "--grid", "200,200,16x", "-o", f"{work}/s"], r"--grid"),
        ("dt-make-nuscenes --samples 2.5 is rejected",
         [os.path.join(BUILD, "bin", "dt-make-nuscenes"), "--samples", "2.5", "-o", f"{work}/n"], r"--samples.*2\.5"),
        ("dt-tokenize-dataset --limit 1e3 is not 1",
         [os.path.join(BUILD, "bin", "dt-tokenize-dataset"), "--dataset", work, "--model", model, "--check", "--limit",
          "1e3"], r"--limit.*1e3.*integer"),
        ("dt-quant --smooth 2 is out of range",
         [os.path.join(BUILD, "bin", "dt-quant"), "--precision", "int8", "--smooth", "2", weights, "-o", f"{work}/x.dtm"],
         r"--smooth.*\[0, 1\]"),
    ]:
        rc, out, err = run(args)
        check(f"numbers: {name}", rc == 2 and re.search(pat, err), f"exit {rc}: {last(err)}")
    rc, out, err = run(dt("--cam", "v4l2:/dev/video0,size=4294967300x2"))
    check("numbers: size=4294967300x2 is rejected, not 4x2", rc == 1 and "size=4294967300x2" in err and "WxH" in err,
          f"exit {rc}: {last(err)}")
    rc, out, err = run(dt("--threads", "1", "--arena-bytes", "60000000"))
    check("numbers: --arena-bytes 60000000 is sixty million bytes", rc == 0 and "arena       60000000 bytes" in out,
          f"exit {rc}: {last(out + err)}")


def json_names(work, model, quant):
    odd = f'{work}/q"x\\y\t.dtm'
    shutil.copy(model, odd)
    out = f'{work}/acc "1".json'
    rc, o, e = run([os.path.join(BUILD, "bin", "dt-accuracy"), "--ref", model, "--model", odd, "--frames", "1",
                    "--min-cosine", "0", "--min-sqnr", "-1000", "--json", out])
    try:
        d = json.load(open(out))
        ok = d["model"] == odd and d["pass"] is True
    except (OSError, ValueError, KeyError) as ex:
        ok, d = False, str(ex)
    check('dt-accuracy: the JSON parses for a model named q"x', rc == 0 and ok, f"exit {rc}: {last(e) if rc else ''}")
    out = f"{work}/bench'\"b.json"
    rc, o, e = run([os.path.join(BUILD, "bin", "dt-bench"), "--model", odd, "--frames", "1", "--threads", "1",
                    "--json", out], timeout=600)
    try:
        ok = json.load(open(out))["model"] == odd
    except (OSError, ValueError, KeyError):
        ok = False
    check('dt-bench: the JSON parses for a model named q"x', rc == 0 and ok, f"exit {rc}: {last(e) if rc else ''}")


def installed(work, weights):
    prefix = f"{work}/prefix"
    rc, out, err = run(["make", "--no-print-directory", "-s", f"BUILD={BUILD}", f"PREFIX={prefix}", "install"], cwd=ROOT)
    check("make install PREFIX=…", rc == 0 and os.path.isfile(f"{prefix}/share/drivetok/rigs/nuscenes6.json"),
          f"exit {rc}: {last(err)}")
    elsewhere = f"{work}/elsewhere"
    os.mkdir(elsewhere)
    env = {k: v for k, v in os.environ.items() if k != "DRIVETOK_DATA"}
    if not os.path.isfile(f"{prefix}/bin/dt-quant"):
        check("installed: the tools are in PREFIX/bin", False, f"no {prefix}/bin/dt-quant")
        return
    rc, out, err = run([f"{prefix}/bin/dt-quant", "--precision", "int8", "--calib", "1", os.path.abspath(weights),
                        "-o", "i8.dtm"], cwd=elsewhere, env=env)
    check("installed: dt-quant --precision int8 finds its rig from another directory",
          rc == 0 and os.path.isfile(f"{elsewhere}/i8.dtm"), f"exit {rc}: {last(err)}")
    rc, out, err = run([f"{prefix}/bin/dt-init", "--help"], cwd=elsewhere, env=env)
    check("installed: the default rig is under PREFIX/share/drivetok",
          f"{prefix}/share/drivetok/rigs/nuscenes6.json" in out, last(out))
    lone = f"{work}/lone"
    os.mkdir(lone)
    shutil.copy(f"{prefix}/bin/dt-init", lone)
    rc, out, err = run([f"{lone}/dt-init", "--inputs-out", "in.safetensors"], cwd=elsewhere, env=env)
    check("a tool with no data directory asks for --rig", rc == 2 and "--rig" in err, f"exit {rc}: {last(err)}")
    env["DRIVETOK_DATA"] = os.path.join(ROOT, "firmware")
    rc, out, err = run([f"{lone}/dt-init", "--inputs-out", "in.safetensors"], cwd=elsewhere, env=env)
    check("DRIVETOK_DATA names the data directory", rc == 0 and os.path.isfile(f"{elsewhere}/in.safetensors"),
          f"exit {rc}: {last(err)}")


def main():
    work = tempfile.mkdtemp(prefix="dt-cli-")
    try:
        names = tools()
        check("every user tool is found", len(names) >= 15 and "dt-synth" in names, " ".join(names))
        helps = help_and_version(names)
        vocabulary(helps)
        modes(work)
        w, m = f"{work}/w.safetensors", f"{work}/m.dtm"
        subprocess.run([os.path.join(BUILD, "bin", "dt-init"), "--preset", "tiny", "--seed", "2", "-o", w], check=True)
        subprocess.run([os.path.join(BUILD, "bin", "dt-quant"), "--precision", "fp32", w, "-o", m], check=True,
                       capture_output=True)
        numbers(work, m, w)
        json_names(work, m, None)
        if os.environ.get("SAN"):
            # make install builds the shared library and the tools without sanitizers: like
            # the install and examples check of run_all.sh, a plain-build check.
            print(f"SKIP installed tree checks (a plain-build check; SAN={os.environ['SAN']})")
        else:
            installed(work, w)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return finish("cli")


if __name__ == "__main__":
    sys.exit(main())
