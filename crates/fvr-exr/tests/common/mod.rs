//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::Path;

#[allow(unused_imports)]
pub use fvr_testkit::TempDir as TestDir;

#[allow(unused_imports)]
pub use fvr_testkit::Rng;

/// Raw little-endian float32 bytes, row-major, as `tools/check_exr.py` reads.
pub fn write_raw_f32(path: &Path, data: &[f32]) {
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap();
}

/// Bit patterns, so that NaN compares equal to itself and -0 differs from 0.
pub fn bits(data: &[f32]) -> Vec<u32> {
    data.iter().map(|v| v.to_bits()).collect()
}
