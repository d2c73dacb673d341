//! The in-core forward transform: deapodize, centre in a zero-padded grid, 3D real-to-complex
//! FFT (x by realfft, or two bands at once through one complex rustfft FFT, then y and z by
//! rustfft in tiles of columns), and pack into the band-interleaved half spectrum with its
//! halo.

use crate::{Band, Deapodization, HalfSpectrum, Kernel, SpectrumError, SpectrumMeta};
use fvr_core::Progress;
use rayon::prelude::*;
use realfft::{RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};
use std::ops::Range;
use std::sync::Arc;

/// Columns gathered per strided FFT pass: DESIGN-NOTES measured 4–16 as best on this machine
/// (fewer columns waste the cache line, more thrash the L1).
const TILE: usize = 8;

/// Columns gathered per strided FFT pass by [`fft_columns`].
pub const COLUMN_TILE: usize = TILE;

/// Largest padded grid accepted in core (2^33 complex values, 64 GiB).
const MAX_PADDED: u64 = 1 << 33;

/// Smallest n ≥ `min` of the form 2^a·3^b·5^c (sizes rustfft transforms fastest).
pub fn fast_size(min: usize) -> usize {
    let mut n = min.max(1);
    loop {
        let mut m = n;
        for p in [2, 3, 5] {
            while m % p == 0 {
                m /= p;
            }
        }
        if m == 1 {
            return n;
        }
        n += 1;
    }
}

/// How voxels map into the padded grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PaddedLayout {
    pub dims: [usize; 3],
    pub padded: [usize; 3],
}

impl PaddedLayout {
    /// The padded sizes for `pad` (≥ 1): the next fast size ≥ ⌈pad·N⌉, and at least 2 so every
    /// axis has a non-zero frequency.
    pub fn new(dims: [usize; 3], pad: f64) -> Result<Self, SpectrumError> {
        if !pad.is_finite() || pad < 1.0 {
            return Err(SpectrumError::BadPad(pad));
        }
        let padded: [usize; 3] =
            std::array::from_fn(|d| fast_size(((dims[d] as f64 * pad).ceil() as usize).max(2)));
        let total = padded.iter().map(|&n| n as u64).product::<u64>();
        if total > MAX_PADDED {
            return Err(SpectrumError::TooLarge(padded[0], padded[1], padded[2]));
        }
        Ok(PaddedLayout { dims, padded })
    }

    /// Padded grid index of voxel `i` along axis `d` (voxel i at signed index i − ⌊N/2⌋).
    #[inline]
    pub fn grid_index(&self, d: usize, i: usize) -> usize {
        let n = self.padded[d] as isize;
        (i as isize - (self.dims[d] / 2) as isize).rem_euclid(n) as usize
    }

    /// The voxel at padded grid index `g` along axis `d`, if any.
    #[inline]
    pub fn voxel_index(&self, d: usize, g: usize) -> Option<usize> {
        let c = self.dims[d] / 2;
        let j = if g + c < self.dims[d] {
            g as isize
        } else {
            g as isize - self.padded[d] as isize
        };
        let i = j + c as isize;
        (0..self.dims[d] as isize)
            .contains(&i)
            .then_some(i as usize)
    }
}

/// A raw pointer that may be shared between rayon tasks which write disjoint elements.
#[derive(Clone, Copy)]
struct SharedMut(*mut Complex32);
// SAFETY: only used by `z_pass_into` and `fill_halos`, whose tasks write pairwise disjoint
// index sets and read none that another task writes.
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}

/// Forward-transforms `bands` real volumes of `dims` into one band-interleaved half spectrum.
///
/// `fill_plane(k, out)` writes z-plane `k` of every band, band-major (`bands` blocks of
/// Nx·Ny samples, x fastest); it is called once per plane, from several threads at once, so
/// the bands can be generated plane by plane (e.g. spherical-harmonic volumes from one
/// gradient evaluation) rather than held whole. Every voxel is multiplied by the kernel's
/// deapodization before the transform.
pub fn forward_bands<F, E>(
    dims: [usize; 3],
    spacing: [f64; 3],
    pad: f64,
    kernel: Kernel,
    deapodization: Deapodization,
    bands: &[Band],
    fill_plane: F,
) -> Result<HalfSpectrum, E>
where
    F: Fn(usize, &mut [f32]) -> Result<(), E> + Sync,
    E: From<SpectrumError> + Send,
{
    forward_bands_with_progress(
        dims,
        spacing,
        pad,
        kernel,
        deapodization,
        bands,
        fill_plane,
        &fvr_core::NoProgress,
    )
}

/// [`forward_bands`], reporting its two stages to `progress`: the x and y transforms of every
/// voxel plane (in planes, from several threads), then the z transforms (in bands).
#[allow(clippy::too_many_arguments)]
pub fn forward_bands_with_progress<F, E>(
    dims: [usize; 3],
    spacing: [f64; 3],
    pad: f64,
    kernel: Kernel,
    deapodization: Deapodization,
    bands: &[Band],
    fill_plane: F,
    progress: &(dyn Progress + Sync),
) -> Result<HalfSpectrum, E>
where
    F: Fn(usize, &mut [f32]) -> Result<(), E> + Sync,
    E: From<SpectrumError> + Send,
{
    forward_meta(
        spectrum_meta(dims, spacing, pad, kernel, deapodization, bands)?,
        fill_plane,
        progress,
    )
}

/// [`forward_bands_with_progress`] of the spectrum `meta` describes ([`spectrum_meta`]).
pub fn forward_meta<F, E>(
    meta: SpectrumMeta,
    fill_plane: F,
    progress: &(dyn Progress + Sync),
) -> Result<HalfSpectrum, E>
where
    F: Fn(usize, &mut [f32]) -> Result<(), E> + Sync,
    E: From<SpectrumError> + Send,
{
    let [_, n1, n2] = meta.padded;
    let total = meta.row_len() * meta.band_count() * n1 * n2;
    let mut out = crate::alloc::zeroed_spectrum(total, "the spectrum")?;
    forward_bands_into(
        &meta,
        fill_plane,
        progress,
        &mut out,
        RowOrder::new(n1, n2, n1),
    )?;
    Ok(HalfSpectrum::from_parts(meta, out))
}

/// The description of the spectrum [`forward_bands`] makes of `bands` real volumes of `dims`
/// (value scale one).
pub fn spectrum_meta(
    dims: [usize; 3],
    spacing: [f64; 3],
    pad: f64,
    kernel: Kernel,
    deapodization: Deapodization,
    bands: &[Band],
) -> Result<SpectrumMeta, SpectrumError> {
    let layout = PaddedLayout::new(dims, pad)?;
    Ok(SpectrumMeta {
        dims,
        spacing,
        padded: layout.padded,
        pad,
        kernel,
        deapodization,
        bands: bands.to_vec(),
        value_scale: fvr_core::ValueScale::ONE,
    })
}

/// The order of the (y, z) rows of a band-interleaved half spectrum in its buffer: blocks of
/// `y_block` consecutive y (the last block may be shorter), each block's rows z-major with y
/// inside. `y_block` = n1 is the order of [`HalfSpectrum`] (row (y, z) at z·n1 + y); the bricks
/// of a store, `by` rows in y each, hold their rows in the order of `y_block` = `by`
/// (`formats/spectrum.md`), so a spectrum transformed in that order is a store's brick
/// section as it stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RowOrder {
    n1: usize,
    n2: usize,
    y_block: usize,
}

impl RowOrder {
    /// Rows of an `n1 × n2` (y, z) grid in blocks of `y_block` (clamped to 1 ..= n1) y.
    pub fn new(n1: usize, n2: usize, y_block: usize) -> Self {
        RowOrder {
            n1,
            n2,
            y_block: y_block.clamp(1, n1.max(1)),
        }
    }

    /// Row (y, z) is row `first + z · stride` of the buffer: (first, stride) of column y.
    #[inline]
    pub fn column(&self, y: usize) -> (usize, usize) {
        let y0 = y - y % self.y_block;
        let rows_y = self.y_block.min(self.n1 - y0);
        (y0 * self.n2 + (y - y0), rows_y)
    }

    /// The buffer's row index of row (y, z).
    #[inline]
    pub fn row(&self, y: usize, z: usize) -> usize {
        let (first, stride) = self.column(y);
        first + z * stride
    }
}

/// [`forward_bands_with_progress`] into a caller's buffer (`out`, every value overwritten: the
/// spectrum's `row_len · bands · n1 · n2` values, rows in `order`), for example a store's
/// brick section mapped from its file. `meta` comes from [`spectrum_meta`].
pub fn forward_bands_into<F, E>(
    meta: &SpectrumMeta,
    fill_plane: F,
    progress: &(dyn Progress + Sync),
    out: &mut [Complex32],
    order: RowOrder,
) -> Result<(), E>
where
    F: Fn(usize, &mut [f32]) -> Result<(), E> + Sync,
    E: From<SpectrumError> + Send,
{
    let layout = PaddedLayout::new(meta.dims, meta.pad)?;
    let [_, n1, n2] = layout.padded;
    let bands = meta.band_count();
    if layout.padded != meta.padded
        || (order.n1, order.n2) != (n1, n2)
        || out.len() != meta.row_len() * bands * n1 * n2
    {
        return Err(SpectrumError::Buffer(format!(
            "{} values in rows of {}x{} for a spectrum of {} values in rows of {n1}x{n2}",
            out.len(),
            order.n1,
            order.n2,
            meta.row_len() * bands * n1 * n2
        ))
        .into());
    }
    progress.begin(
        &format!("transform 1/2: x, y FFTs of {bands} band(s)"),
        meta.dims[2] as u64,
    );
    let planes = transform_planes(
        &layout,
        meta.kernel,
        meta.deapodization,
        &meta.bands,
        fill_plane,
        progress,
    );
    progress.end();
    let halves = planes?;
    progress.begin(
        &format!("transform 2/2: z FFTs of {bands} band(s)"),
        n1 as u64,
    );
    z_pass_into(&layout, meta, &halves, out, order, progress);
    drop(halves);
    fill_halos(meta, out, order);
    progress.end();
    Ok(())
}

/// The pass-1 building block shared by the in-core and the out-of-core transforms: one z-plane
/// of one band is deapodized, placed centred in the padded (x, y) grid, real-to-complex
/// transformed along x and complex transformed along y.
///
/// The result is a `[gy][kx]` plane of [`half_x`](Self::half_x) = ⌊n0/2⌋ + 1 columns and
/// n1 rows. Planes are independent, so callers transform them in any order and on any thread.
pub struct PlaneTransform {
    layout: PaddedLayout,
    deapod: [Vec<f64>; 3],
    r2c: Arc<dyn RealToComplex<f32>>,
    /// The complex FFT along x that [`transform_pair`](Self::transform_pair) puts two real
    /// rows through at once.
    fft_x: Arc<dyn Fft<f32>>,
    fft_y: Arc<dyn Fft<f32>>,
}

/// Work buffers of one thread for [`PlaneTransform::transform`].
pub struct PlaneScratch {
    line: Vec<f32>,
    spec: Vec<Complex32>,
    r2c: Vec<Complex32>,
    cols: Vec<Complex32>,
    fft: Vec<Complex32>,
    /// A row of two real rows packed as re + i·im, and its FFT's scratch (`transform_pair`).
    pair: Vec<Complex32>,
    pair_fft: Vec<Complex32>,
}

impl PlaneTransform {
    /// Plans the transforms of `layout` with the deapodization of `kernel` by `rule`.
    pub fn new(layout: PaddedLayout, kernel: Kernel, rule: Deapodization) -> Self {
        let deapod: [Vec<f64>; 3] =
            std::array::from_fn(|d| kernel.deapodization(layout.dims[d], layout.padded[d], rule));
        let r2c = RealFftPlanner::<f32>::new().plan_fft_forward(layout.padded[0]);
        let mut planner = FftPlanner::<f32>::new();
        let fft_x = planner.plan_fft_forward(layout.padded[0]);
        let fft_y = planner.plan_fft_forward(layout.padded[1]);
        PlaneTransform {
            layout,
            deapod,
            r2c,
            fft_x,
            fft_y,
        }
    }

    /// The grid layout.
    pub fn layout(&self) -> &PaddedLayout {
        &self.layout
    }

    /// Columns of a transformed plane: ⌊n0/2⌋ + 1.
    pub fn half_x(&self) -> usize {
        self.layout.padded[0] / 2 + 1
    }

    /// Complex values of a transformed plane: `half_x() · n1`.
    pub fn plane_len(&self) -> usize {
        self.half_x() * self.layout.padded[1]
    }

    /// Fresh work buffers for one thread.
    pub fn scratch(&self) -> PlaneScratch {
        let n1 = self.layout.padded[1];
        PlaneScratch {
            line: self.r2c.make_input_vec(),
            spec: self.r2c.make_output_vec(),
            r2c: self.r2c.make_scratch_vec(),
            cols: vec![Complex32::new(0.0, 0.0); TILE * n1],
            fft: vec![Complex32::new(0.0, 0.0); self.fft_y.get_inplace_scratch_len()],
            pair: vec![Complex32::new(0.0, 0.0); self.layout.padded[0]],
            pair_fft: vec![Complex32::new(0.0, 0.0); self.fft_x.get_inplace_scratch_len()],
        }
    }

    /// Transforms voxel plane `k` (`0..dims[2]`) of one band: `voxels` holds its Nx·Ny samples,
    /// x fastest; `out` receives the `[gy][kx]` plane (`plane_len()` values, overwritten).
    pub fn transform(&self, k: usize, voxels: &[f32], out: &mut [Complex32], s: &mut PlaneScratch) {
        let layout = &self.layout;
        let [nx, ny, _] = layout.dims;
        let hx = self.half_x();
        let n1 = layout.padded[1];
        assert_eq!(voxels.len(), nx * ny, "voxel plane size");
        assert_eq!(out.len(), hx * n1, "transformed plane size");
        out.iter_mut().for_each(|v| *v = Complex32::new(0.0, 0.0));
        let wz = self.deapod[2][k];
        for j in 0..ny {
            let gy = layout.grid_index(1, j);
            s.line.iter_mut().for_each(|v| *v = 0.0);
            let wyz = self.deapod[1][j] * wz;
            for i in 0..nx {
                s.line[layout.grid_index(0, i)] =
                    (voxels[i + nx * j] as f64 * self.deapod[0][i] * wyz) as f32;
            }
            self.r2c
                .process_with_scratch(&mut s.line, &mut s.spec, &mut s.r2c)
                .expect("buffer sizes come from the plan");
            out[gy * hx..(gy + 1) * hx].copy_from_slice(&s.spec);
        }
        fft_columns(out, hx, n1, self.fft_y.as_ref(), &mut s.cols, &mut s.fft);
    }

    /// [`transform`](Self::transform) of voxel plane `k` of two bands at once: each row of
    /// `a` and `b` goes through one complex FFT along x as a + i·b, and the two real rows'
    /// half spectra are separated by Hermitian symmetry, A(kx) = (Z(kx) + conj Z(−kx)) / 2 and
    /// B(kx) = (Z(kx) − conj Z(−kx)) / 2i, before the y FFTs of each plane.
    pub fn transform_pair(
        &self,
        k: usize,
        [a, b]: [&[f32]; 2],
        [out_a, out_b]: [&mut [Complex32]; 2],
        s: &mut PlaneScratch,
    ) {
        let layout = &self.layout;
        let [nx, ny, _] = layout.dims;
        let (n0, n1, hx) = (layout.padded[0], layout.padded[1], self.half_x());
        assert!(a.len() == nx * ny && b.len() == nx * ny, "voxel plane size");
        assert!(
            out_a.len() == hx * n1 && out_b.len() == hx * n1,
            "transformed plane size"
        );
        out_a.iter_mut().for_each(|v| *v = Complex32::new(0.0, 0.0));
        out_b.iter_mut().for_each(|v| *v = Complex32::new(0.0, 0.0));
        let wz = self.deapod[2][k];
        for j in 0..ny {
            let gy = layout.grid_index(1, j);
            s.pair
                .iter_mut()
                .for_each(|v| *v = Complex32::new(0.0, 0.0));
            let wyz = self.deapod[1][j] * wz;
            let (mut peak_a, mut peak_b) = (0.0f32, 0.0f32);
            for i in 0..nx {
                // The same arithmetic as `transform`'s, so a row on its own (below) is the same
                // bits as there.
                let v = Complex32::new(
                    (a[i + nx * j] as f64 * self.deapod[0][i] * wyz) as f32,
                    (b[i + nx * j] as f64 * self.deapod[0][i] * wyz) as f32,
                );
                (peak_a, peak_b) = (peak_a.max(v.re.abs()), peak_b.max(v.im.abs()));
                s.pair[layout.grid_index(0, i)] = v;
            }
            // The FFT's rounding is relative to the larger of the two rows: the smaller row is
            // brought to the larger's scale first (by a power of two, exactly) and back after,
            // so each band keeps its own relative precision whatever their ratio (a density
            // paired with a gradient band many orders of magnitude larger).
            let ra = &mut out_a[gy * hx..(gy + 1) * hx];
            let rb = &mut out_b[gy * hx..(gy + 1) * hx];
            if peak_a == 0.0 || peak_b == 0.0 {
                // A row of zeros stays exact zeros (the pair's FFT would leave the other row's
                // rounding in it): the other row through its own real FFT, as `transform` does.
                let (row, im) = if peak_b == 0.0 {
                    (ra, false)
                } else {
                    (rb, true)
                };
                for (l, p) in s.line.iter_mut().zip(&s.pair) {
                    *l = if im { p.im } else { p.re };
                }
                self.r2c
                    .process_with_scratch(&mut s.line, &mut s.spec, &mut s.r2c)
                    .expect("buffer sizes come from the plan");
                row.copy_from_slice(&s.spec);
                continue;
            }
            let e = ((peak_a as f64 / peak_b as f64).log2().round()).clamp(-100.0, 100.0) as i32;
            let down = 2f32.powi(-e);
            if e != 0 {
                let up = 2f32.powi(e);
                s.pair.iter_mut().for_each(|v| v.im *= up);
            }
            self.fft_x
                .process_with_scratch(&mut s.pair, &mut s.pair_fft);
            for kx in 0..hx {
                let z = s.pair[kx];
                let m = s.pair[(n0 - kx) % n0].conj();
                ra[kx] = (z + m) * 0.5;
                // (z − m) / 2i = −i·(z − m) / 2
                let d = (z - m) * (0.5 * down);
                rb[kx] = Complex32::new(d.im, -d.re);
            }
        }
        fft_columns(out_a, hx, n1, self.fft_y.as_ref(), &mut s.cols, &mut s.fft);
        fft_columns(out_b, hx, n1, self.fft_y.as_ref(), &mut s.cols, &mut s.fft);
    }

    /// Voxel plane `k` of several bands (`voxels[b]`, into `out[b]`), grouped as
    /// [`x_fft_groups`] groups them: a pair through [`transform_pair`](Self::transform_pair)
    /// (the plane pass 10–24 % faster than with two real FFTs, BENCHMARKS.md "Two bands
    /// through one complex FFT"), a band on its own through [`transform`](Self::transform).
    pub fn transform_bands(
        &self,
        k: usize,
        groups: &[Range<usize>],
        voxels: &[&[f32]],
        out: &mut [&mut [Complex32]],
        s: &mut PlaneScratch,
    ) {
        assert_eq!(voxels.len(), out.len(), "one output plane per band");
        for g in groups {
            match (&voxels[g.clone()], &mut out[g.clone()]) {
                ([a, b], [oa, ob]) => self.transform_pair(k, [a, b], [oa, ob], s),
                ([a], [oa]) => self.transform(k, a, oa, s),
                _ => panic!("a group of one or two bands, not {g:?}"),
            }
        }
    }
}

/// Where stored column `c` of a half-spectrum row comes from, for rows of `n0` padded columns
/// and `halo` extra columns on each side: `(kx, false)` is column kx (< ⌊n0/2⌋ + 1) of the same
/// row; `(kx, true)` is the complex conjugate of column kx of the mirrored row (−ky, −kz)
/// (Hermitian symmetry F(−k) = conj F(k) with periodicity).
#[inline]
pub fn halo_source(n0: usize, halo: usize, c: usize) -> (usize, bool) {
    let hx = n0 / 2 + 1;
    let kx = (c as isize - halo as isize).rem_euclid(n0 as isize) as usize;
    if kx < hx {
        (kx, false)
    } else {
        (n0 - kx, true)
    }
}

/// How the bands go through the x FFT: two consecutive bands of the same kind (the same
/// [`Band`] variant: SH with SH, moment with moment) as one pair, every other band alone. A
/// band's partner so depends only on the bands of its own kind, which a store keeps in one
/// group: the density of a combined X-ray and contour store is the same bits as an X-ray
/// store's, and so are its SH bands as a contour store's.
pub fn x_fft_groups(bands: &[Band]) -> Vec<Range<usize>> {
    let mut groups = Vec::with_capacity(bands.len().div_ceil(2));
    let mut b = 0;
    while b < bands.len() {
        let pair = bands
            .get(b + 1)
            .is_some_and(|n| std::mem::discriminant(n) == std::mem::discriminant(&bands[b]));
        let len = if pair { 2 } else { 1 };
        groups.push(b..b + len);
        b += len;
    }
    groups
}

/// Pass 1 for all bands: per voxel z-plane, fill, deapodize, transform along x (two bands per
/// complex FFT, [`PlaneTransform::transform_bands`]) and c2c along y.
/// Returns per band one `[k][y][x]` array of the volume's nz planes (voxel plane k; the other
/// padded planes are zero and not stored) with ⌊n0/2⌋+1 columns.
fn transform_planes<E: Send + From<SpectrumError>>(
    layout: &PaddedLayout,
    kernel: Kernel,
    rule: Deapodization,
    band_list: &[Band],
    fill_plane: impl Fn(usize, &mut [f32]) -> Result<(), E> + Sync,
    progress: &(dyn Progress + Sync),
) -> Result<Vec<Vec<Complex32>>, E> {
    let [nx, ny, _] = layout.dims;
    let n2 = layout.padded[2];
    let bands = band_list.len();
    let groups = x_fft_groups(band_list);
    let plan = PlaneTransform::new(*layout, kernel, rule);
    let plane_len = plan.plane_len();
    // The halves and the packed output are held together at the end: refuse at once a
    // transform whose peak would not fit, before any work.
    let peak = (plane_len * n2).saturating_mul(2 * bands);
    if let Some(m) = crate::alloc::physical_memory() {
        let bytes = (peak as u64).saturating_mul(std::mem::size_of::<Complex32>() as u64);
        if bytes > m {
            return Err(SpectrumError::OutOfMemory {
                what: format!(
                    "transforming {bands} band(s) of {:?} in memory",
                    layout.padded
                ),
                bytes,
                physical: Some(m),
            }
            .into());
        }
    }
    let nz = layout.dims[2];
    let mut halves: Vec<Vec<Complex32>> = (0..bands)
        .map(|_| crate::alloc::zeroed_spectrum(plane_len * nz, "a band's plane transforms"))
        .collect::<Result<_, _>>()?;
    // One list of plane slices per voxel plane k, holding that plane of every band.
    let mut per_plane: Vec<Vec<&mut [Complex32]>> =
        (0..nz).map(|_| Vec::with_capacity(bands)).collect();
    for half in halves.iter_mut() {
        for (k, plane) in half.chunks_mut(plane_len).enumerate() {
            per_plane[k].push(plane);
        }
    }
    per_plane
        .into_par_iter()
        .enumerate()
        .try_for_each(|(k, mut planes)| {
            let mut voxels = vec![0.0f32; bands * nx * ny];
            fill_plane(k, &mut voxels)?;
            let mut scratch = plan.scratch();
            let bands: Vec<&[f32]> = voxels.chunks(nx * ny).collect();
            plan.transform_bands(k, &groups, &bands, &mut planes, &mut scratch);
            progress.advance(1);
            Ok::<(), E>(())
        })?;
    Ok(halves)
}

/// Pass 2 of every band, straight into the interleaved output: per (y, tile of x columns),
/// each band's z columns are gathered from its compact planes (zero where the padded plane
/// holds no voxels), c2c transformed along z, and written into the band's slot of the rows
/// (z, y), columns x + halo. The halo columns are left to [`fill_halos`].
fn z_pass_into(
    layout: &PaddedLayout,
    meta: &SpectrumMeta,
    halves: &[Vec<Complex32>],
    out: &mut [Complex32],
    order: RowOrder,
    progress: &(dyn Progress + Sync),
) {
    let [n0, n1, n2] = layout.padded;
    let hx = n0 / 2 + 1;
    let (h, row_len, bands) = (meta.halo(), meta.row_len(), halves.len());
    let zmap: Vec<Option<usize>> = (0..n2).map(|gz| layout.voxel_index(2, gz)).collect();
    let fft_z = FftPlanner::<f32>::new().plan_fft_forward(n2);
    let ptr = SharedMut(out.as_mut_ptr());
    let tiles = hx.div_ceil(TILE);
    let done = std::sync::atomic::AtomicUsize::new(0);
    (0..n1 * tiles).into_par_iter().for_each_init(
        || {
            (
                vec![Complex32::new(0.0, 0.0); TILE * n2],
                vec![Complex32::new(0.0, 0.0); fft_z.get_inplace_scratch_len()],
            )
        },
        |(buf, scratch), task| {
            let y = task / tiles;
            let x0 = (task % tiles) * TILE;
            let w = TILE.min(hx - x0);
            let (first, stride) = order.column(y);
            for (band, half) in halves.iter().enumerate() {
                for (z, k) in zmap.iter().enumerate() {
                    match k {
                        Some(k) => {
                            let row = &half[(k * n1 + y) * hx + x0..][..w];
                            for (t, v) in row.iter().enumerate() {
                                buf[t * n2 + z] = *v;
                            }
                        }
                        None => {
                            for t in 0..w {
                                buf[t * n2 + z] = Complex32::new(0.0, 0.0);
                            }
                        }
                    }
                }
                fft_z.process_with_scratch(&mut buf[..w * n2], scratch);
                let p = ptr;
                // SAFETY: task (y, x0) writes only the elements of rows (z, y), z < n2, at
                // columns x0 + h .. x0 + w + h (< row_len), all inside `out` (its length was
                // checked: n1·n2 rows, and `order` maps the rows one to one onto them);
                // distinct tasks differ in y or in the column range, so no element is written
                // by two tasks, and `out` is borrowed mutably for the whole loop.
                unsafe {
                    for z in 0..n2 {
                        let base = ((first + z * stride) * row_len + x0 + h) * bands + band;
                        for t in 0..w {
                            *p.0.add(base + t * bands) = buf[t * n2 + z];
                        }
                    }
                }
            }
            if x0 + w == hx {
                let rows = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if rows % 8 == 7 {
                    progress.advance(8);
                }
            }
        },
    );
    progress.advance((n1 % 8) as u64);
}

/// Fills the halo columns of every band of `out` (written by [`z_pass_into`] everywhere
/// else) from Hermitian symmetry (F(−k) = conj F(k)) and periodicity ([`halo_source`]).
fn fill_halos(meta: &SpectrumMeta, out: &mut [Complex32], order: RowOrder) {
    let [n0, n1, n2] = meta.padded;
    let hx = n0 / 2 + 1;
    let (h, row_len, bands) = (meta.halo(), meta.row_len(), meta.band_count());
    let halo: Vec<usize> = (0..h).chain(h + hx..row_len).collect();
    let ptr = SharedMut(out.as_mut_ptr());
    (0..n2).into_par_iter().for_each(|gz| {
        let p = ptr;
        for gy in 0..n1 {
            let row = order.row(gy, gz) * row_len * bands;
            let mirror = order.row((n1 - gy) % n1, (n2 - gz) % n2) * row_len * bands;
            for &c in &halo {
                let (kx, conj) = halo_source(n0, h, c);
                let src = if conj { mirror } else { row } + (kx + h) * bands;
                let dst = row + c * bands;
                for b in 0..bands {
                    // SAFETY: every index is inside `out` (rows < n1·n2, columns < row_len);
                    // the halo columns written here are never a source (halo_source returns
                    // kx < hx, an interior column), and each task writes only its own plane
                    // gz's halo columns, so no element is written by two tasks or read while
                    // written.
                    unsafe {
                        let v = *p.0.add(src + b);
                        *p.0.add(dst + b) = if conj { v.conj() } else { v };
                    }
                }
            }
        }
    });
}

/// In-place c2c FFT along the slow axis of a `[row][column]` block of `n1` rows and `hx`
/// columns, gathering [`COLUMN_TILE`] columns at a time; `buf` holds `COLUMN_TILE · n1` values,
/// `scratch` the FFT's in-place scratch. Used for the y pass here and the z pass out of core.
pub fn fft_columns(
    plane: &mut [Complex32],
    hx: usize,
    n1: usize,
    fft: &dyn rustfft::Fft<f32>,
    buf: &mut [Complex32],
    scratch: &mut [Complex32],
) {
    for x0 in (0..hx).step_by(TILE) {
        let w = TILE.min(hx - x0);
        for y in 0..n1 {
            for t in 0..w {
                buf[t * n1 + y] = plane[y * hx + x0 + t];
            }
        }
        fft.process_with_scratch(&mut buf[..w * n1], scratch);
        for y in 0..n1 {
            for t in 0..w {
                plane[y * hx + x0 + t] = buf[t * n1 + y];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SpectrumSource;

    /// ISSUE 14: a 1024³ volume at pad 2 in memory needs ~69 GB at its peak: a clear error
    /// naming the size and the out-of-core way round it, before any plane is filled — not an
    /// abort in the allocator (the finding: "memory allocation of 34393292800 bytes failed").
    #[test]
    fn a_transform_larger_than_memory_is_refused_not_aborted() {
        let Some(m) = crate::alloc::physical_memory() else {
            eprintln!("skipped: physical memory unknown on this system");
            return;
        };
        if m >= 80 << 30 {
            eprintln!("skipped: this machine has {m} bytes, enough to try the transform");
            return;
        }
        let filled = std::sync::atomic::AtomicUsize::new(0);
        let r = forward_bands::<_, SpectrumError>(
            [1024; 3],
            [1.0; 3],
            2.0,
            Kernel::Linear,
            Deapodization::Discrete,
            &[Band::Density],
            |_, _| {
                filled.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                Ok(())
            },
        );
        let Err(e) = r else {
            panic!("a 1024³ pad-2 transform was not refused");
        };
        assert!(matches!(e, SpectrumError::OutOfMemory { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains("GiB") && msg.contains("--memory"), "{msg}");
        assert_eq!(filled.load(std::sync::atomic::Ordering::Relaxed), 0);
        // The allocation itself is fallible too.
        let e = crate::alloc::zeroed_spectrum(usize::MAX / 8, "a test").unwrap_err();
        assert!(e.to_string().contains("a test needs"), "{e}");
    }

    #[test]
    fn fast_sizes() {
        assert_eq!(fast_size(1), 1);
        assert_eq!(fast_size(7), 8);
        assert_eq!(fast_size(62), 64);
        assert_eq!(fast_size(250), 250);
        assert_eq!(fast_size(251), 256);
    }

    #[test]
    fn layout_round_trips_voxel_indices() {
        for (n, pad) in [(31usize, 2.0), (40, 1.0), (1, 2.0), (2, 1.25), (27, 1.5)] {
            let l = PaddedLayout::new([n, n, n], pad).unwrap();
            for i in 0..n {
                assert_eq!(l.voxel_index(0, l.grid_index(0, i)), Some(i));
            }
            let used = (0..l.padded[0])
                .filter(|&g| l.voxel_index(0, g).is_some())
                .count();
            assert_eq!(used, n);
        }
        assert!(PaddedLayout::new([4, 4, 4], 0.5).is_err());
        assert!(PaddedLayout::new([4, 4, 4], f64::NAN).is_err());
    }

    /// The stored spectrum equals a brute-force DTFT of the deapodized, centred volume at every
    /// stored frequency, halo included.
    #[test]
    fn matches_brute_force_dft_including_halo() {
        // [2, 3, 5] at pad 1: rows of two columns, so the halo wraps onto the row's own
        // columns as well as onto the mirrored rows' conjugates.
        for (dims, pad) in [([5, 4, 3], 2.0), ([2, 3, 5], 1.0)] {
            brute_force_dft_check(dims, pad);
        }
    }

    fn brute_force_dft_check(dims: [usize; 3], pad: f64) {
        let n = dims.iter().product::<usize>();
        let plane = dims[0] * dims[1];
        let vals: Vec<f32> = (0..n).map(|i| ((i * 37 % 11) as f32) - 4.0).collect();
        let kernel = Kernel::exp_semicircle(4, 2.0);
        let rule = Deapodization::Discrete;
        let spec = forward_bands(
            dims,
            [1.0; 3],
            pad,
            kernel,
            rule,
            &[Band::Density],
            |k, out| {
                out.copy_from_slice(&vals[k * plane..(k + 1) * plane]);
                Ok::<(), SpectrumError>(())
            },
        )
        .unwrap();
        let meta = spec.meta().clone();
        assert_eq!(meta.deapodization, rule);
        let layout = PaddedLayout::new(dims, pad).unwrap();
        let de: [Vec<f64>; 3] =
            std::array::from_fn(|d| kernel.deapodization(dims[d], meta.padded[d], rule));
        let h = meta.halo() as isize;
        for gz in 0..meta.padded[2] {
            for gy in 0..meta.padded[1] {
                let row = spec.row(gy, gz);
                for (c, &got) in row.iter().enumerate() {
                    let kx = c as isize - h;
                    let (mut re, mut im) = (0.0f64, 0.0f64);
                    for k in 0..dims[2] {
                        for j in 0..dims[1] {
                            for i in 0..dims[0] {
                                let v = vals[i + dims[0] * (j + dims[1] * k)] as f64
                                    * de[0][i]
                                    * de[1][j]
                                    * de[2][k];
                                let g = [
                                    layout.grid_index(0, i),
                                    layout.grid_index(1, j),
                                    layout.grid_index(2, k),
                                ];
                                let ph = -2.0
                                    * std::f64::consts::PI
                                    * (kx as f64 * g[0] as f64 / meta.padded[0] as f64
                                        + gy as f64 * g[1] as f64 / meta.padded[1] as f64
                                        + gz as f64 * g[2] as f64 / meta.padded[2] as f64);
                                re += v * ph.cos();
                                im += v * ph.sin();
                            }
                        }
                    }
                    let scale = 1.0 + (re * re + im * im).sqrt();
                    assert!(
                        ((got.re as f64 - re).abs() + (got.im as f64 - im).abs()) < 1e-4 * scale,
                        "{dims:?} pad {pad}: k=({kx},{gy},{gz}) got {got} want {re}+{im}i"
                    );
                }
            }
        }
    }

    /// Two bands through one complex FFT along x give each band's plane as its own real FFT
    /// does (`transform`, checked against a direct DFT above), to f32 rounding relative to that
    /// band's own values: padded rows of even and odd length, a row of one column, the Nyquist
    /// column, bands of equal scale and one band 1e9 times (or 1e-12 of) the other, as a
    /// density beside a gradient band; a band of zeros stays exact zeros.
    #[test]
    fn paired_planes_are_the_single_planes() {
        let cases = [
            ([6, 5, 2], 2.0),
            ([7, 4, 3], 1.0),
            ([5, 3, 1], 1.25),
            ([1, 3, 2], 1.0),
            ([40, 6, 2], 2.0),
        ];
        for ((dims, pad), ratio) in cases
            .into_iter()
            .flat_map(|c| [1.0f32, 1e9, 1e-12, 0.0].map(|r| (c, r)))
        {
            let layout = PaddedLayout::new(dims, pad).unwrap();
            let kernel = Kernel::exp_semicircle(5, pad);
            let plan = PlaneTransform::new(layout, kernel, Deapodization::Discrete);
            let (nxy, len) = (dims[0] * dims[1], plan.plane_len());
            let mut s = plan.scratch();
            for k in 0..dims[2] {
                let a: Vec<f32> = (0..nxy)
                    .map(|i| ((i * 37 + k * 5) % 11) as f32 - 4.5)
                    .collect();
                let b: Vec<f32> = (0..nxy)
                    .map(|i| (((i * 13 + k * 7) % 17) as f32 * 0.25 - 2.0) * ratio)
                    .collect();
                let mut want = [0, 1].map(|_| vec![Complex32::new(0.0, 0.0); len]);
                plan.transform(k, &a, &mut want[0], &mut s);
                plan.transform(k, &b, &mut want[1], &mut s);
                let mut got = [0, 1].map(|_| vec![Complex32::new(f32::NAN, 0.0); len]);
                let [ga, gb] = &mut got;
                plan.transform_pair(k, [&a, &b], [ga, gb], &mut s);
                if ratio == 0.0 {
                    // A band of zeros stays exact zeros, and the other is its own real FFT's
                    // bits.
                    let same = |x: &[Complex32], y: &[Complex32]| {
                        x.iter().zip(y).all(|(p, q)| {
                            p.re.to_bits() == q.re.to_bits() && p.im.to_bits() == q.im.to_bits()
                        })
                    };
                    assert!(got[1].iter().all(|v| v.re == 0.0 && v.im == 0.0));
                    assert!(same(&got[0], &want[0]), "{dims:?} pad {pad} plane {k}");
                    continue;
                }
                for (band, (g, w)) in got.iter().zip(&want).enumerate() {
                    let peak = w.iter().map(|v| v.norm()).fold(0.0f32, f32::max);
                    for (i, (x, y)) in g.iter().zip(w).enumerate() {
                        assert!(
                            (x - y).norm() <= 2e-6 * peak,
                            "{dims:?} pad {pad} ratio {ratio:e} plane {k} band {band} value \
                             {i}: {x} against {y}"
                        );
                    }
                }
            }
        }
    }

    /// Bands pair with a neighbour of their own kind only: the density stays alone beside SH
    /// bands (so it is the same bits as in an X-ray store), an odd run leaves its last band
    /// alone, and every band is in exactly one group.
    #[test]
    #[allow(clippy::single_range_in_vec_init)]
    fn bands_pair_within_their_kind() {
        let sh = |l, m| crate::sh_band(l, m);
        let mom = |axis| Band::Moment { axis };
        let cases: [(Vec<Band>, Vec<Range<usize>>); 5] = [
            (vec![], vec![]),
            (vec![Band::Density], vec![0..1]),
            (
                vec![Band::Density, sh(0, 0), sh(1, -1), sh(1, 0)],
                vec![0..1, 1..3, 3..4],
            ),
            (
                vec![Band::Density, mom(0), mom(1), mom(2), sh(0, 0), sh(1, -1)],
                vec![0..1, 1..3, 3..4, 4..6],
            ),
            (
                vec![sh(0, 0), sh(1, -1), sh(1, 0), sh(1, 1)],
                vec![0..2, 2..4],
            ),
        ];
        for (bands, want) in cases {
            assert_eq!(x_fft_groups(&bands), want, "{bands:?}");
        }
    }

    /// A spectrum transformed in blocks of y rows holds, row for row, the values of the
    /// usual order (the same bits: only where the rows go differs), and every row order is a
    /// one-to-one map of the buffer's rows; a buffer of the wrong size is refused.
    #[test]
    fn row_orders_permute_the_rows_only() {
        let dims = [5, 7, 3];
        let bands = [Band::Density, crate::sh_band(1, -1), crate::sh_band(2, 1)];
        let fill = |k: usize, out: &mut [f32]| {
            for (i, v) in out.iter_mut().enumerate() {
                *v = (((i + 13 * k) * 31 % 17) as f32) - 8.0;
            }
            Ok::<(), SpectrumError>(())
        };
        let kernel = Kernel::exp_semicircle(5, 1.5);
        let whole = forward_bands(
            dims,
            [1.0; 3],
            1.5,
            kernel,
            Deapodization::Discrete,
            &bands,
            fill,
        )
        .unwrap();
        let meta =
            spectrum_meta(dims, [1.0; 3], 1.5, kernel, Deapodization::Discrete, &bands).unwrap();
        assert_eq!(&meta, whole.meta());
        let [_, n1, n2] = meta.padded;
        let rv = meta.row_len() * bands.len();
        for y_block in [1, 3, 4, n1, n1 + 5] {
            let order = RowOrder::new(n1, n2, y_block);
            let mut seen = vec![false; n1 * n2];
            for z in 0..n2 {
                for y in 0..n1 {
                    let r = order.row(y, z);
                    assert!(!std::mem::replace(&mut seen[r], true), "row {r} twice");
                }
            }
            let mut out = vec![Complex32::new(f32::NAN, 0.0); rv * n1 * n2];
            forward_bands_into(&meta, fill, &fvr_core::NoProgress, &mut out, order).unwrap();
            for z in 0..n2 {
                for y in 0..n1 {
                    let r = order.row(y, z);
                    let got = &out[r * rv..(r + 1) * rv];
                    let want = whole.row(y, z);
                    assert!(
                        got.iter()
                            .zip(want.iter())
                            .all(|(a, b)| a.re.to_bits() == b.re.to_bits()
                                && a.im.to_bits() == b.im.to_bits()),
                        "block {y_block}: row ({y}, {z}) differs"
                    );
                }
            }
        }
        let mut short = vec![Complex32::new(0.0, 0.0); rv * n1 * n2 - 1];
        let e = forward_bands_into(
            &meta,
            fill,
            &fvr_core::NoProgress,
            &mut short,
            RowOrder::new(n1, n2, 2),
        )
        .unwrap_err();
        assert!(matches!(e, SpectrumError::Buffer(_)), "{e}");
    }
}
