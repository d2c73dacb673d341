#!/usr/bin/env python3
"""Runs `fvr info` on every input of the fuzz corpora (fuzz/corpus/<target>/) and reports any
that ends by a signal, with exit code 101 (a panic) or by the timeout: ISSUE 14's "no command
exits by a signal or with 101 on any input the fuzz corpus holds".

usage: tools/fuzz_cli_check.py [FVR_BINARY] (default target/release/fvr)
"""
import os
import shutil
import struct
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FVR = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "target", "release", "fvr")
EXT = {"nrrd": "nrrd", "nifti": "nii", "metaimage": "mha", "dicom": "dcm", "fvol": "fvol",
       "fvrs": "fvrs", "dicom_series": None}
TIMEOUT = 30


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
    total = 0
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
            try:
                rc = subprocess.run([FVR, "info", path], stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL, timeout=TIMEOUT).returncode
            except subprocess.TimeoutExpired:
                rc = "timeout"
            if rc == "timeout" or rc == 101 or rc < 0:
                bad.append((target, name, rc))
            count += 1
        total += count
        print(f"{target}: {count} inputs")
    shutil.rmtree(tmp, ignore_errors=True)
    print(f"{total} inputs, {len(bad)} ended by a signal, a panic or the {TIMEOUT} s timeout")
    for b in bad:
        print("  %s/%s: %s" % b)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
