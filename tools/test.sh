#!/usr/bin/env bash
# The project's test command (README: "Run the tests"; .ci/run calls exactly this).
# Installs what the tests need, then: formatting, lints, and the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."

# The independent EXR reader (PyPI OpenEXR) that the end-to-end tests compare against, zstd
# for the independent spectrum-store reader (PyPI zstandard), and the NUFFT (PyPI finufft)
# behind the accuracy harness's exact images.
if ! python3 -c "import OpenEXR, numpy, finufft, zstandard" 2>/dev/null; then
    python3 -m pip install --quiet --disable-pip-version-check "OpenEXR>=3.3" numpy finufft \
        zstandard
fi
export FVR_REQUIRE_OPENEXR=1

cargo fmt --all --check
cargo clippy --workspace --all-targets --release -- -D warnings
cargo test --workspace --release
# The small core crates once more without --release, so debug_assert! and overflow checks run.
cargo test -p fvr-core -p fvr-geometry
# The speed/accuracy harness, quick: every named setting within its bound on phantoms, white
# noise and real scans, against exact images computed without fvr's code (tools/accuracy.py).
python3 tools/accuracy.py --quick --fvr target/release/fvr
