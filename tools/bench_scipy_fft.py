#!/usr/bin/env python3
"""The yardstick for `fvr prepare` throughput: scipy.fft.rfftn(workers=2) of the same volume,
zero-padded to the same FFT size (pad 2 -> the next 2^a 3^b 5^c >= 2N per axis, as fvr's
PaddedLayout), float32 in, complex64 out.

Usage: tools/bench_scipy_fft.py VOLUME.fvol [PAD] [REPEATS]

Prints one line per measurement: seconds (best of REPEATS) and input voxels per second
(N^3 / seconds, the unit fvr prepare reports). Only the 3D FFT is timed: no deapodization,
no halo packing, no encoding, no writing.
"""
import math
import struct
import sys
import time

import numpy as np
import scipy
import scipy.fft


def fast_size(n):
    n = max(n, 1)
    while True:
        m = n
        for p in (2, 3, 5):
            while m % p == 0:
                m //= p
        if m == 1:
            return n
        n += 1


def read_fvol(path):
    with open(path, "rb") as f:
        head = f.read(64)
    assert head[:8] == b"\x89FVOL\r\n\x1a", "not a .fvol file"
    header_size = struct.unpack_from("<I", head, 12)[0]
    dims = struct.unpack_from("<3Q", head, 16)
    n = dims[0] * dims[1] * dims[2]
    data = np.memmap(path, dtype="<f4", mode="r", offset=header_size, shape=(n,))
    return dims, np.asarray(data).reshape(dims[2], dims[1], dims[0])


def main():
    path = sys.argv[1]
    pad = float(sys.argv[2]) if len(sys.argv) > 2 else 2.0
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    dims, vol = read_fvol(path)
    padded = [fast_size(max(2, math.ceil(d * pad))) for d in dims]
    x = np.zeros((padded[2], padded[1], padded[0]), dtype=np.float32)
    x[: dims[2], : dims[1], : dims[0]] = vol
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        y = scipy.fft.rfftn(x, workers=2)
        best = min(best, time.perf_counter() - t)
        del y
    voxels = dims[0] * dims[1] * dims[2]
    print(
        f"scipy {scipy.__version__} rfftn(workers=2) {dims[0]}x{dims[1]}x{dims[2]} padded "
        f"{padded[0]}x{padded[1]}x{padded[2]} float32: {best:.3f} s, "
        f"{voxels / best / 1e6:.1f} Mvoxel/s (best of {repeats})"
    )


if __name__ == "__main__":
    main()
