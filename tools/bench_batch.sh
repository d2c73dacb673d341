#!/usr/bin/env bash
# A turntable from a mapped spectrum store through a brick cache smaller than the store:
# batches in one pass over the store (the default) against one view at a time
# (--batch-memory 0), and the store loaded into memory as the reference. Alternates the three
# for ROUNDS rounds and prints wall time, per-view slice time and brick decodes.
#
# With COLD=1 the page cache is dropped before every run (needs root), so the store is read
# from disk: the case of a store larger than the page cache. MODE=contour (default xray)
# prepares and renders contours (L = 4: 15 bands) instead; QUALITY=Q prepares the store with
# --quality Q (default: the default kernel and pad).
#
# Usage: [COLD=1] [MODE=xray|contour] [QUALITY=Q] bash tools/bench_batch.sh [N=256] [VIEWS=32] [CACHE=128MiB] [ROUNDS=3]
set -euo pipefail
N=${1:-256}; VIEWS=${2:-32}; CACHE=${3:-128MiB}; ROUNDS=${4:-3}
MODE=${MODE:-xray}
FVR=${FVR:-target-bench/release/fvr}
TMP=${TMPDIR:-/tmp}/fvr-bench-batch
mkdir -p "$TMP"
QARGS=(); [ -n "${QUALITY:-}" ] && QARGS=(--quality "$QUALITY")
VOL=$TMP/sl$N.nrrd; STORE=$TMP/sl$N-$MODE${QUALITY:+-$QUALITY}.fvrs
[ -f "$VOL" ] || "$FVR" phantom shepp-logan --size "$N" -o "$VOL"
[ -f "$STORE" ] || "$FVR" prepare "$VOL" --modes "$MODE" ${QARGS[@]+"${QARGS[@]}"} -o "$STORE" -q
echo "store: $MODE, cold page cache: ${COLD:-0}, $(du -h "$STORE" | cut -f1), $VIEWS views, brick cache $CACHE, $(nproc) threads, load $(cut -d' ' -f1-3 /proc/loadavg)"
run() { # label, extra args...
  local label=$1; shift
  local t0 t1 log
  rm -f "$TMP"/out.*exr # earlier runs' frames (another view count is refused as a sequence)
  if [ "${COLD:-0}" = 1 ]; then sync; echo 3 > /proc/sys/vm/drop_caches; fi
  t0=$(date +%s.%N)
  log=$("$FVR" render "$STORE" -o "$TMP/out.exr" --mode "$MODE" --turntable "$VIEWS" \
        --elevation 20 --exr-compression none "$@" 2>&1)
  t1=$(date +%s.%N)
  local slice decodes
  slice=$(grep -o '[0-9.]* ms slice' <<<"$log" | head -1)
  decodes=$(grep -o '[0-9]* decodes of [0-9]* bricks' <<<"$log" || echo "in memory")
  printf '%-28s wall %6.2f s  %-16s %s\n' "$label" "$(echo "$t1 - $t0" | bc)" "$slice" "$decodes"
}
for r in $(seq 1 "$ROUNDS"); do
  echo "round $r"
  run "batched (one pass/batch)" --memory "$CACHE"
  run "one view at a time" --memory "$CACHE" --batch-memory 0
  run "store in memory" --memory 4GiB
done
echo "load at the end $(cut -d' ' -f1-3 /proc/loadavg); $(date -u '+%Y-%m-%d %H:%M UTC')"
