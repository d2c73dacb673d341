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

The SH modes' images are the projections of the sample volume |g|²·f_L(n̂·d) (sample_volume
below: the gradient g by the operator's documented taps, n̂ = g/|g|, f_L the degree-L Legendre
truncation of sin^{2k}θ or of the clamped cosine, windowed as fvrShWindow says, d the view or
minus the light), so their exact images come the same way, without fvr's gradient, SH or
kernel code.

It sweeps, over the closed-form phantoms, white noise (the worst case for interpolation) and
every real scan of ../shared/data, on three oblique views and both voxel models:
- X-ray: kernel (linear, cubic, es:3 … es:8) × pad (1.25 … 3);
- contours k = 8, L = 4 (the default series), central differences: the same kernels at pads
  1.5 … 3 (the cells of the error model; on a volume over BIG_VOXELS the named cells only);
- contours k = 2, L = 4 (= 2k: the untruncated sin^4), contours with the Sobel and Gaussian
  (σ = 1) operators, shading at L = 2: the named settings' cells;
- f16 stores at the named settings' cells, X-ray and contours;
- every named setting (--quality draft|balanced|exact) and --max-error 1e-3, 1e-4, in every mode.
Each cell is prepared once (`fvr prepare`), then rendered from its store (`--views`, all views
in one process). The CSV has one row per image: volume, mode, gradient, k, lmax, view, voxel
model, setting, interp, pad, precision, the error's source and rel_l2 (against the exact image
of the same model and series), source_part (the part of rel_l2 due to the source), the
integral error, prepare_s, store_bytes, ms_view (slice + inverse FFT, as fvr reports it),
prepare_rss_mib and render_rss_mib (peak resident set of that process). Sources: `kernel` (an
f32 store: the kernel and pad's approximation), `precision` (an f16 store; source_part its
distance from the f32 store's image over the exact image's norm), `truncation` (contours: the
exact image of the series against the exact image of the untruncated transfer function, both
computed here: the series' own error, without fvr).

The error model of crates/fvr/src/quality.rs is fitted from its CSV (tools/fit_error_model.py:
predicted = twice the largest error measured, over every mode); a named setting or bound over
its promise, or an image integral off by more than 1e-3, fails the run.

Usage:
  tools/accuracy.py [--quick] [--fvr target/release/fvr] [--csv OUT.csv] [--shared ../shared]
      [--no-qualities | --qualities-only] [--voxel-models]

--quick (CI; about 80 s on 2 cores): two phantoms, white noise, two scans, two views; X-ray at
three kernels × two pads, contours and shading at es:4 pad 1.5 and es:7 pad 2; the named settings in every
mode.

Needs numpy, finufft and OpenEXR (PyPI). Exit status 1 when a named setting exceeds its bound
on a harness volume.
"""
import argparse, csv, os, re, struct, subprocess, sys, tempfile, time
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


# --- The SH modes' sample volumes, from their definitions (formats/exr.md: fvrGradient, fvrK,
# fvrLmax, fvrShWindow, fvrLight), without fvr's gradient, spherical-harmonic or series code:
# an SH-mode image is the projection of the sample volume |g|²·f_L(n̂·d), g the gradient,
# n̂ = g/|g|, f_L the degree-L Legendre truncation of the transfer function (the addition
# theorem turns fvr's Σ_m c_lm(v)·Y_lm(n̂) into it), d the view direction (contours) or minus
# the light (shading). Its exact image is exact_image() of that volume.

def gradient_taps(op):
    """Derivative taps h(1..r) and smoothing taps w(0..r) of a gradient operator (the
    normalisations crates/fvr-sh/src/gradient.rs documents: Σ t·h(t) = 1 over ±t, Σ w = 1)."""
    if op == "central":
        return np.array([0.5]), np.array([1.0])
    if op == "sobel":
        return np.array([0.5]), np.array([0.5, 0.25])
    if op.startswith("gaussian:"):
        s = float(op.split(":", 1)[1])
        r = max(int(np.ceil(3 * s)), 1)
        t = np.arange(0, r + 1, dtype=np.float64)
        d = t[1:] * np.exp(-(t[1:] ** 2) / (2 * s * s))
        w = np.exp(-(t ** 2) / (2 * s * s))
        return d / (2 * (t[1:] * d).sum()), w / (w[0] + 2 * w[1:].sum())
    raise ValueError(f"unknown gradient operator {op}")


def _taps_along(v, axis, taps, odd):
    """Σ_t taps[t]·(v[i+t] ∓ v[i−t]) along an axis (t from 1; taps[0] on v itself when even),
    the samples beyond a face linearly extrapolated (point reflection through the face sample,
    numpy's odd reflection, as fvr's borders)."""
    r = len(taps) - (0 if odd else 1)
    n = v.shape[axis]
    p = np.pad(v, [(r, r) if a == axis else (0, 0) for a in range(3)], mode="reflect",
               reflect_type="odd")
    out = np.zeros_like(v) if odd else taps[0] * v
    for t in range(1, r + 1):
        hi = np.take(p, np.arange(r + t, r + t + n), axis=axis)
        lo = np.take(p, np.arange(r - t, r - t + n), axis=axis)
        out = out + taps[t - 1 if odd else t] * (hi - lo if odd else hi + lo)
    return out


def gradient(vol, spacing, op):
    """The gradient (x, y, z components last), per world unit; 0 along an axis of length 1."""
    deriv, smooth = gradient_taps(op)
    comps = []
    for d in range(3):
        if vol.shape[d] == 1:
            comps.append(np.zeros_like(vol))
            continue
        g = _taps_along(vol, d, deriv, odd=True)
        for o in range(3):
            if o != d and vol.shape[o] > 1 and len(smooth) > 1:
                g = _taps_along(g, o, smooth, odd=False)
        comps.append(g / spacing[d])
    return np.stack(comps, axis=-1)


def transfer(mode, k):
    """The transfer function of cos θ: sin^{2k}θ (contours) or max(cos θ, 0) (shading)."""
    return (lambda t: (1.0 - t * t) ** k) if mode == "contour" else (lambda t: np.maximum(t, 0.0))


def legendre_series(mode, k, lmax, window):
    """Coefficients a_l (f_L = Σ a_l P_l) of the windowed degree-L truncation, by Gauss–Legendre
    quadrature (exact for these polynomials; the clamped cosine on [0, 1] only)."""
    x, w = np.polynomial.legendre.leggauss(512)
    if mode == "shaded":
        x, w = 0.5 * (x + 1.0), 0.5 * w
    f = transfer(mode, k)(x)
    l = np.arange(lmax + 1)
    a = np.array([(2 * j + 1) / 2.0 * np.sum(w * f * np.polynomial.legendre.legval(x, np.eye(lmax + 1)[j]))
                  for j in l])
    if window == "lanczos":
        a = a * np.sinc(l / (lmax + 1))
    elif window == "fejer":
        a = a * (1.0 - l / (lmax + 1))
    elif window != "none":
        raise ValueError(f"unknown fvrShWindow {window}")
    return a


def sample_volume(vol, spacing, h, grads, untruncated=False):
    """The sample volume whose projection the image of header h is: the voxels (X-ray) or
    |g|²·f_L(n̂·d) (SH modes; with untruncated, the transfer function itself). grads caches
    gradients by operator."""
    mode = h["fvrMode"]
    if mode == "xray":
        return vol
    op = h["fvrGradient"]
    if op not in grads:
        grads[op] = gradient(vol, spacing, op)
    g = grads[op]
    k = int(h["fvrK"]) if mode == "contour" else 0
    d = (np.ravel(h["fvrDir"]) if mode == "contour" else -np.ravel(h["fvrLight"])).astype(np.float64)
    d = d / np.linalg.norm(d)
    g2 = (g * g).sum(axis=-1)
    mag = np.sqrt(g2)
    t = np.clip((g @ d) / np.where(mag > 0, mag, 1.0), -1.0, 1.0)
    if untruncated:
        f = transfer(mode, k)(t)
    else:
        f = np.polynomial.legendre.legval(t, legendre_series(mode, k, int(h["fvrLmax"]), h["fvrShWindow"]))
    return np.where(g2 > 0, g2 * f, 0.0)


VIEWS = [("1,2,0.5", "0,0,1"), ("-0.3,1,1.7", "0,0,1"), ("0.9,-0.4,0.2", "0,0,1")]
# Kernel, pad: the settings swept (the named settings' choices among them).
FULL = [(k, p) for k in ["linear", "cubic", "es:3", "es:4", "es:5", "es:6", "es:7", "es:8"]
        for p in [1.25, 1.5, 2.0, 3.0]]
QUICK = [(k, p) for k in ["linear", "es:4", "es:7"] for p in [1.5, 2.0]]
# The cells the named settings choose (draft, balanced, exact), also measured with f16 stores.
NAMED_CELLS = [("es:5", 1.5), ("es:6", 1.5), ("es:7", 1.5), ("es:8", 1.5)]
# (es:6 pad 1.5 is balanced since the quiet re-measurement of the costs, 2026-12-23; es:7 pad
# 1.5 is what --max-error 5e-4 … 1e-4 choose.)
# (Before the slab slicer's costs and the all-mode fit of 2026-12-16 they were es:4 pad 1.5,
# es:5 pad 2 and es:7 pad 2, where docs/accuracy-harness.csv measured the f16 stores and the
# Sobel, Gaussian and shading modes; `--named-cells` measures the cells above in every mode,
# f32 and f16. The named settings themselves are measured in every mode by their `quality …`
# rows.)
QUALITIES = {"draft": 2e-2, "balanced": 1e-3, "exact": 1e-5}
MAX_ERRORS = [1e-3, 1e-4]
# An independent reference's own floor on real scans (ISSUE 12: ~3e-5), so `exact` is held to
# 1e-4 there.
SCAN_EXACT_BOUND = 1e-4
# The modes swept: (mode, gradient operator, k, L). X-ray over every cell; contours at k = 8,
# L = 4 (the default series) over every cell too; the others (L = 2k = 4: the untruncated
# sin^4; the Sobel and Gaussian operators; shading at its default L = 2) over the named cells.
# A volume over BIG_VOXELS (the resampled MR series, 13 M voxels: 15 bands at pad 3 are a
# 20 GB store) takes the default contours at the named cells only, and not the other SH modes.
BIG_VOXELS = 4_000_000
MODES = [("xray", None, None, None), ("contour", "central", 8, 4), ("contour", "central", 2, 4),
         ("contour", "sobel", 8, 4), ("contour", "gaussian:1", 8, 4), ("shaded", "central", None, 2)]


def mode_args(mode, op, k, lmax, prepare):
    if mode == "xray":
        return ["--modes", "xray"] if prepare else []
    args = ["--modes" if prepare else "--mode", mode, "--gradient", op, "--lmax", str(lmax)]
    return args + (["--k", str(k)] if k is not None else [])


def measured(cmd):
    """Runs cmd: (stderr, wall seconds, peak RSS in MiB) of that process alone (wait4)."""
    with tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, text=True)
        _, status, usage = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        err.seek(0)
        text = err.read()
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {text.strip()}")
    return text, wall, usage.ru_maxrss / 1024.0


STORED_PRECISION = re.compile(r", (f16|f32) precision")
PER_VIEW = re.compile(r"([\d.]+) ms slice \+ ([\d.]+) ms inverse FFT per view")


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
    run([fvr, "render", fv, "--dir", d, "--up", u, "--no-cache", "-o", out, *args])
    return read_exr(out)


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
                img, _ = render(fvr, fv, (d, u), ["--voxel-model", model, "-q"],
                                os.path.join(tmp, "img.exr"))
                peak = img.max()
                print(f"| {name} | {vname} | {model} | {rel_l2(img, ref):.2e} | "
                      f"{img.min() / peak * 100:.2f} % | {np.mean(img < -1e-3 * peak) * 100:.2f} % |",
                      flush=True)


def cells(mode, quick, sweep, qualities, big=False, named=None):
    """(label, prepare and render args, precision) of every setting measured in a mode (on a
    big volume, the SH modes at the named cells only)."""
    kernels = QUICK if quick else FULL
    if named:
        kernels = named
    elif mode[0] != "xray" and not quick:
        kernels = [c for c in FULL if c[1] >= 1.5] if mode == MODES[1] and not big else NAMED_CELLS
    if quick and mode[0] != "xray":
        kernels = [c for c in QUICK if c in NAMED_CELLS]
    out = []
    if sweep:
        out += [(f"{k} pad {p:g}", ["--interp", k, "--pad", f"{p:g}"], "f32") for k, p in kernels]
        if not quick or mode[0] == "xray":
            out += [(f"{k} pad {p:g}", ["--interp", k, "--pad", f"{p:g}"], "f16")
                    for k, p in (named or NAMED_CELLS) if (k, p) in kernels]
    if qualities:
        out += [(f"quality {q}", ["--quality", q], "auto") for q in QUALITIES]
        out += [(f"max-error {e:g}", ["--max-error", f"{e:g}"], "auto") for e in MAX_ERRORS]
    return out


def bound_of(label, scan):
    """The bound a named setting or --max-error promises on this volume (None: a plain cell)."""
    if not label.startswith(("quality ", "max-error ")):
        return None
    word = label.split()[1]
    bound = QUALITIES[word] if label.startswith("quality") else float(word)
    return max(bound, SCAN_EXACT_BOUND) if scan else bound


def sweep(a, tmp):
    """Every measurement of the harness, written to the CSV as it is made; the rows over their
    bound."""
    failures = []
    out_csv = open(a.csv, "w", newline="") if a.csv else None
    writer = None

    def emit(row):
        nonlocal writer
        if out_csv is None:
            return
        if writer is None:
            writer = csv.DictWriter(out_csv, fieldnames=list(row))
            writer.writeheader()
        writer.writerow(row)
        out_csv.flush()

    views = VIEWS[:2] if a.quick else VIEWS
    views_file = os.path.join(tmp, "views.txt")
    with open(views_file, "w") as f:
        f.write("".join(f"{d},{u}\n" for d, u in views))
    modes = MODES[:2] + MODES[-1:] if a.quick else MODES
    models = ["band-limited", "linear"]
    for name, fv, scan in volumes(a.fvr, a.shared, tmp, a.quick):
        vol, spacing = read_fvol(fv)
        grads, exact = {}, {}
        big = vol.size > BIG_VOXELS

        def reference(h, view, untruncated=False):
            key = (h["fvrMode"], h.get("fvrGradient"), h.get("fvrK"), h.get("fvrLmax"),
                   h.get("fvrShWindow"), h["fvrVoxelModel"], tuple(int(v) for v in h["fvrImagePeriod"]),
                   view, untruncated)
            if key not in exact:
                w = sample_volume(vol, spacing, h, grads, untruncated)
                exact[key] = exact_image(w, spacing, h, h["_w"], h["_h"])
            return exact[key]

        for mode in modes:
            mname, op, k, lmax = mode
            if big and mname != "xray" and mode != MODES[1]:
                continue
            f32_images = {}
            # The series' truncation is measured once per view and model, with the first cell.
            first_cell = cells(mode, a.quick, True, False, big, a.cells)[0][0]
            for label, sargs, precision in cells(mode, a.quick, a.sweep, a.qualities, big,
                                                 a.cells):
                store = os.path.join(tmp, "store.fvrs")
                prep = [a.fvr, "prepare", fv, "-o", store, "--force", *mode_args(*mode, True), *sargs]
                if precision != "auto":
                    prep += ["--precision", precision]
                log, prep_s, prep_rss = measured(prep)
                stored = STORED_PRECISION.search(log)
                stored = stored.group(1) if stored else "?"
                store_bytes = os.path.getsize(store)
                for model in models if not a.quick or mname == "xray" else ["linear"]:
                    out = os.path.join(tmp, "img.exr")
                    log, _, rss = measured([a.fvr, "render", store, "--views", views_file, "-o", out,
                                            *mode_args(*mode, False), "--voxel-model", model,
                                            *(sargs if precision == "auto" else [])])
                    m = PER_VIEW.search(log)
                    ms_view = float(m.group(1)) + float(m.group(2)) if m else float("nan")
                    for vi in range(len(views)):
                        img, h = read_exr(out.replace(".exr", f".{vi:04d}.exr"))
                        if "fvrImagePeriod" not in h:
                            raise RuntimeError(f"{out}: no fvrImagePeriod in the header ({log})")
                        h["_h"], h["_w"] = img.shape
                        ref = reference(h, vi)
                        e = rel_l2(img, ref)
                        integral = float(img.sum() / ref.sum() - 1.0)
                        cell = (h["fvrInterp"], float(np.ravel(h["fvrPad"])[0]))
                        source, part = "kernel", ""
                        if precision == "f32":
                            f32_images[(cell, model, vi)] = img
                        elif precision == "f16" and (cell, model, vi) in f32_images:
                            source = "precision"
                            # What the half-precision samples add: its distance from the f32
                            # store's image, relative to the exact image.
                            part = float(np.linalg.norm(img - f32_images[(cell, model, vi)])
                                         / np.linalg.norm(ref))
                        row = dict(volume=name, scan=scan, mode=mname, gradient=op or "", k=k or "",
                                   lmax=lmax or "", view=vi, model=model, setting=label,
                                   interp=cell[0], pad=cell[1], precision=stored, source=source, rel_l2=e,
                                   source_part=part if part != "" else e, integral=integral,
                                   prepare_s=round(prep_s, 3), store_bytes=store_bytes,
                                   ms_view=round(ms_view, 3), prepare_rss_mib=round(prep_rss, 1),
                                   render_rss_mib=round(rss, 1))
                        emit(row)
                        bound = bound_of(label, scan)
                        zero_mean = name == "white-noise-signed" and mname == "xray"
                        if bound is not None and not (e <= bound and (zero_mean or abs(integral) <= 1e-3)):
                            failures.append(row)
                        print(f"{name:12} {mname:7} {op or '':10} view {vi} {model:12} {label:18} "
                              f"{precision:4} {cell[0]:7} pad {cell[1]:4} rel L2 {e:.2e} "
                              f"integral {integral:+.1e}", flush=True)
                        # The series' truncation alone, between two exact images (no fvr code):
                        # once per contour mode, view and model, on the f32 cells' first.
                        if mname == "contour" and label == first_cell and precision == "f32":
                            series = ref
                            full = reference(h, vi, untruncated=True)
                            t = rel_l2(series, full)
                            emit(dict(row, setting="series against untruncated",
                                             interp="", pad="", precision="", source="truncation",
                                             rel_l2=t, source_part=t,
                                             integral=float(series.sum() / full.sum() - 1.0),
                                             prepare_s="", store_bytes="", ms_view="",
                                             prepare_rss_mib="", render_rss_mib=""))
    if out_csv:
        out_csv.close()
    return failures


def parse_cells(text):
    """`es:5@1.25,es:6@1.5` → [("es:5", 1.25), ("es:6", 1.5)]."""
    out = []
    for item in text.split(","):
        k, _, p = item.strip().partition("@")
        if not k or not p:
            raise argparse.ArgumentTypeError(f"{item!r}: expected KERNEL@PAD")
        out.append((k, float(p)))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a subset (CI): under 3 minutes")
    ap.add_argument("--fvr", default="target/release/fvr")
    ap.add_argument("--shared", default="../shared")
    ap.add_argument("--csv", help="write every measurement here")
    ap.add_argument("--no-qualities", dest="qualities", action="store_false",
                    help="sweep kernels and pads only")
    ap.add_argument("--qualities-only", dest="sweep", action="store_false",
                    help="render only the named settings and bounds (after a refit of the model)")
    ap.add_argument("--named-cells", action="store_true",
                    help="sweep only the named settings' kernel x pad cells (NAMED_CELLS), in every "
                         "mode, with f32 and f16 stores (with --no-qualities: no named-setting rows)")
    ap.add_argument("--cells", type=parse_cells, default=None,
                    help="as --named-cells for these cells: K@P,K@P,… (e.g. es:5@1.25,es:6@1.25)")
    ap.add_argument("--voxel-models", action="store_true",
                    help="only the voxel-model table: both models against the ray march on the scans")
    a = ap.parse_args()
    if a.named_cells and not a.cells:
        a.cells = NAMED_CELLS
    if a.voxel_models:
        with tempfile.TemporaryDirectory() as tmp:
            voxel_models(a.fvr, a.shared, tmp)
        return
    with tempfile.TemporaryDirectory() as tmp:
        failures = sweep(a, tmp)
    for r in failures:
        print(f"FAIL: {r['volume']} {r['mode']} view {r['view']} {r['model']} {r['setting']}: rel L2 "
              f"{r['rel_l2']:.2e}, integral {r['integral']:+.1e}", file=sys.stderr)
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
