//! The slicer and projector: the central slice of a half spectrum perpendicular to the view,
//! sampled by kernel interpolation, weighted per band, and inverse-transformed to an image.
//!
//! By the Fourier projection-slice theorem the 2D spectrum of the projection along `forward`
//! is the 3D spectrum on the plane through the origin spanned by `right` and `up`. The image
//! is the band-limited, periodic reconstruction of that projection on an Mx×My grid of the
//! output's pixel size, cropped to W×H (see [`image_fft_sizes`] for how Mx, My are chosen).

mod batch;
pub mod isa;
mod lanes;
pub mod peak;
mod sampler;
mod slab;
pub use batch::BATCH_BYTES_PER_SAMPLE;
/// The modes live beside the band rules in `fvr-sh` ([`fvr_sh::mode`]).
pub use fvr_sh::{mode, RenderMode, ShWindow};
pub use isa::Isa;
pub use sampler::KernelTable;
use sampler::Sampler;
use slab::{Slab, SlabScratch};

pub use fvr_core::VoxelModel;
use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_spectrum::{fast_size, SpectrumSource};
use rayon::prelude::*;
use realfft::RealFftPlanner;
use rustfft::num_complex::Complex32;
use rustfft::FftPlanner;
use std::f64::consts::PI;
use std::sync::Arc;
use std::sync::Mutex;

/// Why a view could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The weights do not match the spectrum's bands.
    #[error("{got} band weights for a spectrum of {bands} bands")]
    Weights { got: usize, bands: usize },
    /// The spectrum's source failed (a store brick that fails its checksum): no image.
    #[error(transparent)]
    Source(fvr_spectrum::SourceError),
    /// Weights on bands of different degrees in ρ of a spectrum whose values are scaled
    /// ([`fvr_spectrum::ValueScale`]): no one factor undoes the scale of their sum.
    #[error(
        "the spectrum's values are scaled by 2^-{exponent}, and the weights mix bands of \
         degree 1 and 2 in the density: no one factor undoes it"
    )]
    MixedDegrees { exponent: u32 },
}

fn check_weights<S: SpectrumSource + ?Sized>(src: &S, weights: &[f32]) -> Result<(), RenderError> {
    let bands = src.meta().band_count();
    if weights.len() != bands {
        return Err(RenderError::Weights {
            got: weights.len(),
            bands,
        });
    }
    image_factor(src.meta(), weights).map(|_| ())
}

/// What an image of `weights` on `meta`'s bands is multiplied by to undo the spectrum's value
/// scale: 2^d·e for bands of degree d ([`fvr_spectrum::ValueScale::image_factor`]); 1 for
/// unscaled spectra.
fn image_factor(meta: &fvr_spectrum::SpectrumMeta, weights: &[f32]) -> Result<f64, RenderError> {
    let scale = meta.value_scale;
    if scale.is_one() {
        return Ok(1.0);
    }
    let mut degrees = meta
        .bands
        .iter()
        .zip(weights)
        .filter(|(_, &w)| w != 0.0)
        .map(|(b, _)| b.degree());
    let Some(first) = degrees.next() else {
        return Ok(1.0);
    };
    if degrees.any(|d| d != first) {
        return Err(RenderError::MixedDegrees {
            exponent: scale.exponent(),
        });
    }
    Ok(scale.image_factor(first))
}

/// A rendered image, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Rendered {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
    /// Seconds spent sampling the slice (interpolation and band weighting).
    pub slice_seconds: f64,
    /// Of `slice_seconds`, the seconds spent planning and combining the bands over the
    /// slice's slab (`slab`; zero when the bands were read tap by tap): the rest is the
    /// sampling itself.
    pub slab_seconds: [f64; 2],
    /// Stored grid points the slab combined (each read once per band and written once as one
    /// complex value; zero when the bands were read tap by tap): the combine's memory traffic.
    pub slab_points: usize,
    /// Seconds spent in the inverse 2D FFT and the crop.
    pub ifft_seconds: f64,
    /// The image FFT sizes (Mx, My): the image is the periodic band-limited reconstruction of
    /// the projection with period (Mx·p, My·p) (see [`image_fft_sizes`]).
    pub period: [usize; 2],
}

/// Slice columns (a) and rows (b) sampled together; see `fill_slice`.
const TILE_A: usize = 8;
const TILE_B: usize = 8;

/// Extra samples of image period on each side of the projected support, so the periodic
/// copies of a projection's tails stay clear of it.
const PERIOD_MARGIN: usize = 4;

/// The image FFT size along one image axis (`axis` = right or up).
///
/// The volume projects onto a support of S = Σ_d |axis_d|·(N_d + 1)·s_d world units around the
/// image centre; the image is the band-limited periodic reconstruction of period M·p. Two
/// periods are exact, and the smaller one is used (the slice costs ~M² samples):
/// - M ≥ W/2 + S/(2p) + margin, at least W: every crop pixel is inside one period and the
///   copies of the support fall outside the crop;
/// - M ≥ S/p + 2·margin: one period holds the support with a margin, and crop pixels outside
///   that period are outside the volume's shadow, where the projection is zero (they are set
///   to zero by the crop). For an image wider than the volume's shadow, most views.
///
/// Sampling axis-aligned views on the spectrum's own grid (M = n_d·s_d/p) was tried and
/// dropped: with the deapodization on the volume no kernel is more exact on grid points (the
/// exp-of-semicircle result is within 1e-6 everywhere, and linear's sinc² correction is not
/// undone there), while the padded-grid period made axis views 2× slower than oblique ones.
fn fft_size_along(
    axis: [f64; 3],
    extent: usize,
    pixel: f64,
    dims: [usize; 3],
    spacing: [f64; 3],
) -> usize {
    let support: f64 = (0..3)
        .map(|d| axis[d].abs() * (dims[d] + 1) as f64 * spacing[d])
        .sum();
    let crop = (extent as f64 / 2.0 + support / (2.0 * pixel)).ceil() as usize + PERIOD_MARGIN;
    let shadow = (support / pixel).ceil() as usize + 2 * PERIOD_MARGIN;
    fast_size(crop.max(extent)).min(fast_size(shadow))
}

/// The FFT output index of the crop pixel `offset` pixels from the crop's centre pixel, for
/// period `m`; None where the pixel lies outside the period centred on the image (then it is
/// outside the volume's shadow, see [`fft_size_along`]).
fn period_index(offset: isize, m: usize) -> Option<usize> {
    let half = (m / 2) as isize;
    (-half..m as isize - half)
        .contains(&offset)
        .then(|| offset.rem_euclid(m as isize) as usize)
}

/// The image FFT sizes (Mx, My) for a view.
pub fn image_fft_sizes<S: SpectrumSource + ?Sized>(
    src: &S,
    basis: &ViewBasis,
    grid: &ImageGrid,
) -> (usize, usize) {
    let m = src.meta();
    (
        fft_size_along(basis.right, grid.width, grid.pixel, m.dims, m.spacing),
        fft_size_along(basis.up, grid.height, grid.pixel, m.dims, m.spacing),
    )
}

/// exp(2πi·t) in f32.
fn phase(t: f64) -> Complex32 {
    let (s, c) = (2.0 * PI * t).sin_cos();
    Complex32::new(c as f32, s as f32)
}

/// The signed frequency index of FFT bin `b` of `m`: b for b < ⌈m/2⌉, else b − m.
fn signed_index(b: usize, m: usize) -> f64 {
    if b < m.div_ceil(2) {
        b as f64
    } else {
        b as f64 - m as f64
    }
}

/// What one view's slice needs besides the spectrum.
struct SliceParams<'a> {
    basis: &'a ViewBasis,
    /// Image FFT sizes.
    mx: usize,
    my: usize,
    /// Pixel size.
    pixel: f64,
    /// Shift of the image (world units along right and up), applied as a phase.
    alpha: f64,
    beta: f64,
    /// Voxel volume over the image FFT's size and pixel area.
    scale: f32,
    /// exp(2πi·ξ2·β) per row b.
    row_phases: Vec<Complex32>,
    /// The crop's centre pixel (column, row counted from the bottom).
    centre: (usize, usize),
    /// The continuous model of the voxels whose projection the image is.
    model: VoxelModel,
    /// What the image is multiplied by (in f64) to undo the spectrum's value scale.
    value_factor: f64,
}

impl<'a> SliceParams<'a> {
    /// The view `basis` on `grid` of Σ_b `weights[b]`·band_b (weights already checked,
    /// [`check_weights`]).
    fn new<S: SpectrumSource + ?Sized>(
        src: &S,
        basis: &'a ViewBasis,
        grid: &ImageGrid,
        model: VoxelModel,
        weights: &[f32],
    ) -> Self {
        let meta = src.meta();
        let (mx, my) = image_fft_sizes(src, basis, grid);
        let p = grid.pixel;
        // Phase that moves the result from the spectrum grid's origin to the world origin
        // (centre offset e of the voxels) and from the FFT's sample 0 to the crop's centre
        // (half-pixel offset δ when W or H is even): exp(2πi(ξ1·α + ξ2·β)).
        let e = meta.centre_offset();
        let centre = ((grid.width - 1) / 2, (grid.height - 1) / 2);
        let dx = (centre.0 as f64 - (grid.width as f64 - 1.0) / 2.0) * p;
        let dy = (centre.1 as f64 - (grid.height as f64 - 1.0) / 2.0) * p;
        let shift = |axis: [f64; 3]| -> f64 {
            (0..3)
                .map(|d| axis[d] * meta.spacing[d] * e[d])
                .sum::<f64>()
        };
        let alpha = dx - shift(basis.right);
        let beta = dy - shift(basis.up);
        let voxel_volume: f64 = meta.spacing.iter().product();
        let scale = voxel_volume / (mx as f64 * my as f64 * p * p);
        let row_phases = (0..my)
            .map(|b| phase(signed_index(b, my) / (my as f64 * p) * beta))
            .collect();
        SliceParams {
            basis,
            mx,
            my,
            pixel: p,
            alpha,
            beta,
            scale: scale as f32,
            row_phases,
            centre,
            model,
            value_factor: image_factor(meta, weights).unwrap_or(f64::NAN),
        }
    }

    /// Columns of the half slice: 0..=Mx/2.
    fn half_columns(&self) -> usize {
        self.mx / 2 + 1
    }

    /// exp(2πi·ξ1·α) times the scale for column `a`. The phase is separable,
    /// exp(2πi·ξ1·α)·exp(2πi·ξ2·β): one factor per column and one per row instead of a sin/cos
    /// per sample; the scale rides on the column factor.
    fn col_phase(&self, a: usize) -> Complex32 {
        phase(a as f64 / (self.mx as f64 * self.pixel) * self.alpha) * self.scale
    }

    /// Calls `f(k, b, factor)` for every sample of slice column `a` in rows `rows`: k the world
    /// frequency, b the row it goes to, factor its phase and scale (`col_phase` is
    /// `self.col_phase(a)`).
    #[inline(always)]
    fn column_samples(
        &self,
        a: usize,
        col_phase: Complex32,
        rows: std::ops::Range<usize>,
        mut f: impl FnMut([f64; 3], usize, Complex32),
    ) {
        let (mx, my, p) = (self.mx, self.my, self.pixel);
        let basis = self.basis;
        let xi1 = a as f64 / (mx as f64 * p);
        let row_step = 1.0 / (my as f64 * p);
        let at = |bs: f64| -> [f64; 3] {
            let xi2 = bs * row_step;
            std::array::from_fn(|d| xi1 * basis.right[d] + xi2 * basis.up[d])
        };
        for b in rows {
            if my % 2 == 0 && b == my / 2 {
                // The Nyquist row stands for +My/2 and −My/2 at once: the band-limited
                // reconstruction takes the mean of both. (The Nyquist column a = Mx/2 needs no
                // such care: the real inverse FFT keeps only its real part, the same mean by
                // symmetry.)
                let half = (my / 2) as f64;
                let h = col_phase * 0.5;
                f(at(half), b, h * phase(half / (my as f64 * p) * self.beta));
                f(at(-half), b, h * self.row_phases[b]);
            } else {
                f(at(signed_index(b, my)), b, col_phase * self.row_phases[b]);
            }
        }
    }
}

/// Samples the half slice (column-major, `mx/2 + 1` columns of `my`) with a kernel of width W:
/// Σ_b `weights[b]`·G_b from the source tap by tap, or, given the view's combined `slab`, from
/// the slab (then `weights` are not used: they are in the slab).
///
/// Work goes in tiles of TILE_A columns × TILE_B rows: neighbouring samples of the plane share
/// most of their kernel taps, so a tile's taps stay in cache while it is sampled, whatever the
/// view's orientation relative to the stored rows.
///
/// The tiles run the instruction set [`Isa::sampler`] gives for `isa` ([`isa`]).
fn fill_slice<S: SpectrumSource + ?Sized, const W: usize>(
    src: &S,
    table: &KernelTable,
    weights: &[f32],
    slab: Option<Slab>,
    sp: &SliceParams,
    slice: &mut [Complex32],
    isa: Isa,
) {
    let my = sp.my;
    slice
        .par_chunks_mut(TILE_A * my)
        .enumerate()
        .for_each(|(group, cols)| {
            isa::run_as!(
                isa.sampler(),
                fill_tile,
                fill_tile_avx2,
                // Not reached: `sampler` gives AVX2 + FMA for AVX-512.
                fill_tile_avx2,
                <S, W>,
                (src, table, weights, slab, sp, group, cols)
            )
        });
}

/// Samples tile column group `group` (slice columns TILE_A·group.., `cols`) of [`fill_slice`].
/// `L` must be available ([`lanes::Lanes`]).
#[inline(always)]
fn fill_tile<S: SpectrumSource + ?Sized, const W: usize, L: lanes::Lanes>(
    src: &S,
    table: &KernelTable,
    weights: &[f32],
    slab: Option<Slab>,
    sp: &SliceParams,
    group: usize,
    cols: &mut [Complex32],
) {
    let my = sp.my;
    let mut sampler = match slab {
        Some(slab) => Sampler::<S, W, L>::over_slab(src, table, slab, sp.model),
        None => Sampler::<S, W, L>::new(src, table, weights, sp.model),
    };
    let a0 = group * TILE_A;
    let ncols = cols.len() / my;
    let col_phases: Vec<Complex32> = (a0..a0 + ncols).map(|a| sp.col_phase(a)).collect();
    for b0 in (0..my).step_by(TILE_B) {
        let b1 = (b0 + TILE_B).min(my);
        for (t, &col_phase) in col_phases.iter().enumerate() {
            sp.column_samples(
                a0 + t,
                col_phase,
                b0..b1,
                // Inlined into the instruction-set wrappers: out of line, the closure would
                // run the baseline instruction set.
                #[inline(always)]
                |k, b, factor| sampler.plan(k, t * my + b, factor, cols),
            );
        }
    }
    sampler.finish(cols);
}

/// [`fill_tile`] compiled for AVX2 + FMA (see [`isa`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fill_tile_avx2<S: SpectrumSource + ?Sized, const W: usize>(
    src: &S,
    table: &KernelTable,
    weights: &[f32],
    slab: Option<Slab>,
    sp: &SliceParams,
    group: usize,
    cols: &mut [Complex32],
) {
    fill_tile::<S, W, lanes::Avx2>(src, table, weights, slab, sp, group, cols)
}

/// [`fill_slice`] by the bands combined over the slice's slab first ([`slab`]): for a
/// multi-band source held in one slice (`data`, its [`SpectrumSource::contiguous`]). Returns
/// the seconds spent planning and combining the slab.
#[allow(clippy::too_many_arguments)]
fn fill_slice_slab<S: SpectrumSource + ?Sized, const W: usize>(
    src: &S,
    data: &[Complex32],
    table: &KernelTable,
    weights: &[f32],
    sp: &SliceParams,
    slice: &mut [Complex32],
    scratch: &mut SlabScratch,
    isa: Isa,
) -> ([f64; 2], usize) {
    let (slab, seconds) = scratch.build::<S, W>(src, data, table, weights, sp, isa);
    let points = slab.values.len();
    fill_slice::<S, W>(src, table, weights, Some(slab), sp, slice, isa);
    (seconds, points)
}

/// Kernels narrower than this read a multi-band spectrum tap by tap even in memory: with
/// linear's 2³ taps the slab's planning and combining cost more than they save (measured at
/// 128³, contour L = 4, pad 2: 11.4 against 9.1 ms/view, under load; es:5 2.3× and es:7 4.3×
/// faster by the slab; BENCHMARKS.md, "Slab pre-combination").
const SLAB_MIN_WIDTH: usize = 3;

/// How the in-memory slicer reads a multi-band spectrum.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum BandPath {
    /// The slab for kernels at least [`SLAB_MIN_WIDTH`] wide, tap by tap otherwise.
    Auto,
    /// Bands combined over the slab first where the source allows ([`slab`]).
    #[cfg_attr(not(test), allow(dead_code))]
    Slab,
    /// Every tap of every band summed, then weighted (the reference, and the path of sources
    /// read through rows); the tests force it on contiguous sources.
    #[cfg_attr(not(test), allow(dead_code))]
    PerTap,
}

/// Calls `$f::<W>` for the kernel width `$w` (1..=16: the widths kernels can have), so the
/// sampler's tap loops have compile-time trip counts.
macro_rules! by_kernel_width {
    ($w:expr, $f:ident::<$s:ty>($($arg:expr),*)) => {
        by_kernel_width!(@ $w, $f, $s, ($($arg),*), 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
    };
    (@ $w:expr, $f:ident, $s:ty, $args:tt, $($n:literal)*) => {
        match $w {
            $($n => by_kernel_width!(@call $f, $s, $n, $args),)*
            w => unreachable!("kernel width {w} outside 1..=16, refused when parsed"),
        }
    };
    (@call $f:ident, $s:ty, $n:literal, ($($arg:expr),*)) => {
        $f::<$s, $n>($($arg),*)
    };
}
pub(crate) use by_kernel_width;

/// Renders views of spectra; holds the FFT plans so repeated views of one size plan once.
///
/// Every image is the projection of the [`VoxelModel`] the projector was made with
/// (band-limited by default).
pub struct Projector {
    plans: Mutex<Plans>,
    model: VoxelModel,
    /// The slab buffers, kept from view to view (a view finding them in use takes fresh ones).
    slab: Mutex<SlabScratch>,
    /// The instruction set of the hot loops ([`isa`]).
    isa: Isa,
    /// Kernel tables of the kernels rendered so far, most recent first (at most
    /// [`KEPT_TABLES`]): tabulating a kernel evaluates it 4096 times per grid unit of its
    /// half width (14 k exponentials for es:7), 0.10, 0.14 and 0.27 ms for es:5, es:7 and
    /// es:8 on one core, which every view paid before its sampling started (BENCHMARKS.md,
    /// "Kernel tables kept from view to view").
    tables: Mutex<Vec<Arc<KernelTable>>>,
}

/// Runs `f`, a view's render, on a thread of rayon's pool (at once where it is already on
/// one): its three to five parallel loops (sampling, the slab's combine, the inverse FFT's two
/// passes) then split from a worker, instead of each being handed into the pool from outside
/// it and waited for (BENCHMARKS.md, "A view's loops run inside the pool").
pub(crate) fn in_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    if rayon::current_thread_index().is_some() {
        f()
    } else {
        rayon::scope(|_| f())
    }
}

/// Kernel tables a [`Projector`] keeps (one per kernel; a store has one kernel).
const KEPT_TABLES: usize = 4;

impl Default for Projector {
    fn default() -> Self {
        Projector::with_voxel_model(VoxelModel::BandLimited)
    }
}

struct Plans {
    complex: FftPlanner<f32>,
    real: RealFftPlanner<f32>,
}

impl Default for Plans {
    fn default() -> Self {
        Plans {
            complex: FftPlanner::new(),
            real: RealFftPlanner::new(),
        }
    }
}

impl Projector {
    pub fn new() -> Self {
        Self::default()
    }

    /// A projector whose images are projections of `model`.
    pub fn with_voxel_model(model: VoxelModel) -> Self {
        Projector {
            plans: Mutex::default(),
            model,
            slab: Mutex::default(),
            isa: Isa::selected(),
            tables: Mutex::default(),
        }
    }

    /// The table of `kernel`, made once per projector and kept (see [`Projector::tables`]).
    fn table(&self, kernel: fvr_spectrum::Kernel) -> Arc<KernelTable> {
        let mut kept = self.tables.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(i) = kept.iter().position(|t| t.kernel() == kernel) {
            let table = kept.remove(i);
            kept.insert(0, Arc::clone(&table));
            return table;
        }
        let table = Arc::new(KernelTable::new(kernel));
        kept.insert(0, Arc::clone(&table));
        kept.truncate(KEPT_TABLES);
        table
    }

    /// The same projector with its hot loops run in `isa`, or None where this CPU (or this
    /// build) cannot run it. For comparisons: the default, [`Isa::selected`], is the widest.
    pub fn with_isa(mut self, isa: Isa) -> Option<Self> {
        isa.available().then(|| {
            self.isa = isa;
            self
        })
    }

    /// The instruction set its hot loops run.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// The voxel model it renders.
    pub fn voxel_model(&self) -> VoxelModel {
        self.model
    }

    fn plan(
        &self,
        mx: usize,
        my: usize,
    ) -> (
        Arc<dyn rustfft::Fft<f32>>,
        Arc<dyn realfft::ComplexToReal<f32>>,
    ) {
        let mut p = self.plans.lock().unwrap_or_else(|e| e.into_inner());
        (p.complex.plan_fft_inverse(my), p.real.plan_fft_inverse(mx))
    }

    /// The image on `grid` from a filled half slice: inverse FFT along b, then c2r along a for
    /// the rows the crop needs, cropped around the centre pixel.
    fn image(&self, mut slice: Vec<Complex32>, sp: &SliceParams, grid: &ImageGrid) -> Vec<f32> {
        let (mx, my, hx) = (sp.mx, sp.my, sp.half_columns());
        let (ifft_y, c2r) = self.plan(mx, my);
        // Inverse along the b (up) axis, contiguous per column.
        slice.par_chunks_mut(my).for_each_init(
            || vec![Complex32::new(0.0, 0.0); ifft_y.get_inplace_scratch_len()],
            |scratch, col| ifft_y.process_with_scratch(col, scratch),
        );
        let (cxi, cyi) = sp.centre;
        let columns: Vec<Option<usize>> = (0..grid.width)
            .map(|col| period_index(col as isize - cxi as isize, mx))
            .collect();
        let mut data = vec![0.0f32; grid.width * grid.height];
        data.par_chunks_mut(grid.width).enumerate().for_each_init(
            || {
                (
                    c2r.make_input_vec(),
                    c2r.make_output_vec(),
                    c2r.make_scratch_vec(),
                )
            },
            |(input, output, scratch), (row, out)| {
                let j = grid.height - 1 - row; // rows counted from the bottom (growing along up)
                let Some(my_idx) = period_index(j as isize - cyi as isize, my) else {
                    return; // outside the volume's shadow: zero
                };
                for a in 0..hx {
                    input[a] = slice[a * my + my_idx];
                }
                input[0].im = 0.0;
                if mx % 2 == 0 {
                    input[hx - 1].im = 0.0;
                }
                // The DC and Nyquist imaginary parts are zeroed above, so the only error realfft
                // can report is impossible here.
                let _ = c2r.process_with_scratch(input, output, scratch);
                let f = sp.value_factor;
                for (o, idx) in out.iter_mut().zip(&columns) {
                    if let Some(i) = idx {
                        *o = if f == 1.0 {
                            output[*i]
                        } else {
                            (output[*i] as f64 * f) as f32
                        };
                    }
                }
            },
        );
        data
    }

    /// The projection for `basis` on `grid` of Σ_b `weights[b]`·band_b.
    ///
    /// For X-ray mode pass one band with weight 1: each pixel is then the line integral of ρ in
    /// world units.
    ///
    /// # Errors
    /// [`RenderError::Weights`] when `weights` does not hold one weight per band;
    /// [`RenderError::Source`] when the source delivered data that failed its checks (a
    /// corrupt store brick): the image is then not returned.
    pub fn render<S: SpectrumSource + ?Sized>(
        &self,
        src: &S,
        weights: &[f32],
        basis: &ViewBasis,
        grid: &ImageGrid,
    ) -> Result<Rendered, RenderError> {
        check_weights(src, weights)?;
        let image = in_pool(|| self.render_unchecked(src, weights, basis, grid));
        src.failure().map_err(RenderError::Source)?;
        Ok(image)
    }

    /// [`render`](Self::render) without asking the source for failures (the batch pass asks
    /// once for all its views).
    fn render_unchecked<S: SpectrumSource + ?Sized>(
        &self,
        src: &S,
        weights: &[f32],
        basis: &ViewBasis,
        grid: &ImageGrid,
    ) -> Rendered {
        self.render_by(src, weights, basis, grid, BandPath::Auto).0
    }

    /// [`render_unchecked`](Self::render_unchecked) by `path`; also says whether the bands were
    /// combined over the slab (only for several bands in one contiguous slice).
    fn render_by<S: SpectrumSource + ?Sized>(
        &self,
        src: &S,
        weights: &[f32],
        basis: &ViewBasis,
        grid: &ImageGrid,
        path: BandPath,
    ) -> (Rendered, bool) {
        let meta = src.meta();
        let started = std::time::Instant::now();
        let sp = SliceParams::new(src, basis, grid, self.model, weights);
        let table = self.table(meta.kernel);
        let table = &*table;
        // Slice, stored column-major: for each kx-like index a (0..=Mx/2) the My values of b.
        let mut slice = vec![Complex32::new(0.0, 0.0); sp.half_columns() * sp.my];
        let slab = match path {
            BandPath::Auto => meta.kernel.width() >= SLAB_MIN_WIDTH,
            BandPath::Slab => true,
            BandPath::PerTap => false,
        };
        let slab_data = src.contiguous().filter(|_| slab && weights.len() > 1);
        let (mut slab_seconds, mut slab_points) = ([0.0; 2], 0);
        match slab_data {
            Some(data) => {
                let mut own = None;
                let mut kept = self.slab.try_lock();
                let scratch = match kept.as_deref_mut() {
                    Ok(kept) => kept,
                    Err(_) => own.insert(SlabScratch::default()),
                };
                (slab_seconds, slab_points) = by_kernel_width!(
                    meta.kernel.width(),
                    fill_slice_slab::<S>(
                        src, data, table, weights, &sp, &mut slice, scratch, self.isa
                    )
                );
            }
            None => by_kernel_width!(
                meta.kernel.width(),
                fill_slice::<S>(src, table, weights, None, &sp, &mut slice, self.isa)
            ),
        }
        let mut image = self.finish(slice, &sp, grid, started.elapsed().as_secs_f64());
        image.slab_seconds = slab_seconds;
        image.slab_points = slab_points;
        (image, slab_data.is_some())
    }

    /// The rendered view from its filled half slice (timing the inverse FFT and crop).
    fn finish(
        &self,
        slice: Vec<Complex32>,
        sp: &SliceParams,
        grid: &ImageGrid,
        slice_seconds: f64,
    ) -> Rendered {
        let started = std::time::Instant::now();
        let data = self.image(slice, sp, grid);
        Rendered {
            width: grid.width,
            height: grid.height,
            data,
            slice_seconds,
            slab_seconds: [0.0; 2],
            slab_points: 0,
            ifft_seconds: started.elapsed().as_secs_f64(),
            period: [sp.mx, sp.my],
        }
    }
}
