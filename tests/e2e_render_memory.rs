//! `--memory` as a render's bound (issue 13): a store larger than the budget is read through a
//! brick cache of that size, and the store's mapped pages leave the process as their bricks
//! are decoded, so the peak resident set — anonymous memory plus mapped pages, as the kernel
//! counts them — stays within the budget plus a constant, however large the store. (Before,
//! every mapped page a render touched stayed resident: this case peaked at 507 MB under
//! `--memory 64MiB`.) Alone in its test binary because it reads the peak resident size of
//! this process's children (`getrusage(RUSAGE_CHILDREN)`), which any other child would
//! disturb.

mod common;

#[cfg(target_os = "linux")]
use common::children_peak_rss;

/// What a render adds to its brick cache: code and the allocator, each thread's few recent
/// bricks beyond the cache, the planned samples of a batch, the images (measured 53 MiB here).
const CONSTANT: u64 = 96 << 20;

#[cfg(target_os = "linux")]
#[test]
fn a_turntable_from_a_store_larger_than_memory_stays_within_it() {
    let budget: u64 = 64 << 20;
    let dir = common::scratch("e2e-render-memory");
    let vol = dir.join("p.nrrd");
    let store = dir.join("p.fvrs");
    let p = |p: &std::path::Path| p.to_str().unwrap().to_string();
    common::run_ok(&[
        "phantom",
        "shepp-logan",
        "--size",
        "96x96x96",
        "-o",
        &p(&vol),
    ]);
    // 15 contour bands of a 192³ padded grid: ~460 MB, seven times the budget.
    common::run_ok(&[
        "prepare",
        &p(&vol),
        "--modes",
        "contour",
        "--lmax",
        "4",
        "--memory",
        &budget.to_string(),
        "-o",
        &p(&store),
    ]);
    let file = std::fs::metadata(&store).unwrap().len();
    assert!(
        file > 2 * (budget + CONSTANT),
        "the store ({file} bytes) must dwarf the bound for the test to mean anything"
    );
    let out = common::run_ok(&[
        "render",
        &p(&store),
        "--mode",
        "contour",
        "--turntable",
        "8",
        "--memory",
        &budget.to_string(),
        "-o",
        &p(&dir.join("t.exr")),
    ]);
    let log = common::stderr(&out);
    // Read through the cache, most of the store decoded (so most of it was mapped and read).
    let decoded: u64 = log
        .split("MiB decoded")
        .next()
        .and_then(|s| s.rsplit('(').next())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or_else(|| panic!("no brick cache line in:\n{log}"));
    assert!(decoded << 20 > file / 2, "{decoded} MiB decoded:\n{log}");
    let peak = children_peak_rss();
    assert!(
        peak <= budget + CONSTANT,
        "prepare or render peaked at {} MiB resident, over --memory {} MiB + {} MiB",
        peak >> 20,
        budget >> 20,
        CONSTANT >> 20
    );
}
