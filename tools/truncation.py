#!/usr/bin/env python3
"""Image-level truncation error of the contour series against L, for k = 2, 4, 8, 16, 32: the
figure for choosing --lmax / --tolerance.

sin^{2k} θ is a polynomial of degree 2k in cos θ, so its Legendre series ends at l = 2k: the
render at L = 2k is the untruncated transfer function, with the same kernel, pad and voxel
model as every truncated one, so the difference is the truncation alone. (Views of a set
span few combinations of the bands, so fvr prepares stores of 3 combined bands here even at
L = 64, whose series has 2145 bands.) For each volume, k and L the relative L2 distance of
the L image from the L = 2k image, worst of three oblique views, and the series' own captured
norm ‖f_L‖/‖f‖ (what --tolerance goes by, printed by `fvr coeffs`), and the distance of the L
image from an independent exact image of the untruncated transfer function: the projection of
|∇ρ|²·sin^{2k}θ evaluated by tools/accuracy.py without fvr's gradient, SH or kernel code (its
sample_volume and exact_image: a FINUFFT of that volume, times the voxel model's transform).
At L = 2k that distance is fvr's own error on the exact series (kernel es:7, pad 2).

Usage: tools/truncation.py [--fvr target/release/fvr] [--shared ../shared] [--csv OUT.csv]
       [--plot OUT.png]

Needs numpy, finufft and OpenEXR (PyPI); matplotlib for --plot.
"""
import argparse, csv, os, re, subprocess, sys, tempfile
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from accuracy import exact_image, read_exr, read_fvol, rel_l2, sample_volume  # noqa: E402

VIEWS = ["0.3,-1,0.4", "-0.8,0.2,0.5", "0.5,0.6,-0.7"]
KS = [2, 4, 8, 16, 32]
LS = [2, 4, 6, 8, 10, 12, 16, 20, 24, 32, 48, 64]


def run(args, env=None):
    r = subprocess.run(args, capture_output=True, text=True, env=env)
    if r.returncode != 0:
        sys.exit(f"{' '.join(args)} failed:\n{r.stderr}")
    return r


def captured_norm(fvr, k, lmax):
    out = run([fvr, "coeffs", "--k", str(k), "--lmax", str(lmax)]).stdout
    m = re.search(r"captured norm fraction\s*=\s*([\d.]+) %", out)
    return float(m.group(1)) / 100.0 if m else float("nan")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fvr", default="target/release/fvr")
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--csv")
    ap.add_argument("--plot")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, FVR_CACHE=os.path.join(tmp, "cache"))
        views = os.path.join(tmp, "views.txt")
        open(views, "w").write("\n".join(VIEWS) + "\n")
        phantom = os.path.join(tmp, "shepp-logan.nrrd")
        run([a.fvr, "phantom", "shepp-logan", "--size", "64", "-o", phantom])
        volumes = [("shepp-logan 64", phantom)]
        for name, rel in [("ct-chest", "data/ctchest/CTChest4.nrrd"),
                          ("nifti-mr", "data/nifti-small/anatomical.nii")]:
            p = os.path.join(a.shared, rel)
            if os.path.exists(p):
                volumes.append((name, p))
            else:
                print(f"truncation.py: {p} absent: skipped", file=sys.stderr)
        for name, path in volumes:
            fv = os.path.join(tmp, "volume.fvol")
            run([a.fvr, "ingest", path, "-o", fv, "-q"])
            vol, spacing = read_fvol(fv)
            grads = {}
            for k in KS:
                images = {}
                for lmax in [l for l in LS if l <= 2 * k]:
                    out = os.path.join(tmp, f"f{lmax}.exr")
                    run([a.fvr, "render", fv, "--mode", "contour", "--k", str(k),
                         "--lmax", str(lmax), "--views", views, "-o", out, "-q"], env)
                    images[lmax] = [read_exr(out.replace(".exr", f".{i:04d}.exr"))
                                    for i in range(len(VIEWS))]
                # The independent exact image of the untruncated transfer function, per view
                # (on the grid of the L = 2k frame; every L renders the same grid).
                independent = []
                for img, h in images[2 * k]:
                    w = sample_volume(vol, spacing, h, grads, untruncated=True)
                    independent.append(exact_image(w, spacing, h, img.shape[1], img.shape[0]))
                exact = [img for img, _ in images[2 * k]]
                for lmax, frames in images.items():
                    imgs = [img for img, _ in frames]
                    err = max(rel_l2(x, y) for x, y in zip(imgs, exact))
                    ind = max(rel_l2(x, y) for x, y in zip(imgs, independent))
                    norm = captured_norm(a.fvr, k, lmax)
                    rows.append(dict(volume=name, k=k, lmax=lmax, image_rel_l2=err,
                                     vs_independent_untruncated=ind, series_norm_captured=norm))
                    print(f"{name:15} k {k:2} L {lmax:2}: image rel L2 {err:.2e}, against the "
                          f"independent untruncated image {ind:.2e}, series norm {norm:.4f}",
                          flush=True)
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    print()
    print("| k | " + " | ".join(f"L = {l}" for l in LS) + " |")
    print("|---|" + "---|" * len(LS))
    for k in KS:
        cells = []
        for l in LS:
            es = [r["image_rel_l2"] for r in rows if r["k"] == k and r["lmax"] == l]
            cells.append(f"{max(es):.1e}" if es and l < 2 * k else ("exact" if es else ""))
        print(f"| {k} | " + " | ".join(cells) + " |")
    print()
    print("Against the independent exact image of the untruncated transfer function:")
    print("| k | " + " | ".join(f"L = {l}" for l in LS) + " |")
    print("|---|" + "---|" * len(LS))
    for k in KS:
        cells = []
        for l in LS:
            es = [r["vs_independent_untruncated"] for r in rows if r["k"] == k and r["lmax"] == l]
            cells.append(f"{max(es):.1e}" if es else "")
        print(f"| {k} | " + " | ".join(cells) + " |")
    if a.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for k in KS:
            pts = sorted((r["lmax"], r["image_rel_l2"]) for r in rows
                         if r["k"] == k and r["lmax"] < 2 * k)
            worst = {}
            for l, e in pts:
                worst[l] = max(worst.get(l, 0.0), e)
            ax.semilogy(list(worst), list(worst.values()), marker="o", label=f"k = {k}")
        ax.set_xlabel("degree L")
        ax.set_ylabel("image rel. L2 vs the untruncated series (worst volume, view)")
        ax.set_title("Contour truncation error (L = 2k is exact)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(a.plot, dpi=110)
        print(f"wrote {a.plot}")


if __name__ == "__main__":
    main()
