#!/usr/bin/env python3
"""Draws the speed/accuracy trade from the harness CSV (tools/accuracy.py --csv), one panel per
mode (X-ray; contours k = 8, L = 4; shading L = 2):

- docs/images/accuracy-pareto.png: the largest relative L2 error over every harness volume,
  view and voxel model (f32 stores, the mode's gradient operators all included) against the
  slice + inverse-FFT time per view the harness measured on the reference volume (the CT
  chest, the largest real scan; median over its renders), one point per kernel x pad, the
  Pareto front joined;
- docs/images/accuracy-store-size.png: the reference volume's store bytes against the same
  error, f32 and f16 stores (the f16 points: their own largest error).

It also prints what each named setting and --max-error bound chose in each mode and measured,
and, per real scan and mode, what each named setting costs beside the default
(es:7, pad 2, f32): the store's bytes, the prepare time, ms/view (medians over the renders) and
the largest error.

Usage: tools/plot_accuracy.py HARNESS.csv [OUTDIR] [--volume ct-chest]
"""
import argparse, collections, csv, os, statistics
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

MODES = [("xray", "X-ray"), ("contour", "contours (k = 8, L = 4)"), ("shaded", "shading (L = 2)")]
BOUNDS = [("draft", 2e-2), ("balanced", 1e-3), ("exact", 1e-5)]
PAD_COLOUR = {1.25: "tab:red", 1.5: "tab:orange", 2.0: "tab:blue", 3.0: "tab:green"}


def plain(r):
    return not r["setting"].startswith(("quality", "max-error")) and r["source"] != "truncation"


def measure(rows, volume):
    """Per (mode, precision, interp, pad): largest rel L2 over the harness, median ms/view and
    the store bytes on the reference volume."""
    err = collections.defaultdict(float)
    ms = collections.defaultdict(list)
    size = {}
    for r in rows:
        if not plain(r):
            continue
        key = (r["mode"], r["precision"], r["interp"], float(r["pad"]))
        err[key] = max(err[key], float(r["rel_l2"]))
        if r["volume"] == volume:
            ms[key].append(float(r["ms_view"]))
            size[key] = int(r["store_bytes"])
    return err, {k: statistics.median(v) for k, v in ms.items()}, size


def savings(rows):
    """Markdown: per real scan and mode, the named settings beside the default cell."""
    groups = collections.defaultdict(list)
    for r in rows:
        if r["scan"] != "True" or r["source"] == "truncation" or r["gradient"] not in ("", "central"):
            continue
        if r["mode"] == "contour" and r["k"] != "8":
            continue
        if r["setting"] in ("quality draft", "quality balanced", "quality exact") or (
                r["setting"] == "es:7 pad 2" and r["precision"] == "f32"):
            groups[(r["volume"], r["mode"], r["setting"])].append(r)
    print("| scan | mode | setting | chose | store MiB | prepare s | ms/view | largest rel L2 |")
    print("|---|---|---|---|---|---|---|---|")
    order = ["es:7 pad 2", "quality exact", "quality balanced", "quality draft"]
    for (v, m, s) in sorted(groups, key=lambda g: (g[0], MODES.index(next(x for x in MODES if x[0] == g[1])),
                                                   order.index(g[2]))):
        g = groups[(v, m, s)]
        r = g[0]
        label = "default (es:7 pad 2 f32)" if s == "es:7 pad 2" else s.split()[1]
        print(f"| {v} | {m} | {label} | {r['interp']} pad {float(r['pad']):g} {r['precision']} "
              f"| {int(r['store_bytes']) / 2 ** 20:.1f} | {statistics.median(float(x['prepare_s']) for x in g):.2f} "
              f"| {statistics.median(float(x['ms_view']) for x in g):.1f} "
              f"| {max(float(x['rel_l2']) for x in g):.1e} |")


def requests(rows):
    """Markdown: each named setting and bound, per mode: what it chose and what it measured."""
    bounds = {"quality draft": 2e-2, "quality balanced": 1e-3, "quality exact": 1e-5,
              "max-error 0.001": 1e-3, "max-error 0.0001": 1e-4}
    print("| request | bound | mode | chose | largest rel L2 on scans | on phantoms and noise "
          "| largest integral error |")
    print("|---|---|---|---|---|---|---|")
    for req, bound in bounds.items():
        for mode, _ in MODES:
            g = [r for r in rows if r["setting"] == req and r["mode"] == mode]
            if not g:
                continue
            chose = sorted({f"{r['interp']} pad {float(r['pad']):g} {r['precision']}" for r in g})
            scans = max((float(r["rel_l2"]) for r in g if r["scan"] == "True"), default=float("nan"))
            other = max((float(r["rel_l2"]) for r in g if r["scan"] != "True"), default=float("nan"))
            integral = max(abs(float(r["integral"])) for r in g
                           if not (r["volume"] == "white-noise-signed" and mode == "xray"))
            b = f"{bound:g}" + (" (1e-4 on scans)" if bound < 1e-4 else "")
            print(f"| `--{req.replace(' ', ' ')}` | {b} | {mode} | {', '.join(chose)} | {scans:.2e} "
                  f"| {other:.2e} | {integral:.2e} |")


def panels(title):
    fig, axes = plt.subplots(1, len(MODES), figsize=(5 * len(MODES), 4.6), sharey=True)
    fig.suptitle(title, fontsize=10)
    return fig, axes


def decorate(ax, label, xlabel):
    for name, bound in BOUNDS:
        ax.axhline(bound, ls=":", lw=0.8, color="grey")
        ax.text(ax.get_xlim()[0], bound * 1.12, name, fontsize=7, color="grey")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_title(label, fontsize=9)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.grid(True, which="both", alpha=0.25)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("csv")
    ap.add_argument("outdir", nargs="?", default="docs/images")
    ap.add_argument("--volume", default="ct-chest")
    a = ap.parse_args()
    rows = list(csv.DictReader(open(a.csv)))
    err, ms, size = measure(rows, a.volume)
    requests(rows)
    print()
    savings(rows)
    print()

    fig, axes = panels(f"Speed against accuracy (harness CSV; ms/view on {a.volume}); "
                       "pad 1.25 red, 1.5 orange, 2 blue, 3 green")
    for ax, (mode, label) in zip(axes, MODES):
        pts = sorted((ms[k], err[k], k) for k in err if k[0] == mode and k[1] == "f32" and k in ms)
        for c, e, k in pts:
            ax.scatter(c, e, s=16, color=PAD_COLOUR.get(k[3], "k"))
            ax.annotate(f"{k[2]} {k[3]:g}", (c, e), fontsize=6, xytext=(3, 2), textcoords="offset points")
        front, best = [], float("inf")
        for c, e, _ in pts:
            if e < best:
                front.append((c, e))
                best = e
        if front:
            ax.plot(*zip(*front), color="grey", lw=1, label="Pareto front")
            ax.legend(fontsize=7)
        decorate(ax, label, "slice + inverse FFT per view (ms)")
    axes[0].set_ylabel("largest relative L2 over the harness")
    fig.tight_layout()
    out = os.path.join(a.outdir, "accuracy-pareto.png")
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")

    fig, axes = panels(f"Store size against accuracy (store bytes of {a.volume}); "
                       "dots f32, crosses f16")
    for ax, (mode, label) in zip(axes, MODES):
        for k in sorted(err):
            if k[0] != mode or k not in size:
                continue
            f16 = k[1] == "f16"
            ax.scatter(size[k] / 2 ** 20, err[k], s=22 if f16 else 14, marker="x" if f16 else "o",
                       color=PAD_COLOUR.get(k[3], "k"))
            ax.annotate(f"{k[2]} {k[3]:g}{' f16' if f16 else ''}", (size[k] / 2 ** 20, err[k]),
                        fontsize=6, xytext=(3, 2), textcoords="offset points")
        decorate(ax, label, "store size (MiB)")
    axes[0].set_ylabel("largest relative L2 over the harness")
    fig.tight_layout()
    out = os.path.join(a.outdir, "accuracy-store-size.png")
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
