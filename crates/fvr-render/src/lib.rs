//! The slicer and projector: the central slice of a half spectrum perpendicular to the view,
//! sampled by kernel interpolation, weighted per band, and inverse-transformed to an image.
//!
//! By the Fourier projection-slice theorem the 2D spectrum of the projection along `forward`
//! is the 3D spectrum on the plane through the origin spanned by `right` and `up`. The image
//! is the band-limited, periodic reconstruction of that projection on an Mx×My grid of the
//! output's pixel size, cropped to W×H (see [`image_fft_sizes`] for how Mx, My are chosen).

pub mod mode;
pub use mode::RenderMode;

use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_spectrum::{fast_size, SpectrumSource};
use rayon::prelude::*;
use realfft::RealFftPlanner;
use rustfft::num_complex::Complex32;
use rustfft::FftPlanner;
use std::f64::consts::PI;
use std::sync::Arc;
use std::sync::Mutex;

/// A rendered image, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Rendered {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
    /// Seconds spent sampling the slice (interpolation and band weighting).
    pub slice_seconds: f64,
    /// Seconds spent in the inverse 2D FFT and the crop.
    pub ifft_seconds: f64,
}

/// Slice columns (a) and rows (b) sampled together; see `Projector::render`.
const TILE_A: usize = 8;
const TILE_B: usize = 8;

/// Extra samples of image period beyond the projected support, so the periodic copies of a
/// projection's tails stay out of the crop.
const PERIOD_MARGIN: usize = 4;

/// The image FFT size along one image axis (`axis` = right or up).
///
/// The image period M·p must hold the crop and the projected support without overlap of the
/// periodic copies: M ≥ W/2 + S/(2p) + margin, S = Σ_d |axis_d|·(N_d + 1)·s_d.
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
    let need = (extent as f64 / 2.0 + support / (2.0 * pixel)).ceil() as usize + PERIOD_MARGIN;
    fast_size(need.max(extent))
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

/// Renders views of spectra; holds the FFT plans so repeated views of one size plan once.
#[derive(Default)]
pub struct Projector {
    plans: Mutex<Plans>,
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

    /// The projection for `basis` on `grid` of Σ_b weights[b]·band_b.
    ///
    /// For X-ray mode pass one band with weight 1: each pixel is then the line integral of ρ in
    /// world units.
    pub fn render<S: SpectrumSource + ?Sized>(
        &self,
        src: &S,
        weights: &[f32],
        basis: &ViewBasis,
        grid: &ImageGrid,
    ) -> Rendered {
        let meta = src.meta();
        assert_eq!(weights.len(), meta.band_count(), "one weight per band");
        let (mx, my) = image_fft_sizes(src, basis, grid);
        let hx = mx / 2 + 1;
        let p = grid.pixel;

        // Phase that moves the result from the spectrum grid's origin to the world origin
        // (centre offset e of the voxels) and from the FFT's sample 0 to the crop's centre
        // (half-pixel offset δ when W or H is even): exp(2πi(ξ1·α + ξ2·β)).
        let e = meta.centre_offset();
        let cxi = ((grid.width - 1) / 2) as f64;
        let cyi = ((grid.height - 1) / 2) as f64;
        let dx = (cxi - (grid.width as f64 - 1.0) / 2.0) * p;
        let dy = (cyi - (grid.height as f64 - 1.0) / 2.0) * p;
        let alpha = dx
            - (0..3)
                .map(|d| basis.right[d] * meta.spacing[d] * e[d])
                .sum::<f64>();
        let beta = dy
            - (0..3)
                .map(|d| basis.up[d] * meta.spacing[d] * e[d])
                .sum::<f64>();

        let voxel_volume: f64 = meta.spacing.iter().product();
        let scale = voxel_volume / (mx as f64 * my as f64 * p * p);

        let started = std::time::Instant::now();
        let table = KernelTable::new(meta.kernel);
        // The phase is separable, exp(2πi·ξ1·α)·exp(2πi·ξ2·β): one factor per column and one
        // per row instead of a sin/cos per sample. The scale rides on the column factor.
        let phase = |t: f64| {
            let (s, c) = (2.0 * PI * t).sin_cos();
            Complex32::new(c as f32, s as f32)
        };
        let row_phases: Vec<Complex32> = (0..my)
            .map(|b| {
                let bs = if b < my.div_ceil(2) {
                    b as f64
                } else {
                    b as f64 - my as f64
                };
                phase(bs / (my as f64 * p) * beta)
            })
            .collect();
        // Slice, stored column-major: for each kx-like index a (0..=Mx/2) the My values of b.
        let mut slice = vec![Complex32::new(0.0, 0.0); hx * my];
        // Work in tiles of TILE_A columns × TILE_B rows: neighbouring samples of the plane share
        // most of their kernel taps, so a tile's taps stay in cache while it is sampled, whatever
        // the view's orientation relative to the stored rows.
        slice
            .par_chunks_mut(TILE_A * my)
            .enumerate()
            .for_each(|(group, cols)| {
                let mut sampler = Sampler::new(src, &table);
                let a0 = group * TILE_A;
                let ncols = cols.len() / my;
                let col_phases: Vec<Complex32> = (0..ncols)
                    .map(|t| phase((a0 + t) as f64 / (mx as f64 * p) * alpha) * scale as f32)
                    .collect();
                for b0 in (0..my).step_by(TILE_B) {
                    for (t, col) in cols.chunks_mut(my).enumerate() {
                        let xi1 = (a0 + t) as f64 / (mx as f64 * p);
                        let mut at = |bs: f64, b: usize| {
                            let xi2 = bs / (my as f64 * p);
                            let k: [f64; 3] =
                                std::array::from_fn(|d| xi1 * basis.right[d] + xi2 * basis.up[d]);
                            let row_phase = if b < my {
                                row_phases[b]
                            } else {
                                phase(xi2 * beta)
                            };
                            sampler.sample(k, weights) * (col_phases[t] * row_phase)
                        };
                        let b1 = (b0 + TILE_B).min(my);
                        for (b, out) in col.iter_mut().enumerate().take(b1).skip(b0) {
                            *out = if my % 2 == 0 && b == my / 2 {
                                // The Nyquist row stands for +My/2 and −My/2 at once: the
                                // band-limited reconstruction takes the mean of both. (The
                                // Nyquist column a = Mx/2 needs no such care: the real inverse
                                // FFT keeps only its real part, the same mean by symmetry.)
                                let half = (my / 2) as f64;
                                (at(half, usize::MAX) + at(-half, b)) * 0.5
                            } else {
                                let bs = if b < my.div_ceil(2) {
                                    b as f64
                                } else {
                                    b as f64 - my as f64
                                };
                                at(bs, b)
                            };
                        }
                    }
                }
            });

        let slice_seconds = started.elapsed().as_secs_f64();
        let started = std::time::Instant::now();
        let (ifft_y, c2r) = self.plan(mx, my);
        // Inverse along the b (up) axis, contiguous per column.
        slice.par_chunks_mut(my).for_each_init(
            || vec![Complex32::new(0.0, 0.0); ifft_y.get_inplace_scratch_len()],
            |scratch, col| ifft_y.process_with_scratch(col, scratch),
        );
        // c2r along a for the H rows the crop needs.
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
                let my_idx = (j as isize - cyi as isize).rem_euclid(my as isize) as usize;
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
                for (col, o) in out.iter_mut().enumerate() {
                    let mx_idx = (col as isize - cxi as isize).rem_euclid(mx as isize) as usize;
                    *o = output[mx_idx];
                }
            },
        );
        Rendered {
            width: grid.width,
            height: grid.height,
            data,
            slice_seconds,
            ifft_seconds: started.elapsed().as_secs_f64(),
        }
    }
}

/// Views complex values as their interleaved (re, im) floats.
#[inline]
fn as_floats(c: &[Complex32]) -> &[f32] {
    // SAFETY: `Complex<f32>` is `#[repr(C)]` with fields `re` and `im` of type f32, so a slice
    // of n of them is 2n contiguous, aligned f32 values borrowed for the same lifetime.
    unsafe { std::slice::from_raw_parts(c.as_ptr().cast::<f32>(), c.len() * 2) }
}

/// Kernel weights by table lookup: the Kaiser–Bessel and exponential-of-semicircle kernels
/// cost a Bessel series or an exp and a sqrt per tap, which would dominate the slicer. ψ is
/// tabulated at TABLE_STEPS points per grid unit and interpolated linearly: the error is
/// below 1e-7 of the peak (h²/8·max|ψ''| with h = 1/4096), under f32 resolution.
pub struct KernelTable {
    kernel: fvr_spectrum::Kernel,
    values: Vec<f32>,
    peak: f32,
}

const TABLE_STEPS: f64 = 4096.0;

impl KernelTable {
    pub fn new(kernel: fvr_spectrum::Kernel) -> Self {
        let values = match kernel {
            fvr_spectrum::Kernel::KaiserBessel { .. }
            | fvr_spectrum::Kernel::ExpSemicircle { .. } => {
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
        }
    }

    /// As [`fvr_spectrum::Kernel::weights`], from the table where there is one.
    #[inline]
    fn weights(&self, g: f64, w: &mut [f32]) -> i64 {
        if let fvr_spectrum::Kernel::Linear = self.kernel {
            // The hot case of fast previews: two taps, no table. (`floor_fast` because without
            // SSE4.1 in the baseline target f64::floor is a libm call.)
            let f = floor_fast(g);
            let t = (g - f as f64) as f32;
            w[0] = 1.0 - t;
            w[1] = t;
            return f;
        }
        if self.values.is_empty() {
            return self.kernel.weights(g, w);
        }
        let width = self.kernel.width() as f64;
        let first = -floor_fast(width / 2.0 - g); // ⌈g − W/2⌉, as Kernel::first_tap
        let peak = self.peak;
        for (t, wt) in w.iter_mut().enumerate() {
            let x = (g - (first + t as i64) as f64).abs() * TABLE_STEPS;
            let i = x as usize;
            *wt = if i + 1 < self.values.len() {
                let f = (x - i as f64) as f32;
                (self.values[i] * (1.0 - f) + self.values[i + 1] * f) * peak
            } else {
                0.0
            };
        }
        first
    }
}

/// ⌊x⌋ for |x| < 2^52 without a libm call.
#[inline]
fn floor_fast(x: f64) -> i64 {
    let t = x as i64; // truncates toward zero
    t - ((t as f64) > x) as i64
}

/// Samples a spectrum at arbitrary frequencies with its kernel.
struct Sampler<'a, S: SpectrumSource + ?Sized> {
    src: &'a S,
    width: usize,
    table: &'a KernelTable,
    yi: Vec<usize>,
    zi: Vec<usize>,
    wx: Vec<f32>,
    wy: Vec<f32>,
    wz: Vec<f32>,
    acc: Vec<f32>,
}

impl<'a, S: SpectrumSource + ?Sized> Sampler<'a, S> {
    fn new(src: &'a S, table: &'a KernelTable) -> Self {
        let m = src.meta();
        let w = m.kernel.width();
        Sampler {
            src,
            table,
            yi: vec![0; w],
            zi: vec![0; w],
            width: w,
            wx: vec![0.0; w],
            wy: vec![0.0; w],
            wz: vec![0.0; w],
            acc: vec![0.0; 2 * m.band_count()],
        }
    }

    /// Σ_b weights[b]·G_b(κ) at world frequency `k` (cycles per world unit), G the DTFT of the
    /// voxels relative to the padded grid's origin; zero outside the voxel grid's band
    /// (|k_d·s_d| > ½), where the volume as a band-limited function has no content.
    #[inline]
    fn sample(&mut self, k: [f64; 3], weights: &[f32]) -> Complex32 {
        let m = self.src.meta();
        let mut g = [0.0f64; 3];
        for d in 0..3 {
            let kappa = k[d] * m.spacing[d];
            if kappa.abs() > 0.5 + 1e-12 {
                return Complex32::new(0.0, 0.0);
            }
            g[d] = kappa * m.padded[d] as f64;
        }
        // Only kx ≥ 0 is stored: G(−κ) = conj G(κ) for a real volume.
        let conj = g[0] < 0.0;
        if conj {
            g = [-g[0], -g[1], -g[2]];
        }
        let fx = self.table.weights(g[0], &mut self.wx);
        let fy = self.table.weights(g[1], &mut self.wy);
        let fz = self.table.weights(g[2], &mut self.wz);
        let bands = m.band_count();
        let h = m.halo() as i64;
        let [_, n1, n2] = m.padded;
        // Accumulate re and im of every band as one contiguous f32 run, so each tap is a
        // vectorisable multiply-add over 2·bands floats.
        let acc = &mut self.acc;
        acc.iter_mut().for_each(|a| *a = 0.0);
        let c0 = (fx + h) as usize;
        let run = 2 * bands;
        // Periodic wrap of the y and z taps, once per sample rather than once per tap row.
        for t in 0..self.width {
            self.yi[t] = (fy + t as i64).rem_euclid(n1 as i64) as usize;
            self.zi[t] = (fz + t as i64).rem_euclid(n2 as i64) as usize;
        }
        for (&wz, &z) in self.wz.iter().zip(&self.zi) {
            if wz == 0.0 {
                continue;
            }
            for (&wy, &y) in self.wy.iter().zip(&self.yi) {
                let wyz = wy * wz;
                if wyz == 0.0 {
                    continue;
                }
                let row = self.src.row(y, z);
                let taps = as_floats(&row[c0 * bands..(c0 + self.width) * bands]);
                for (tap, &wx) in taps.chunks_exact(run).zip(&self.wx) {
                    let w = wx * wyz;
                    for (a, v) in acc.iter_mut().zip(tap) {
                        *a += w * v;
                    }
                }
            }
        }
        let mut v = Complex32::new(0.0, 0.0);
        for (pair, w) in acc.chunks_exact(2).zip(weights) {
            v.re += pair[0] * w;
            v.im += pair[1] * w;
        }
        if conj {
            v.conj()
        } else {
            v
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn floor_fast_matches_floor() {
        for x in [
            -2.5,
            -2.0,
            -1e-9,
            0.0,
            1e-9,
            0.5,
            1.0,
            3.999,
            1e6 + 0.5,
            -1e6 - 0.5,
        ] {
            assert_eq!(super::floor_fast(x), x.floor() as i64, "{x}");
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
                let fa = table.weights(g, &mut a);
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
