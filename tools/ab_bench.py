#!/usr/bin/env python3
"""Two fvr binaries timed against each other in one run, alternating, on the same cases.

On a shared host the speed of one binary drifts by up to 2x within minutes, so a change is
measured by running the binary before it (A) and after it (B) in turns: each round runs every
case with A then B, the next round B then A (ABBA), and the table gives the median and range
per case of `fvr bench --json`'s `ms_per_view` (and of the slice's parts). Views are rendered
back to back (`--no-write`) unless a case says otherwise.

Usage: python3 tools/ab_bench.py A B [--rounds 3] [--views 32] [--case LABEL=ARGS ...]
       [--json-out FILE]

A and B are fvr binaries (e.g. two copies of target/release/fvr built at different commits).
Without --case the default cases are the ones ISSUES 12 and 13 name: 128³ and 256³ X-ray
es:7 pad 2 (Shepp-Logan), 128³ contour L = 4 draft and exact, and the CT chest of
../shared/data (contour L = 4, draft and exact; left out, saying so, where it is absent). A
case's ARGS are the `fvr bench` arguments after `bench`, split on spaces, e.g.
`--case "x64=--phantom shepp-logan --phantom-size 64 --interp es:7"`; `--views N --no-write
--json` are added unless ARGS give --views or --views-file (resp. --exr-compression).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CHEST = os.path.join(ROOT, "..", "shared", "data", "ctchest", "CTChest4.nrrd")
PARTS = ("ms_per_view", "slab_plan_ms", "slab_combine_ms", "sample_ms", "ifft_ms")


def default_cases():
    sl = "--phantom shepp-logan --phantom-size"
    cases = {
        "x128 es:7": f"{sl} 128 --interp es:7 --pad 2",
        "x256 es:7": f"{sl} 256 --interp es:7 --pad 2",
        "contour128 draft": f"{sl} 128 --mode contour --lmax 4 --quality draft",
        "contour128 exact": f"{sl} 128 --mode contour --lmax 4 --quality exact",
    }
    if os.path.exists(CHEST):
        cases["chest draft"] = f"{CHEST} --mode contour --lmax 4 --quality draft"
        cases["chest exact"] = f"{CHEST} --mode contour --lmax 4 --quality exact"
    else:
        print(f"ab_bench: {CHEST} absent: the CT chest cases are left out", file=sys.stderr)
    return cases


def loadavg():
    with open("/proc/loadavg") as f:
        return float(f.read().split()[0])


def bench(binary, args, views):
    extra = []
    if "--views" not in args and "--views-file" not in args:
        extra += ["--views", str(views)]
    if "--exr-compression" not in args and "--no-write" not in args:
        extra.append("--no-write")
    cmd = [binary, "bench", *args, *extra, "--json"]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads([l for l in out.splitlines() if l.strip()][-1])


def fmt(values):
    if not values:
        return "–"
    return f"{statistics.median(values):.2f} ({min(values):.2f}–{max(values):.2f})"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", help="fvr binary A (before)")
    ap.add_argument("b", help="fvr binary B (after)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--views", type=int, default=32)
    ap.add_argument("--case", action="append", default=[], metavar="LABEL=ARGS")
    ap.add_argument("--json-out", help="write every run's JSON object here")
    a = ap.parse_args()
    if a.rounds < 1:
        ap.error("--rounds must be at least 1")
    cases = {}
    for c in a.case:
        label, sep, args = c.partition("=")
        if not sep or not args.strip():
            ap.error(f"--case {c!r}: expected LABEL=ARGS")
        cases[label] = args
    cases = cases or default_cases()
    runs = []
    started = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    load0 = loadavg()
    for rnd in range(a.rounds):
        order = [("A", a.a), ("B", a.b)] if rnd % 2 == 0 else [("B", a.b), ("A", a.a)]
        for label, args in cases.items():
            for name, binary in order:
                j = bench(binary, args.split(), a.views)
                runs.append({"round": rnd, "case": label, "binary": name, "load": loadavg(),
                             "json": j})
                print(f"round {rnd} {label:>18} {name}: {j['ms_per_view']:.2f} ms/view "
                      f"(load {runs[-1]['load']:.2f})", file=sys.stderr)
    ended = time.strftime("%H:%M:%S UTC", time.gmtime())
    print(f"{started}–{ended}, load average {load0:.2f} → {loadavg():.2f}, {a.rounds} rounds "
          f"ABBA; A = {a.a}, B = {a.b}; median (range) ms per view\n")
    print("| case | " + " | ".join(f"{p} A | {p} B" for p in PARTS) + " | B / A |")
    print("|---|" + "---|---|" * len(PARTS) + "---|")
    for label in cases:
        row = [label]
        med = {}
        for p in PARTS:
            for name in ("A", "B"):
                vals = [r["json"][p] for r in runs
                        if r["case"] == label and r["binary"] == name and r["json"].get(p)]
                row.append(fmt(vals))
                if p == "ms_per_view" and vals:
                    med[name] = statistics.median(vals)
        ratio = med["B"] / med["A"] if med.get("A") and med.get("B") else float("nan")
        row.append(f"{ratio:.2f}")
        print("| " + " | ".join(row) + " |")
    if a.json_out:
        with open(a.json_out, "w") as f:
            json.dump(runs, f, indent=1)


if __name__ == "__main__":
    main()
