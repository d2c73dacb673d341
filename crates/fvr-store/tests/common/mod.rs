//! Shared helpers of the store tests.
#![allow(dead_code)]

use fvr_core::content_hash;
use fvr_phantom::GaussianMixture;
use fvr_spectrum::{Band, HalfSpectrum, SpectrumSource};
use fvr_store::{prepare_into, Input, PrepareOptions, SpectrumStore};
use fvr_volume::Volume;
use std::path::Path;

/// A seeded Gaussian mixture with some white speckle (content up to Nyquist).
pub fn volume(dims: [usize; 3], spacing: [f64; 3], seed: u64) -> Volume {
    let mix = GaussianMixture::seeded(dims, spacing, seed);
    let mut v = mix.sample(dims, spacing).unwrap();
    let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
    for x in v.data_mut() {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *x += ((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.05;
    }
    v
}

#[allow(unused_imports)]
pub use fvr_testkit::{rel_l2, TempDir};

/// A store of `vol` built in memory (the out-of-core transform's temporary files go to `tmp`).
pub fn store_bytes(vol: &Volume, opts: &PrepareOptions, tmp: &Path) -> Vec<u8> {
    let bytes = prepare_into(
        &Input::Memory(vol),
        opts,
        content_hash(vol),
        tmp,
        Vec::new(),
    )
    .unwrap()
    .out;
    bytes
}

pub fn open_bytes(bytes: Vec<u8>, cache: usize) -> SpectrumStore {
    SpectrumStore::from_bytes(bytes, "test-store", cache).unwrap()
}

/// max |a − b| over all rows, relative to max |b|.
pub fn max_rel_diff<A: SpectrumSource, B: SpectrumSource>(a: &A, b: &B) -> f64 {
    let m = b.meta();
    assert_eq!(a.meta(), m);
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for kz in 0..m.padded[2] {
        for ky in 0..m.padded[1] {
            let ra = a.row(ky, kz);
            let rb = b.row(ky, kz);
            assert_eq!(ra.len(), rb.len());
            for (x, y) in ra.iter().zip(rb.iter()) {
                num = num.max((x - y).norm() as f64);
                den = den.max(y.norm() as f64);
            }
        }
    }
    num / den
}

/// The in-core spectrum of the same bands, for comparison.
pub fn in_core(vol: &Volume, opts: &PrepareOptions) -> HalfSpectrum {
    fvr_spectrum::forward_spectrum(vol, &opts.gradient, &opts.bands, opts.pad, opts.kernel).unwrap()
}

pub fn sh_bands(lmax: usize) -> Vec<Band> {
    fvr_sh::RenderMode::Contour {
        k: 8,
        lmax,
        window: fvr_sh::ShWindow::None,
    }
    .bands()
}
