#!/usr/bin/env python3
"""fvr from Python (`render_views`) against the CLI's `fvr bench` and RTK's (and DiffDRR's)
Python projectors, side by side in one run on the same volume (ISSUE 17, "Benchmark").

For each volume size N (default 256; `--sizes 128,256` adds 128³) and each `--quality` Q
(`default` = the CLI's default, es:7 at pad 2; `draft`, `balanced`, `exact`) this

1. writes the Shepp–Logan phantom with `fvr phantom shepp-logan --size N -o /tmp/slN.nrrd`
   (kept if already there) and opens it once in every engine: `fvr.open` (Python), `itk.imread`
   (RTK, `tools/bench_rtk.py`'s `load_volume`), and the samples of `fvr.open(...).array()`
   handed to DiffDRR as a `.npy` file;
2. prepares the spectra once from Python, `fvr.prepare(vol, quality=Q, cache=False)` (in
   memory, as `fvr bench` does), renders one warm-up view, then in each of --rounds rounds,
   in an order rotated by one engine per round:
   (a) Python: the wall time of `spectra.render_views(views)` for the round's --views gantry
       views (W×W images, W = fvr's default ⌈√3·N⌉ + 1, stacked into one (V, W, W) float32
       array, GIL released) divided by V;
   (b) the CLI: `fvr bench /tmp/slN.nrrd [--quality Q] --views-file F --json` of the same
       views, its `ms_per_view` (slice + inverse FFT per view, after its own warm-up view and
       spectrum preparation; the EXR writes it also times are not in it);
   (c) RTK: `rtk.JosephForwardProjectionImageFilter` (CPU, PyPI `itk-rtk`), one parallel
       projection per `Update()` at --rtk-views of the round's gantry angles (`bench_rtk.py`'s
       `rtk_project`, one warm-up view first), the median ms/view;
   (d) DiffDRR (PyPI `diffdrr`, CPU torch), if --diffdrr-python names the python of a venv
       that has it: a worker process (this script with --diffdrr-worker) renders
       --diffdrr-views of the round's views with DiffDRR's Siddon renderer (`DRR.render`,
       `torch.no_grad`, in chunks of --diffdrr-chunk rays; OMP_WAIT_POLICY=PASSIVE so that its
       idle threads do not spin while the others are timed), the median ms/view. DiffDRR's own
       detector is a pinhole (cone beam); the closest geometry to fvr's is given by handing
       `DRR.render` parallel rays: for fvr's basis (forward f, right r, up u) of each view,
       pixel (row, col) is the ray through c·r + v·u along f, c = col − (W−1)/2,
       v = (W−1)/2 − row, from −N·f to +N·f (the volume is centred on the origin with spacing
       1 by its affine, voxel centres on integer indices: `voxel_shift` 0.5). Its cost does not
       depend on fvr's setting, so it is timed in the first --quality's rounds only (unless
       --diffdrr-every-quality);
3. reports medians over the rounds, the binding's overhead (Python / CLI − 1 per round, then
   the median; the issue's must-hold: ≤ 10 %), the fastest round of each (the figure least
   disturbed by other load on a shared machine), and the agreement of one view (gantry θ =
   --angle): Python's image against `fvr render --no-cache` of the same view (bit for bit,
   PyPI OpenEXR reading the EXR; `bench_rtk.py`'s `fvr_render`), and the
   relative L2 of fvr's (Python) image against RTK's and DiffDRR's, as `bench_rtk.py` does.

The views are gantry angles about +y, RTK's parallel geometry mapped onto fvr's views as in
`tools/bench_rtk.py` (its docstring: `--dir −sinθ,0,−cosθ --up 0,1,0`, RTK's image
row-flipped): round r times the V angles 360°·i/V + 11° + 3°·r; RTK's --rtk-views and
DiffDRR's --diffdrr-views angles are the same formula with fewer views, which are among the V
when V is a multiple of them.

Setup (the test venv is not changed; a venv of its own with the wheel and RTK):

    target/test-venv/bin/python -m venv /work/venv-bench
    /work/venv-bench/bin/pip install target/wheels/fvr-python/fvr-*.whl numpy itk-rtk OpenEXR
    python3 -m venv /work/venv-diffdrr && /work/venv-diffdrr/bin/pip install diffdrr  # optional

The CLI given by --fvr and the installed wheel must be built from the same tree (the same
commit, no uncommitted changes in either): otherwise neither the bit-for-bit check nor the
overhead measures the binding.

Usage: /work/venv-bench/bin/python tools/bench_python.py [--fvr target/release/fvr]
       [--sizes 256] [--quality default,draft,balanced] [--views 64] [--rounds 5]
       [--rtk-views 4] [--diffdrr-python /work/venv-diffdrr/bin/python] [--diffdrr-views 1]
       [--md-out FILE] [--json-out FILE] [--from-json FILE]
"""

import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

TOOLS = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(TOOLS)
sys.path.insert(0, TOOLS)

import bench_rtk as rtkb  # noqa: E402  (the geometry mapping, RTK's projector, fvr_bench's views)

log = rtkb.log
med = statistics.median


# --- DiffDRR worker (runs under the DiffDRR venv's python; no fvr, no ITK there) -----------

class DiffDRRRenderer:
    """DiffDRR's Siddon renderer on parallel rays of fvr's pixel grid (see the module docs)."""

    def __init__(self, npy, renderer, chunk):
        import torch
        from torchio import ScalarImage

        from diffdrr.data import read
        from diffdrr.drr import DRR

        self.torch = torch
        arr = np.load(npy)  # (nz, ny, nx) float32, fvr's samples
        nz, ny, nx = arr.shape
        self.n = max(arr.shape)
        ijk = np.ascontiguousarray(arr.transpose(2, 1, 0))  # torchio's (i, j, k)
        affine = np.eye(4)
        affine[:3, 3] = [-(nx - 1) / 2.0, -(ny - 1) / 2.0, -(nz - 1) / 2.0]
        subject = read(ScalarImage(tensor=torch.from_numpy(ijk)[None], affine=affine),
                       orientation=None, center_volume=False)
        # sdd, height and delx only shape DiffDRR's own pinhole detector, unused here.
        self.drr = DRR(subject, sdd=1000.0, height=8, delx=1.0, renderer=renderer)
        self.drr.density = torch.from_numpy(ijk)  # the samples as given (not HU → density)
        self.chunk = chunk

    def render(self, forward, right, up, width):
        torch = self.torch
        f, r, u = (torch.tensor(v, dtype=torch.float32) for v in (forward, right, up))
        c = torch.arange(width, dtype=torch.float32) - (width - 1) / 2.0
        v = (width - 1) / 2.0 - torch.arange(width, dtype=torch.float32)
        p = (v[:, None, None] * u + c[None, :, None] * r).reshape(1, -1, 3)  # row-major
        src, tgt = p - self.n * f, p + self.n * f
        out = []
        with torch.no_grad():
            for s, t in zip(src.split(self.chunk, dim=1), tgt.split(self.chunk, dim=1)):
                out.append(self.drr.render(self.drr.density, s, t)[0, 0])
        return torch.cat(out).reshape(width, width).numpy()


def diffdrr_worker(args):
    """JSON lines on stdin → JSON lines on stdout: load, render (timed), quit."""
    import torch

    import diffdrr

    r = None
    out = sys.stdout
    sys.stdout = sys.stderr  # stray prints must not break the protocol
    for line in sys.stdin:
        req = json.loads(line)
        if req["cmd"] == "load":
            r = DiffDRRRenderer(req["npy"], req["renderer"], req["chunk"])
            reply = {"diffdrr": getattr(diffdrr, "__version__", "?"), "torch": torch.__version__,
                     "threads": torch.get_num_threads()}
        elif req["cmd"] == "render":
            times = []
            for i, (f, rt, u) in enumerate(req["views"]):
                t0 = time.perf_counter()
                img = r.render(f, rt, u, req["width"])
                times.append((time.perf_counter() - t0) * 1e3)
                if req.get("save") and i == 0:
                    np.save(req["save"], img)
            reply = {"ms": times}
        else:
            break
        out.write(json.dumps(reply) + "\n")
        out.flush()


class DiffDRRClient:
    def __init__(self, python, npy, renderer, chunk):
        # Passive OpenMP waits: torch's idle threads must not spin while the others are timed.
        env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
        self.p = subprocess.Popen([python, os.path.abspath(__file__), "--diffdrr-worker"],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                  env=env)
        self.info = self.ask({"cmd": "load", "npy": npy, "renderer": renderer, "chunk": chunk})

    def ask(self, req):
        self.p.stdin.write(json.dumps(req) + "\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline()
        if not line:
            raise RuntimeError("the DiffDRR worker died (see its messages above)")
        return json.loads(line)

    def render(self, bases, width, save=None):
        return self.ask({"cmd": "render", "views": bases, "width": width, "save": save})["ms"]

    def close(self):
        try:
            self.p.stdin.write(json.dumps({"cmd": "quit"}) + "\n")
            self.p.stdin.close()
        except OSError:
            pass
        self.p.wait(timeout=60)


# --- the benchmark ------------------------------------------------------------------------

def gantry_views(angles):
    """fvr views (dir, up) of RTK's gantry angles (bench_rtk.py's mapping)."""
    return [((-math.sin(math.radians(th)), 0.0, -math.cos(math.radians(th))), (0.0, 1.0, 0.0))
            for th in angles]


def bases(views):
    import fvr

    out = []
    for d, u in views:
        v = fvr.View(d, u)
        out.append([list(v.forward), list(v.right), list(v.up)])
    return out


def cli_args(quality):
    return [] if quality == "default" else ["--quality", quality]


def machine():
    info = {"nproc": os.cpu_count()}
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            k, _, v = line.partition(":")
            if k.strip() in ("Model name", "CPU(s)", "Thread(s) per core", "Flags"):
                info[k.strip()] = v.strip() if k.strip() != "Flags" else \
                    " ".join(f for f in v.split() if f.startswith("avx"))
    except OSError:
        pass
    try:
        info["nproc"] = int(subprocess.run(["nproc"], capture_output=True, text=True).stdout)
    except (OSError, ValueError):
        pass
    return info


def uptime():
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return str(rtkb.loadavg())


def run_size(a, n, ddr_python, record):
    import fvr

    path = f"/tmp/sl{n}.nrrd"
    if not os.path.exists(path):
        subprocess.run([a.fvr, "phantom", "shepp-logan", "--size", str(n), "-o", path],
                       check=True, capture_output=True)
    width = math.ceil(math.sqrt(3) * n) + 1  # fvr's default image size for N³, spacing 1
    vol = fvr.open(path)
    rtk_vol = rtkb.load_volume(path, n)
    tmpdir = tempfile.mkdtemp(prefix="fvr-pybench-")
    ddr = None
    if ddr_python:
        npy = os.path.join(tmpdir, f"sl{n}.npy")
        np.save(npy, vol.array())
        t0 = time.perf_counter()
        ddr = DiffDRRClient(ddr_python, npy, a.diffdrr_renderer, a.diffdrr_chunk)
        ddr.info["load_s"] = time.perf_counter() - t0
        record["diffdrr"] = ddr.info
        log(f"# DiffDRR {ddr.info}")

    # One view compared by every engine.
    th = a.angle
    ((d, u),) = gantry_views([th])
    rtk_img, _ = rtkb.rtk_project(rtk_vol, width, th)  # also RTK's warm-up
    rtk_img = rtkb.to_fvr(rtk_img)
    ddr_img = None
    if ddr:
        save = os.path.join(tmpdir, "ddr.npy")
        ddr.render(bases([(d, u)]), width, save=save)  # also DiffDRR's warm-up
        ddr_img = np.load(save).astype(np.float64)

    out = []
    for q in a.quality.split(","):
        t0 = time.perf_counter()
        spectra = fvr.prepare(vol, quality=None if q == "default" else q, cache=False)
        prepare_s = time.perf_counter() - t0
        img = spectra.render(d, up=u).astype(np.float64)  # Python's warm-up view
        # `--no-cache`: spectra in memory as Python's (a cached store may hold f16 samples).
        cli_img = rtkb.fvr_render(a.fvr, path, th, width, None, tmpdir,
                                  extra=cli_args(q) + ["--no-cache"])
        agree = {
            "theta": th,
            "python_eq_cli": bool(img.shape == cli_img.shape and np.array_equal(img, cli_img)),
            "python_vs_cli_max_abs": float(np.max(np.abs(img - cli_img))),
            "fvr_vs_rtk": rtkb.rel_l2(img, rtk_img),
            "sum_fvr_over_rtk": float(img.sum() / rtk_img.sum()),
        }
        if ddr_img is not None:
            agree["fvr_vs_diffdrr"] = rtkb.rel_l2(img, ddr_img)
            agree["diffdrr_vs_rtk"] = rtkb.rel_l2(ddr_img, rtk_img)
            agree["sum_diffdrr_over_rtk"] = float(ddr_img.sum() / rtk_img.sum())
        log(f"N={n} {q}: kernel {spectra.kernel} pad {spectra.pad}, prepare {prepare_s:.2f} s; "
            f"θ={th:g}: {agree}")

        # DiffDRR's cost does not depend on fvr's setting: timed with the first one only.
        with_ddr = ddr is not None and (q == a.quality.split(",")[0] or a.diffdrr_every_quality)
        engines = ["python", "cli", "rtk"] + (["diffdrr"] if with_ddr else [])
        rounds = []
        for rnd in range(a.rounds):
            views = gantry_views(rtkb.gantry_angles(a.views, rnd))
            views_file = rtkb.gantry_views_file(rtkb.gantry_angles(a.views, rnd), tmpdir)
            k = rnd % len(engines)
            order = engines[k:] + engines[:k]
            row = {"order": order}
            for e in order:
                if e == "python":
                    t0 = time.perf_counter()
                    stack = spectra.render_views(views)
                    row["python_ms"] = (time.perf_counter() - t0) * 1e3 / len(views)
                    assert stack.shape == (len(views), width, width), stack.shape
                elif e == "cli":
                    b = rtkb.fvr_bench(a.fvr, path, None, views_file, extra=cli_args(q))
                    row["cli_ms"] = b["ms_per_view"]
                    row["cli"] = {k2: b.get(k2) for k2 in ("interp", "pad", "prepare_s", "slice_ms",
                                                          "ifft_ms", "image", "views", "threads")}
                    assert b["image"] == [width, width], b["image"]
                elif e == "rtk":
                    ts = [rtkb.rtk_project(rtk_vol, width, t)[1] * 1e3
                          for t in rtkb.gantry_angles(a.rtk_views, rnd)]
                    row["rtk_ms"], row["rtk_ms_all"] = med(ts), ts
                elif e == "diffdrr":
                    ts = ddr.render(bases(gantry_views(rtkb.gantry_angles(a.diffdrr_views, rnd))),
                                    width)
                    row["diffdrr_ms"], row["diffdrr_ms_all"] = med(ts), ts
            row["overhead"] = row["python_ms"] / row["cli_ms"] - 1
            row["load"] = rtkb.loadavg()
            rounds.append(row)
            log(f"  N={n} {q} round {rnd} ({'→'.join(order)}): Python {row['python_ms']:.2f}, "
                f"CLI {row['cli_ms']:.2f} ms/view (overhead {100 * row['overhead']:+.1f} %), "
                f"RTK {row['rtk_ms']:.1f}"
                + (f", DiffDRR {row['diffdrr_ms']:.0f}" if with_ddr else "")
                + f" ms/view; load {row['load']}")
        s = {
            "n": n, "quality": q, "width": width, "kernel": spectra.kernel, "pad": spectra.pad,
            "cli_kernel": rounds[0]["cli"]["interp"], "cli_pad": rounds[0]["cli"]["pad"],
            "python_prepare_s": prepare_s,
            "cli_prepare_s": med(r["cli"]["prepare_s"] for r in rounds),
            "python_ms": med(r["python_ms"] for r in rounds),
            "cli_ms": med(r["cli_ms"] for r in rounds),
            "rtk_ms": med(r["rtk_ms"] for r in rounds),
            "overhead": med(r["overhead"] for r in rounds),
            "overhead_range": [min(r["overhead"] for r in rounds),
                               max(r["overhead"] for r in rounds)],
            "agreement": agree, "rounds": rounds,
        }
        if with_ddr:
            s["diffdrr_ms"] = med(r["diffdrr_ms"] for r in rounds)
            s["diffdrr_ms_range"] = [min(t for r in rounds for t in r["diffdrr_ms_all"]),
                                     max(t for r in rounds for t in r["diffdrr_ms_all"])]
        out.append(s)
        del spectra
    if ddr:
        ddr.close()
    shutil.rmtree(tmpdir, ignore_errors=True)
    return out


def add_minima(record):
    """The fastest round of each engine: the figure least disturbed by other load."""
    for s in record["results"]:
        rounds = s["rounds"]
        s["python_min"] = min(r["python_ms"] for r in rounds)
        s["cli_min"] = min(r["cli_ms"] for r in rounds)
        s["overhead_min"] = s["python_min"] / s["cli_min"] - 1
        s["rtk_min"] = min(t for r in rounds for t in r["rtk_ms_all"])


def markdown(a, record):
    add_minima(record)
    md = ["| volume | image | kernel (Python / CLI) | Python `render_views` ms/view | "
          "CLI `fvr bench` ms/view | binding overhead, median (range) | ≤ 10 %? | "
          "fastest round: Python / CLI ms/view (overhead) | "
          "RTK Joseph ms/view | DiffDRR Siddon ms/view | RTK / Python | DiffDRR / Python |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in record["results"]:
        lo, hi = s["overhead_range"]
        ddr_ms = s.get("diffdrr_ms") or next((t["diffdrr_ms"] for t in record["results"]
                                             if t["n"] == s["n"] and "diffdrr_ms" in t), None)
        ddr = "—" if ddr_ms is None else f"{ddr_ms:.0f}" + ("" if "diffdrr_ms" in s else " (as above)")
        ddr_x = "—" if ddr_ms is None else f"{ddr_ms / s['python_ms']:.0f}×"
        md.append(
            f"| {s['n']}³ | {s['width']}×{s['width']} | {s['quality']}: {s['kernel']} pad "
            f"{s['pad']:g} / {s['cli_kernel']} pad {s['cli_pad']:g} | {s['python_ms']:.2f} | "
            f"{s['cli_ms']:.2f} | {100 * s['overhead']:+.1f} % ({100 * lo:+.1f} … {100 * hi:+.1f}) | "
            f"{'yes' if s['overhead'] <= 0.10 else 'no'} | {s['python_min']:.2f} / "
            f"{s['cli_min']:.2f} ({100 * s['overhead_min']:+.1f} %) | {s['rtk_ms']:.1f} | {ddr} | "
            f"{s['rtk_ms'] / s['python_ms']:.1f}× | {ddr_x} |")
    md += ["", f"Medians over {a.rounds} rounds (engine order rotated each round); per round "
               f"{a.views} views for Python and the CLI, {a.rtk_views} for RTK"
               + (f", {a.diffdrr_views} for DiffDRR" if record.get("diffdrr") else "") + "."]
    md += ["", "| volume | setting | gantry θ | Python = `fvr render` (bit for bit) | "
               "rel. L2 fvr vs RTK | Σ fvr / Σ RTK | rel. L2 fvr vs DiffDRR | "
               "rel. L2 DiffDRR vs RTK |", "|---|---|---|---|---|---|---|---|"]
    for s in record["results"]:
        g = s["agreement"]
        eq = "yes" if g["python_eq_cli"] else f"no (max |Δ| {g['python_vs_cli_max_abs']:.3g})"
        dd = (f"{g['fvr_vs_diffdrr']:.4f} | {g['diffdrr_vs_rtk']:.4f}" if "fvr_vs_diffdrr" in g
              else "— | —")
        md.append(f"| {s['n']}³ | {s['quality']} | {g['theta']:g}° | {eq} | "
                  f"{g['fvr_vs_rtk']:.4f} | {g['sum_fvr_over_rtk']:.5f} | {dd} |")
    md += ["", f"Load average (1, 5, 15 min): start {record['load_start']}, end "
               f"{record['load_end']}; {record['date']}."]
    return "\n".join(md)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fvr", default=os.path.join(ROOT, "target", "release", "fvr"))
    ap.add_argument("--sizes", default="256")
    ap.add_argument("--quality", default="default",
                    help="comma-separated: default (es:7 pad 2), draft, balanced, exact")
    ap.add_argument("--views", type=int, default=64, help="views of one render_views / fvr bench")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--rtk-views", type=int, default=4, help="RTK views timed per round")
    ap.add_argument("--angle", type=float, default=37.0, help="gantry angle of the compared view")
    ap.add_argument("--diffdrr-python", help="python of a venv with PyPI diffdrr (else skipped)")
    ap.add_argument("--diffdrr-views", type=int, default=1, help="DiffDRR views timed per round")
    ap.add_argument("--diffdrr-every-quality", action="store_true",
                    help="time DiffDRR in every --quality's rounds, not only the first's")
    ap.add_argument("--diffdrr-renderer", default="siddon", choices=["siddon", "trilinear"])
    ap.add_argument("--diffdrr-chunk", type=int, default=16384, help="rays per DRR.render call")
    ap.add_argument("--diffdrr-worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--md-out")
    ap.add_argument("--json-out")
    ap.add_argument("--from-json", help="print the tables of an earlier --json-out, run nothing")
    a = ap.parse_args()
    if a.diffdrr_worker:
        return diffdrr_worker(a)
    if a.from_json:
        with open(a.from_json) as f:
            record = json.load(f)
        print(markdown(ap.parse_args(record["argv"][1:]), record))
        return 0

    import itk

    import fvr

    fvr_version = subprocess.run([a.fvr, "--version"], capture_output=True, text=True).stdout
    record = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "argv": sys.argv,
              "machine": machine(), "uptime_start": uptime(), "load_start": rtkb.loadavg(),
              "fvr_cli": fvr_version.strip(), "fvr_python": fvr.__version__,
              "fvr_module": fvr.__file__, "itk": itk.Version.GetITKVersion(),
              "itk_threads": itk.MultiThreaderBase.GetGlobalDefaultNumberOfThreads(),
              "results": []}
    log(f"# {record['uptime_start']}; {record['machine']}; fvr CLI {a.fvr} ({record['fvr_cli']}), "
        f"module {fvr.__file__}; ITK {record['itk']}, {record['itk_threads']} threads")
    ddr_python = a.diffdrr_python
    if ddr_python and not os.path.exists(ddr_python):
        log(f"# {ddr_python} not found: DiffDRR skipped")
        ddr_python = None
    for n in [int(s) for s in a.sizes.split(",")]:
        record["results"] += run_size(a, n, ddr_python, record)
    record["load_end"] = rtkb.loadavg()
    record["uptime_end"] = uptime()
    text = markdown(a, record)  # also adds the fastest rounds' figures to the record
    print(text)
    log(f"# {record['uptime_end']}")
    if a.md_out:
        with open(a.md_out, "w") as f:
            f.write(text + "\n")
    if a.json_out:
        with open(a.json_out, "w") as f:
            json.dump(record, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
