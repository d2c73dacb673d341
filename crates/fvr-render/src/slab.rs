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
//!    plane ([`SlabTarget::combine_group`], which also combines a store's bricks, row group
//!    by row group, in a batch of views: `crate::batch`).
//! 3. `fill_slice` with a sampler over the compact buffer ([`Slab`]): tap row (z, y), columns
//!    col.. is at `base[z·n1 + y] + col` of the buffer.
//!
//! The passes must locate the same taps: the plan computes the sampler's grid coordinates
//! ([`grid_position`], as [`crate::sampler::grid_coordinates`]) of the same frequencies (from
//! `SliceParams::column_samples`) and [`KernelTable::first_tap`], the first tap
//! [`KernelTable::weights`] gives.

use crate::isa::{run_as, Isa};
use crate::lanes::{Lanes, RunWeights};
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

    /// Places every touched row in the compact buffer: `base` from the planned ranges (a
    /// prefix sum), `values` sized to hold them.
    fn layout(&mut self) {
        self.base.clear();
        let mut next = 0usize;
        for (&lo, &hi) in self.lo.iter().zip(&self.hi) {
            self.base.push(next.wrapping_sub(lo as usize));
            next += hi.saturating_sub(lo) as usize;
        }
        // Not cleared first: the combine writes every one of the `next` values (each
        // touched row its h − lo), so the last view's values are only overwritten, and the
        // serial zero fill (~10 % of the combine at 128³, BENCHMARKS.md) is saved.
        self.values.resize(next, Complex32::new(0.0, 0.0));
    }

    /// Pass 1 and the layout of a view whose source is read through row groups (a batch of
    /// views over a store's bricks, `crate::batch`): the rows are then combined group by group
    /// ([`SlabTarget::combine_group`]). The planning's scratch is released, so that a batch
    /// holds per view only the slab and its per-row ranges.
    pub(crate) fn plan_for_groups<S: SpectrumSource + ?Sized, const W: usize>(
        &mut self,
        src: &S,
        table: &KernelTable,
        sp: &SliceParams,
    ) {
        self.plan::<S, W>(src, table, sp);
        self.layout();
        self.tmp_lo = Vec::new();
        self.tmp_hi = Vec::new();
        self.partial = Vec::new();
    }

    /// The combined slab, as [`SlabScratch::build`] returns it.
    pub(crate) fn slab(&self) -> Slab<'_> {
        Slab {
            values: &self.values,
            base: &self.base,
        }
    }

    /// Bytes held for the view (its per-row ranges and the slab).
    pub(crate) fn bytes(&self) -> usize {
        use std::mem::size_of_val;
        size_of_val(&self.lo[..])
            + size_of_val(&self.hi[..])
            + size_of_val(&self.base[..])
            + size_of_val(&self.values[..])
    }

    /// Where the groups' combine writes this view's slab (see [`SlabTarget`]).
    pub(crate) fn target(&mut self, weights: &[f32]) -> SlabTarget<'_> {
        SlabTarget {
            lo: &self.lo,
            hi: &self.hi,
            base: &self.base,
            len: self.values.len(),
            values: self.values.as_mut_ptr(),
            weights: RunWeights::duplicated(weights),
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
        self.layout();
        let target = self.target(weights);
        // The z planes in parallel, each a group of rows of its own.
        (0..n2).into_par_iter().for_each(|z| {
            let plane = RowGroup {
                data: &data[z * n1 * row_stride..],
                ys: 0..n1,
                zs: z..z + 1,
                n1,
                bands,
                row_values: row_stride,
            };
            // SAFETY: each plane is combined by one call, and planes share no row.
            unsafe { target.combine_group(&plane, isa) };
        });
    }
}

/// One view's planned slab, filled group by group: several groups (disjoint sets of rows)
/// write into it at once, each only the runs of its own rows, which the layout placed at
/// disjoint ranges of the buffer ([`SlabScratch::layout`]).
pub(crate) struct SlabTarget<'a> {
    lo: &'a [u32],
    hi: &'a [u32],
    base: &'a [usize],
    values: *mut Complex32,
    len: usize,
    weights: RunWeights,
}

// SAFETY: the buffer behind `values` is only written through `combine_group`, at the runs of
// the rows of the group it is given; callers give each group to one thread at a time and the
// groups' rows are disjoint, so no two threads write one value (and nothing reads the buffer
// until every group is done: the borrow of the scratch lasts as long as the target).
unsafe impl Send for SlabTarget<'_> {}
unsafe impl Sync for SlabTarget<'_> {}

impl SlabTarget<'_> {
    /// Whether the slab holds any of the rows `ys` × `zs`.
    pub(crate) fn touches(
        &self,
        ys: std::ops::Range<usize>,
        zs: std::ops::Range<usize>,
        n1: usize,
    ) -> bool {
        zs.into_iter().any(|z| {
            let rows = z * n1 + ys.start..z * n1 + ys.end;
            self.lo[rows.clone()]
                .iter()
                .zip(&self.hi[rows])
                .any(|(l, h)| h > l)
        })
    }

    /// Combines the touched runs of the rows of `g` into the slab.
    ///
    /// # Safety
    /// No other call for a group sharing a row of this one may run at the same time.
    pub(crate) unsafe fn combine_group(&self, g: &RowGroup, isa: Isa) {
        run_as!(
            isa,
            combine_group,
            combine_group_avx2,
            combine_group_avx512,
            <>,
            (self, g)
        )
    }
}

/// A group of stored rows, as [`SlabTarget::combine_group`] reads it: `data` its samples,
/// rows z-major (row (y, z) at `((z − zs.start)·ys.len() + y − ys.start)·row_values`, then
/// column c at `c·bands` more), for a grid of `n1` rows per z plane.
pub(crate) struct RowGroup<'a> {
    pub(crate) data: &'a [Complex32],
    pub(crate) ys: std::ops::Range<usize>,
    pub(crate) zs: std::ops::Range<usize>,
    pub(crate) n1: usize,
    pub(crate) bands: usize,
    pub(crate) row_values: usize,
}

/// [`SlabTarget::combine_group`] with `L`'s sums; `L` must be available.
#[inline(always)]
fn combine_group<L: Lanes>(t: &SlabTarget, g: &RowGroup) {
    let RowGroup {
        data,
        ref ys,
        ref zs,
        n1,
        bands,
        row_values,
    } = *g;
    let ny = ys.len();
    for (zi, z) in zs.clone().enumerate() {
        // Row yi's index, the start of its touched run in `data`, and its columns.
        let run = |yi: usize| {
            let r = z * n1 + ys.start + yi;
            let (l, h) = (t.lo[r] as usize, t.hi[r] as usize);
            (r, (zi * ny + yi) * row_values + l * bands, l, h)
        };
        // The rows are a row stride apart and a touched run is short (~W columns of all
        // bands), too short for the hardware prefetcher to get going: hint each row's run
        // ROWS_AHEAD rows before combining it.
        let hint = |yi: usize| {
            let (_, start, l, h) = run(yi);
            if h > l {
                fvr_spectrum::prefetch_run(data, start, (h - l) * bands);
            }
        };
        (0..ny.min(ROWS_AHEAD)).for_each(hint);
        for yi in 0..ny {
            if yi + ROWS_AHEAD < ny {
                hint(yi + ROWS_AHEAD);
            }
            let (r, start, l, h) = run(yi);
            if h <= l {
                continue;
            }
            let at = t.base[r].wrapping_add(l);
            // The layout placed the run inside the slab ([`SlabScratch::layout`]: `base` is
            // the prefix sum of the same ranges, and `len` their total); both sides are
            // checked all the same (one compare each per row of ~W points), since the write
            // below goes through a raw pointer: a wrong plan panics instead of writing out of
            // bounds.
            assert!(
                at.checked_add(h - l).is_some_and(|end| end <= t.len),
                "a planned run outside the slab"
            );
            assert!(
                start + (h - l) * bands <= data.len(),
                "a planned run outside its row group"
            );
            // SAFETY: in bounds (above); this row's run is written by this call only (the
            // type's and the caller's contract).
            let out = unsafe { std::slice::from_raw_parts_mut(t.values.add(at), h - l) };
            // SAFETY: `combine_group::<L>` runs only where `L` is available (its docs).
            unsafe { L::combine_run(as_floats(&data[start..]), &t.weights, out) };
        }
    }
}

/// [`combine_group`] compiled for AVX2 + FMA ([`crate::isa`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn combine_group_avx2(t: &SlabTarget, g: &RowGroup) {
    combine_group::<crate::lanes::Avx2>(t, g)
}

/// [`combine_group`] compiled for AVX-512 ([`crate::isa`]).
#[cfg(all(target_arch = "x86_64", fvr_avx512))]
#[clippy::msrv = "1.89"]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn combine_group_avx512(t: &SlabTarget, g: &RowGroup) {
    combine_group::<crate::lanes::Avx512>(t, g)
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
pub(crate) mod tests {
    use super::dilate;
    use crate::{BandPath, Projector};
    use fvr_core::{Band, VoxelModel};
    use fvr_geometry::{ImageGrid, ViewBasis};
    use fvr_spectrum::{Deapodization, HalfSpectrum, Kernel, SpectrumMeta};
    use fvr_testkit::{rel_l2, Rng};
    use rustfft::num_complex::Complex32;

    /// A spectrum of `bands` bands with random values (the paths must agree on any data, not
    /// only on the Hermitian-consistent spectra of real volumes).
    pub(crate) fn random_spectrum(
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
            Kernel::exp_semicircle(2, 2.0),
            Kernel::exp_semicircle(3, 1.5),
            Kernel::exp_semicircle(4, 2.0),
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
        assert!(checked >= 8 * 3 * 2, "{checked}");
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

    /// A projector keeps its kernels' tables from view to view (`Projector::table`): views of
    /// spectra with different kernels, alternating through one projector, are bit-identical to
    /// those of fresh projectors. The kernels include two es:7 of different β (pads 2 and 1.5:
    /// a cache keyed by width alone would mix them), in every instruction set (the portable
    /// sums read the table's values, the wide ones evaluate es directly).
    #[test]
    fn kept_kernel_tables_match_fresh_ones() {
        let mut rng = Rng::new(29);
        let kernels = [
            Kernel::exp_semicircle(7, 2.0),
            Kernel::exp_semicircle(7, 1.5),
            Kernel::kaiser_bessel(7, 2.0),
            Kernel::exp_semicircle(4, 2.0),
            Kernel::kaiser_bessel(6, 1.5),
            Kernel::Cubic,
        ];
        let spectra: Vec<_> = kernels
            .iter()
            .map(|&k| random_spectrum([9, 8, 7], [18, 16, 15], k, 1, &mut rng))
            .collect();
        let basis = ViewBasis::new([-0.3, 0.7, -1.1], Some([1.0, 0.0, 0.2])).unwrap();
        let grid = ImageGrid::new(13, 10, 1.0).unwrap();
        for isa in crate::Isa::ALL.into_iter().filter(|i| i.available()) {
            let kept = Projector::new().with_isa(isa).unwrap();
            // Twice round, so every kernel is also met again after others were kept.
            for spec in spectra.iter().chain(&spectra) {
                let fresh = Projector::new().with_isa(isa).unwrap();
                let a = kept.render(spec, &[1.0], &basis, &grid).unwrap();
                let b = fresh.render(spec, &[1.0], &basis, &grid).unwrap();
                assert!(a.data.iter().any(|&v| v != 0.0));
                assert_eq!(
                    a.data,
                    b.data,
                    "{isa:?} {:?}",
                    fvr_spectrum::SpectrumSource::meta(spec).kernel
                );
            }
            assert!(kept.tables.lock().unwrap().len() <= crate::KEPT_TABLES);
        }
    }
}
