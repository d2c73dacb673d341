#!/usr/bin/env bash
# Times `fvr prepare` single-process (1 and 2 threads) and under `mpirun -n R` (R = 1, 2, 4;
# one rayon thread per rank; R = 4 oversubscribes a 2-core machine) — BENCHMARKS.md, "MPI".
# usage: tools/mpi_bench.sh INPUT.fvol PREPARE-FLAGS…   (e.g. --modes xray,contour --lmax 4)
# Needs the MPI build (cargo build --release --features mpi). Writes s.fvrs/d.fvrs in the
# current directory and removes them.
set -euo pipefail
F=${FVR:-$(dirname "$0")/../target/release/fvr}
IN=$1
shift
echo "load $(cut -d' ' -f1-3 /proc/loadavg)"
for T in 1 2; do
    /usr/bin/time -f "single threads=$T wall %e s user %U s sys %S s maxrss %M KB" \
        env RAYON_NUM_THREADS=$T "$F" prepare "$IN" "$@" -o s.fvrs 2>&1 | grep -E "prepared|wall"
    rm -f s.fvrs
done
for R in 1 2 4; do
    /usr/bin/time -f "mpirun R=$R wall %e s user %U s sys %S s maxrss(largest rank) %M KB" \
        env RAYON_NUM_THREADS=1 mpirun --oversubscribe --allow-run-as-root -n $R "$F" prepare "$IN" "$@" -o d.fvrs 2>&1 |
        grep -E "prepared|rank [0-9]+:|slowest|wall"
    rm -f d.fvrs
done
