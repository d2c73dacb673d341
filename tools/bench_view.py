#!/usr/bin/env python3
"""The viewer's benchmark (BENCHMARKS.md, "Interactive viewer"): a replayed drag of SECONDS
on a volume under Xvfb, in one mode; prints the draft frames per second logged during the
drag, their render times and pixel scales, and the time from the last input to the still
(exact) frame after it, per run, with the load average.

    python3 tools/bench_view.py --fvr target/release/fvr [--input V.nrrd] [--mode contour]
        [--seconds 5] [--runs 3] [--rate 120] [--view-args '--draft-budget-ms 1000']

Without --input, the 128³ Shepp–Logan phantom (`fvr phantom shepp-logan --size 128`) is
written to a temporary folder. The store cache is a temporary folder too, prepared once by the
first run (its frames are not counted before the replay's `ready`); both are removed at the end.
"""

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time


def field(line, key):
    for w in line.split():
        if w.startswith(key + "="):
            return w[len(key) + 1:]
    return None


def start_xvfb():
    for num in range(140, 200):
        if os.path.exists(f"/tmp/.X{num}-lock"):
            continue
        p = subprocess.Popen(["Xvfb", f":{num}", "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(100):
            if os.path.exists(f"/tmp/.X11-unix/X{num}"):
                return p, f":{num}"
            if p.poll() is not None:
                break
            time.sleep(0.05)
        p.kill()
    sys.exit("Xvfb did not start")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fvr", default="target/release/fvr")
    ap.add_argument("--input")
    ap.add_argument("--mode", default="contour")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--rate", type=float, default=120.0, help="pointer moves per second")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--view-args", default="", help="more fvr view flags, e.g. '--draft-budget-ms 1000'")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="fvr-bench-view-")
    env = dict(os.environ, FVR_CACHE=os.path.join(tmp, "cache"))
    inp = a.input
    if not inp:
        inp = os.path.join(tmp, "sl128.nrrd")
        subprocess.run([a.fvr, "phantom", "shepp-logan", "--size", "128", "-o", inp], check=True,
                       env=env, stderr=subprocess.DEVNULL)
    ms = a.seconds * 1e3
    n = int(a.seconds * a.rate)
    lines = ["ready", "0 press 40 111"]
    for i in range(1, n + 1):
        f = i / n
        # Across and back: a turn of about 250° about up, with some tilt.
        x = 40 + 140 * (f * 2 if f < 0.5 else 2 - f * 2)
        lines.append(f"{f * ms:.2f} move {x:.2f} {111 + 40 * f:.2f}")
    lines += [f"{ms:.2f} release", f"{ms + 1000:.2f} close"]
    replay = os.path.join(tmp, "drag.txt")
    with open(replay, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    xvfb, display = start_xvfb()
    try:
        for run in range(a.runs):
            load = open("/proc/loadavg").read().split()[:3]
            out = subprocess.run([a.fvr, "view", inp, "--mode", a.mode, "--log", "--replay", replay]
                                 + a.view_args.split(),
                                 env=dict(env, DISPLAY=display), capture_output=True, text=True,
                                 check=True)
            frames = [l for l in out.stdout.splitlines() if l.startswith("frame=")]
            first = float(field(frames[0], "t_ms"))  # the replay's clock starts here
            drag = [l for l in frames if field(l, "tier") == "draft"
                    and first <= float(field(l, "t_ms")) <= first + ms]
            draft_ms = [float(field(l, "render_ms")) for l in drag]
            scales = {}
            for l in drag:
                scales[field(l, "scale")] = scales.get(field(l, "scale"), 0) + 1
            still = [l for l in frames if field(l, "tier") == "still"
                     and float(field(l, "t_ms")) > first + ms]
            latency = float(field(still[-1], "since_input_ms")) if still else float("nan")
            dropped = [l for l in out.stderr.splitlines() if "dropped" in l]
            print(f"run {run + 1}: load {' '.join(load)}; {len(drag)} draft frames in {a.seconds:g} s "
                  f"= {len(drag) / a.seconds:.1f} fps; draft render ms median "
                  f"{statistics.median(draft_ms):.2f} (min {min(draft_ms):.2f}, max "
                  f"{max(draft_ms):.2f}); scales {scales}; still frame "
                  f"{field(still[-1], 'quality') if still else '-'} {latency:.1f} ms after the last "
                  f"input (render {field(still[-1], 'render_ms') if still else '-'} ms); "
                  f"{dropped[-1].removeprefix('fvr: ') if dropped else ''}")
    finally:
        xvfb.kill()
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
