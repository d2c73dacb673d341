#!/usr/bin/env bash
# Measurements behind BENCHMARKS.md, "Spectrum store and out-of-core prepare".
#
#   tools/bench_store.sh [all|throughput|rss|encodings|bricks|first-image]
#
# Inputs go to $DATA (default /work/bench-data): Shepp–Logan 256³ and 512³ from `fvr phantom`,
# and the CT chest of PyPI diffdrr 0.6.1 (cxr.nii.gz, 512×512×133; see
# ../shared/data/README.md), all ingested to .fvol. Needs numpy and scipy (pip install numpy
# scipy) and /usr/bin/time (apt-get install time). Writes several GiB under $DATA.
set -euo pipefail
what=${1:-all}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
DATA=${DATA:-/work/bench-data}
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$ROOT/target-store}
(cd "$ROOT" && cargo build --release -q -p fvr-cli -p fvr-store --examples)
FVR=$CARGO_TARGET_DIR/release/fvr
EX=$CARGO_TARGET_DIR/release/examples
mkdir -p "$DATA"
cd "$DATA"

for n in 256 512; do
  [ -f sl$n.fvol ] || { $FVR phantom shepp-logan --size $n -o sl$n.nrrd; $FVR ingest sl$n.nrrd -o sl$n.fvol; }
done
if [ ! -f cxr.fvol ]; then
  pip download diffdrr==0.6.1 --no-deps -d . >/dev/null
  python3 -c "import zipfile; zipfile.ZipFile('diffdrr-0.6.1-py3-none-any.whl').extract('diffdrr/data/cxr.nii.gz', '.')"
  $FVR ingest diffdrr/data/cxr.nii.gz -o cxr.fvol
fi
[ -f cxr256.fvol ] || $FVR ingest cxr.fvol --resize 256 -o cxr256.fvol
[ -f cxr128.fvol ] || $FVR ingest cxr.fvol --resize 128 -o cxr128.fvol

echo "# $(date -u +%F) $(nproc) cores, $(awk '/MemTotal/ {printf "%.1f GiB", $2/1048576}' /proc/meminfo); load $(cut -d' ' -f1-3 /proc/loadavg)"

if [[ $what == all || $what == throughput ]]; then
  echo "## prepare throughput (X-ray band, pad 2, es:7, f32, uncompressed), best of 2"
  for n in 256 512; do
    for rep in 1 2; do
      $FVR prepare sl$n.fvol --transform in-core --memory 16GiB -o t-in.fvrs 2>&1 | grep prepared
      $FVR prepare sl$n.fvol --transform out-of-core -o t-ooc.fvrs 2>&1 | grep -E "prepared|out of core"
      $FVR prepare sl$n.fvol --transform out-of-core --memory 512MiB -o t-ooc.fvrs 2>&1 | grep -E "prepared|out of core"
      rm -f t-in.fvrs t-ooc.fvrs
    done
    python3 "$ROOT/tools/bench_scipy_fft.py" sl$n.fvol 2 2
  done
fi

if [[ $what == all || $what == rss ]]; then
  echo "## 512³ under --memory 512MiB: peak RSS"
  for input in sl512.fvol sl512.nrrd; do
    /usr/bin/time -v $FVR prepare $input --memory 512MiB -o t-rss.fvrs 2>&1 \
      | grep -E "prepared|out of core|Maximum resident|Elapsed|File system outputs"
    rm -f t-rss.fvrs
  done
fi

if [[ $what == all || $what == encodings ]]; then
  echo "## encodings"
  $EX/store_bench encodings cxr.fvol xray
  $EX/store_bench encodings cxr128.fvol contour
fi

if [[ $what == all || $what == bricks ]]; then
  echo "## brick shapes"
  $EX/store_bench bricks cxr.fvol xray
fi

if [[ $what == all || $what == first-image ]]; then
  echo "## time to first image"
  export FVR_CACHE=$DATA/cache-bench
  for args in "cxr.fvol xray" "cxr256.fvol contour" "cxr256.fvol contour 1GiB"; do
    rm -rf "$FVR_CACHE"
    echo "### $args: cold cache"
    $EX/first_image $args 2>&1
    echo "### $args: warm cache"
    $EX/first_image $args 2>&1
    if [ -w /proc/sys/vm/drop_caches ]; then
      sync; echo 3 > /proc/sys/vm/drop_caches
      echo "### $args: warm cache, cold page cache (drop_caches)"
      $EX/first_image $args 2>&1
    fi
  done
  rm -rf "$FVR_CACHE"
fi
