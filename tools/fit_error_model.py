#!/usr/bin/env python3
"""Fits the error model of crates/fvr/src/quality.rs from the harness CSV (tools/accuracy.py
--csv): for every kernel x pad, the predicted relative L2 error is twice the largest measured
over every volume, view and voxel model, and the predicted integral error twice the largest
|sum(image)/sum(exact) - 1| over the densities (the zero-mean noise left out). The relative
costs are kept from the SETTINGS table as it stands (tools/bench_settings.py measures them).

Prints the new SETTINGS rows (Rust) and a markdown table; with --before OLD.csv the table
sets the old measurement beside the new one.

Usage: tools/fit_error_model.py HARNESS.csv [--before OLD.csv] [--quality crates/fvr/src/quality.rs]
"""
import argparse, collections, csv, math, re

ZERO_MEAN = {"white-noise-signed"}


def worst(path):
    err, integral, scans, other = (collections.defaultdict(float) for _ in range(4))
    for r in csv.DictReader(open(path)):
        if r["setting"].startswith(("quality", "max-error")):
            continue
        k = (r["interp"], float(r["pad"]))
        e = float(r["rel_l2"])
        err[k] = max(err[k], e)
        (scans if r["scan"] in ("True", "1", "true") else other)[k] = max(
            (scans if r["scan"] in ("True", "1", "true") else other)[k], e)
        if r["volume"] not in ZERO_MEAN:
            integral[k] = max(integral[k], abs(float(r["integral"])))
    return err, integral, scans, other


def up(x):
    """x rounded up to two significant digits (a prediction is never below the measurement)."""
    if x <= 0:
        return "0.0"
    e = math.floor(math.log10(x)) - 1
    m = math.ceil(x / 10 ** e - 1e-9) * 10 ** e
    return f"{m:.1e}"


def costs(quality_rs):
    out = {}
    pat = re.compile(r"kernel: (KernelChoice::(\w+)|es\((\d+)\)), pad: ([\d.]+),.*relative_cost: ([\d.]+)")
    for line in open(quality_rs):
        m = pat.search(line)
        if m:
            name = f"es:{m.group(3)}" if m.group(3) else m.group(2).lower()
            out[(name, float(m.group(4)))] = float(m.group(5))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("csv")
    ap.add_argument("--before")
    ap.add_argument("--quality", default="crates/fvr/src/quality.rs")
    a = ap.parse_args()
    err, integral, scans, other = worst(a.csv)
    old = worst(a.before) if a.before else None
    cost = costs(a.quality)
    order = lambda k: (["linear", "cubic"].index(k[0]) if k[0] in ("linear", "cubic")
                       else 2 + int(k[0].split(":")[1]), k[1])
    for k in sorted(cost, key=order):
        if k not in err:
            continue
        kern = {"linear": "KernelChoice::Linear", "cubic": "KernelChoice::Cubic"}.get(
            k[0], f"es({k[0][3:]})")
        print(f"    Setting {{ kernel: {kern}, pad: {k[1]:.1f}, predicted_error: {up(2 * err[k])}, "
              f"predicted_integral: {up(2 * integral[k])}, relative_cost: {cost[k]} }},")
    print()
    head = "| kernel | pad | largest rel L2 | on scans | on phantoms and noise | largest integral error |"
    if old:
        head += " before: rel L2 | before: integral |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for k in sorted(err, key=order):
        line = (f"| {k[0]} | {k[1]:g} | {err[k]:.2e} | {scans.get(k, 0):.2e} | {other.get(k, 0):.2e} "
                f"| {integral[k]:.2e} |")
        if old:
            line += f" {old[0].get(k, float('nan')):.2e} | {old[1].get(k, float('nan')):.2e} |"
        print(line)


if __name__ == "__main__":
    main()
