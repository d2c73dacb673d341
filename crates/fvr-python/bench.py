"""render_views per view from Python against `fvr bench` (BENCHMARKS.md, "Python binding").

python3 crates/fvr-python/bench.py --fvr target/release/fvr --size 256 --views 64 --runs 5
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import fvr


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fvr", default="target/release/fvr")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--views", type=int, default=64)
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="fvr-pybench-"))
    vol = tmp / "g.nrrd"
    subprocess.run([a.fvr, "phantom", "gaussians", "--size", str(a.size), "-o", str(vol)],
                   check=True, capture_output=True)
    # The CLI: the same phantom (seed 1, spacing 1), in memory, turntable about +z at 20°.
    cli = []
    for _ in range(a.runs):
        r = subprocess.run([a.fvr, "bench", "--phantom", "gaussians", "--phantom-size",
                            str(a.size), "--views", str(a.views), "--json"],
                           check=True, capture_output=True, text=True)
        cli.append(json.loads(r.stdout.strip().splitlines()[-1])["ms_per_view"])
    # Python: the same views, the wall time of render_views (GIL released, frames copied
    # into one (N, H, W) array), after one warm-up view as the CLI's.
    t = time.perf_counter()
    spectra = fvr.prepare(fvr.open(vol), cache=False)
    prepare_s = time.perf_counter() - t
    views = fvr.turntable(a.views, elevation=20.0)
    spectra.render(views[0])
    py = []
    for _ in range(a.runs):
        t = time.perf_counter()
        stack = spectra.render_views(views)
        py.append((time.perf_counter() - t) * 1e3 / a.views)
    out = {
        "size": a.size, "views": a.views, "image": list(stack.shape[1:]),
        "cli_ms_per_view": cli, "python_ms_per_view": py,
        "cli_median": statistics.median(cli), "python_median": statistics.median(py),
        "ratio": statistics.median(py) / statistics.median(cli), "python_prepare_s": prepare_s,
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
