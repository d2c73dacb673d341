#!/usr/bin/env python3
"""Runs `fvr info` on every input of the fuzz corpora (fuzz/corpus/<target>/) and, for each
input `info` accepts, the commands that read it further: `fvr ingest` (scans), and X-ray and
contour renders without a cache (scans, .fvol and .fvrs); reports any command that ends by a
signal, with exit code 101 (a panic) or by the timeout: ISSUE 14's "no command exits by a
signal or with 101 on any input the fuzz corpus holds". Also reports the largest peak RSS of
`fvr info` over all inputs, and fails if it exceeds 256 MiB (ISSUE 14: "peak RSS for info on
any file stays under 256 MiB"; the corpus files are at most 64 KiB, so their decoded headers
are too).

usage: tools/fuzz_cli_check.py [FVR_BINARY] (default target/release/fvr)
"""
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FVR = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "target", "release", "fvr")
EXT = {"nrrd": "nrrd", "nifti": "nii", "metaimage": "mha", "dicom": "dcm", "fvol": "fvol",
       "fvrs": "fvrs", "dicom_series": None}
TIMEOUT = 30
RSS_LIMIT_KIB = 256 * 1024


def series_dir(data, into):
    """The dicom_series target's split (fuzz/src/lib.rs input_dir)."""
    shutil.rmtree(into, ignore_errors=True)
    os.makedirs(into)
    rest = data
    for i in range(8):
        if len(rest) < 2:
            break
        n = min(struct.unpack("<H", rest[:2])[0], len(rest) - 2)
        with open(os.path.join(into, "%02d" % i), "wb") as f:
            f.write(rest[2:2 + n])
        rest = rest[2 + n:]
    return into


def main():
    tmp = tempfile.mkdtemp(prefix="fvr-corpus-")
    bad = []
    odd = []
    total = 0
    accepted = 0
    runs = 0
    info_peak = [0, None]
    for target, ext in EXT.items():
        folder = os.path.join(ROOT, "fuzz", "corpus", target)
        if not os.path.isdir(folder):
            continue
        count = 0
        for name in sorted(os.listdir(folder)):
            try:
                with open(os.path.join(folder, name), "rb") as f:
                    data = f.read()
            except FileNotFoundError:  # a running fuzzer replaced it
                continue
            if ext is None:
                path = series_dir(data, os.path.join(tmp, "series"))
            else:
                path = os.path.join(tmp, "input." + ext)
                with open(path, "wb") as f:
                    f.write(data)
            rc, rss = run_measured(["info", path])
            if rss > info_peak[0]:
                info_peak[:] = [rss, f"{target}/{name}"]
            commands = 1
            if rc == 0:
                out = os.path.join(tmp, "out.exr")
                further = [["render", path, "-o", out, "--no-cache", "--size", "32x32"],
                           ["render", path, "-o", out, "--no-cache", "--size", "32x32",
                            "--mode", "contour", "--lmax", "2"]]
                if target not in ("fvol", "fvrs"):
                    further.append(["ingest", path, "-o", os.path.join(tmp, "out.fvol")])
                accepted += 1
                for args in further:
                    r = run(args)
                    commands += 1
                    if r not in (0, 1) and not failed(r):
                        odd.append((target, name, args[0], r))
                    if failed(r):
                        bad.append((target, name, " ".join(args[:1] + args[3:]), r))
            if failed(rc):
                bad.append((target, name, "info", rc))
            count += 1
            runs += commands
        total += count
        print(f"{target}: {count} inputs")
    shutil.rmtree(tmp, ignore_errors=True)
    print(f"{total} inputs ({accepted} accepted by info and read further), {runs} commands: "
          f"{len(bad)} ended by a signal, a panic or the {TIMEOUT} s timeout")
    for b in bad:
        print("  %s/%s: %s: %s" % b)
    for o in odd:
        print("  (exit code other than 0 or 1) %s/%s: %s: %s" % o)
    print(f"largest peak RSS of fvr info: {info_peak[0] / 1024:.1f} MiB ({info_peak[1]}); "
          f"limit {RSS_LIMIT_KIB // 1024} MiB")
    return 1 if bad or info_peak[0] > RSS_LIMIT_KIB else 0


def run_measured(args):
    """(exit code or "timeout", peak RSS in KiB) of one fvr command (wait4's rusage)."""
    p = subprocess.Popen([FVR] + args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + TIMEOUT
    while True:
        pid, status, usage = os.wait4(p.pid, os.WNOHANG)
        if pid == p.pid:
            p.returncode = os.waitstatus_to_exitcode(status)
            return p.returncode, usage.ru_maxrss
        if time.monotonic() > deadline:
            p.kill()
            _, _, usage = os.wait4(p.pid, 0)
            p.returncode = -9
            return "timeout", usage.ru_maxrss
        time.sleep(0.002)


def run(args):
    try:
        return subprocess.run([FVR] + args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              timeout=TIMEOUT).returncode
    except subprocess.TimeoutExpired:
        return "timeout"


def failed(rc):
    return rc == "timeout" or rc == 101 or rc < 0


if __name__ == "__main__":
    sys.exit(main())
