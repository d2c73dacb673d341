//! Dev-only helpers shared by the tests of every fvr crate (a dev-dependency only; nothing
//! here is part of fvr's API): [`TempDir`], a seeded generator [`Rng`], the error norms the
//! accuracy tests assert on ([`rel_l2`], [`max_abs_over_peak`]), and the shared-data lookup
//! ([`shared_data`]), and a counting allocator for bounds on what a call allocates
//! ([`CountingAlloc`], [`allocations`]).

mod alloc;
pub use alloc::{allocations, Allocations, CountingAlloc};

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A fresh, empty folder under the system temporary directory, unique per process, time and
/// call; removed with everything in it on drop.
pub struct TempDir(PathBuf);

impl TempDir {
    /// Creates `fvr-test-TAG-PID-NANOS-N`.
    pub fn new(tag: &str) -> TempDir {
        static N: AtomicU64 = AtomicU64::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let p = std::env::temp_dir().join(format!(
            "fvr-test-{tag}-{}-{nanos}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.0
    }

    /// A path inside the folder.
    pub fn join(&self, file: impl AsRef<Path>) -> PathBuf {
        self.0.join(file)
    }

    /// Writes `bytes` to `file` in the folder and returns its path.
    pub fn write(&self, file: &str, bytes: &[u8]) -> PathBuf {
        let p = self.join(file);
        // Unlinking first is much faster than truncating an existing file on some filesystems.
        let _ = std::fs::remove_file(&p);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    /// Names of the entries in the folder, sorted.
    pub fn listing(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Deterministic SplitMix64 generator: tests depend on no RNG crate and on no seed taken
/// from the environment.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform in [lo, hi) as f32.
    pub fn range_f32(&mut self, lo: f32, hi: f32) -> f32 {
        let t = (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        lo + (hi - lo) * t
    }

    /// A uniformly random bit pattern that is not NaN (infinities, subnormals, ±0 and huge
    /// values included).
    pub fn any_non_nan_f32(&mut self) -> f32 {
        loop {
            let v = f32::from_bits((self.next_u64() >> 32) as u32);
            if !v.is_nan() {
                return v;
            }
        }
    }

    /// A uniformly distributed unit vector.
    pub fn unit(&mut self) -> [f64; 3] {
        let z = self.range(-1.0, 1.0);
        let phi = self.range(0.0, std::f64::consts::TAU);
        let s = (1.0 - z * z).sqrt();
        [s * phi.cos(), s * phi.sin(), z]
    }
}

/// Relative L2 distance ‖got − want‖ / ‖want‖, summed in f64 (`want` of f32 or f64).
pub fn rel_l2<T: Copy + Into<f64>>(got: &[f32], want: &[T]) -> f64 {
    assert_eq!(got.len(), want.len(), "images of different sizes");
    let num: f64 = got
        .iter()
        .zip(want)
        .map(|(&a, &b)| (a as f64 - b.into()).powi(2))
        .sum();
    let den: f64 = want.iter().map(|&b| b.into().powi(2)).sum();
    (num / den).sqrt()
}

/// max |got − want| over max |want|.
pub fn max_abs_over_peak<T: Copy + Into<f64>>(got: &[f32], want: &[T]) -> f64 {
    assert_eq!(got.len(), want.len(), "images of different sizes");
    let peak = want.iter().map(|&b| b.into().abs()).fold(0.0, f64::max);
    let diff = got
        .iter()
        .zip(want)
        .map(|(&a, &b)| (a as f64 - b.into()).abs())
        .fold(0.0, f64::max);
    diff / peak
}

/// `../shared/data` from the repository root, or None (with a message: tests that need it
/// skip) where it is absent.
pub fn shared_data() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipped: ../shared/data is absent");
        None
    }
}

/// A volume of `dims` voxels of `spacing` from a function of the voxel index.
pub fn volume_from(
    dims: [usize; 3],
    spacing: [f64; 3],
    f: impl FnMut(usize, usize, usize) -> f32,
) -> fvr_core::Volume {
    fvr_core::Volume::from_fn(dims, spacing, f).unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// This binary does not install the counting allocator: `allocations` refuses to count.
    #[test]
    #[should_panic(expected = "is not this test binary's #[global_allocator]")]
    fn allocations_needs_the_counting_allocator() {
        let _ = allocations(|| 1);
    }

    #[test]
    fn helpers_behave() {
        let t = TempDir::new("kit");
        let p = t.write("a.bin", b"xy");
        assert_eq!(std::fs::read(&p).unwrap(), b"xy");
        assert_eq!(t.listing(), vec!["a.bin"]);
        let u = TempDir::new("kit");
        assert_ne!(t.path(), u.path());
        let dir = t.path().to_path_buf();
        drop(t);
        assert!(!dir.exists());
        let (mut a, mut b) = (Rng::new(7), Rng::new(7));
        assert_eq!(a.next_u64(), b.next_u64());
        let x = a.range(2.0, 3.0);
        assert!((2.0..3.0).contains(&x));
        let v = a.unit();
        assert!((v[0] * v[0] + v[1] * v[1] + v[2] * v[2] - 1.0).abs() < 1e-12);
        assert_eq!(rel_l2(&[1.0, 2.0], &[1.0f64, 2.0]), 0.0);
        assert!((rel_l2(&[0.0, 0.0], &[3.0f32, 4.0]) - 1.0).abs() < 1e-15);
        assert!((max_abs_over_peak(&[1.0, 1.0], &[2.0f64, 1.0]) - 0.5).abs() < 1e-15);
    }
}
