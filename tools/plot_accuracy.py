#!/usr/bin/env python3
"""Draws the speed/accuracy trade from the harness CSV (tools/accuracy.py --csv) and the cost
table (tools/bench_settings.py output): the largest relative L2 error over the harness
volumes against the relative slice cost per view, one point per kernel × pad, the Pareto
front joined, to docs/images/accuracy-pareto.png.

Usage: tools/plot_accuracy.py HARNESS.csv COSTS.md [OUT.png]
"""
import collections, csv, re, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt


def main():
    rows = list(csv.DictReader(open(sys.argv[1])))
    out = sys.argv[3] if len(sys.argv) > 3 else "docs/images/accuracy-pareto.png"
    costs = {}
    for line in open(sys.argv[2]):
        m = re.match(r"\| (\S+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|", line)
        if m:
            costs[(m.group(1), float(m.group(2)))] = float(m.group(4))
    worst = collections.defaultdict(float)
    for r in rows:
        if r["setting"].startswith(("quality", "max-error")):
            continue
        k = (r["interp"], float(r["pad"]))
        worst[k] = max(worst[k], float(r["rel_l2"]))
    pts = [(costs[k], worst[k], k) for k in worst if k in costs]
    fig, ax = plt.subplots(figsize=(7, 5))
    for c, e, (kern, pad) in pts:
        ax.scatter(c, e, s=18, color={1.5: "tab:orange", 2.0: "tab:blue", 3.0: "tab:green"}.get(pad, "k"))
        ax.annotate(f"{kern} {pad:g}", (c, e), fontsize=6, xytext=(3, 2), textcoords="offset points")
    front, best = [], float("inf")
    for c, e, k in sorted(pts):
        if e < best:
            front.append((c, e))
            best = e
    ax.plot(*zip(*front), color="grey", lw=1, label="Pareto front")
    for name, bound in [("draft", 2e-2), ("balanced", 1e-3), ("exact", 1e-5)]:
        ax.axhline(bound, ls=":", lw=0.8, color="grey")
        ax.text(0.9, bound * 1.1, name, fontsize=7, color="grey")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("slice + inverse FFT per view, relative to linear at pad 2 (contour L = 4, 128³)")
    ax.set_ylabel("largest relative L2 over the harness volumes (X-ray)")
    ax.set_title("Speed against accuracy: pad 1.5 orange, 2 blue, 3 green")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
