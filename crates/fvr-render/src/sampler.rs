//! Sampling a half spectrum on the slice plane: kernel weights, tap planning and reading.
//!
//! `Sampler::plan` locates and weights a sample's taps and hints their rows to the cache; the
//! sample is read LOOKAHEAD samples later, while later samples are being planned. Hinting the
//! taps well before reading them lets the memory loads of many samples overlap instead of
//! waiting on one another, which is what limits a slicer whose spectrum is far larger than
//! the caches.
//!
//! The sampler is generic over the kernel width `W` so that every per-tap loop has a
//! compile-time trip count (unrolled, no bounds checks, weights in registers); `render`
//! dispatches once per view on the kernel's width.

use crate::lanes::Lanes;
use crate::slab::Slab;
use fvr_core::math::{floor_fast, round_fast};
use fvr_core::VoxelModel;
use fvr_spectrum::{Kernel, SpectrumSource};
use rustfft::num_complex::Complex32;

/// Views complex values as their interleaved (re, im) floats.
#[inline]
pub(crate) fn as_floats(c: &[Complex32]) -> &[f32] {
    // SAFETY: `Complex<f32>` is `#[repr(C)]` with fields `re` and `im` of type f32, so a slice
    // of n of them is 2n contiguous, aligned f32 values borrowed for the same lifetime.
    unsafe { std::slice::from_raw_parts(c.as_ptr().cast::<f32>(), c.len() * 2) }
}

/// Kernel weights by table lookup: the Kaiser–Bessel and exponential-of-semicircle kernels
/// cost a Bessel series or an exp and a sqrt per tap, which would dominate the slicer. ψ is
/// tabulated at TABLE_STEPS points per grid unit and interpolated linearly: the error,
/// h²/8·max|ψ''| with h = 1/4096, is below 1.5e-7 of the peak for every kernel from width 4 up
/// (measured, `every_instruction_set_weights_are_the_kernel`); es:2 and es:3, whose ψ'' grows
/// large near the support's edge, reach 7e-6 there. The last step before the edge is not
/// interpolated but evaluated directly: the Kaiser–Bessel and exponential-of-semicircle
/// kernels jump to 0 within it (the latter at its guard, [`fvr_spectrum::ES_EDGE_GUARD`]),
/// which a linear step would smear over its taps. The wide instruction sets evaluate the
/// exponential of semicircle directly instead (`Lanes::weights`).
pub struct KernelTable {
    kernel: Kernel,
    values: Vec<f32>,
    peak: f32,
    /// Table offsets from here to the support's edge (the last step) are evaluated directly.
    last_step: f64,
}

const TABLE_STEPS: f64 = 4096.0;

impl KernelTable {
    pub fn new(kernel: Kernel) -> Self {
        let values = match kernel {
            Kernel::KaiserBessel { .. } | Kernel::ExpSemicircle { .. } => {
                let half = kernel.width() as f64 / 2.0;
                let n = (half * TABLE_STEPS).ceil() as usize + 2;
                // Normalised to a peak of 1 (a Kaiser–Bessel peak I₀(β) is ~1e5); `weights`
                // multiplies the peak back.
                let peak = kernel.value(0.0);
                (0..n)
                    .map(|i| (kernel.value(i as f64 / TABLE_STEPS) / peak) as f32)
                    .collect()
            }
            _ => Vec::new(),
        };
        KernelTable {
            kernel,
            values,
            peak: kernel.value(0.0) as f32,
            last_step: kernel.width() as f64 / 2.0 * TABLE_STEPS - 1.0,
        }
    }

    /// The kernel it tabulates.
    pub(crate) fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// β of an exponential-of-semicircle kernel (evaluated directly by the wide instruction
    /// sets, [`crate::lanes::Lanes::weights`]), None for the other kernels.
    #[inline(always)]
    pub(crate) fn exp_semicircle_beta(&self) -> Option<f64> {
        match self.kernel {
            Kernel::ExpSemicircle { beta, .. } => Some(beta),
            _ => None,
        }
    }

    /// The first grid index of the taps [`weights`](Self::weights) gives for `g`.
    #[inline(always)]
    pub(crate) fn first_tap<const W: usize>(&self, g: f64) -> i64 {
        if W == 2 {
            if let Kernel::Linear = self.kernel {
                return floor_fast(g);
            }
        }
        if self.values.is_empty() {
            return self.kernel.first_tap(g);
        }
        -floor_fast(W as f64 / 2.0 - g) // ⌈g − W/2⌉, as Kernel::first_tap
    }

    /// As [`Kernel::weights`] for a kernel of width `W`, from the table where there is one.
    #[inline(always)]
    pub(crate) fn weights<const W: usize>(&self, g: f64, w: &mut [f32; W]) -> i64 {
        if W == 2 {
            if let Kernel::Linear = self.kernel {
                // The hot case of fast previews: two taps, no table. (`floor_fast` because
                // without SSE4.1 in the baseline target f64::floor is a libm call.)
                let f = floor_fast(g);
                let t = (g - f as f64) as f32;
                w[0] = 1.0 - t;
                w[1] = t;
                return f;
            }
        }
        if self.values.is_empty() {
            return self.kernel.weights(g, w);
        }
        let first = self.first_tap::<W>(g);
        let peak = self.peak;
        for (t, wt) in w.iter_mut().enumerate() {
            let d = g - (first + t as i64) as f64;
            let x = d.abs() * TABLE_STEPS;
            let i = x as usize;
            *wt = match (self.values.get(i), self.values.get(i + 1)) {
                (Some(&a), Some(&b)) if x < self.last_step => {
                    let f = (x - i as f64) as f32;
                    (a * (1.0 - f) + b * f) * peak
                }
                // The last step (where the kernel jumps to 0), and beyond it.
                _ => self.kernel.value(d) as f32,
            };
        }
        first
    }
}

/// Samples planned ahead of the one being read (see `Sampler::plan`). Measured on
/// 256³ linear X-ray and 128³ contour L = 4 (BENCHMARKS.md): 8–24 are within noise of each
/// other, 64 and 128 were 10–20 % slower.
const LOOKAHEAD: usize = 16;

/// Whether samples over a combined slab hint their tap rows too (the slab is small enough
/// to stay mostly in the caches).
const SLAB_PREFETCH: bool = true;

/// A sample whose taps are located and weighted, waiting to be read: tap rows (z index t,
/// y index u), columns `col..col + W` of each.
#[derive(Clone, Copy)]
struct Planned<const W: usize> {
    /// Where the sample goes in the output slice.
    slot: usize,
    /// Phase, scale (and ½ for a Nyquist half) applied to the sample.
    factor: Complex32,
    /// The sample is the conjugate of the stored half's value at the mirrored frequency.
    conj: bool,
    /// First stored column of the x taps (halo included).
    col: usize,
    /// Tap row (t, u): for a contiguous source (or a combined slab) the offset of its first tap
    /// (column `col`) in the source's samples (the slab's values); otherwise the row's index
    /// z·n1 + y (both wrapped into the grid).
    row: [[usize; W]; W],
    wx: [f32; W],
    wy: [f32; W],
    wz: [f32; W],
}

impl<const W: usize> Planned<W> {
    const EMPTY: Self = Planned {
        slot: 0,
        factor: Complex32::new(0.0, 0.0),
        conj: false,
        col: 0,
        row: [[0; W]; W],
        wx: [0.0; W],
        wy: [0.0; W],
        wz: [0.0; W],
    };
}

/// Samples a spectrum with its kernel of width `W` through a look-ahead window (see the module
/// docs).
///
/// One-band reads from memory (X-ray, a combined slab) sum their taps with `L`'s instruction
/// set ([`crate::lanes`]); a `Sampler<_, _, L>` may only be made where `L` is available.
pub(crate) struct Sampler<'a, S: SpectrumSource + ?Sized, const W: usize, L: Lanes> {
    src: &'a S,
    /// The source's samples when it holds them in one slice, or a view's combined slab.
    data: Option<&'a [Complex32]>,
    /// For a combined slab ([`Sampler::over_slab`]): where each stored row's column 0 is in
    /// `data` ([`Slab::base`]).
    row_base: Option<&'a [usize]>,
    /// Values per stored row and per z plane.
    row_stride: usize,
    plane_stride: usize,
    bands: usize,
    table: &'a KernelTable,
    spacing: [f64; 3],
    padded: [f64; 3],
    halo: i64,
    n1: i64,
    n2: i64,
    /// Per-band weights of the view.
    weights: &'a [f32],
    model: VoxelModel,
    /// The look-ahead window: sample number i is planned into `ring[i % LOOKAHEAD]`, once the
    /// sample planned LOOKAHEAD before it has been read out of that entry.
    ring: [Planned<W>; LOOKAHEAD],
    /// Samples planned so far.
    planned: usize,
    acc: Vec<f32>,
    lanes: std::marker::PhantomData<L>,
}

impl<'a, S: SpectrumSource + ?Sized, const W: usize, L: Lanes> Sampler<'a, S, W, L> {
    pub(crate) fn new(
        src: &'a S,
        table: &'a KernelTable,
        weights: &'a [f32],
        model: VoxelModel,
    ) -> Self {
        let m = src.meta();
        debug_assert_eq!(m.kernel.width(), W);
        let row_stride = m.row_len() * m.band_count();
        Sampler {
            src,
            data: src.contiguous(),
            row_base: None,
            row_stride,
            plane_stride: row_stride * m.padded[1],
            bands: m.band_count(),
            table,
            spacing: m.spacing,
            padded: m.padded.map(|n| n as f64),
            halo: m.halo() as i64,
            n1: m.padded[1] as i64,
            n2: m.padded[2] as i64,
            weights,
            model,
            ring: [Planned::EMPTY; LOOKAHEAD],
            planned: 0,
            acc: vec![0.0; 2 * m.band_count()],
            lanes: std::marker::PhantomData,
        }
    }

    /// A sampler of `src`'s view whose bands are combined in `slab` ([`crate::slab`]): it reads
    /// the slab's one complex value per grid point as a one-band spectrum of weight 1.
    pub(crate) fn over_slab(
        src: &'a S,
        table: &'a KernelTable,
        slab: Slab<'a>,
        model: VoxelModel,
    ) -> Self {
        const ONE: &[f32] = &[1.0];
        let mut sampler = Self::new(src, table, ONE, model);
        sampler.data = Some(slab.values);
        sampler.row_base = Some(slab.base);
        sampler.bands = 1;
        sampler.acc = vec![0.0; 2];
        sampler
    }

    /// Plans the sample at world frequency `k` (cycles per world unit) for `slot`: the value
    /// there is G(κ)·T(κ), κ_d = k_d·s_d, G the DTFT of the voxels relative to the padded
    /// grid's origin and T the voxel model's transform ([`grid_coordinates`]); samples where
    /// the model has no content are not planned at all.
    ///
    /// The window entry this sample takes is first read out: the sample planned LOOKAHEAD
    /// earlier, so the taps of a sample are hinted to the cache that many samples before they
    /// are read, and reading one sample overlaps planning the next.
    #[inline(always)]
    pub(crate) fn plan(
        &mut self,
        k: [f64; 3],
        slot: usize,
        factor: Complex32,
        out: &mut [Complex32],
    ) {
        // SAFETY: a sampler is only made where `L` is available (the type's docs).
        let transform = |model, kappa| unsafe { L::model_transform(model, kappa) };
        let Some((g, conj, weight)) =
            grid_coordinates_by(k, self.spacing, self.padded, self.model, transform)
        else {
            return;
        };
        let entry = self.planned % LOOKAHEAD;
        if self.planned >= LOOKAHEAD {
            self.read(entry, out);
        }
        self.planned += 1;
        let s = &mut self.ring[entry];
        s.slot = slot;
        s.factor = factor * weight;
        s.conj = conj;
        // SAFETY: a sampler is only made where `L` is available (the type's docs).
        let [fx, fy, fz] = unsafe { L::weights(self.table, g, [&mut s.wx, &mut s.wy, &mut s.wz]) };
        s.col = (fx + self.halo) as usize;
        // Periodic wrap of the y and z taps, once per sample rather than once per tap row.
        let ys: [usize; W] = wrap_run(fy, self.n1);
        let zs: [usize; W] = wrap_run(fz, self.n2);
        match (self.data, self.row_base) {
            (Some(data), Some(base)) => {
                // A combined slab: the plan of this view located the rows and columns.
                for (rows, &z) in s.row.iter_mut().zip(&zs) {
                    let zo = z * self.n1 as usize;
                    for (row, &y) in rows.iter_mut().zip(&ys) {
                        *row = base[zo + y].wrapping_add(s.col);
                        if SLAB_PREFETCH {
                            fvr_spectrum::prefetch_run(data, *row, W);
                        }
                    }
                }
            }
            (Some(data), None) => {
                let run = W * self.bands;
                let col = s.col * self.bands;
                let ys = ys.map(|y| y * self.row_stride + col);
                for (rows, &z) in s.row.iter_mut().zip(&zs) {
                    let zo = z * self.plane_stride;
                    for (row, &y) in rows.iter_mut().zip(&ys) {
                        *row = zo + y;
                        fvr_spectrum::prefetch_run(data, *row, run);
                    }
                }
            }
            (None, _) => {
                for (rows, &z) in s.row.iter_mut().zip(&zs) {
                    let zo = z * self.n1 as usize;
                    for (row, &y) in rows.iter_mut().zip(&ys) {
                        *row = zo + y;
                    }
                }
            }
        }
    }

    /// Reads every sample still in the window into `out`, oldest first.
    pub(crate) fn finish(&mut self, out: &mut [Complex32]) {
        let waiting = self.planned.min(LOOKAHEAD);
        for i in self.planned - waiting..self.planned {
            self.read(i % LOOKAHEAD, out);
        }
        self.planned = 0;
    }

    /// Adds window entry `n`, Σ_b weights[b]·G_b times its factor, into its slot of `out`.
    #[inline(always)]
    fn read(&mut self, n: usize, out: &mut [Complex32]) {
        let s = &self.ring[n];
        let n1 = self.n1 as usize;
        let mut v = if let (1, Some(data)) = (self.weights.len(), self.data) {
            // SAFETY: a sampler is only made where `L` is available (the type's docs).
            unsafe { L::sample::<W>(data, &s.row, &s.wx, &s.wy, &s.wz) * self.weights[0] }
        } else if self.weights.len() == 1 {
            read_one(self.src, self.data, n1, s) * self.weights[0]
        } else {
            read_bands(self.src, self.data, n1, s, self.weights, &mut self.acc)
        };
        if s.conj {
            v = v.conj();
        }
        out[s.slot] += v * s.factor;
    }
}

/// `f` of the samples of tap row `row` of `s` (`len` values from column `s.col`, see
/// [`Planned::row`]).
#[inline(always)]
fn with_tap_row<S: SpectrumSource + ?Sized, const W: usize, R>(
    src: &S,
    data: Option<&[Complex32]>,
    n1: usize,
    s: &Planned<W>,
    row: usize,
    len: usize,
    f: impl FnOnce(&[Complex32]) -> R,
) -> R {
    match data {
        Some(data) => f(&data[row..row + len]),
        None => {
            let first = s.col * (len / W);
            f(&src.row(row % n1, row / n1)[first..first + len])
        }
    }
}

/// Σ_(t,u,x) wz_t·wy_u·wx_x·G(t, u, x) of one band, accumulated one tap row at a time, in
/// registers.
///
/// Kernels wider than 2 sum the tap rows column by column with their y·z weights first,
/// S_x = Σ_(t,u) wz_t·wy_u·G(t, u, x), a multiply-add of whole rows (two taps per 128-bit
/// vector, no horizontal sum per row), then v = Σ_x wx_x·S_x: es:7 takes 22 % fewer
/// instructions than with a dot product per row. For linear's two taps the dot product per
/// row is 4 % fewer (callgrind, five 128³ views).
pub(crate) struct OneBandSum<const W: usize> {
    /// S_x as interleaved (re, im) floats, 2W of them used (W ≤ 16): one flat run, so a
    /// row's multiply-add is a few whole vectors at the build's width, not one per complex.
    cols: [f32; 32],
    v: Complex32,
}

impl<const W: usize> OneBandSum<W> {
    #[inline(always)]
    pub(crate) fn new() -> Self {
        OneBandSum {
            cols: [0.0; 32],
            v: Complex32::new(0.0, 0.0),
        }
    }

    /// Adds the W taps of one row with the row's weight wy·wz.
    #[inline(always)]
    pub(crate) fn add_row(&mut self, taps: &[Complex32], wx: &[f32; W], wyz: f32) {
        if W <= 2 {
            let mut r = Complex32::new(0.0, 0.0);
            for (tap, &w) in taps.iter().zip(wx) {
                r += tap * w;
            }
            self.v += r * wyz;
        } else {
            let f = &as_floats(&taps[..W])[..2 * W];
            for (c, &x) in self.cols[..2 * W].iter_mut().zip(f) {
                *c += x * wyz;
            }
        }
    }

    /// The sum of every row added.
    #[inline(always)]
    pub(crate) fn total(&self, wx: &[f32; W]) -> Complex32 {
        if W <= 2 {
            return self.v;
        }
        let mut v = Complex32::new(0.0, 0.0);
        for (c, &w) in self.cols[..2 * W].chunks_exact(2).zip(wx) {
            v.re += c[0] * w;
            v.im += c[1] * w;
        }
        v
    }
}

/// One band (X-ray), see [`OneBandSum`].
#[inline(always)]
fn read_one<S: SpectrumSource + ?Sized, const W: usize>(
    src: &S,
    data: Option<&[Complex32]>,
    n1: usize,
    s: &Planned<W>,
) -> Complex32 {
    let mut sum = OneBandSum::<W>::new();
    for (rows, &wz) in s.row.iter().zip(&s.wz) {
        for (&row, &wy) in rows.iter().zip(&s.wy) {
            with_tap_row(src, data, n1, s, row, W, |taps| {
                sum.add_row(taps, &s.wx, wy * wz)
            });
        }
    }
    sum.total(&s.wx)
}

/// Several interleaved bands: re and im of every band accumulate as one contiguous f32 run in
/// `acc`, so each tap is a vectorisable multiply-add over 2·bands floats, and the band weights
/// are one dot product per sample.
#[inline(always)]
fn read_bands<S: SpectrumSource + ?Sized, const W: usize>(
    src: &S,
    data: Option<&[Complex32]>,
    n1: usize,
    s: &Planned<W>,
    weights: &[f32],
    acc: &mut [f32],
) -> Complex32 {
    let bands = weights.len();
    let run = 2 * bands;
    acc.fill(0.0);
    for (rows, &wz) in s.row.iter().zip(&s.wz) {
        for (&row, &wy) in rows.iter().zip(&s.wy) {
            let wyz = wy * wz;
            if wyz == 0.0 {
                continue;
            }
            with_tap_row(src, data, n1, s, row, W * bands, |values| {
                for (tap, &wx) in as_floats(values).chunks_exact(run).zip(&s.wx) {
                    let wt = wx * wyz;
                    for (a, v) in acc.iter_mut().zip(tap) {
                        *a += wt * v;
                    }
                }
            });
        }
    }
    let mut v = Complex32::new(0.0, 0.0);
    for (pair, wb) in acc.chunks_exact(2).zip(weights) {
        v.re += pair[0] * wb;
        v.im += pair[1] * wb;
    }
    v
}

/// The stored-half grid coordinates of world frequency `k` (cycles per world unit), whether
/// the value there is to be conjugated, and the voxel model's transform there (which
/// multiplies the sample); None where the model has no content (band-limited: outside the
/// voxel grid's band |κ_d| > ½, κ_d = k_d·s_d).
///
/// The voxels' DTFT is periodic in κ with period 1, so a frequency beyond the box (linear
/// model, pixels finer than the voxels) is read at κ wrapped into [−½, ½].
#[inline(always)]
pub(crate) fn grid_coordinates(
    k: [f64; 3],
    spacing: [f64; 3],
    padded: [f64; 3],
    model: VoxelModel,
) -> Option<([f64; 3], bool, f32)> {
    grid_coordinates_by(k, spacing, padded, model, VoxelModel::transform)
}

/// [`grid_coordinates`] with the model's transform computed by `transform` (an instruction
/// set's, [`Lanes::model_transform`]).
#[inline(always)]
pub(crate) fn grid_coordinates_by(
    k: [f64; 3],
    spacing: [f64; 3],
    padded: [f64; 3],
    model: VoxelModel,
    transform: impl FnOnce(VoxelModel, [f64; 3]) -> Option<f64>,
) -> Option<([f64; 3], bool, f32)> {
    let kappa: [f64; 3] = std::array::from_fn(|d| k[d] * spacing[d]);
    let weight = transform(model, kappa)?;
    let (g, conj) = stored_position(kappa, padded, model);
    Some((g, conj, weight as f32))
}

/// [`grid_coordinates`] without the model's transform (for the slab's plan, which needs
/// only where the taps are): the same coordinates and conjugation, None in the same places.
#[inline(always)]
pub(crate) fn grid_position(
    k: [f64; 3],
    spacing: [f64; 3],
    padded: [f64; 3],
    model: VoxelModel,
) -> Option<[f64; 3]> {
    let kappa: [f64; 3] = std::array::from_fn(|d| k[d] * spacing[d]);
    // The linear model has content everywhere (its transform, a product of sinc², is only
    // needed as a weight); the band-limited one's transform is a cheap test of the box.
    if model != VoxelModel::Linear {
        model.transform(kappa)?;
    }
    Some(stored_position(kappa, padded, model).0)
}

/// The stored-half grid coordinates of κ and whether to conjugate (see [`grid_coordinates`]).
#[inline(always)]
fn stored_position(kappa: [f64; 3], padded: [f64; 3], model: VoxelModel) -> ([f64; 3], bool) {
    let mut g: [f64; 3] = std::array::from_fn(|d| {
        let wrapped = match model {
            VoxelModel::BandLimited => kappa[d],
            // `round_fast`: f64::round is a libm call on the baseline target.
            VoxelModel::Linear => kappa[d] - round_fast(kappa[d]) as f64,
        };
        wrapped * padded[d]
    });
    // Only kx ≥ 0 is stored: G(−κ) = conj G(κ) for a real volume.
    let conj = g[0] < 0.0;
    if conj {
        g = [-g[0], -g[1], -g[2]];
    }
    (g, conj)
}

/// `i` modulo `n`. Taps leave the grid by at most a kernel width, so one add or subtract
/// nearly always does; tiny grids (an axis of 1 or 2) take the division.
#[inline(always)]
pub(crate) fn wrap(i: i64, n: i64) -> usize {
    let j = if i < 0 {
        i + n
    } else {
        i - n * (i >= n) as i64
    };
    if (0..n).contains(&j) {
        j as usize
    } else {
        i.rem_euclid(n) as usize
    }
}

/// The W consecutive grid indices from `first`, each modulo `n` (≥ 1): one general wrap, then
/// a branch-free step per tap (a successor of an index in 0..n is in 1..=n).
#[inline(always)]
pub(crate) fn wrap_run<const W: usize>(first: i64, n: i64) -> [usize; W] {
    let mut j = wrap(first, n) as i64;
    std::array::from_fn(|_| {
        let i = j as usize;
        j += 1;
        j -= n * (j == n) as i64;
        i
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn wrap_run_matches_rem_euclid() {
        for n in [1i64, 2, 3, 7, 512] {
            for first in [-20i64, -8, -1, 0, 1, 5, 6, 511, 515, 1030] {
                let got: [usize; 9] = super::wrap_run(first, n);
                let want: Vec<usize> = (0..9).map(|t| (first + t).rem_euclid(n) as usize).collect();
                assert_eq!(got.to_vec(), want, "n {n} first {first}");
            }
        }
    }

    /// The table (and the linear fast path) give the same interpolant as direct evaluation.
    #[test]
    fn table_weights_match_direct_evaluation() {
        for kernel in [
            fvr_spectrum::Kernel::Linear,
            fvr_spectrum::Kernel::Cubic,
            fvr_spectrum::Kernel::exp_semicircle(7, 2.0),
            fvr_spectrum::Kernel::kaiser_bessel(6, 1.5),
        ] {
            let table = super::KernelTable::new(kernel);
            let w = kernel.width();
            for g in [0.0, 0.3, 5.5, 17.999, -3.25] {
                let (mut a, mut b) = (vec![0.0f32; w], vec![0.0f32; w]);
                let fa = match w {
                    2 => table.weights::<2>(g, (&mut a[..]).try_into().unwrap()),
                    4 => table.weights::<4>(g, (&mut a[..]).try_into().unwrap()),
                    6 => table.weights::<6>(g, (&mut a[..]).try_into().unwrap()),
                    7 => table.weights::<7>(g, (&mut a[..]).try_into().unwrap()),
                    _ => unreachable!(),
                };
                let fb = kernel.weights(g, &mut b);
                // Interpolate a test signal: on grid points linear may pick the other pair of
                // taps (with weights 1 and 0), so compare interpolated values, not weights.
                let interp = |first: i64, ws: &[f32]| -> f64 {
                    ws.iter()
                        .enumerate()
                        .map(|(t, &x)| x as f64 * (0.7 * (first + t as i64) as f64).cos())
                        .sum()
                };
                let peak = kernel.value(0.0);
                let (va, vb) = (interp(fa, &a), interp(fb, &b));
                assert!(
                    (va - vb).abs() < 1e-6 * peak,
                    "{kernel} g {g}: {va} vs {vb}"
                );
            }
        }
    }
}
