//! Multi-band slicing by combining the bands over the slice's slab first.
//!
//! A view of a multi-band spectrum (contour and shaded modes: B interleaved bands, 15 at
//! L = 4) samples Σ_b w_b·G_b, the per-band weights w_b being the same for every sample of the
//! slice. The kernel is linear, so for every sample
//!
//! Σ_b w_b·(Σ_taps k·G_b) = Σ_taps k·(Σ_b w_b·G_b):
//!
//! the bands can be combined first, once per stored grid point, into one complex value
//! C = Σ_b w_b·G_b, and the slice then sampled from C as a one-band (X-ray) spectrum. Summing
//! per tap costs W³·2B multiply-adds per sample (~10 k for es:7 at B = 15); combining first
//! costs 2B per grid point of the slab the slice's taps touch (a plane ~W+1 grid points thick,
//! each point shared by the W³ samples around it) plus W³·2 per sample.
//!
//! The stored half's values are conjugated for samples at kx < 0 ([`crate::sampler::grid_coordinates`]'s
//! `conj`); the weights are real, so conjugation commutes with the combination and the slab
//! is combined in stored coordinates, the sampler conjugating after as it does for one band.
//!
//! Three passes per view, each over only what the slice touches (memory is proportional to
//! the slab, not to the grid, apart from a few dense per-row arrays of n1·n2 entries):
//!
//! 1. [`SlabScratch::plan`]: every sample records, at its first tap row (z, y) (wrapped), the
//!    stored columns [col, col + W) its taps cover. A sample's taps cover the W×W rows from
//!    that one, so the column range each row needs is the union of the ranges recorded at the
//!    W×W rows before it (cyclically): a min/max dilation of the dense per-row arrays, along y
//!    then along z. This costs one update per sample instead of W².
//! 2. [`SlabScratch::combine`]: a prefix sum over the rows gives each touched row its place
//!    in one compact buffer; the rows are combined into it in storage order, in parallel by z
//!    plane.
//! 3. `fill_slice` with a sampler over the compact buffer ([`Slab`]): tap row (z, y), columns
//!    col.. is at `base[z·n1 + y] + col` of the buffer.
//!
//! The passes must locate the same taps: the plan computes the sampler's grid coordinates
//! ([`grid_position`], as [`crate::sampler::grid_coordinates`]) of the same frequencies (from
//! `SliceParams::column_samples`) and [`KernelTable::first_tap`], the first tap
//! [`KernelTable::weights`] gives.

use crate::isa::{run_as, Isa};
use crate::lanes::Lanes;
use crate::sampler::{as_floats, grid_position, wrap, KernelTable};
use crate::SliceParams;
use fvr_spectrum::SpectrumSource;
use rayon::prelude::*;
use rustfft::num_complex::Complex32;

/// The combined slab of one view, as the sampler reads it.
#[derive(Clone, Copy)]
pub(crate) struct Slab<'a> {
    /// Σ_b w_b·G_b at every touched stored grid point, row by row.
    pub(crate) values: &'a [Complex32],
    /// Per stored row z·n1 + y: the index in `values` of the row's stored column 0 (wrapping:
    /// column `c` of the row, for c in the row's touched range, is at `base[row] + c`).
    pub(crate) base: &'a [usize],
}

/// Buffers for the slab passes, kept across views (see [`crate::Projector`]).
#[derive(Default)]
pub(crate) struct SlabScratch {
    /// Per stored row z·n1 + y: the touched stored columns [lo, hi); an untouched row has
    /// lo = [`UNTOUCHED`], hi = 0.
    lo: Vec<u32>,
    hi: Vec<u32>,
    /// Ping-pong buffers of the dilation, and the per-worker partial plans.
    tmp_lo: Vec<u32>,
    tmp_hi: Vec<u32>,
    partial: Vec<(Vec<u32>, Vec<u32>)>,
    /// See [`Slab::base`].
    base: Vec<usize>,
    /// The first index in `values` of each z plane's rows, n2 + 1 entries.
    plane_start: Vec<usize>,
    values: Vec<Complex32>,
}

/// Rows hinted to the cache ahead of the one being combined.
const ROWS_AHEAD: usize = 4;

/// Columns are recorded as u32 (a row holds at most padded/2 + 1 + 2·halo columns).
const UNTOUCHED: u32 = u32::MAX;

impl SlabScratch {
    /// Plans, combines and returns the slab of the view `sp` of `data` (the source's contiguous
    /// samples) with band weights `weights`, and the seconds each of the two passes took.
    pub(crate) fn build<S: SpectrumSource + ?Sized, const W: usize>(
        &mut self,
        src: &S,
        data: &[Complex32],
        table: &KernelTable,
        weights: &[f32],
        sp: &SliceParams,
        isa: Isa,
    ) -> (Slab<'_>, [f64; 2]) {
        let started = std::time::Instant::now();
        self.plan::<S, W>(src, table, sp);
        let planned = started.elapsed().as_secs_f64();
        self.combine(src, data, weights, isa);
        let slab = Slab {
            values: &self.values,
            base: &self.base,
        };
        (slab, [planned, started.elapsed().as_secs_f64() - planned])
    }

    /// Pass 1: the touched column range [lo, hi) of every stored row (see the module docs).
    fn plan<S: SpectrumSource + ?Sized, const W: usize>(
        &mut self,
        src: &S,
        table: &KernelTable,
        sp: &SliceParams,
    ) {
        let meta = src.meta();
        let [_, n1, n2] = meta.padded;
        let rows = n1 * n2;
        let spacing = meta.spacing;
        let padded = meta.padded.map(|n| n as f64);
        let halo = meta.halo() as i64;
        let hx = sp.half_columns();
        // Seeds: each worker records its columns' samples in its own arrays, merged after.
        let workers = rayon::current_num_threads().clamp(1, hx);
        self.partial.resize_with(workers, Default::default);
        let per = hx.div_ceil(workers);
        self.partial
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, (lo, hi))| {
                reset(lo, rows, UNTOUCHED);
                reset(hi, rows, 0);
                let one = Complex32::new(1.0, 0.0);
                for a in (i * per).min(hx)..((i + 1) * per).min(hx) {
                    sp.column_samples(a, one, 0..sp.my, |k, _, _| {
                        let Some(g) = grid_position(k, spacing, padded, sp.model) else {
                            return;
                        };
                        let col = (table.first_tap::<W>(g[0]) + halo) as u32;
                        let y = wrap(table.first_tap::<W>(g[1]), n1 as i64);
                        let z = wrap(table.first_tap::<W>(g[2]), n2 as i64);
                        let r = z * n1 + y;
                        lo[r] = lo[r].min(col);
                        hi[r] = hi[r].max(col + W as u32);
                    });
                }
            });
        let (first, others) = self.partial.split_first().expect("one worker at least");
        self.lo.clone_from(&first.0);
        self.hi.clone_from(&first.1);
        for (lo, hi) in others {
            merge(&mut self.lo, lo, u32::min);
            merge(&mut self.hi, hi, u32::max);
        }
        // Dilation: row (z, y) is covered by the seeds at (z − dz, y − dy), dz, dy in 0..W.
        reset(&mut self.tmp_lo, rows, 0);
        reset(&mut self.tmp_hi, rows, 0);
        for (period, unit) in [(n1, 1), (rows, n1)] {
            dilate(&mut self.lo, &mut self.tmp_lo, period, unit, W, u32::min);
            dilate(&mut self.hi, &mut self.tmp_hi, period, unit, W, u32::max);
        }
    }

    /// Pass 2: places every touched row in the compact buffer and fills it with Σ_b w_b·G_b.
    fn combine<S: SpectrumSource + ?Sized>(
        &mut self,
        src: &S,
        data: &[Complex32],
        weights: &[f32],
        isa: Isa,
    ) {
        let meta = src.meta();
        let [_, n1, n2] = meta.padded;
        let bands = meta.band_count();
        let row_stride = meta.row_len() * bands;
        self.base.clear();
        self.plane_start.clear();
        let mut next = 0usize;
        for (r, (&lo, &hi)) in self.lo.iter().zip(&self.hi).enumerate() {
            if r % n1 == 0 {
                self.plane_start.push(next);
            }
            self.base.push(next.wrapping_sub(lo as usize));
            next += hi.saturating_sub(lo) as usize;
        }
        self.plane_start.push(next);
        // Not cleared first: the planes below write every one of the `next` values (each
        // touched row its h − lo), so the last view's values are only overwritten, and the
        // serial zero fill (~10 % of the combine at 128³, BENCHMARKS.md) is saved.
        self.values.resize(next, Complex32::new(0.0, 0.0));
        // The weights duplicated per float (w0, w0, w1, w1, …) against the bands' (re, im).
        let wd: Vec<f32> = weights.iter().flat_map(|&w| [w, w]).collect();
        // One disjoint piece of the buffer per z plane.
        let mut planes = Vec::with_capacity(n2);
        let mut rest = &mut self.values[..];
        for z in 0..n2 {
            let (plane, tail) = rest.split_at_mut(self.plane_start[z + 1] - self.plane_start[z]);
            planes.push((z, plane));
            rest = tail;
        }
        let (lo, hi) = (&self.lo, &self.hi);
        planes.into_par_iter().for_each(|(z, plane)| {
            let rows = z * n1..(z + 1) * n1;
            run_as!(
                isa,
                combine_plane,
                combine_plane_avx2,
                combine_plane_avx512,
                <>,
                (data, lo, hi, rows, bands, row_stride, &wd, plane)
            )
        });
    }
}

/// Combines the touched rows `rows` (one z plane) of `data` into `plane` (see
/// [`SlabScratch::combine`]): `lo`/`hi` the rows' column ranges, `wd` the band weights
/// duplicated per float.
/// `L` must be available ([`crate::lanes::Lanes`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn combine_plane<L: Lanes>(
    data: &[Complex32],
    lo: &[u32],
    hi: &[u32],
    rows: std::ops::Range<usize>,
    bands: usize,
    row_stride: usize,
    wd: &[f32],
    plane: &mut [Complex32],
) {
    let run_of = |r: usize| {
        let (l, h) = (lo[r] as usize, hi[r] as usize);
        (r * row_stride + l * bands, h.saturating_sub(l) * bands)
    };
    // The rows of a plane are 16 KB and more apart, and a touched run is short (~W
    // columns of all bands), too short for the hardware prefetcher to get going:
    // hint each row's run ROWS_AHEAD rows before combining it.
    for r in rows.clone().take(ROWS_AHEAD) {
        let (start, len) = run_of(r);
        if len > 0 {
            fvr_spectrum::prefetch_run(data, start, len);
        }
    }
    let mut out = 0;
    for r in rows.clone() {
        if rows.contains(&(r + ROWS_AHEAD)) {
            let (start, len) = run_of(r + ROWS_AHEAD);
            if len > 0 {
                fvr_spectrum::prefetch_run(data, start, len);
            }
        }
        let (l, h) = (lo[r] as usize, hi[r] as usize);
        if h <= l {
            continue;
        }
        let start = r * row_stride + l * bands;
        // The run's points and whatever follows them in `data` (which the sum may read,
        // weighted by zero).
        let run = as_floats(&data[start..]);
        debug_assert!(run.len() >= (h - l) * bands * 2);
        // SAFETY: `combine_plane::<L>` runs only where `L` is available (its docs).
        unsafe { L::combine_run(run, wd, &mut plane[out..out + h - l]) };
        out += h - l;
    }
}

/// [`combine_plane`] compiled for AVX2 + FMA ([`crate::isa`]).
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx2,fma")]
unsafe fn combine_plane_avx2(
    data: &[Complex32],
    lo: &[u32],
    hi: &[u32],
    rows: std::ops::Range<usize>,
    bands: usize,
    row_stride: usize,
    wd: &[f32],
    plane: &mut [Complex32],
) {
    combine_plane::<crate::lanes::Avx2>(data, lo, hi, rows, bands, row_stride, wd, plane)
}

/// [`combine_plane`] compiled for AVX-512 ([`crate::isa`]).
#[cfg(all(target_arch = "x86_64", fvr_avx512))]
#[clippy::msrv = "1.89"]
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn combine_plane_avx512(
    data: &[Complex32],
    lo: &[u32],
    hi: &[u32],
    rows: std::ops::Range<usize>,
    bands: usize,
    row_stride: usize,
    wd: &[f32],
    plane: &mut [Complex32],
) {
    combine_plane::<crate::lanes::Avx512>(data, lo, hi, rows, bands, row_stride, wd, plane)
}

/// Makes `v` `len` copies of `value`, reusing its allocation.
fn reset(v: &mut Vec<u32>, len: usize, value: u32) {
    v.clear();
    v.resize(len, value);
}

/// `acc[i] = op(acc[i], other[i])`.
fn merge(acc: &mut [u32], other: &[u32], op: impl Fn(u32, u32) -> u32) {
    for (a, &b) in acc.iter_mut().zip(other) {
        *a = op(*a, b);
    }
}

/// Cyclic dilation of `v` (in blocks of `period` entries): `v[i] = op` over s in 0..width of
/// the entry s·unit before i in its block, cyclically. `tmp` (as long as `v`) is scratch.
///
/// By doubling: a window of offsets 0..c dilated by itself shifted by s ≤ c covers 0..c + s,
/// so ⌈log2 width⌉ passes. Offsets repeat modulo the block's period/unit, so a window covering
/// that many covers all.
fn dilate(
    v: &mut Vec<u32>,
    tmp: &mut Vec<u32>,
    period: usize,
    unit: usize,
    width: usize,
    op: impl Fn(u32, u32) -> u32,
) {
    let n = period / unit;
    let mut covered = 1;
    while covered < width.min(n) {
        let step = covered.min(width - covered);
        let shift = step * unit;
        for (dst, src) in tmp.chunks_exact_mut(period).zip(v.chunks_exact(period)) {
            // dst[i] = op(src[i], src[i − shift]), cyclically.
            let (head, tail) = dst.split_at_mut(shift);
            for ((d, &a), &b) in tail.iter_mut().zip(&src[shift..]).zip(src) {
                *d = op(a, b);
            }
            for ((d, &a), &b) in head.iter_mut().zip(src).zip(&src[period - shift..]) {
                *d = op(a, b);
            }
        }
        std::mem::swap(v, tmp);
        covered += step;
    }
}

#[cfg(test)]
mod tests {
    use super::dilate;
    use crate::{BandPath, Projector};
    use fvr_core::{Band, VoxelModel};
    use fvr_geometry::{ImageGrid, ViewBasis};
    use fvr_spectrum::{Deapodization, HalfSpectrum, Kernel, SpectrumMeta};
    use fvr_testkit::{rel_l2, Rng};
    use rustfft::num_complex::Complex32;

    /// A spectrum of `bands` bands with random values (the paths must agree on any data, not
    /// only on the Hermitian-consistent spectra of real volumes).
    fn random_spectrum(
        dims: [usize; 3],
        padded: [usize; 3],
        kernel: Kernel,
        bands: usize,
        rng: &mut Rng,
    ) -> HalfSpectrum {
        let meta = SpectrumMeta {
            dims,
            spacing: [1.0, 0.8, 1.3],
            padded,
            pad: 2.0,
            kernel,
            deapodization: Deapodization::Discrete,
            bands: (0..bands as u16)
                .map(|index| Band::Combined { index })
                .collect(),
            value_scale: fvr_core::ValueScale::ONE,
        };
        let len = meta.row_len() * bands * padded[1] * padded[2];
        let data = (0..len)
            .map(|_| Complex32::new(rng.range_f32(-1.0, 1.0), rng.range_f32(-1.0, 1.0)))
            .collect();
        HalfSpectrum::from_parts(meta, data)
    }

    /// Contour-like (multi-band) views rendered with the bands combined over the slab first
    /// and tap by tap agree, for every kernel width, band count, voxel model (the linear model
    /// reads beyond the Nyquist box, wrapped, when the pixels are finer than the voxels) and
    /// odd, even and tiny grids (axes of 1 and 2 voxels, padded to 2 and 4).
    #[test]
    fn slab_matches_per_tap() {
        let mut rng = Rng::new(13);
        let kernels = [
            Kernel::Nearest,
            Kernel::Linear,
            Kernel::Cubic,
            Kernel::exp_semicircle(4, 2.0),
            Kernel::exp_semicircle(7, 2.0),
            Kernel::kaiser_bessel(6, 1.5),
        ];
        let grids = [
            ([9, 8, 7], [18, 16, 15]),
            ([1, 6, 5], [2, 12, 10]),
            ([2, 1, 4], [4, 2, 8]),
            ([3, 2, 1], [6, 4, 2]),
        ];
        let views = [
            ([1.0, 2.0, 0.5], None),
            ([-0.3, 0.7, -1.1], Some([1.0, 0.0, 0.2])),
            ([0.0, 0.0, 1.0], None),
        ];
        let mut checked = 0;
        for kernel in kernels {
            for bands in [3, 9, 15, 28] {
                for (dims, padded) in grids {
                    let spec = random_spectrum(dims, padded, kernel, bands, &mut rng);
                    let weights: Vec<f32> = (0..bands).map(|_| rng.range_f32(-1.0, 1.0)).collect();
                    for model in [VoxelModel::BandLimited, VoxelModel::Linear] {
                        let projector = Projector::with_voxel_model(model);
                        for (dir, up) in views {
                            let basis = ViewBasis::new(dir, up).unwrap();
                            for grid in [ImageGrid::new(13, 10, 1.0), ImageGrid::new(24, 21, 0.45)]
                            {
                                let grid = grid.unwrap();
                                let render = |path| {
                                    projector.render_by(&spec, &weights, &basis, &grid, path)
                                };
                                let (slab, by_slab) = render(BandPath::Slab);
                                let (taps, by_taps) = render(BandPath::PerTap);
                                assert!(by_slab && !by_taps, "both paths taken");
                                let norm: f64 = taps.data.iter().map(|&v| (v as f64).powi(2)).sum();
                                assert!(norm > 0.0, "a non-zero image");
                                let err = rel_l2(&slab.data, &taps.data);
                                assert!(
                                    err < 1e-6,
                                    "{kernel} {bands} bands {dims:?} {model} {dir:?} \
                                     pixel {}: {err:e}",
                                    grid.pixel
                                );
                                checked += 1;
                            }
                        }
                    }
                }
            }
        }
        assert_eq!(checked, 6 * 4 * 4 * 2 * 3 * 2);
    }

    /// Every instruction set this CPU runs renders the portable build's images within 1e-6
    /// (relative L2), one band (X-ray) and several (contours), for kernels from linear to the
    /// widest, through the slab and tap by tap.
    #[test]
    fn every_instruction_set_renders_the_portable_images() {
        use crate::Isa;
        let mut rng = Rng::new(17);
        let grid = ImageGrid::new(27, 22, 0.8).unwrap();
        let basis = ViewBasis::new([0.4, -1.0, 0.7], None).unwrap();
        let portable = Projector::new().with_isa(Isa::Portable).unwrap();
        let mut checked = 0;
        for kernel in [
            Kernel::Linear,
            Kernel::Cubic,
            Kernel::exp_semicircle(5, 1.5),
            Kernel::exp_semicircle(8, 1.5),
            Kernel::exp_semicircle(13, 2.0),
        ] {
            for bands in [1, 6, 15] {
                let spec = random_spectrum([12, 9, 10], [24, 18, 20], kernel, bands, &mut rng);
                let weights: Vec<f32> = (0..bands).map(|_| rng.range_f32(-1.0, 1.0)).collect();
                for path in [BandPath::Slab, BandPath::PerTap] {
                    let (want, _) = portable.render_by(&spec, &weights, &basis, &grid, path);
                    for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
                        let projector = Projector::new().with_isa(isa).unwrap();
                        assert_eq!(projector.isa(), isa);
                        let (got, _) = projector.render_by(&spec, &weights, &basis, &grid, path);
                        let err = rel_l2(&got.data, &want.data);
                        assert!(err < 1e-6, "{isa} {kernel} {bands} bands {path:?}: {err:e}");
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked >= 5 * 3 * 2, "{checked}");
        // Sets this CPU does not run are refused, not run.
        for isa in Isa::ALL.into_iter().filter(|i| !i.available()) {
            assert!(Projector::new().with_isa(isa).is_none(), "{isa}");
        }
    }

    /// One band (X-ray) and several views of one projector (the kept buffers reused across
    /// views of different slabs).
    #[test]
    fn one_band_takes_the_tap_path_and_buffers_are_reused() {
        let mut rng = Rng::new(5);
        let kernel = Kernel::exp_semicircle(7, 2.0);
        let one = random_spectrum([9, 8, 7], [18, 16, 15], kernel, 1, &mut rng);
        let projector = Projector::new();
        let grid = ImageGrid::new(16, 16, 1.0).unwrap();
        let basis = ViewBasis::new([1.0, 2.0, 0.5], None).unwrap();
        let (_, by_slab) = projector.render_by(&one, &[1.0], &basis, &grid, BandPath::Slab);
        assert!(!by_slab, "one band is sampled directly");
        let many = random_spectrum([9, 8, 7], [18, 16, 15], kernel, 15, &mut rng);
        let weights: Vec<f32> = (0..15).map(|_| rng.range_f32(-1.0, 1.0)).collect();
        for dir in [
            [1.0, 2.0, 0.5],
            [0.0, 1.0, 0.0],
            [-1.0, 0.3, 0.2],
            [1.0, 2.0, 0.5],
        ] {
            let basis = ViewBasis::new(dir, None).unwrap();
            let slab = projector.render(&many, &weights, &basis, &grid).unwrap();
            let (taps, _) = projector.render_by(&many, &weights, &basis, &grid, BandPath::PerTap);
            assert!(rel_l2(&slab.data, &taps.data) < 1e-6, "{dir:?}");
        }
    }

    /// The doubling dilation equals the direct union of shifted copies, tiny periods included.
    #[test]
    fn dilation_matches_direct() {
        let mut rng = fvr_testkit::Rng::new(7);
        for (n1, n2) in [(1, 1), (2, 1), (1, 3), (2, 2), (5, 3), (8, 7), (13, 4)] {
            for width in [1, 2, 3, 4, 5, 7, 16] {
                let rows = n1 * n2;
                let v: Vec<u32> = (0..rows).map(|_| (rng.next_u64() % 100) as u32).collect();
                let mut got = v.clone();
                let mut tmp = vec![0; rows];
                dilate(&mut got, &mut tmp, n1, 1, width, u32::max);
                dilate(&mut got, &mut tmp, rows, n1, width, u32::max);
                for z in 0..n2 {
                    for y in 0..n1 {
                        let want = (0..width)
                            .flat_map(|dz| (0..width).map(move |dy| (dz, dy)))
                            .map(|(dz, dy)| {
                                v[(z + n2 * 16 - dz) % n2 * n1 + (y + n1 * 16 - dy) % n1]
                            })
                            .max()
                            .unwrap();
                        assert_eq!(got[z * n1 + y], want, "{n1}x{n2} width {width} at {z},{y}");
                    }
                }
            }
        }
    }
}
