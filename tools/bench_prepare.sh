#!/usr/bin/env bash
# ISSUE 13's "in-core prepare of 256³ (pad 2, X-ray) ≤ 1.5× rustfft's 3D real FFT of the same
# padded volume in the same run", as BENCHMARKS.md measures it.
#
#   tools/bench_prepare.sh [ROUNDS] [FVR ...]
#
# Builds the release binaries it needs (fvr unless given, the rustfft_3d yardstick unless
# $YARDSTICK names one), writes the volume once (`fvr phantom gaussians --size 256 --seed 4`,
# the size $BENCH_SIZE if set, ingested to g<size>.fvol in $BENCH_DIR, default
# /tmp/fvr-bench-prepare), then for each round runs the yardstick (`rustfft_3d 512 1`: the
# 512³ padded volume, buffers touched before its clock starts) and
# `fvr prepare g<size>.fvol --transform in-core --memory 16GiB` with each FVR binary in turn
# (the order reversed every other round), printing one line per run: seconds, the prepare's
# own split (transform, bricks, fsync), the ratio to the round's yardstick, and the state the
# run started in (MemFree, and whether the guest hands freed pages back to its host:
# page_reporting on the kernel command line), since on such a VM a prepare's first touch of
# fresh memory varies 2–3× with the same work.
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${1:-5}
shift || true
DIR=${BENCH_DIR:-/tmp/fvr-bench-prepare}
SIZE=${BENCH_SIZE:-256}
mkdir -p "$DIR"
YARD=${YARDSTICK:-}
if [ -z "$YARD" ]; then
    cargo build --release -q -p fvr-spectrum --example rustfft_3d
    YARD=target/release/examples/rustfft_3d
fi
if [ $# -eq 0 ]; then
    cargo build --release -q -p fvr-cli
    set -- target/release/fvr
fi
FVR=("$@")
VOL="$DIR/g$SIZE.fvol"
if [ ! -s "$VOL" ]; then
    "${FVR[0]}" phantom gaussians --size "$SIZE" --seed 4 -o "$DIR/g$SIZE.nrrd" >/dev/null
    "${FVR[0]}" ingest "$DIR/g$SIZE.nrrd" -o "$VOL" >/dev/null
fi
reporting=$(grep -o 'page_reporting[^ ]*' /proc/cmdline || echo "no page_reporting")
echo "# $(date -u '+%Y-%m-%d %H:%M:%S UTC'), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg), $reporting"
echo "| round | run | seconds | transform / bricks / fsync | × FFT | MemFree before |"
echo "|---|---|---|---|---|---|"
for round in $(seq 1 "$ROUNDS"); do
    free=$(awk '/MemFree/ {printf "%.1f GiB", $2 / 1048576}' /proc/meminfo)
    fft=$("$YARD" $((2 * SIZE)) 1 | awk '/median/ {print $2}')
    [ -n "$fft" ] || { echo "bench_prepare: no median from $YARD" >&2; exit 1; }
    echo "| $round | rustfft_3d $((2 * SIZE)) | $fft | | 1.0 | $free |"
    order=("${FVR[@]}")
    if [ $((round % 2)) -eq 0 ]; then
        order=()
        for ((i = ${#FVR[@]} - 1; i >= 0; i--)); do order+=("${FVR[$i]}"); done
    fi
    for bin in "${order[@]}"; do
        free=$(awk '/MemFree/ {printf "%.1f GiB", $2 / 1048576}' /proc/meminfo)
        rm -f "$DIR/t.fvrs"
        log=$("$bin" prepare "$VOL" --transform in-core --memory 16GiB \
            -o "$DIR/t.fvrs" 2>&1 >/dev/null)
        line=$(grep -m1 'fvr: prepared' <<<"$log") || { echo "$log" >&2; exit 1; }
        total=$(sed -E 's/.*: ([0-9.]+) s, .*/\1/' <<<"$line")
        split=$(sed -E 's/.*transform ([0-9.]+) s, bricks ([0-9.]+) s, fsync ([0-9.]+) s.*/\1 \/ \2 \/ \3/' <<<"$line")
        ratio=$(awk -v a="$total" -v b="$fft" 'BEGIN {printf "%.2f", a / b}')
        echo "| $round | $bin | $total | $split | $ratio | $free |"
    done
done
rm -f "$DIR/t.fvrs"
