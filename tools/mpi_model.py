#!/usr/bin/env python3
"""The cluster model of `mpirun -n R fvr prepare` (BENCHMARKS.md, "MPI").

From the per-core rates measured on this machine (fvr's own per-rank timings of a
distributed prepare, one thread per rank) and stated network, filesystem and node figures,
predicts the time of the slab-decomposed prepare of an N^3 volume, its split into compute,
all-to-all and I/O, and each rank's memory, for one rank per node.

    python3 tools/mpi_model.py [--compute-core-s S] [--net GBPS] [--fs GBPS] ...

Every default is written out in BENCHMARKS.md; change them to model another cluster.
"""

import argparse
import math


def fast_size(n):
    """The smallest 2^a 3^b 5^c >= n (fvr's padded FFT size)."""
    best = None
    p2 = 1
    while p2 < 2 * n:
        p3 = p2
        while p3 < 2 * n:
            p5 = p3
            while p5 < 2 * n:
                if p5 >= n and (best is None or p5 < best):
                    best = p5
                p5 *= 5
            p3 *= 3
        p2 *= 2
    return best


def model(n, bands, nodes, a):
    """Seconds (compute, all-to-all, I/O, serial) and bytes per rank of one prepare."""
    pad = 2.0
    n0 = fast_size(math.ceil(pad * n))
    hx = n0 // 2 + 1
    halo = 4  # es:7
    row_len = hx + 2 * halo
    m = 2 * halo  # mirrored columns (at most)
    # Compute: measured core-seconds per band per padded grid point at the measured size,
    # scaled by N^3 log N (the FFTs dominate), spread over the node's cores.
    points = n0 ** 3
    ref = fast_size(2 * a.measured_n) ** 3
    per_band = a.compute_core_s * points / ref * math.log2(n0) / math.log2(fast_size(2 * a.measured_n))
    compute = bands * per_band / (nodes * a.cores * a.efficiency)
    # All-to-all: per band, Nz x n1 x (hx + m) complex f32 travel; a node sends and receives
    # (R-1)/R^2 of it, at its injection bandwidth (full-bisection fat tree assumed).
    exchange_bytes = bands * n * n0 * (hx + m) * 8
    a2a = exchange_bytes * (nodes - 1) / nodes ** 2 / (a.net * 1e9)
    a2a += bands * nodes * a.latency_us * 1e-6  # R messages per node per band
    # I/O: the store written once (f32, uncompressed), the input read twice (each rank's
    # share of the .fvol checksum, then its planes), at the smaller of the nodes' client
    # bandwidth and the filesystem's aggregate.
    store = bands * n0 * n0 * row_len * 8
    io_bw = min(nodes * a.client, a.fs) * 1e9
    io = (store + 2 * 4 * n ** 3) / io_bw
    # Serial: rank 0's index, manifest and footer (B x 24 bytes) and the rename: negligible.
    bricks = (n0 // 8) * (n0 // 8)
    serial = (24 * bricks) / (a.client * 1e9)
    # Memory per rank: its slab's transformed planes + its rows' pencils + one band's
    # exchange buffers (fvr's DistPlan estimate, less the small terms).
    slab = bands * (n / nodes) * n0 * (hx + m) * 8 + bands * n * n * (n / nodes) * 4
    pencils = bands * (n0 / nodes) * n0 * (hx + m) * 8
    memory = slab + pencils + 2 * n * n0 * (hx + m) * 8 / nodes
    return compute, a2a, io, serial, memory, exchange_bytes, store


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--measured-n", type=int, default=128, help="edge of the measured volume")
    p.add_argument("--compute-core-s", type=float, required=True,
                   help="measured compute seconds per band on one core at --measured-n")
    p.add_argument("--cores", type=int, default=64, help="cores per node")
    p.add_argument("--efficiency", type=float, default=0.6, help="parallel efficiency of a node's threads")
    p.add_argument("--net", type=float, default=10.0, help="all-to-all bandwidth per node, GB/s")
    p.add_argument("--latency-us", type=float, default=5.0, help="per-message latency, microseconds")
    p.add_argument("--client", type=float, default=5.0, help="filesystem bandwidth per node, GB/s")
    p.add_argument("--fs", type=float, default=100.0, help="filesystem aggregate bandwidth, GB/s")
    p.add_argument("--node-memory", type=float, default=512.0, help="memory per node, GiB")
    p.add_argument("--bands", type=int, default=16, help="bands (L = 4 contours + X-ray: 16)")
    a = p.parse_args()
    print(f"| N | nodes | compute s | all-to-all s | I/O s | serial s | total s | memory/rank GiB | fits {a.node_memory:.0f} GiB |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n in (1024, 2048):
        for nodes in (8, 32, 128):
            c, x, io, ser, mem, xb, store = model(n, a.bands, nodes, a)
            total = c + x + io + ser
            fits = "yes" if mem / 2 ** 30 <= a.node_memory else "no"
            print(f"| {n} | {nodes} | {c:.1f} | {x:.1f} | {io:.1f} | {ser:.1f} | {total:.1f} | {mem / 2**30:.0f} | {fits} |")
        _, _, _, _, _, xb, store = model(n, a.bands, 8, a)
        print(f"|   {n}: all-to-all {xb / 1e9:.0f} GB in all ({xb / a.bands / n**3:.1f}·N³ bytes per band), store {store / 1e9:.0f} GB | | | | | | | | |")


if __name__ == "__main__":
    main()
