//! Helpers shared by the integration tests: temporary folders, hand encoding of samples, and
//! error checks.
#![allow(dead_code)]

use std::io::Write;
use std::path::Path;

use fvr_volume::{Endian, ScalarType, Scan, VolumeError};

#[allow(unused_imports)]
pub use fvr_testkit::TempDir;

/// `n` values exactly representable in `ty` (and in f64), including the type's extremes.
pub fn test_values(ty: ScalarType, n: usize) -> Vec<f64> {
    let specials: &[f64] = match ty {
        ScalarType::U8 => &[0.0, 255.0],
        ScalarType::I8 => &[-128.0, 127.0],
        ScalarType::I16 => &[-32768.0, 32767.0],
        ScalarType::U16 => &[0.0, 65535.0],
        ScalarType::I32 => &[-2147483648.0, 2147483647.0, 16777217.0],
        ScalarType::U32 => &[0.0, 4294967295.0],
        ScalarType::I64 => &[-9223372036854775808.0, 9007199254740993.0 - 1.0],
        ScalarType::U64 => &[0.0, 18446744073709549568.0],
        ScalarType::F32 => &[-1.5, 3.25e10, 1.0e-20],
        ScalarType::F64 => &[0.1, -1.0e30, 2.5],
    };
    let signed = matches!(
        ty,
        ScalarType::I8 | ScalarType::I16 | ScalarType::I32 | ScalarType::I64
    );
    (0..n)
        .map(|i| {
            if i < specials.len() {
                specials[i]
            } else if ty.is_float() {
                i as f64 * 0.5 - 3.0
            } else if signed {
                ((i * 37) % 200) as f64 - 100.0
            } else {
                ((i * 37) % 200) as f64
            }
        })
        .collect()
}

/// What a reader must return for `vals`: each value rounded to f32.
pub fn expected(vals: &[f64]) -> Vec<f32> {
    vals.iter().map(|&v| v as f32).collect()
}

macro_rules! enc {
    ($v:expr, $t:ty, $e:expr) => {
        match $e {
            Endian::Little => ($v as $t).to_le_bytes().to_vec(),
            Endian::Big => ($v as $t).to_be_bytes().to_vec(),
        }
    };
}

/// The bytes of `vals` stored as `ty` in byte order `e`.
pub fn encode(ty: ScalarType, e: Endian, vals: &[f64]) -> Vec<u8> {
    let mut out = Vec::new();
    for &v in vals {
        out.extend(match ty {
            ScalarType::U8 => enc!(v, u8, e),
            ScalarType::I8 => enc!(v, i8, e),
            ScalarType::I16 => enc!(v, i16, e),
            ScalarType::U16 => enc!(v, u16, e),
            ScalarType::I32 => enc!(v, i32, e),
            ScalarType::U32 => enc!(v, u32, e),
            ScalarType::I64 => enc!(v, i64, e),
            ScalarType::U64 => enc!(v, u64, e),
            ScalarType::F32 => enc!(v, f32, e),
            ScalarType::F64 => enc!(v, f64, e),
        });
    }
    out
}

pub fn f32_le(vals: &[f32]) -> Vec<u8> {
    vals.iter().flat_map(|v| v.to_le_bytes()).collect()
}

pub fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

pub fn zlib(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

pub fn cat(parts: &[&[u8]]) -> Vec<u8> {
    parts.concat()
}

/// Asserts a `Format` error whose message names `file` and contains `needle`
/// (case-insensitive).
#[track_caller]
pub fn expect_format<T: std::fmt::Debug>(r: Result<T, VolumeError>, file: &Path, needle: &str) {
    match r {
        Err(e @ VolumeError::Format { .. }) => {
            let msg = e.to_string();
            let name = file.file_name().unwrap().to_string_lossy();
            assert!(
                msg.contains(name.as_ref()),
                "message does not name {name}: {msg}"
            );
            assert!(
                msg.to_lowercase().contains(&needle.to_lowercase()),
                "message lacks '{needle}': {msg}"
            );
        }
        Err(e) => panic!("expected a format error about '{needle}', got {e:?}"),
        Ok(v) => panic!("expected a format error about '{needle}', got Ok({v:?})"),
    }
}

/// Every binary of these tests counts its allocations ([`bounded`]).
#[global_allocator]
static ALLOC: fvr_testkit::CountingAlloc = fvr_testkit::CountingAlloc;

/// The most a reader may request at once, and in all, to refuse one of these small hostile
/// files: a header's claimed size trusted would ask for gigabytes.
const LARGEST_REQUEST: usize = 16 << 20;
const TOTAL_REQUESTS: usize = 64 << 20;

/// Runs `f` (a read of a small, hostile file) and asserts that its thread neither requested a
/// large allocation nor many small ones: the header's claims were checked against the file
/// before anything was sized by them.
#[track_caller]
pub fn bounded<T>(f: impl FnOnce() -> T) -> T {
    let (v, seen) = fvr_testkit::allocations(f);
    assert!(
        seen.largest <= LARGEST_REQUEST && seen.total <= TOTAL_REQUESTS,
        "the read requested {} bytes at once, {} in all",
        seen.largest,
        seen.total
    );
    v
}

/// Asserts a scan holds `dims` and exactly `data`.
#[track_caller]
pub fn assert_scan(scan: &Scan, dims: [usize; 3], data: &[f32]) {
    assert_eq!(scan.volume.dims(), dims);
    assert_eq!(scan.volume.data().len(), data.len());
    for (i, (a, b)) in scan.volume.data().iter().zip(data).enumerate() {
        assert!(
            a == b || (a.is_nan() && b.is_nan()),
            "sample {i}: {a} != {b}"
        );
    }
}
