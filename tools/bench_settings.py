#!/usr/bin/env python3
"""Slice cost of every kernel × pad of the error model (crates/fvr/src/quality.rs, SETTINGS).

Runs, interleaved over --reps rounds so drift of a shared host spreads over all cells,

    fvr bench --phantom shepp-logan --phantom-size 128 --mode contour --lmax 4 \
              --interp K --pad P --views 16 --json

and prints, per cell, the median slice + inverse-FFT ms per view, that median relative to
linear at pad 2, and the median prepare seconds, as a markdown table.

Usage: python3 tools/bench_settings.py [--fvr target/release/fvr] [--reps 3] [--size 128]
       [--pads 1.25,1.5,2,3] [--views 16]
       python3 tools/bench_settings.py --qualities [--input SCAN] ...

--qualities benches the named settings (--quality draft|balanced|exact) instead of the grid,
interleaved the same way, and prints each one's ms/view against exact's; --input renders a
scan instead of the phantom.
"""
import argparse, json, os, statistics, subprocess

KERNELS = ["linear", "cubic", "es:3", "es:4", "es:5", "es:6", "es:7", "es:8"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fvr", default="target/release/fvr")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--size", default="128")
    ap.add_argument("--pads", default="1.25,1.5,2,3", help="comma-separated pads")
    ap.add_argument("--views", default="16")
    ap.add_argument("--qualities", action="store_true", help="the named settings, not the grid")
    ap.add_argument("--input", help="a volume file instead of the Shepp-Logan phantom")
    a = ap.parse_args()
    if a.qualities:
        return qualities(a)
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    runs = {}
    for _ in range(a.reps):
        for k in KERNELS:
            for p in [float(x) for x in a.pads.split(",")]:
                out = subprocess.run(
                    [a.fvr, "bench", "--phantom", "shepp-logan", "--phantom-size", a.size,
                     "--mode", "contour", "--lmax", "4", "--interp", k, "--pad", str(p),
                     "--views", a.views, "--json"], capture_output=True, text=True, check=True)
                j = json.loads(out.stdout)
                runs.setdefault((k, p), []).append((j["ms_per_view"], j["prepare_s"]))
    base = statistics.median(ms for ms, _ in runs[("linear", 2.0)])
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    print("| kernel | pad | ms/view | relative to linear pad 2 | prepare s |")
    print("|---|---|---|---|---|")
    for (k, p), v in runs.items():
        ms = statistics.median(m for m, _ in v)
        prep = statistics.median(s for _, s in v)
        print(f"| {k} | {p} | {ms:.2f} | {ms / base:.2f} | {prep:.2f} |")


def qualities(a):
    source = ([a.input] if a.input else
              ["--phantom", "shepp-logan", "--phantom-size", a.size])
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    runs = {}
    for _ in range(a.reps):
        for q in ["draft", "balanced", "exact"]:
            out = subprocess.run(
                [a.fvr, "bench", *source, "--mode", "contour", "--lmax", "4", "--quality", q,
                 "--views", a.views, "--json"], capture_output=True, text=True, check=True)
            j = json.loads(out.stdout)
            runs.setdefault(q, []).append(j)
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    exact = statistics.median(j["ms_per_view"] for j in runs["exact"])
    print("| quality | chose | ms/view (median) | runs | exact / this | prepare s |")
    print("|---|---|---|---|---|---|")
    for q, js in runs.items():
        ms = statistics.median(j["ms_per_view"] for j in js)
        each = ", ".join(f"{j['ms_per_view']:.1f}" for j in js)
        prep = statistics.median(j["prepare_s"] for j in js)
        print(f"| {q} | {js[0]['interp']} pad {js[0]['pad']:g} | {ms:.2f} | {each} | "
              f"{exact / ms:.2f} | {prep:.2f} |")


if __name__ == "__main__":
    main()
