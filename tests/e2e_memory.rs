//! Memory a file can force (issue 14): `fvr info` streams the samples, so a small compressed
//! file claiming a large volume is described within a bounded footprint. Alone in its test
//! binary because it reads the peak resident size of this process's children
//! (`getrusage(RUSAGE_CHILDREN)`), which any other child would disturb.

mod common;

#[cfg(target_os = "linux")]
use common::children_peak_rss;

use std::io::Write;

/// A gzip NRRD of `n`³ uchar zeros: a few hundred KiB on disk, `4·n³` bytes as f32.
fn zeros_nrrd(path: &std::path::Path, n: usize) {
    let mut f = std::fs::File::create(path).unwrap();
    write!(
        f,
        "NRRD0004\ntype: uchar\ndimension: 3\nsizes: {n} {n} {n}\nspacings: 1 1 1\n\
         encoding: gzip\n\n"
    )
    .unwrap();
    let mut z = flate2::write::GzEncoder::new(f, flate2::Compression::fast());
    let slice = vec![0u8; n * n];
    for _ in 0..n {
        z.write_all(&slice).unwrap();
    }
    z.finish().unwrap();
}

#[cfg(target_os = "linux")]
#[test]
fn info_on_a_large_compressed_volume_stays_within_256_mib() {
    const N: usize = 512; // 512 MiB as f32: what `info` used to hold
    const LIMIT: u64 = 256 << 20;
    let dir = common::scratch("e2e-memory");
    let path = dir.join("zeros.nrrd");
    zeros_nrrd(&path, N);
    assert!(std::fs::metadata(&path).unwrap().len() < 4 << 20);
    let before = children_peak_rss();
    let out = common::run_ok(&["info", path.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(&format!("dims: [{N},{N},{N}]")), "{text}");
    assert!(text.contains("value_range: [0.0,0.0]"), "{text}");
    let peak = children_peak_rss();
    assert!(
        peak.max(before) < LIMIT,
        "fvr info peaked at {} MiB resident (limit {} MiB)",
        peak >> 20,
        LIMIT >> 20
    );
}
