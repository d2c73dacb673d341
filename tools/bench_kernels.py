#!/usr/bin/env python3
"""Kernel × pad trade-off of the Fourier X-ray projection: accuracy against speed.

For every interpolation kernel and zero-padding factor, runs

    fvr bench --phantom gaussians --phantom-size 96 --seed 5 --views 8 --json --interp K --pad P

(X-ray mode; `rel_l2` is the relative L2 error against the closed-form projection of the
Gaussian mixture, mean over a turntable of 8 views at 20° elevation), repeats each run
--reps times and keeps the median ms/view, then prints a markdown table and writes a plot of
the trade-off (ms/view against error) to docs/images/kernel-tradeoff.png.

It then times contour mode with L = 4 (15 spherical-harmonic bands) on the Shepp–Logan
phantom: 128³ with linear, cubic and es:7 at pad 2, and 256³ with linear (about 9 GB of
spectra and a minute of preparation; skip it with --no-256).

Usage: python3 tools/bench_kernels.py [--fvr target-bench/release/fvr] [--reps 3]
       [--json-out FILE] [--md-out FILE] [--no-contour] [--no-256] [--no-xray] [--no-plot]
       [--contour-reps N] [--stat median|min]

Timings are wall-clock on a shared machine: run it when the 1-minute load average is low
(the script records the load average at its start and end).
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

KERNELS = [
    "nearest",
    "linear",
    "cubic",
    "kaiser-bessel:4",
    "kaiser-bessel:6",
    "kaiser-bessel:8",
    "es:4",
    "es:6",
    "es:7",
    "es:8",
]
PADS = ["1", "1.25", "1.5", "2"]
EXTRA_PADS = {"linear": ["3"]}

STAT = statistics.median  # or min (--stat min): the run least disturbed by other work

XRAY_ARGS = ["--phantom", "gaussians", "--phantom-size", "96", "--seed", "5", "--views", "8"]


def loadavg():
    with open("/proc/loadavg") as f:
        return [float(x) for x in f.read().split()[:3]]


def run_bench(fvr, args):
    cmd = [fvr, "bench", *args, "--json"]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    # The JSON object is the last non-empty line.
    line = [l for l in out.splitlines() if l.strip()][-1]
    return json.loads(line)


def median_runs(fvr, args, reps):
    runs = [run_bench(fvr, args) for _ in range(reps)]
    best = dict(runs[0])
    for key in ("ms_per_view", "slice_ms", "ifft_ms", "write_ms", "prepare_s"):
        best[key] = STAT(r[key] for r in runs)
    best["fps"] = 1000.0 / best["ms_per_view"]
    best["ms_per_view_min"] = min(r["ms_per_view"] for r in runs)
    best["ms_per_view_all"] = [r["ms_per_view"] for r in runs]
    return best


def fmt_err(e):
    return "–" if e is None else f"{e:.2e}"


def kernel_table(results):
    pads = PADS + sorted({p for ps in EXTRA_PADS.values() for p in ps})
    lines = [
        "| kernel | " + " | ".join(f"pad {p}" for p in pads) + " |",
        "|---|" + "---|" * len(pads),
    ]
    for k in KERNELS:
        cells = []
        for p in pads:
            r = results.get((k, p))
            cells.append("" if r is None else f"{fmt_err(r['rel_l2'])} · {r['ms_per_view']:.2f} ms")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    markers = ["o", "s", "^", "v", "<", ">", "D", "p", "*", "X"]
    fig, ax = plt.subplots(figsize=(9, 6.5), dpi=110)
    for k, m in zip(KERNELS, markers):
        pts = [(p, results[(k, p)]) for p in PADS + EXTRA_PADS.get(k, []) if (k, p) in results]
        xs = [r["ms_per_view"] for _, r in pts]
        ys = [r["rel_l2"] for _, r in pts]
        ax.plot(xs, ys, marker=m, linestyle="-", linewidth=0.8, markersize=7, label=k)
        for (p, r) in pts:
            ax.annotate(
                p, (r["ms_per_view"], r["rel_l2"]), textcoords="offset points",
                xytext=(5, 3), fontsize=7,
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import FormatStrFormatter, LogLocator

    ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 3.0, 5.0)))
    ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.xaxis.set_minor_formatter(FormatStrFormatter(""))
    ax.set_xlabel(f"ms per view (slice + inverse FFT, {'best' if STAT is min else 'median'} of runs)")
    ax.set_ylabel("relative L2 error vs closed-form projection")
    ax.set_title("fvr X-ray: kernel × pad trade-off (Gaussian mixture 96³, seed 5, 8 views)\n"
                 "point labels = pad factor")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fvr", default=os.path.join(ROOT, "target-bench", "release", "fvr"))
    ap.add_argument("--reps", type=int, default=3, help="runs per configuration (median kept)")
    ap.add_argument("--json-out", help="write all raw results here")
    ap.add_argument("--md-out", help="write the markdown tables here too")
    ap.add_argument("--plot", default=os.path.join(ROOT, "docs", "images", "kernel-tradeoff.png"))
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--no-contour", action="store_true")
    ap.add_argument("--no-xray", action="store_true", help="contour timings only")
    ap.add_argument("--stat", choices=["median", "min"], default="median",
                    help="statistic of the runs reported for each configuration")
    ap.add_argument("--no-256", action="store_true")
    ap.add_argument("--contour-views", default="16")
    ap.add_argument("--contour-reps", type=int, help="runs per 128³ contour case (default --reps)")
    a = ap.parse_args()
    global STAT
    STAT = min if a.stat == "min" else statistics.median
    stat_word = "best" if a.stat == "min" else "median"

    log = {"load_start": loadavg(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    print(f"# load average at start: {log['load_start']}", file=sys.stderr)

    results = {}
    for k in ([] if a.no_xray else KERNELS):
        for p in PADS + EXTRA_PADS.get(k, []):
            r = median_runs(a.fvr, XRAY_ARGS + ["--interp", k, "--pad", p], a.reps)
            results[(k, p)] = r
            print(f"{k:16s} pad {p:5s} padded {r['padded']} image {r['image']} "
                  f"rel_l2 {fmt_err(r['rel_l2'])}  ms/view {r['ms_per_view']:.2f} "
                  f"(slice {r['slice_ms']:.2f}, ifft {r['ifft_ms']:.2f}; runs {r['ms_per_view_all']})",
                  file=sys.stderr)
    log["load_after_xray"] = loadavg()

    md = [] if a.no_xray else [
        f"Cells: relative L2 error · ms per view ({stat_word} of "
        f"{a.reps} runs of 8 views each).", "", kernel_table(results)]

    contour = []
    if not a.no_contour:
        cases = [("128", "linear"), ("128", "cubic"), ("128", "es:7")]
        if not a.no_256:
            cases.append(("256", "linear"))
        for n, k in cases:
            args = ["--phantom", "shepp-logan", "--phantom-size", n, "--mode", "contour",
                    "--lmax", "4", "--interp", k, "--pad", "2", "--views", a.contour_views]
            reps = (a.contour_reps or a.reps) if n == "128" else 1
            r = median_runs(a.fvr, args, reps)
            r["load"] = loadavg()
            contour.append((n, k, r))
            print(f"contour {n}³ L=4 {k}: bands {r['bands']} padded {r['padded']} image {r['image']} "
                  f"ms/view {r['ms_per_view']:.2f} fps {r['fps']:.1f} prepare {r['prepare_s']:.1f} s "
                  f"(runs {r['ms_per_view_all']}) load {r['load']}", file=sys.stderr)
        md += ["", f"Contour mode, L = 4, pad 2, {a.contour_views} views a run; {stat_word} of "
               f"{a.contour_reps or a.reps} runs for 128³ (best run in brackets), one run for 256³.", "",
               "| volume | kernel | bands | padded | image | ms/view (slice + iFFT) | fps (best run) | prepare |",
               "|---|---|---|---|---|---|---|---|"]
        for n, k, r in contour:
            p = r["padded"]
            img = r["image"]
            md.append(f"| {n}³ | {k} | {r['bands']} | {p[0]}×{p[1]}×{p[2]} | {img[0]}×{img[1]} | "
                      f"{r['ms_per_view']:.2f} ({r['slice_ms']:.2f} + {r['ifft_ms']:.2f}) | "
                      f"{r['fps']:.0f} ({1000.0 / r['ms_per_view_min']:.0f}) | {r['prepare_s']:.1f} s |")
    log["load_end"] = loadavg()
    md += ["", f"Load average (1, 5, 15 min): start {log['load_start']}, "
               f"end {log['load_end']}; {log['date']}."]
    text = "\n".join(md)
    print(text)
    if a.md_out:
        with open(a.md_out, "w") as f:
            f.write(text + "\n")
    if a.json_out:
        with open(a.json_out, "w") as f:
            json.dump({"log": log,
                       "xray": [{**r, "kernel": k, "pad": p} for (k, p), r in results.items()],
                       "contour": [{**r, "size": n, "kernel": k} for n, k, r in contour]},
                      f, indent=1)
    if not a.no_plot and not a.no_xray:
        plot(results, a.plot)
        print(f"# plot written to {a.plot}", file=sys.stderr)


if __name__ == "__main__":
    main()
