#!/usr/bin/env bash
# The project's test command (README: "Run the tests"; .ci/run calls exactly this).
# Installs what the tests need, then: formatting, lints, and the whole test suite.
#
# It runs in numbered stages, each announced with the seconds elapsed. A failing stage N ends
# the script with exit status 30 + N and a line naming it, so that a CI summary that shows
# only the status and the time still says where it failed: 31 set-up, 32 formatting,
# 33 clippy, 34 API docs, 35 the tests, 36 the doc tests, 37 the Python module's build,
# 38 its pytest suite, 39 the core crates in debug, 40 MPI, 41 the accuracy harness,
# 42 the aarch64 NEON tests.
set -Eeuo pipefail
cd "$(dirname "$0")/.."
STAGE=0 STAGE_NAME="start"
stage() {
    STAGE=$1 STAGE_NAME=$2
    echo "== tools/test.sh stage $STAGE: $STAGE_NAME ($SECONDS s)" >&2
}
trap 'status=$?; echo "tools/test.sh: stage $STAGE ($STAGE_NAME) failed with exit status $status after $SECONDS s" >&2; exit $((30 + STAGE))' ERR
stage 1 "set-up (Python venv, system packages)"

# The independent EXR reader (PyPI OpenEXR) that the end-to-end tests compare against, zstd
# for the independent spectrum-store reader (PyPI zstandard), and the NUFFT (PyPI finufft)
# behind the accuracy harness's exact images — in a virtual environment of the tests' own
# (a stock Debian refuses pip into the system Python), first on PATH so that every `python3`
# the tests and tools run is it. As root without the venv module, apt installs it.
VENV=${FVR_TEST_VENV:-target/test-venv}
PY_PACKAGES=("OpenEXR>=3.3" numpy finufft zstandard)
if ! "$VENV/bin/python3" -c "import OpenEXR, numpy, finufft, zstandard" 2>/dev/null; then
    rm -rf "$VENV"
    if ! python3 -m venv "$VENV" 2>/dev/null; then
        rm -rf "$VENV"
        if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
            echo "installing python3-venv (apt)" >&2
            apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv
        fi
        python3 -m venv "$VENV"
    fi
    "$VENV/bin/python3" -m pip install --quiet --disable-pip-version-check "${PY_PACKAGES[@]}"
fi
export PATH="$PWD/$VENV/bin:$PATH"
export FVR_REQUIRE_OPENEXR=1

# The Python module (crates/fvr-python) builds against the venv's interpreter. The variables
# maturin sets for its build are set for every cargo command here too, so that the PyO3
# crates compiled by clippy and the tests are the ones maturin reuses (a different value
# would rebuild them).
export PYO3_PYTHON="$PWD/$VENV/bin/python" PYTHON_SYS_EXECUTABLE="$PWD/$VENV/bin/python"
export PYO3_BUILD_EXTENSION_MODULE=1
PYO3_ENVIRONMENT_SIGNATURE=$("$PYO3_PYTHON" -c 'import sys, struct; v = sys.version_info; print("%s-%d.%d-%dbit" % (sys.implementation.name, v[0], v[1], struct.calcsize("P") * 8))')
export PYO3_ENVIRONMENT_SIGNATURE
if ! "$VENV/bin/python3" -c "import maturin, pytest" 2>/dev/null; then
    "$VENV/bin/python3" -m pip install --quiet --disable-pip-version-check "maturin>=1.7,<2" pytest
fi

# OpenImageIO's oiiotool, what compositing pipelines script, reads the layered EXRs in
# tests/e2e_output.rs: installed by apt as root (CI), required wherever it is present.
if ! command -v oiiotool >/dev/null && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing openimageio-tools (apt)" >&2
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq openimageio-tools
fi
if command -v oiiotool >/dev/null; then
    export FVR_REQUIRE_OIIO=1
else
    echo "oiiotool not installed (not root): the OpenImageIO checks are skipped" >&2
fi

# Xvfb, the X server without a screen that tests/e2e_view.rs runs `fvr view` under: installed
# by apt as root (CI), required wherever it is present; elsewhere those tests skip, saying so.
# xdotool drives the window's own pointer and keys there.
if ! { command -v Xvfb && command -v xdotool; } >/dev/null && [ "$(id -u)" = 0 ] \
    && command -v apt-get >/dev/null; then
    echo "installing xvfb and xdotool (apt)" >&2
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq xvfb xdotool
fi
if command -v xdotool >/dev/null; then
    export FVR_REQUIRE_XDOTOOL=1
fi
if command -v Xvfb >/dev/null; then
    export FVR_REQUIRE_XVFB=1
else
    echo "Xvfb not installed (not root): the viewer's window tests are skipped" >&2
fi

stage 2 "formatting"
cargo fmt --all --check
stage 3 "clippy"
cargo clippy --workspace --all-targets --release -- -D warnings
stage 4 "API docs"
# The API docs build without warnings (broken or private intra-doc links).
# With --release it reuses the dependencies clippy just checked and the build scripts and
# proc macros it compiled (the release profile's): 7 s after clippy on a fresh clone, against
# 151 s for the dev profile's own (2026-12-25, BENCHMARKS.md "Build and CI time").
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --release
# The libraries, binaries and tests, then the doc tests; not the examples (benchmarks run by
# hand, see BENCHMARKS.md), which clippy above has already checked: each links a copy of
# the projector and building them took ~4 of CI's minutes.
stage 5 "tests"
cargo test --workspace --release --lib --bins --tests
stage 6 "doc tests"
cargo test --workspace --release --doc
# The Python module: a wheel built by maturin into this workspace's target dir with the
# release profile (the library crates compiled above are reused), installed into the test
# venv, and its pytest suite (against the CLI built above, bit for bit).
stage 7 "Python module build"
rm -rf target/wheels/fvr-python
(cd crates/fvr-python && maturin build --release --quiet -i "$PYO3_PYTHON" --out ../../target/wheels/fvr-python)
"$VENV/bin/python3" -m pip install --quiet --disable-pip-version-check --force-reinstall --no-deps target/wheels/fvr-python/fvr-*.whl
stage 8 "Python tests"
FVR_BIN="$PWD/target/release/fvr" "$VENV/bin/python3" -m pytest -q -p no:cacheprovider crates/fvr-python/tests
stage 9 "core crates in debug"
# The small core crates once more without --release, so debug_assert! and overflow checks run.
cargo test -p fvr-core -p fvr-geometry
stage 10 "MPI"
# MPI (README: "Past one machine: MPI"): Open MPI, and libclang for the bindings' build,
# installed by apt as root (CI); where they are present the MPI build of fvr
# (`--features mpi`, into target/release/fvr) is linted and tests/e2e_mpi.rs runs
# `mpirun --oversubscribe --allow-run-as-root -n 2` on it; elsewhere those tests skip.
if ! command -v mpirun >/dev/null && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing libopenmpi-dev openmpi-bin libclang-dev (apt)" >&2
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libopenmpi-dev openmpi-bin libclang-dev
fi
if command -v mpirun >/dev/null && command -v mpicc >/dev/null; then
    cargo clippy -p fvr-cli -p fvr-mpi --all-targets --release --features fvr-cli/mpi,fvr-mpi/mpi -- -D warnings
    FVR_REQUIRE_MPI=1 cargo test --release -p fvr-cli --features mpi --test e2e_mpi
else
    echo "mpirun or the MPI headers not installed (not root): the MPI build and tests are skipped" >&2
fi
stage 11 "accuracy harness"
# The speed/accuracy harness, quick: every named setting within its bound on phantoms, white
# noise and real scans, against exact images computed without fvr's code (tools/accuracy.py).
python3 tools/accuracy.py --quick --fvr target/release/fvr
stage 12 "aarch64 NEON tests"
# aarch64: the renderer's NEON sums (crates/fvr-render/src/lanes.rs, `Neon`) linted, and its
# tests cross-compiled and run under qemu's user-mode emulator, so that the NEON paths are
# checked against the portable ones on every run. The Rust target comes from rustup, the
# cross linker and qemu from apt (as root); where they cannot be installed the check is
# skipped, saying so.
AARCH64=aarch64-unknown-linux-gnu
# (grep reads the whole list: with -q it could close the pipe early, and pipefail then fail it.)
has_aarch64() { command -v rustup >/dev/null && rustup target list --installed 2>/dev/null | grep -x "$AARCH64" >/dev/null; }
if ! has_aarch64 && command -v rustup >/dev/null; then
    echo "installing the $AARCH64 Rust target (rustup)" >&2
    rustup target add "$AARCH64" >&2 || true
fi
if ! { command -v aarch64-linux-gnu-gcc && command -v qemu-aarch64; } >/dev/null && [ "$(id -u)" = 0 ] \
    && command -v apt-get >/dev/null; then
    echo "installing gcc-aarch64-linux-gnu and qemu-user (apt)" >&2
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq gcc-aarch64-linux-gnu qemu-user
fi
if has_aarch64 && command -v aarch64-linux-gnu-gcc >/dev/null && command -v qemu-aarch64 >/dev/null; then
    export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
    export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L /usr/aarch64-linux-gnu"
    cargo clippy -p fvr-render --all-targets --target "$AARCH64" -- -D warnings
    cargo test -p fvr-render --lib --target "$AARCH64"
else
    echo "the $AARCH64 target, its cross linker or qemu-aarch64 not installed: the NEON tests are skipped" >&2
fi
