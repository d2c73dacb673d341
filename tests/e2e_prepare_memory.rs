//! `--memory` as the in-core transform's bound (issue 13): `fvr prepare` takes the in-core
//! path when [`fvr_store::in_core_bytes`] fits the budget, and its peak resident set then
//! stays within that estimate plus a constant. Alone in its test binary because it reads the
//! peak resident size of this process's children (`getrusage(RUSAGE_CHILDREN)`), which any
//! other child would disturb.

mod common;

#[cfg(target_os = "linux")]
use common::children_peak_rss;

/// What the process itself adds to the transform's buffers: code, the allocator, the input
/// volume (3 MiB here), the brick writer's buffers.
const CONSTANT: u64 = 64 << 20;

#[cfg(target_os = "linux")]
#[test]
fn in_core_contour_prepare_fits_its_estimate() {
    let dims = [128, 128, 48];
    let dir = common::scratch("e2e-prepare-memory");
    let vol = dir.join("p.nrrd");
    let store = dir.join("p.fvrs");
    common::run_ok(&[
        "phantom",
        "shepp-logan",
        "--size",
        "128x128x48",
        "-o",
        vol.to_str().unwrap(),
    ]);
    let layout = fvr_spectrum::PaddedLayout::new(dims, 2.0).unwrap();
    let kernel = fvr_spectrum::KernelChoice::ExpSemicircle { width: 7 }.kernel(2.0);
    let row_len = layout.padded[0] / 2 + 1 + 2 * kernel.halo();
    let estimate = fvr_store::in_core_bytes(&layout, row_len, 15);
    // The spectrum alone (15 interleaved bands with halos) is a floor the estimate must clear.
    let output = (layout.padded[1] * layout.padded[2] * 15 * row_len * 8) as u64;
    assert!(estimate > output, "{estimate} ≤ {output}");
    let prepare = |budget: u64| {
        let out = common::run_ok(&[
            "prepare",
            vol.to_str().unwrap(),
            "--modes",
            "contour",
            "--lmax",
            "4",
            "--interp",
            "es:7",
            "--pad",
            "2",
            "--memory",
            &budget.to_string(),
            "-o",
            store.to_str().unwrap(),
        ]);
        common::stderr(&out)
    };
    // One byte short of the estimate: out of core.
    let log = prepare(estimate - 1);
    assert!(log.contains("out-of-core"), "{log}");
    let log = prepare(estimate);
    assert!(log.contains("in-core"), "{log}");
    let peak = children_peak_rss();
    assert!(
        peak <= estimate + CONSTANT,
        "in-core prepare peaked at {} MiB resident, over its estimate {} MiB + {} MiB",
        peak >> 20,
        estimate >> 20,
        CONSTANT >> 20
    );
}
