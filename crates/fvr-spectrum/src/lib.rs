//! Spectra of volumes: the deapodized, zero-padded forward 3D FFT and the in-memory half
//! spectrum the slicer reads.
//!
//! A real volume has a Hermitian spectrum, F(−k) = conj F(k), so only the half kx ≥ 0 is kept.
//! Rows along x carry a halo of `kernel.halo()` extra columns on both sides (filled from the
//! symmetry and the periodicity) so that the slicer's kernel taps never need a special case at
//! kx = 0 or at the Nyquist column. Several bands (the density, or the spherical-harmonic
//! volumes V_lm) are stored interleaved, all bands of one frequency contiguous, so one kernel
//! tap is one short contiguous read and the per-view band weights become a dot product.
//!
//! The out-of-core transform and the memory-mapped, compressed store live in `fvr-store`,
//! which shares this crate's pass-1 building block ([`PlaneTransform`]) and halo rule
//! ([`halo_source`]); its stores implement [`SpectrumSource`], the interface the slicer reads
//! through.

pub mod alloc;
pub mod fft;
pub mod kernel;

pub use fft::{
    fast_size, fft_columns, forward_bands, forward_bands_into, forward_bands_with_progress,
    forward_meta, halo_source, spectrum_meta, x_fft_groups, PaddedLayout, PlaneScratch,
    PlaneTransform, RowOrder, COLUMN_TILE,
};
pub use kernel::{Deapodization, Kernel, KernelChoice, DEFAULT_KERNEL, ES_EDGE_GUARD};
use rustfft::num_complex::Complex32;

/// Errors while building spectra.
#[derive(Debug, thiserror::Error)]
pub enum SpectrumError {
    #[error("pad factor must be a finite number ≥ 1, got {0}")]
    BadPad(f64),
    #[error("padded size {0}x{1}x{2} is too large")]
    TooLarge(usize, usize, usize),
    /// A spectrum too large for this machine's memory.
    #[error("{what} needs {} GiB{}: too large to hold in memory; prepare it out of core instead (`fvr prepare --memory SIZE`, or `render` with its cache, which streams through a bounded budget)", fmt_gib(*.bytes), .physical.map(|p| format!(", this machine has {} GiB", fmt_gib(p))).unwrap_or_default())]
    OutOfMemory {
        /// What was being allocated.
        what: String,
        /// Bytes asked for.
        bytes: u64,
        /// Physical memory, if known.
        physical: Option<u64>,
    },
    /// A caller's buffer that does not fit the spectrum ([`forward_bands_into`]).
    #[error("the spectrum's buffer does not fit: {0}")]
    Buffer(String),
    /// Filling the bands (gradients, SH volumes) failed.
    #[error("cannot build the bands: {0}")]
    Bands(#[from] fvr_sh::ShError),
}

fn fmt_gib(bytes: u64) -> String {
    format!("{:.1}", bytes as f64 / (1u64 << 30) as f64)
}

/// Why a [`SpectrumSource`] could not deliver its samples (for a store: the file and the
/// brick, as `fvr_store::StoreError`, which callers may downcast to).
pub type SourceError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Everything the slicer needs to know about a spectrum besides its samples.
#[derive(Clone, Debug, PartialEq)]
pub struct SpectrumMeta {
    /// Voxels per axis of the original volume.
    pub dims: [usize; 3],
    /// Voxel spacing in world units.
    pub spacing: [f64; 3],
    /// Padded FFT size per axis.
    pub padded: [usize; 3],
    /// The pad factor asked for (each `padded[d]` is the next fast size ≥ `pad·dims[d]`).
    pub pad: f64,
    /// The kernel whose deapodization was applied to the volume before the FFT.
    pub kernel: Kernel,
    /// Which transform of the kernel the voxels were divided by.
    pub deapodization: Deapodization,
    /// What each interleaved band holds, in storage order.
    pub bands: Vec<Band>,
    /// The bands were filled from ρ·2^−e ([`ValueScale`]): an image of bands of degree d is
    /// multiplied by 2^d·e. [`ValueScale::ONE`] unless ρ's transform would overflow f32.
    pub value_scale: ValueScale,
}

pub use fvr_core::{canonical_bands, sh_band, Band, ValueScale, DEPTH_CUE_BANDS};

impl SpectrumMeta {
    /// Number of interleaved bands.
    pub fn band_count(&self) -> usize {
        self.bands.len()
    }

    /// Extra columns stored on each side of the half spectrum's x range.
    pub fn halo(&self) -> usize {
        self.kernel.halo()
    }

    /// Stored x columns per row: ⌊nx/2⌋ + 1 plus the halo on both sides.
    pub fn row_len(&self) -> usize {
        self.padded[0] / 2 + 1 + 2 * self.halo()
    }

    /// Offset of the voxel centres from the padded grid's origin, per axis, in voxels: voxel i
    /// sits at signed grid index i − ⌊N/2⌋ while its world position is (i − (N−1)/2)·s, so the
    /// grid origin lies ⌊N/2⌋ − (N−1)/2 ∈ {0, ½} voxels from the world origin.
    pub fn centre_offset(&self) -> [f64; 3] {
        std::array::from_fn(|d| (self.dims[d] / 2) as f64 - (self.dims[d] as f64 - 1.0) / 2.0)
    }
}

/// Read access to a half spectrum, whatever holds it: memory, or a memory-mapped, compressed
/// store whose rows live in a brick cache (then `Row` is a handle that keeps its brick alive).
pub trait SpectrumSource: Sync {
    /// A borrowed row.
    type Row<'a>: std::ops::Deref<Target = [Complex32]>
    where
        Self: 'a;

    /// The layout and provenance of the spectrum.
    fn meta(&self) -> &SpectrumMeta;

    /// One stored row along x at (ky, kz) (indices in 0..padded), all bands interleaved:
    /// `row_len() × band_count()` values, column `c` holding kx = c − halo.
    fn row(&self, ky: usize, kz: usize) -> Self::Row<'_>;

    /// All rows as one slice, row (ky, kz) starting at `(kz·padded[1] + ky)·row_len()·bands`,
    /// when the source holds them that way (in memory). The slicer then addresses taps
    /// directly instead of through [`SpectrumSource::row`], and hints each sample's taps to
    /// the cache some samples before it reads them, so the loads overlap instead of waiting
    /// one after another on memory.
    #[inline]
    fn contiguous(&self) -> Option<&[Complex32]> {
        None
    }

    /// A group of rows held together, dereferencing to all its samples (see [`group`]).
    ///
    /// [`group`]: SpectrumSource::group
    type Group<'a>: std::ops::Deref<Target = [Complex32]>
    where
        Self: 'a;

    /// Rows per group along ky and kz. Groups (a store's bricks) are the units the source
    /// reads rows in, and tile the (ky, kz) rows on a grid: row (ky, kz) is in group
    /// [`group_at`](Self::group_at)`(ky / ey, kz / ez)` = `(ky / ey)·⌈n2 / ez⌉ + kz / ez` for
    /// extents (ey, ez) and padded size n2 along kz. A batch of views visits each group once for all its views. A source all in memory
    /// is one group (n1, n2): there no order is cheaper than another.
    fn group_extent(&self) -> (usize, usize);

    /// Number of row groups.
    fn row_groups(&self) -> usize {
        let (ey, ez) = self.group_extent();
        let [_, n1, n2] = self.meta().padded;
        n1.div_ceil(ey) * n2.div_ceil(ez)
    }

    /// The group at block `by` along ky and `bz` along kz (the rows `by·ey..` and `bz·ez..`
    /// for extents (ey, ez)): groups are numbered with kz blocks fastest.
    #[inline]
    fn group_at(&self, by: usize, bz: usize) -> usize {
        by * self.meta().padded[2].div_ceil(self.group_extent().1) + bz
    }

    /// The blocks (by, bz) of group `g`, the inverse of [`group_at`](Self::group_at).
    #[inline]
    fn group_blocks(&self, g: usize) -> (usize, usize) {
        let nz = self.meta().padded[2].div_ceil(self.group_extent().1);
        (g / nz, g % nz)
    }

    /// The rows of group `g` (in 0..row_groups()): ky in the first range, kz in the second.
    fn group_rows(&self, g: usize) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let (ey, ez) = self.group_extent();
        let [_, n1, n2] = self.meta().padded;
        let (by, bz) = self.group_blocks(g);
        let (y0, z0) = (by * ey, bz * ez);
        (y0..(y0 + ey).min(n1), z0..(z0 + ez).min(n2))
    }

    /// Err if any row or group handed out so far came from data that failed its checks (a
    /// store's brick whose checksum does not match: such rows read as NaN). The projector
    /// asks after every render and returns the error instead of the image, so no caller can
    /// forget to. Sources that cannot fail (memory) keep the default.
    fn failure(&self) -> Result<(), SourceError> {
        Ok(())
    }

    /// The samples of group `g`, its rows z-major: row (ky, kz) starts at
    /// `((kz − z.start)·y.len() + (ky − y.start))·row_len()·bands` for the ranges (y, z) of
    /// [`group_rows`](SpectrumSource::group_rows). One call per group: no per-row cost.
    fn group(&self, g: usize) -> Self::Group<'_>;
}

/// Asks the CPU to start loading the cache lines under `data[start..start + len]` into the
/// cache. There is no bounds check (a hint outside `data` is harmless, and the sampler's
/// offsets are in range by construction) and no branch for the common case of a run within
/// two lines: the first and the last line are hinted, then any between.
#[inline(always)]
pub fn prefetch_run(data: &[Complex32], start: usize, len: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        const LINE: usize = 64;
        const VALUE: usize = std::mem::size_of::<Complex32>();
        let first = (data.as_ptr() as usize).wrapping_add(start * VALUE);
        let last = first.wrapping_add(len.max(1) * VALUE - 1);
        // SAFETY: a prefetch is only a hint: it never faults, whatever the address, and changes
        // no memory. SSE, which `_mm_prefetch` needs, is part of the x86-64 baseline.
        let hint = |addr: usize| unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(addr as *const i8)
        };
        hint(first);
        hint(last);
        if len * VALUE > 2 * LINE {
            let mut line = (first / LINE + 1) * LINE;
            while line < last / LINE * LINE {
                hint(line);
                line += LINE;
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (data, start, len);
}

/// A half spectrum held in memory.
#[derive(Clone, Debug)]
pub struct HalfSpectrum {
    meta: SpectrumMeta,
    data: Vec<Complex32>,
}

impl HalfSpectrum {
    /// Wraps samples laid out as described in [`SpectrumSource::row`], z slowest.
    pub fn from_parts(meta: SpectrumMeta, data: Vec<Complex32>) -> Self {
        assert_eq!(
            data.len(),
            meta.row_len() * meta.band_count() * meta.padded[1] * meta.padded[2],
            "half spectrum size"
        );
        HalfSpectrum { meta, data }
    }

    /// The same samples, recorded as the transform of ρ·2^−e ([`SpectrumMeta::value_scale`]).
    pub fn with_value_scale(mut self, scale: ValueScale) -> Self {
        self.meta.value_scale = scale;
        self
    }

    /// All samples.
    pub fn data(&self) -> &[Complex32] {
        &self.data
    }
}

impl SpectrumSource for HalfSpectrum {
    type Row<'a> = &'a [Complex32];
    type Group<'a> = &'a [Complex32];

    fn meta(&self) -> &SpectrumMeta {
        &self.meta
    }

    #[inline]
    fn row(&self, ky: usize, kz: usize) -> &[Complex32] {
        let len = self.meta.row_len() * self.meta.band_count();
        let start = (kz * self.meta.padded[1] + ky) * len;
        &self.data[start..start + len]
    }

    #[inline]
    fn contiguous(&self) -> Option<&[Complex32]> {
        Some(&self.data)
    }

    fn group_extent(&self) -> (usize, usize) {
        (self.meta.padded[1], self.meta.padded[2])
    }

    fn group(&self, _g: usize) -> &[Complex32] {
        &self.data
    }
}

/// The half spectrum of `bands` of a volume, interleaved in canonical order, in memory.
///
/// Each z-plane of every band is filled by the one band rule ([`fvr_sh::bands::fill_bands`]:
/// density, SH volumes from the gradient by `op`, moments) right before its 2D transforms;
/// the band volumes are never held whole in memory. `op` matters only for SH bands.
pub fn forward_spectrum(
    volume: &fvr_core::Volume,
    op: &fvr_sh::GradientOperator,
    bands: &[Band],
    pad: f64,
    kernel: KernelChoice,
) -> Result<HalfSpectrum, SpectrumError> {
    let bands = canonical_bands(bands);
    let layout = fft::PaddedLayout::new(volume.dims(), pad)?;
    let (lo, hi) = volume.value_range();
    let scale = fvr_sh::bands::value_scale_for(
        &bands,
        op,
        volume.dims(),
        volume.spacing(),
        (lo as f64).abs().max((hi as f64).abs()),
        layout.padded.iter().map(|&n| n as f64).product(),
        1.0,
    )?;
    let spec = forward_bands(
        volume.dims(),
        volume.spacing(),
        pad,
        kernel.kernel(pad),
        Deapodization::default(),
        &bands,
        |k, out| -> Result<(), SpectrumError> {
            Ok(fvr_sh::bands::fill_bands(
                volume,
                op,
                scale,
                &bands,
                k..k + 1,
                out,
            )?)
        },
    )?;
    Ok(spec.with_value_scale(scale))
}

/// The single-band (X-ray) half spectrum of a volume: [`forward_spectrum`] of the density.
pub fn forward_volume(
    volume: &fvr_core::Volume,
    pad: f64,
    kernel: KernelChoice,
) -> Result<HalfSpectrum, SpectrumError> {
    forward_spectrum(
        volume,
        &fvr_sh::GradientOperator::Central,
        &[Band::Density],
        pad,
        kernel,
    )
}
