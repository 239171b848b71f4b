#!/usr/bin/env python3
"""`make mutate`: mutation testing in the tree (not a CI step: minutes per mutation).

Each mutation of tests/mutation/mutations.txt (format: the comment at the top of that file)
is applied to a scratch copy of the source tree, the copy is rebuilt incrementally, and the
mutation's named checks run, fastest first, until one fails:

  killed      a check failed
  stillborn   the mutant does not build (e.g. -Werror on an unused variable): no test
              was run, so it counts as neither killed nor survived; rewrite the mutation
  survived    every check passed: a hole in the tests, to be closed by a new test
  equivalent  every check passed and the list argues the mutant equivalent ("equiv:" note)

The scratch copy is build/mutate/src (the files `git ls-files` lists, mtimes kept) with its
own build directory build/mutate/src/build seeded from BUILD's objects, libraries and
programs (mtimes kept, so make rebuilds only what the mutated file touches). After each
mutation the source file and every build file the mutant's build rewrote are copied back
from the tree and BUILD, so the next mutation starts from the unmutated build. BUILD must be
up to date with the tree (`make mutate` runs `make all` first).

Writes build/mutate/report.json and prints a table (id, result, seconds, the check that
killed it).

  /usr/bin/python3 tests/mutation/mutate.py [--build BUILD] [--only ID,ID…] [--list FILE] [--jobs N]
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PY = "/usr/bin/python3"

# The programs a check may run; the scratch build makes only these.
TARGETS = ["test/dt-unit-tests", "bin/dt-init", "bin/dt-quant", "bin/dt-run", "bin/dt-vis", "bin/drivetok"]

# Named checks: NAME (or unit:FILTER) -> the command, run in the scratch tree with B = its build dir.
CHECKS = {
    "golden": ["tests/golden/run_golden.sh", "{B}", "tiny", "7"],
    "golden2": ["tests/golden/run_golden.sh", "{B}", "tiny", "2"],
    "golden-full": ["tests/golden/run_golden_full.sh", "{B}", "tiny", "7"],
    "golden-layers2": ["tests/golden/run_golden_custom.sh", "{B}", "tiny", "7", "enc_layers=2"],
    "golden-ecu": ["tests/golden/run_golden_custom.sh", "{B}", "ecu", "7", "enc_layers=1", "bev_h=64", "bev_w=64",
                   "tok_patch=2"],
    "vis-png": [PY, "tests/cli/check_vis_png.py", "{B}", "ecu", "firmware/rigs/nuscenes6.json"],
    "dt-op": [PY, "tests/ops/test_dt_op.py", "--dt-op", "{B}/bin/dt-op"],
}


def parse_list(path):
    """One mutation per line: ID @@ FILE @@ ORIGINAL @@ MUTATED @@ CHECKS @@ WHAT IT BREAKS."""
    out, seen = [], set()
    with open(path) as f:
        for n, line in enumerate(f, 1):
            line = line.rstrip("\n")
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            parts = [p.strip() for p in line.split(" @@ ")]
            if len(parts) != 6:
                sys.exit(f"{path}:{n}: expected 6 fields separated by ' @@ ', got {len(parts)}")
            mid, file, orig, mut, checks, what = parts
            orig, mut = orig.replace("<NL>", "\n"), mut.replace("<NL>", "\n")
            if mid in seen:
                sys.exit(f"{path}:{n}: duplicate id {mid}")
            seen.add(mid)
            out.append({"id": mid, "file": file, "original": orig, "mutated": mut,
                        "checks": [c for c in checks.split(",") if c], "what": what, "line": n,
                        "equivalent": what.startswith("equiv:")})
    return out


def run(cmd, cwd, timeout, log):
    t0 = time.time()
    try:
        r = subprocess.run(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout)
        rc, out = r.returncode, r.stdout
    except subprocess.TimeoutExpired as e:
        rc, out = 124, (e.stdout or b"").decode(errors="replace") if isinstance(e.stdout, bytes) else (e.stdout or "")
        out += f"\n(timed out after {timeout} s)"
    log.write(f"$ {' '.join(cmd)}  (exit {rc}, {time.time() - t0:.1f} s)\n{out[-4000:]}\n")
    log.flush()
    return rc


def seed_scratch(build, scratch):
    """The tree's tracked files and BUILD's objects/libs/programs, mtimes kept."""
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, stdout=subprocess.PIPE, check=True).stdout
    src = os.path.join(scratch, "src")
    for rel in files.decode().split("\0"):
        if not rel or not os.path.isfile(os.path.join(ROOT, rel)):
            continue
        dst = os.path.join(src, rel)
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        if not os.path.exists(dst) or os.path.getmtime(dst) != os.path.getmtime(os.path.join(ROOT, rel)):
            shutil.copy2(os.path.join(ROOT, rel), dst)
    sb = os.path.join(src, "build")
    os.makedirs(sb, exist_ok=True)
    for d in ("obj", "lib", "gen"):
        if os.path.isdir(os.path.join(build, d)):
            subprocess.run(["cp", "-a", "-T", os.path.join(build, d), os.path.join(sb, d)], check=True)
    for t in TARGETS + ["bin/dt-op"]:
        os.makedirs(os.path.dirname(os.path.join(sb, t)), exist_ok=True)
        shutil.copy2(os.path.join(build, t), os.path.join(sb, t))
    return src, sb


def restore(build, src, sb, rel_file, stamp):
    """Undo a mutation: the source file from the tree and every build file newer than stamp from BUILD."""
    shutil.copy2(os.path.join(ROOT, rel_file), os.path.join(src, rel_file))
    for dirpath, _, names in os.walk(sb):
        for name in names:
            p = os.path.join(dirpath, name)
            if os.path.getmtime(p) <= stamp:
                continue
            orig = os.path.join(build, os.path.relpath(p, sb))
            if os.path.isfile(orig):
                shutil.copy2(orig, p)
            else:
                os.remove(p)


def git_rev(build):
    try:
        with open(os.path.join(build, "gen", "dt_version.h")) as f:
            for line in f:
                if "DTRT_GIT" in line:
                    return line.split('"')[1]
    except OSError:
        pass
    return "unknown"


def check_cmd(name, sb):
    if name == "unit" or name.startswith("unit:"):
        cmd = [os.path.join(sb, "test", "dt-unit-tests")]
        if name.startswith("unit:"):
            cmd.append("--gtest_filter=" + name[5:])
        return cmd
    if name not in CHECKS:
        sys.exit(f"unknown check {name!r} (known: unit, unit:FILTER, {', '.join(CHECKS)})")
    return [a.replace("{B}", "build") for a in CHECKS[name]]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default="build")
    ap.add_argument("--list", default=os.path.join(ROOT, "tests", "mutation", "mutations.txt"))
    ap.add_argument("--only", default="", help="comma-separated ids (or id prefixes ending in '*')")
    ap.add_argument("--jobs", default="2")
    ap.add_argument("--check-timeout", type=int, default=600)
    ap.add_argument("--validate", action="store_true", help="only check that every mutation applies, then exit")
    a = ap.parse_args()
    build = os.path.abspath(a.build)
    muts = parse_list(a.list)
    # Every mutation must apply: ORIGINAL occurs exactly once in FILE, and differs from MUTATED.
    bad = []
    for m in muts:
        try:
            with open(os.path.join(ROOT, m["file"])) as f:
                n = f.read().count(m["original"])
        except OSError:
            n = -1
        if n != 1 or m["original"] == m["mutated"]:
            bad.append(f"{m['id']} (line {m['line']}): {m['file']}: original text found {n} times")
        for c in m["checks"]:
            check_cmd(c, "build")
    if bad:
        sys.exit("mutations that do not apply:\n  " + "\n  ".join(bad))
    if a.validate:
        print(f"mutate: all {len(muts)} mutations apply ({sum(m['equivalent'] for m in muts)} argued equivalent)")
        return 0
    if a.only:
        keys = a.only.split(",")
        muts = [m for m in muts if any(m["id"] == k or (k.endswith("*") and m["id"].startswith(k[:-1])) for k in keys)]
    scratch = os.path.join(build, "mutate")
    os.makedirs(scratch, exist_ok=True)
    t0 = time.time()
    src, sb = seed_scratch(build, scratch)
    print(f"mutate: scratch tree {src} seeded in {time.time() - t0:.0f} s; {len(muts)} mutation(s)", flush=True)
    make = ["make", "-j" + a.jobs, "--no-print-directory", "BUILD=build", "GIT_REV=" + git_rev(build)]
    log = open(os.path.join(scratch, "mutate.log"), "w")
    # The unmutated scratch build must be up to date (nothing to rebuild) and pass its checks:
    # otherwise a "killed" would mean nothing.
    stamp = time.time()
    time.sleep(1.1)
    if run(make + ["build/" + t for t in TARGETS], src, 3600, log) != 0:
        sys.exit(f"mutate: the unmutated scratch tree does not build (see {scratch}/mutate.log)")
    rebuilt = [os.path.relpath(os.path.join(d, n), sb) for d, _, ns in os.walk(sb) for n in ns
               if os.path.getmtime(os.path.join(d, n)) > stamp]
    if rebuilt:
        print(f"mutate: note: the unmutated scratch build rebuilt {len(rebuilt)} file(s) ({', '.join(rebuilt[:4])}…): "
              "is BUILD up to date with the tree?", flush=True)
    results = []
    for i, m in enumerate(muts):
        t1 = time.time()
        path = os.path.join(src, m["file"])
        with open(path) as f:
            text = f.read()
        stamp = time.time()
        time.sleep(1.1)  # mtime granularity: everything the mutant build writes is newer than stamp
        with open(path, "w") as f:
            f.write(text.replace(m["original"], m["mutated"], 1))
        log.write(f"\n===== {m['id']}: {m['file']}: {m['original']!r} -> {m['mutated']!r}\n")
        result, by = None, None
        t_build = time.time()
        if run(make + ["build/" + t for t in TARGETS], src, 3600, log) != 0:
            result, by = "stillborn", "build"
        t_build = time.time() - t_build
        if result is None:
            for c in m["checks"]:
                if run(check_cmd(c, sb), src, a.check_timeout, log) != 0:
                    result, by = "killed", c
                    break
        if result is None:
            result = "equivalent" if m["equivalent"] else "survived"
        restore(build, src, sb, m["file"], stamp)
        secs = time.time() - t1
        results.append({**{k: m[k] for k in ("id", "file", "original", "mutated", "checks", "what")},
                        "result": result, "killed_by": by, "seconds": round(secs, 1), "build_seconds": round(t_build, 1)})
        print(f"  [{i + 1:3d}/{len(muts)}] {m['id']:<28} {result:<10} {secs:6.0f} s  {by or ''}", flush=True)
        with open(os.path.join(scratch, "report.json"), "w") as f:
            json.dump({"mutations": results}, f, indent=1)
    counts = {k: sum(r["result"] == k for r in results) for k in ("killed", "survived", "equivalent", "stillborn")}
    total = time.time() - t0
    per = sum(r["seconds"] for r in results) / max(1, len(results))
    summary = {**counts, "total": len(results), "seconds": round(total), "seconds_per_mutation": round(per, 1)}
    with open(os.path.join(scratch, "report.json"), "w") as f:
        json.dump({"summary": summary, "mutations": results}, f, indent=1)
    print(f"\n| id | file | result | killed by | s |\n|---|---|---|---|---|")
    for r in results:
        print(f"| {r['id']} | {r['file']} | {r['result']} | {r['killed_by'] or '-'} | {r['seconds']:.0f} |")
    print(f"\nmutate: {counts['killed']} killed, {counts['survived']} survived, {counts['equivalent']} equivalent, "
          f"{counts['stillborn']} stillborn (did not build) of {len(results)}; {per:.0f} s per mutation "
          f"({total:.0f} s in all); report {scratch}/report.json")
    return 1 if counts["survived"] or counts["stillborn"] else 0


if __name__ == "__main__":
    sys.exit(main())
