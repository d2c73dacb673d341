#!/usr/bin/env python3
"""Fits the error model of crates/fvr/src/quality.rs from the harness CSV (tools/accuracy.py
--csv): for every kernel x pad, the predicted relative L2 error is twice the largest measured
over every mode (X-ray, contour, shading; every gradient operator), volume, view and voxel
model with f32 stores, and the predicted integral error twice the largest
|sum(image)/sum(exact) - 1| over the densities (the zero-mean noise's X-ray left out). The
f16 rows give the F16_SETTINGS the same way. The relative
costs are kept from the SETTINGS table as it stands (tools/bench_settings.py measures them).

Prints the new SETTINGS and F16_SETTINGS rows (Rust) and markdown tables; with --before OLD.csv the table
sets the old measurement beside the new one.

Usage: tools/fit_error_model.py HARNESS.csv [--before OLD.csv] [--quality crates/fvr/src/quality.rs]
"""
import argparse, collections, csv, math, re

ZERO_MEAN = {"white-noise-signed"}
MODES = ["xray", "contour", "shaded"]


def is_cell(r):
    """A kernel x pad row of f32 stores (not a named setting, a truncation or an f16 row)."""
    return (r.get("source", "kernel") == "kernel" and r.get("precision", "f32") in ("f32", "")
            and not r["setting"].startswith(("quality", "max-error")))


def worst(path):
    """Per kernel x pad: the largest relative L2 (overall, per mode, on scans, on the rest) and
    the largest integral error over densities, from the f32 rows of every mode."""
    err, integral, scans, other = (collections.defaultdict(float) for _ in range(4))
    per_mode = {m: collections.defaultdict(float) for m in MODES}
    for r in csv.DictReader(open(path)):
        if not is_cell(r):
            continue
        k = (r["interp"], float(r["pad"]))
        e = float(r["rel_l2"])
        err[k] = max(err[k], e)
        per_mode[r.get("mode", "xray")][k] = max(per_mode[r.get("mode", "xray")][k], e)
        side = scans if r["scan"] in ("True", "1", "true") else other
        side[k] = max(side[k], e)
        # The zero-mean noise's X-ray image sums to ~0: no relative integral there.
        if r["volume"] not in ZERO_MEAN or r.get("mode", "xray") != "xray":
            integral[k] = max(integral[k], abs(float(r["integral"])))
    return err, integral, scans, other, per_mode


def worst_f16(path):
    """Per kernel x pad of the f16 rows: the largest total relative L2, the largest part the
    half precision adds (its distance from the f32 image) and the largest integral error."""
    out = collections.defaultdict(lambda: [0.0, 0.0, 0.0])
    for r in csv.DictReader(open(path)):
        if r.get("source") != "precision":
            continue
        w = out[(r["interp"], float(r["pad"]))]
        w[0] = max(w[0], float(r["rel_l2"]))
        w[1] = max(w[1], float(r["source_part"]))
        if r["volume"] not in ZERO_MEAN or r["mode"] != "xray":
            w[2] = max(w[2], abs(float(r["integral"])))
    return out


def leave_one_out(path):
    """For each harness volume: the model fitted without it (twice the largest error on the
    others, per kernel x pad) against what was measured on it. Rows: (volume, worst ratio of
    measured to predicted, its cell, cells where the prediction was optimistic)."""
    rows = [r for r in csv.DictReader(open(path)) if is_cell(r)]
    out = []
    noise = {v for v in {r["volume"] for r in rows} if v.startswith("white-noise")}
    splits = [(v, {v}) for v in sorted({r["volume"] for r in rows})]
    # And the model fitted on the white noise alone, against every phantom and scan.
    splits.append(("every volume but the noise (fitted on the noise alone)",
                   {r["volume"] for r in rows} - noise))
    for v, held_out in splits:
        fit, held = collections.defaultdict(float), collections.defaultdict(float)
        for r in rows:
            k = (r["interp"], float(r["pad"]))
            side = held if r["volume"] in held_out else fit
            side[k] = max(side[k], float(r["rel_l2"]))
        ratios = {k: held[k] / (2 * fit[k]) for k in held if fit.get(k, 0) > 0}
        worst_k = max(ratios, key=ratios.get)
        out.append((v, ratios[worst_k], worst_k, sum(1 for x in ratios.values() if x > 1)))
    return out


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
    err, integral, scans, other, per_mode = worst(a.csv)
    old = worst(a.before) if a.before else None
    cost = costs(a.quality)
    order = lambda k: (["linear", "cubic"].index(k[0]) if k[0] in ("linear", "cubic")
                       else 2 + int(k[0].split(":")[1]), k[1])
    # Every measured cell: one the table lacks gets its cost from tools/bench_settings.py
    # (printed as UNMEASURED until then, which does not compile).
    for k in sorted(set(cost) | set(err), key=order):
        if k not in err:
            continue
        kern = {"linear": "KernelChoice::Linear", "cubic": "KernelChoice::Cubic"}.get(
            k[0], f"es({k[0][3:]})")
        print(f"    Setting {{ kernel: {kern}, pad: {k[1]!r}, predicted_error: {up(2 * err[k])}, "
              f"predicted_integral: {up(2 * integral[k])}, relative_cost: {cost.get(k, 'UNMEASURED')} }},")
    print()
    head = ("| kernel | pad | largest rel L2 | X-ray | contour | shaded | on scans | on phantoms and noise "
            "| largest integral error |")
    if old:
        head += " before: rel L2 | before: integral |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for k in sorted(err, key=order):
        modes = " | ".join(f"{per_mode[m][k]:.2e}" if k in per_mode[m] else "" for m in MODES)
        line = (f"| {k[0]} | {k[1]:g} | {err[k]:.2e} | {modes} | {scans.get(k, 0):.2e} "
                f"| {other.get(k, 0):.2e} | {integral[k]:.2e} |")
        if old:
            line += f" {old[0].get(k, float('nan')):.2e} | {old[1].get(k, float('nan')):.2e} |"
        print(line)
    print()
    print("Leave one out: the model fitted without a volume, against that volume")
    print("| held-out volume | largest measured / predicted | at | cells predicted optimistically |")
    print("|---|---|---|---|")
    for v, ratio, k, n in leave_one_out(a.csv):
        print(f"| {v} | {ratio:.2f} | {k[0]} pad {k[1]:g} | {n} |")
    f16 = worst_f16(a.csv)
    if f16:
        print()
        for k in sorted(f16, key=order):
            kern = {"linear": "KernelChoice::Linear", "cubic": "KernelChoice::Cubic"}.get(
                k[0], f"es({k[0][3:]})")
            print(f"    Setting {{ kernel: {kern}, pad: {k[1]!r}, predicted_error: {up(2 * f16[k][0])}, "
                  f"predicted_integral: {up(2 * f16[k][2])}, relative_cost: {cost.get(k, 'UNMEASURED')} }},")
        print()
        print("| kernel | pad | f16 store: largest rel L2 | of it, the half precision | largest integral error |")
        print("|---|---|---|---|---|")
        for k in sorted(f16, key=order):
            print(f"| {k[0]} | {k[1]:g} | {f16[k][0]:.2e} | {f16[k][1]:.2e} | {f16[k][2]:.2e} |")


if __name__ == "__main__":
    main()
