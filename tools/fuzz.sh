#!/usr/bin/env bash
# Runs the cargo-fuzz targets under fuzz/ (issue 14 item 8).
#
# usage: tools/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]
#   SECONDS_PER_TARGET  default 60
#   TARGET              default: every target (nrrd nifti metaimage dicom dicom_series fvol fvrs)
#
# Installs cargo-fuzz if missing, seeds fuzz/corpus/<target>/ from the committed fuzz/seeds/,
# the test fixtures and small files (<= 1 MiB) of ../shared/data (skipped if absent), runs each target with
# libFuzzer for the given time and prints per target the seconds run and whether a crash was
# found (crashing inputs go to fuzz/artifacts/<target>/). cargo-fuzz needs nightly flags:
# RUSTC_BOOTSTRAP=1 lets them through on the stable toolchain; --sanitizer none because ASan
# is not available there. Inputs are capped at FUZZ_MAX_LEN bytes (default 64 KiB) and an input
# taking over 30 s counts as a finding (a hang).
set -u
ROOT=$(cd "$(dirname "$0")/.." && pwd)
SECS=${1:-60}
shift || true
ALL=(nrrd nifti metaimage dicom dicom_series fvol fvrs)
if [ $# -gt 0 ]; then TARGETS=("$@"); else TARGETS=("${ALL[@]}"); fi
SHARED="$ROOT/../shared/data"
MAX_SEED=$((1024 * 1024))

if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "installing cargo-fuzz" >&2
    cargo install cargo-fuzz --locked || { echo "cargo install cargo-fuzz failed" >&2; exit 1; }
fi

# seed TARGET FILE...: copies each existing file of at most 1 MiB into the target's corpus.
seed() {
    local target=$1; shift
    local dir="$ROOT/fuzz/corpus/$target"
    mkdir -p "$dir"
    local f
    for f in "$@"; do
        [ -f "$f" ] || continue
        [ "$(stat -c %s "$f")" -le "$MAX_SEED" ] || continue
        cp -f "$f" "$dir/seed-$(basename "$f")"
    done
}

first_file() { # first regular file of a folder, if any
    local f
    for f in "$1"/*; do [ -f "$f" ] && { echo "$f"; return; }; done
}

# series_seed: the slices of ct-tiny-series as one dicom_series input (u16 LE length, bytes).
series_seed() {
    local src="$SHARED/ct-tiny-series"
    [ -d "$src" ] || return 0
    mkdir -p "$ROOT/fuzz/corpus/dicom_series"
    python3 - "$src" "$ROOT/fuzz/corpus/dicom_series/seed-ct-tiny-series" <<'PY'
import os, struct, sys
src, out = sys.argv[1], sys.argv[2]
parts = [open(os.path.join(src, n), "rb").read() for n in sorted(os.listdir(src))]
with open(out, "wb") as f:
    for p in parts[:8]:
        f.write(struct.pack("<H", min(len(p), 65535)) + p[:65535])
PY
}

for t in "${TARGETS[@]}"; do
    [ -d "$ROOT/fuzz/seeds/$t" ] && seed "$t" "$ROOT/fuzz/seeds/$t"/*
    case $t in
        nrrd) seed nrrd "$SHARED"/ctchest/*.nrrd ;;
        nifti) seed nifti "$SHARED"/nifti-small/*.nii ;;
        metaimage) seed metaimage "$SHARED"/metaimage/*.mha ;;
        dicom) seed dicom "$(first_file "$SHARED/ct-tiny-series")" ;;
        dicom_series) series_seed ;;
        fvol) seed fvol "$ROOT"/crates/fvr-volume/tests/data/*.fvol ;;
        fvrs) seed fvrs "$ROOT"/crates/fvr-store/tests/data/*.fvrs ;;
        *) echo "unknown target $t (targets: ${ALL[*]})" >&2; exit 2 ;;
    esac
done

SUMMARY=()
STATUS=0
cd "$ROOT/fuzz" || exit 1
for t in "${TARGETS[@]}"; do
    mkdir -p "artifacts/$t"
    before=$(ls "artifacts/$t" | wc -l)
    start=$(date +%s)
    RUSTC_BOOTSTRAP=1 cargo fuzz run "$t" --sanitizer none -- \
        -max_total_time="$SECS" -rss_limit_mb=2048 -timeout=30 -max_len="${FUZZ_MAX_LEN:-65536}"
    rc=$?
    took=$(( $(date +%s) - start ))
    after=$(ls "artifacts/$t" | wc -l)
    if [ "$after" -gt "$before" ]; then
        SUMMARY+=("$t: ${took}s, CRASH found (exit $rc), see fuzz/artifacts/$t/")
        STATUS=1
    elif [ "$rc" -ne 0 ]; then
        SUMMARY+=("$t: ${took}s, FAILED (exit $rc, no artifact)")
        STATUS=1
    else
        SUMMARY+=("$t: ${took}s, no crash")
    fi
done

echo
echo "fuzz summary (${SECS}s per target; time includes the build):"
for line in "${SUMMARY[@]}"; do echo "  $line"; done
exit $STATUS
