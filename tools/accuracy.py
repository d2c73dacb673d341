#!/usr/bin/env python3
"""The speed/accuracy harness: fvr images against exact images computed without fvr's code.

The exact image of a voxel model on an fvr image grid is evaluated here from its definition
(formats/exr.md states every quantity used: fvrRight, fvrImageUp, fvrPixelSize, fvrImagePeriod,
fvrVoxelModel):

    I(x) = V/(Mx·My·p²) · Σ_(a,b) w_a·w_b · T(κ)·G(k_ab)·exp(2πi(u_a·x·right + u_b·x·up))

with u_a = a/(Mx·p) over the signed indices of the period Mx (an even period's ±Mx/2 each with
weight ½), k_ab = u_a·right + u_b·up, κ_d = k_d·s_d, G the DTFT of the voxel values about the
voxel grid's centre, computed by FINUFFT (type 2, tolerance 1e-12: no interpolation kernel of
fvr's), and T the voxel model's transform (band-limited: 1 inside |κ_d| ≤ ½, else 0; linear:
Π sinc²(κ_d)). Pixels outside the period centred on the crop's centre pixel are zero, as fvr
documents (they are outside the volume's shadow).

It sweeps kernel (linear, cubic, es:3 … es:8) × pad (1.25 … 3) × voxel model over the closed-form
phantoms, white noise (the worst case for interpolation) and every real scan of ../shared/data,
on three oblique views, and renders every named setting (--quality draft|balanced|exact) too.
The error model of crates/fvr/src/quality.rs is fitted from its CSV (predicted = twice the
largest error measured); a named setting over its bound, or an image integral off by more than
1e-3, fails the run.

Usage:
  tools/accuracy.py [--quick] [--fvr target/release/fvr] [--csv OUT.csv] [--shared ../shared]
      [--no-qualities | --qualities-only]

--quick (CI; well under 3 minutes): two phantoms, white noise, two scans, two views, three
kernels at two pads, and the named settings.

Needs numpy, finufft and OpenEXR (PyPI). Exit status 1 when a named setting exceeds its bound
on a harness volume.
"""
import argparse, csv, os, struct, subprocess, sys, tempfile, time
import numpy as np

try:
    import finufft, OpenEXR
except ImportError as e:  # pragma: no cover
    sys.exit(f"accuracy.py: needs numpy, finufft and OpenEXR from PyPI ({e})")


def read_fvol(path):
    """Voxels (x, y, z) as float64 and spacing, from a .fvol (formats/volume.md)."""
    with open(path, "rb") as f:
        head = f.read(4096)
        if head[:8] != b"\x89FVOL\r\n\x1a":
            raise ValueError(f"{path}: not a .fvol")
        (h,) = struct.unpack_from("<I", head, 12)
        dims = struct.unpack_from("<3Q", head, 16)
        spacing = struct.unpack_from("<3d", head, 40)
        f.seek(h)
        n = dims[0] * dims[1] * dims[2]
        v = np.frombuffer(f.read(4 * n), dtype="<f4").astype(np.float64)
    return v.reshape(dims[2], dims[1], dims[0]).transpose(2, 1, 0).copy(), np.array(spacing)


def read_exr(path):
    with OpenEXR.File(path) as f:
        h = dict(f.header())
        y = np.array(f.channels()["Y"].pixels, dtype=np.float64)
    return y, h


def signed_with_weights(m):
    """Signed frequency indices of a period m and their weights (an even m's ±m/2: ½ each)."""
    idx = list(range(-(m // 2), m - m // 2))
    w = [1.0] * len(idx)
    if m % 2 == 0:
        idx.append(m // 2)
        w[0] = 0.5
        w.append(0.5)
    return np.array(idx, dtype=np.float64), np.array(w)


def exact_image(vol, spacing, header, width, height):
    right = np.array(header["fvrRight"], dtype=np.float64)
    up = np.array(header["fvrImageUp"], dtype=np.float64)
    p = float(np.ravel(header["fvrPixelSize"])[0])
    mx, my = (int(v) for v in header["fvrImagePeriod"])
    model = header["fvrVoxelModel"]
    ia, wa = signed_with_weights(mx)
    ib, wb = signed_with_weights(my)
    ua, ub = ia / (mx * p), ib / (my * p)
    k = ua[:, None, None] * right + ub[None, :, None] * up  # (na, nb, 3)
    kappa = k * spacing
    dims = np.array(vol.shape)
    e = dims // 2 - (dims - 1) / 2.0
    pts = [np.ascontiguousarray(((2 * np.pi * kappa[..., d] + np.pi) % (2 * np.pi) - np.pi).ravel())
           for d in range(3)]
    g = finufft.nufft3d2(pts[0], pts[1], pts[2], vol.astype(np.complex128), isign=-1, eps=1e-12)
    g = g.reshape(kappa.shape[:2]) * np.exp(-2j * np.pi * (kappa * e).sum(axis=2))
    if model == "linear":
        t = np.prod(np.sinc(kappa) ** 2, axis=2)
    elif model == "band-limited":
        t = np.all(np.abs(kappa) <= 0.5 + 1e-12, axis=2).astype(np.float64)
    else:
        raise ValueError(f"unknown fvrVoxelModel {model}")
    f = g * t * wa[:, None] * wb[None, :]
    cols = np.arange(width)
    rows = np.arange(height)
    xc = (cols - (width - 1) / 2.0) * p
    yr = ((height - 1) / 2.0 - rows) * p
    ex = np.exp(2j * np.pi * np.outer(ua, xc))  # (na, W)
    ey = np.exp(2j * np.pi * np.outer(ub, yr))  # (nb, H)
    img = (ey.T @ (f.T @ ex)).real * np.prod(spacing) / (mx * my * p * p)
    cx, cy = (width - 1) // 2, (height - 1) // 2
    ox = cols - cx
    oy = (height - 1 - rows) - cy
    img[:, (ox < -(mx // 2)) | (ox >= mx - mx // 2)] = 0.0
    img[(oy < -(my // 2)) | (oy >= my - my // 2), :] = 0.0
    return img


def rel_l2(a, ref):
    return float(np.linalg.norm(a - ref) / np.linalg.norm(ref))


VIEWS = [("1,2,0.5", "0,0,1"), ("-0.3,1,1.7", "0,0,1"), ("0.9,-0.4,0.2", "0,0,1")]
# Kernel, pad: the settings swept (the named settings' choices among them).
FULL = [(k, p) for k in ["linear", "cubic", "es:3", "es:4", "es:5", "es:6", "es:7", "es:8"]
        for p in [1.25, 1.5, 2.0, 3.0]]
QUICK = [(k, p) for k in ["linear", "es:4", "es:7"] for p in [1.5, 2.0]]
QUALITIES = {"draft": 2e-2, "balanced": 1e-3, "exact": 1e-5}
MAX_ERRORS = [1e-3, 1e-4]
# An independent reference's own floor on real scans (ISSUE 12: ~3e-5), so `exact` is held to
# 1e-4 there.
SCAN_EXACT_BOUND = 1e-4


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr.strip()}")
    return r


def volumes(fvr, shared, tmp, quick):
    """(name, .fvol path, is a real scan) of every harness volume."""
    out = []
    phantoms = [("gaussians", "40x44x36", "1,1.3,0.8"), ("shepp-logan", "48", "1"),
                ("sphere", "33x40x29", "1")]
    if quick:
        phantoms = phantoms[:2]
    for kind, size, sp in phantoms:
        nrrd = os.path.join(tmp, f"{kind}.nrrd")
        run([fvr, "phantom", kind, "--size", size, "--spacing", sp, "-o", nrrd])
        fv = os.path.join(tmp, f"{kind}.fvol")
        run([fvr, "ingest", nrrd, "-o", fv, "-q"])
        out.append((kind, fv, False))
    # White noise, the worst case for interpolation: zero-mean (the harshest relative L2; its
    # integral is ~0, so its relative integral error is not defined and not checked) and
    # uniform in [0, 1) (a density).
    rng = np.random.default_rng(7)
    for name, values in [("white-noise-signed", rng.standard_normal((20, 24, 22))),
                         ("white-noise", rng.uniform(0.0, 1.0, (20, 24, 22)))]:
        noise = os.path.join(tmp, f"{name}.raw")
        values.astype("<f4").tofile(noise)
        fv = os.path.join(tmp, f"{name}.fvol")
        run([fvr, "ingest", noise, "--raw-dims", "22,24,20", "--raw-type", "f32", "-o", fv, "-q"])
        out.append((name, fv, False))
    data = os.path.join(shared, "data")
    scans = [("ct-chest", "ctchest/CTChest4.nrrd", ["--window", "-1000,3000", "--rescale", "0.001,1"]),
             ("nifti-mr", "nifti-small/anatomical.nii", []),
             ("mr-brain", "mr-brain-series", []),
             ("metaimage", "metaimage/BrainProtonDensity3Slices.mha", [])]
    if quick:
        scans = scans[:2]
    if not os.path.isdir(data):
        print(f"accuracy.py: {data} absent: real scans skipped", file=sys.stderr)
        scans = []
    for name, rel, extra in scans:
        fv = os.path.join(tmp, f"{name}.fvol")
        run([fvr, "ingest", os.path.join(data, rel), *extra, "-o", fv, "-q"])
        out.append((name, fv, True))
    return out


def render(fvr, fv, view, args, out):
    d, u = view
    t0 = time.perf_counter()
    r = run([fvr, "render", fv, "--dir", d, "--up", u, "--no-cache", "-o", out, *args])
    wall = time.perf_counter() - t0
    img, h = read_exr(out)
    return img, h, wall, r.stderr


def voxel_models(fvr, shared, tmp):
    """Both voxel models against the trilinear ray march (`fvr reference`) on every real scan:
    the measurement behind the default voxel model (BENCHMARKS.md, "Voxel models")."""
    views = [("AP", "0,1,0", "0,0,1"), ("oblique", "1,2,0.5", "0,0,1"), ("axial", "0,0,1", "0,-1,0")]
    print("| scan | view | model | rel L2 vs march | min / peak | pixels < −0.1 % of peak |")
    print("|---|---|---|---|---|---|")
    for name, fv, scan in volumes(fvr, shared, tmp, False):
        if not scan:
            continue
        for vname, d, u in views:
            ref_path = os.path.join(tmp, "ref.exr")
            run([fvr, "reference", fv, "--dir", d, "--up", u, "-o", ref_path, "-q"])
            ref, _ = read_exr(ref_path)
            for model in ["band-limited", "linear"]:
                img, _, _, _ = render(fvr, fv, (d, u), ["--voxel-model", model, "-q"],
                                      os.path.join(tmp, "img.exr"))
                peak = img.max()
                print(f"| {name} | {vname} | {model} | {rel_l2(img, ref):.2e} | "
                      f"{img.min() / peak * 100:.2f} % | {np.mean(img < -1e-3 * peak) * 100:.2f} % |",
                      flush=True)


def precisions(fvr, shared, tmp):
    """f16 against f32 stores: the error a half-precision store adds, per kernel (prepared with
    `fvr prepare --precision`, rendered from the store)."""
    print("| volume | kernel | pad | f32 store rel L2 | f16 store rel L2 | f16 integral error |")
    print("|---|---|---|---|---|---|")
    for name, fv, scan in volumes(fvr, shared, tmp, False):
        vol, spacing = read_fvol(fv)
        # The cells of the named settings: draft, balanced, exact.
        for kern, pad in [("es:4", 1.5), ("es:5", 2.0), ("es:7", 2.0)]:
            cells = {}
            for prec in ["f32", "f16"]:
                store = os.path.join(tmp, f"{name}-{prec}.fvrs")
                run([fvr, "prepare", fv, "-o", store, "--interp", kern, "--pad", str(pad),
                     "--precision", prec, "-q"])
                worst, worst_i = 0.0, 0.0
                for view in VIEWS:
                    out = os.path.join(tmp, "img.exr")
                    img, h, _, _ = render_store(fvr, store, view, out)
                    ref = exact_image(vol, spacing, h, img.shape[1], img.shape[0])
                    worst = max(worst, rel_l2(img, ref))
                    if name != "white-noise-signed":
                        worst_i = max(worst_i, abs(img.sum() / ref.sum() - 1.0))
                cells[prec] = (worst, worst_i)
            print(f"| {name} | {kern} | {pad:g} | {cells['f32'][0]:.2e} | {cells['f16'][0]:.2e} | "
                  f"{cells['f16'][1]:.1e} |", flush=True)


def render_store(fvr, store, view, out):
    d, u = view
    r = run([fvr, "render", store, "--dir", d, "--up", u, "-o", out, "-q"])
    img, h = read_exr(out)
    return img, h, 0.0, r.stderr


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a subset (CI): under 3 minutes")
    ap.add_argument("--fvr", default="target/release/fvr")
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--csv", help="write every measurement here")
    ap.add_argument("--no-qualities", dest="qualities", action="store_false",
                    help="sweep kernels and pads only")
    ap.add_argument("--qualities-only", action="store_true",
                    help="render only the named settings and bounds (after a refit of the model)")
    ap.add_argument("--voxel-models", action="store_true",
                    help="only the voxel-model table: both models against the ray march on the scans")
    ap.add_argument("--precisions", action="store_true",
                    help="only the f16-against-f32 store table")
    a = ap.parse_args()
    if a.precisions:
        with tempfile.TemporaryDirectory() as tmp:
            precisions(a.fvr, a.shared, tmp)
        return
    if a.voxel_models:
        with tempfile.TemporaryDirectory() as tmp:
            voxel_models(a.fvr, a.shared, tmp)
        return
    settings = QUICK if a.quick else FULL
    rows, failures = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for name, fv, scan in volumes(a.fvr, a.shared, tmp, a.quick):
            vol, spacing = read_fvol(fv)
            for vi, view in enumerate(VIEWS[:2] if a.quick else VIEWS):
                exact = {}
                def err(img, h):
                    key = h["fvrVoxelModel"], tuple(int(v) for v in h["fvrImagePeriod"])
                    if key not in exact:
                        exact[key] = exact_image(vol, spacing, h, img.shape[1], img.shape[0])
                    ref = exact[key]
                    return rel_l2(img, ref), float(img.sum() / ref.sum() - 1.0)
                jobs = [] if a.qualities_only else [
                    (f"{k} pad {p}", ["--interp", k, "--pad", str(p)]) for k, p in settings]
                if a.qualities:
                    jobs += [(f"quality {q}", ["--quality", q]) for q in QUALITIES]
                    jobs += [(f"max-error {e:g}", ["--max-error", f"{e:g}"]) for e in MAX_ERRORS]
                for model in ["band-limited", "linear"]:
                    for label, args in jobs:
                        out = os.path.join(tmp, "img.exr")
                        img, h, wall, log = render(a.fvr, fv, view,
                                                   args + ["--voxel-model", model], out)
                        if "fvrImagePeriod" not in h:
                            raise RuntimeError(f"{out}: no fvrImagePeriod in the header ({log})")
                        e, integral = err(img, h)
                        row = dict(volume=name, scan=scan, view=vi, model=model, setting=label,
                                   interp=h["fvrInterp"], pad=float(np.ravel(h["fvrPad"])[0]),
                                   rel_l2=e, integral=integral, wall_s=round(wall, 3))
                        rows.append(row)
                        if label.startswith(("quality ", "max-error ")):
                            word = label.split()[1]
                            bound = QUALITIES[word] if label.startswith("quality") else float(word)
                            if bound < SCAN_EXACT_BOUND and scan:
                                bound = SCAN_EXACT_BOUND
                            zero_mean = name == "white-noise-signed"
                            ok = e <= bound and (zero_mean or abs(integral) <= 1e-3)
                            if not ok:
                                failures.append(row)
                        print(f"{name:12} view {vi} {model:12} {label:18} {h['fvrInterp']:7} "
                              f"pad {float(np.ravel(h['fvrPad'])[0]):4} rel L2 {e:.2e} integral {integral:+.1e}",
                              flush=True)
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    for r in failures:
        print(f"FAIL: {r['volume']} view {r['view']} {r['model']} {r['setting']}: rel L2 "
              f"{r['rel_l2']:.2e}, integral {r['integral']:+.1e}", file=sys.stderr)
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
