#!/usr/bin/env python3
"""fvr's Fourier X-ray projection against RTK's CPU Joseph forward projector: speed and agreement.

For each volume size N (default 128 and 256) this

1. writes the Shepp–Logan phantom with `fvr phantom shepp-logan --size N -o /tmp/slN.nrrd`
   (kept if already there),
2. loads it in ITK (`itk.imread`, spacing 1) and times `rtk.JosephForwardProjectionImageFilter`
   in parallel geometry (`rtk.ThreeDCircularProjectionGeometry`, source-to-detector distance 0),
   one projection at a time on a W×W detector of pixel 1 (W = fvr's default image size,
   ⌈√3·N⌉ + 1): one warm-up view, then the median over --rtk-views gantry angles,
3. runs `fvr bench /tmp/slN.nrrd --interp K --views-file F --no-write --json` for K = linear
   and es:7 (ms/view = slice + inverse FFT, after the one-time spectrum preparation
   `prepare_s`; the views back to back in memory, as RTK's are timed; `--fvr-writes` writes each
   view's EXR between them, as `fvr bench` does by default, untimed but leaving caches cold), F the
   same parallel geometry as RTK's: --fvr-views gantry angles about +y, which include the
   round's RTK angles; alternating with step 2 for --rounds rounds (speed-up per round, then
   the median),
4. checks that both compute the same projection: for a few gantry angles θ it renders
   `fvr render /tmp/slN.nrrd --dir -sinθ,0,-cosθ --up 0,1,0 --size W --interp K` and compares the
   EXR (PyPI OpenEXR) with the RTK projection of the same angle.

Geometry mapping (RTK → fvr), found by trying every flip/transpose (see `--check-mapping`):
- fvr centres the volume on the world origin, ITK puts voxel (0,0,0) at the NRRD origin (0 here),
  so the ITK image's origin is set to −(N−1)/2 on every axis;
- RTK gantry angle θ (rotation about +y; source at sid·(sinθ, 0, cosθ)) is
  fvr `--dir −sinθ,0,−cosθ --up 0,1,0`; RTK's detector u axis (cosθ, 0, −sinθ) is fvr's `right`
  and v = +y is fvr's `up`;
- fvr's row 0 is the top (largest up), RTK's row 0 is the smallest v: fvr image = RTK row-flipped;
- RTK's detector origin is the physical coordinate of the first pixel's centre; fvr puts the
  projected origin at pixel centre ((W−1)/2, (W−1)/2), so the detector origin is −(W−1)/2 in u, v.

Usage: python3 tools/bench_rtk.py [--fvr target-bench/release/fvr] [--sizes 128,256]
       [--rtk-views 5] [--fvr-views 20] [--rounds 5] [--fvr-writes] [--check-mapping] [--md-out FILE]
       [--json-out FILE]
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def loadavg():
    with open("/proc/loadavg") as f:
        return [float(x) for x in f.read().split()[:3]]


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def load_volume(path, n):
    import itk

    vol = itk.imread(path, itk.F)
    vol.SetOrigin([-(n - 1) / 2.0] * 3)  # fvr: volume centred on the world origin
    vol.SetSpacing([1.0, 1.0, 1.0])
    return vol


def rtk_project(vol, width, theta_deg):
    """One parallel-beam Joseph projection at gantry angle θ; returns (W×W array, seconds)."""
    import itk
    from itk import RTK as rtk

    t0 = time.perf_counter()
    geometry = rtk.ThreeDCircularProjectionGeometry.New()
    geometry.AddProjection(1000.0, 0.0, theta_deg)  # sid, sdd = 0 (parallel), gantry angle
    src = rtk.ConstantImageSource[itk.Image[itk.F, 3]].New()
    src.SetOrigin([-(width - 1) / 2.0, -(width - 1) / 2.0, 0.0])
    src.SetSpacing([1.0, 1.0, 1.0])
    src.SetSize([width, width, 1])
    src.SetConstant(0.0)
    fp = rtk.JosephForwardProjectionImageFilter[itk.Image[itk.F, 3], itk.Image[itk.F, 3]].New()
    fp.SetInput(0, src.GetOutput())
    fp.SetInput(1, vol)
    fp.SetGeometry(geometry)
    fp.Update()
    dt = time.perf_counter() - t0
    arr = itk.array_from_image(fp.GetOutput())[0].copy()  # [v, u]
    return arr, dt


def gantry_angles(count, rnd):
    """The gantry angles (degrees) of timing round `rnd`: `count` evenly spaced, offset per round."""
    return [360.0 * i / count + 11.0 + 3.0 * rnd for i in range(count)]


def gantry_views_file(angles, tmpdir):
    """A `fvr bench --views-file` of the fvr views that match RTK's gantry angles (see the
    geometry mapping in the module docs)."""
    path = os.path.join(tmpdir, "gantry_views.txt")
    with open(path, "w") as f:
        for th in angles:
            t = math.radians(th)
            f.write(f"{-math.sin(t):.17g},0,{-math.cos(t):.17g},0,1,0\n")
    return path


def fvr_bench(fvr, path, interp, views_file, extra=(), writes=False):
    """`fvr bench --json` of the views file with `--interp interp` (None: the CLI's default)
    and the further arguments `extra` (e.g. `--quality draft`), the views back to back unless
    `writes` (then each view's EXR is written between them); the JSON object."""
    out = subprocess.run([fvr, "bench", path, *(["--interp", interp] if interp else []),
                          *extra, *([] if writes else ["--no-write"]),
                          "--views-file", views_file, "--json"],
                         check=True, capture_output=True, text=True).stdout
    return json.loads([l for l in out.splitlines() if l.strip()][-1])


def fvr_render(fvr, path, theta_deg, width, interp, tmpdir, extra=()):
    """`fvr render` of gantry angle θ with `--interp interp` (None: the CLI's default) and the
    further arguments `extra` (e.g. `--quality draft`); the EXR's Y channel as float64."""
    import OpenEXR

    t = math.radians(theta_deg)
    d = f"{-math.sin(t):.17g},0,{-math.cos(t):.17g}"
    tag = "_".join([str(interp)] + list(extra)).replace(":", "").replace("-", "")
    exr = os.path.join(tmpdir, f"v_{theta_deg:g}_{tag}.exr")
    subprocess.run([fvr, "render", path, "-o", exr, "--dir", d, "--up", "0,1,0",
                    "--size", str(width), *(["--interp", interp] if interp else []),
                    *extra, "-q"], check=True)
    with OpenEXR.File(exr) as f:
        return np.array(f.channels()["Y"].pixels, dtype=np.float64)


def rel_l2(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def to_fvr(rtk_img):
    """RTK [v, u] with v growing upward → fvr [row, col] with row 0 at the top."""
    return rtk_img[::-1, :]


def candidates(img):
    return {
        "identity": img,
        "flip rows": img[::-1, :],
        "flip cols": img[:, ::-1],
        "flip both": img[::-1, ::-1],
        "transpose": img.T,
        "transpose+flip rows": img.T[::-1, :],
        "transpose+flip cols": img.T[:, ::-1],
        "transpose+flip both": img.T[::-1, ::-1],
    }


def check_mapping(fvr, n, width, angles, tmpdir):
    """Shows that the mapping is right on a volume with no symmetry: a seeded Gaussian mixture.

    Prints the error of fvr es:7 against every flip/transpose of the RTK image and against the
    chosen mapping shifted by one pixel either way; the chosen one must be clearly the least.
    """
    path = os.path.join(tmpdir, f"gauss{n}.nrrd")
    subprocess.run([fvr, "phantom", "gaussians", "--size", str(n), "--seed", "5", "-o", path],
                   check=True, capture_output=True)
    vol = load_volume(path, n)
    for th in angles:
        r, _ = rtk_project(vol, width, th)
        f = fvr_render(fvr, path, th, width, "es:7", tmpdir)
        errs = {k: rel_l2(f, c) for k, c in candidates(r).items()}
        log(f"  mapping check (gaussians {n}³) θ={th:g}: "
            + ", ".join(f"{k} {v:.3g}" for k, v in errs.items()))
        fr = to_fvr(r)
        shifts = {name: rel_l2(f, np.roll(fr, sh, axis=(0, 1)))
                  for name, sh in (("col+1", (0, 1)), ("col-1", (0, -1)),
                                   ("row+1", (1, 0)), ("row-1", (-1, 0)))}
        log("    chosen (flip rows) shifted by one pixel: "
            + ", ".join(f"{k} {v:.3g}" for k, v in shifts.items()))
        # Same check in the other tilt direction: θ → −θ must be clearly worse.
        f2 = fvr_render(fvr, path, -th, width, "es:7", tmpdir) if th % 180 else None
        if f2 is not None:
            log(f"    fvr at −θ against RTK at θ: {rel_l2(f2, fr):.3g}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fvr", default=os.path.join(ROOT, "target-bench", "release", "fvr"))
    ap.add_argument("--sizes", default="128,256")
    ap.add_argument("--rtk-views", type=int, default=5, help="timed RTK views after one warm-up")
    ap.add_argument("--fvr-views", type=int, default=20,
                    help="fvr views timed per round, at gantry angles (best a multiple of --rtk-views)")
    ap.add_argument("--rounds", type=int, default=5, help="alternating RTK / fvr timing rounds")
    ap.add_argument("--fvr-writes", action="store_true",
                    help="fvr writes each view's EXR between views (fvr bench's default)")
    ap.add_argument("--angles", default="0,37,90,143.5", help="gantry angles compared (degrees)")
    ap.add_argument("--check-mapping", action="store_true",
                    help="also print the error of every flip/transpose of the RTK image")
    ap.add_argument("--md-out")
    ap.add_argument("--json-out")
    a = ap.parse_args()

    import itk

    log(f"# ITK {itk.Version.GetITKVersion()}, threads {itk.MultiThreaderBase.GetGlobalDefaultNumberOfThreads()}")
    record = {"load_start": loadavg(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
              "sizes": []}
    tmpdir = tempfile.mkdtemp(prefix="fvr-rtk-")
    for n in [int(s) for s in a.sizes.split(",")]:
        path = f"/tmp/sl{n}.nrrd"
        if not os.path.exists(path):
            subprocess.run([a.fvr, "phantom", "shepp-logan", "--size", str(n), "-o", path], check=True)
        width = math.ceil(math.sqrt(3) * n) + 1  # fvr's default image size for N³, spacing 1
        vol = load_volume(path, n)

        # --- agreement -------------------------------------------------------------------
        if a.check_mapping:
            check_mapping(a.fvr, n, width, [float(x) for x in a.angles.split(",")], tmpdir)
        agree = []
        for th in [float(x) for x in a.angles.split(",")]:
            r, _ = rtk_project(vol, width, th)
            row = {"theta": th}
            for interp in ("es:7", "linear"):
                f = fvr_render(a.fvr, path, th, width, interp, tmpdir)
                row[interp] = rel_l2(f, to_fvr(r))
                row["sum_ratio " + interp] = float(f.sum() / r.sum())
            agree.append(row)
            log(f"N={n} θ={th:g}: rel L2 vs RTK: fvr es:7 {row['es:7']:.4f}, "
                f"fvr linear {row['linear']:.4f}; sum fvr/RTK: es:7 {row['sum_ratio es:7']:.5f}, "
                f"linear {row['sum_ratio linear']:.5f}")

        # --- speed -----------------------------------------------------------------------
        # RTK and fvr alternate in rounds, so that both see the same machine state (this is a
        # shared machine whose speed drifts); the speed-up is taken per round, then the median.
        rtk_project(vol, width, 5.0)  # warm-up
        rounds = []
        for rnd in range(a.rounds):
            times = []
            for th in gantry_angles(a.rtk_views, rnd):
                _, dt = rtk_project(vol, width, th)
                times.append(dt * 1e3)
            rtk_ms = statistics.median(times)
            # fvr times the same geometry: with --fvr-views a multiple of --rtk-views, RTK's
            # angles of this round are among fvr's.
            views_file = gantry_views_file(gantry_angles(a.fvr_views, rnd), tmpdir)
            fv = {interp: fvr_bench(a.fvr, path, interp, views_file, writes=a.fvr_writes)
                  for interp in ("linear", "es:7")}
            rounds.append({"rtk_ms": rtk_ms, "rtk_ms_all": times, "fvr": fv, "load": loadavg()})
            log(f"  N={n} round {rnd}: RTK {rtk_ms:.1f} ms/view (views {[round(t, 1) for t in times]}); "
                + "; ".join(f"fvr {k} {v['ms_per_view']:.2f} ms/view (slice {v['slice_ms']:.2f}, "
                            f"ifft {v['ifft_ms']:.2f}, prepare {v['prepare_s']:.2f} s)"
                            for k, v in fv.items())
                + f"; load {rounds[-1]['load']}")
        med = statistics.median
        summary = {
            "rtk_ms": med(r["rtk_ms"] for r in rounds),
            "linear_ms": med(r["fvr"]["linear"]["ms_per_view"] for r in rounds),
            "es7_ms": med(r["fvr"]["es:7"]["ms_per_view"] for r in rounds),
            "linear_prepare_s": med(r["fvr"]["linear"]["prepare_s"] for r in rounds),
            "es7_prepare_s": med(r["fvr"]["es:7"]["prepare_s"] for r in rounds),
        }
        for key, interp in (("linear", "linear"), ("es7", "es:7")):
            ratios = [r["rtk_ms"] / r["fvr"][interp]["ms_per_view"] for r in rounds]
            summary[key + "_speedup"] = med(ratios)
            summary[key + "_speedup_range"] = [min(ratios), max(ratios)]
            # Break-even for a new volume: the fewest views N with prepare + N fvr views
            # ≤ N RTK views (None where fvr's view is not faster).
            gain = summary["rtk_ms"] - summary[key + "_ms"]
            summary[key + "_break_even"] = (math.ceil(summary[key + "_prepare_s"] * 1e3 / gain)
                                            if gain > 0 else None)
        record["sizes"].append({"n": n, "width": width, "summary": summary, "rounds": rounds,
                                "agreement": agree, "image": rounds[0]["fvr"]["linear"]["image"],
                                "padded": rounds[0]["fvr"]["linear"]["padded"]})
    record["load_end"] = loadavg()

    md = ["| volume | detector / image | RTK Joseph ms/view | fvr linear ms/view | fvr es:7 ms/view | "
          "fvr linear speed-up (range) | fvr es:7 speed-up (range) | fvr prepare (linear / es:7) | "
          "break-even views (linear / es:7) |",
          "|---|---|---|---|---|---|---|---|---|"]
    for s in record["sizes"]:
        m = s["summary"]
        lr, er = m["linear_speedup_range"], m["es7_speedup_range"]
        md.append(f"| {s['n']}³ | {s['width']}×{s['width']} | {m['rtk_ms']:.1f} | "
                  f"{m['linear_ms']:.2f} | {m['es7_ms']:.2f} | "
                  f"{m['linear_speedup']:.1f}× ({lr[0]:.1f}–{lr[1]:.1f}) | "
                  f"{m['es7_speedup']:.2f}× ({er[0]:.2f}–{er[1]:.2f}) | "
                  f"{m['linear_prepare_s']:.2f} s / {m['es7_prepare_s']:.2f} s | "
                  f"{m['linear_break_even'] or '–'} / {m['es7_break_even'] or '–'} |")
    md += ["", f"Medians over {a.rounds} rounds; each round: RTK median of {a.rtk_views} views "
               f"(after one warm-up view at the start), then `fvr bench` with {a.fvr_views} views "
               f"{'(each written to an EXR between views) ' if a.fvr_writes else '(back to back, not written: --no-write) '}"
               "at gantry angles of the same geometry, RTK's among them (after its warm-up view), "
               "for each kernel; speed-up = RTK / fvr per round; break-even = the fewest views N "
               "for which fvr's prepare (in memory) + N fvr views take no longer than N RTK views "
               "(medians)."]
    md += ["", "| volume | gantry θ | rel. L2 fvr es:7 vs RTK | rel. L2 fvr linear vs RTK | "
               "Σ fvr es:7 / Σ RTK | Σ fvr linear / Σ RTK |", "|---|---|---|---|---|---|"]
    for s in record["sizes"]:
        for r in s["agreement"]:
            md.append(f"| {s['n']}³ | {r['theta']:g}° | {r['es:7']:.4f} | {r['linear']:.4f} | "
                      f"{r['sum_ratio es:7']:.5f} | {r['sum_ratio linear']:.5f} |")
    md += ["", f"Load average (1, 5, 15 min): start {record['load_start']}, end {record['load_end']}; "
               f"{record['date']}."]
    text = "\n".join(md)
    print(text)
    if a.md_out:
        with open(a.md_out, "w") as f:
            f.write(text + "\n")
    if a.json_out:
        with open(a.json_out, "w") as f:
            json.dump(record, f, indent=1)


if __name__ == "__main__":
    main()
