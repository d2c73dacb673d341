//! A batch of views in one pass over a bricked store.
//!
//! Rendering views one after another reads, for each view, every brick its slice crosses; a
//! turntable over a store larger than the brick cache then decodes most bricks once per view.
//! Here the bricks (row groups) are visited once each for all the views of a batch, in one of
//! two ways:
//!
//! - By the slab ([`slab_pass`], kernels at least `SLAB_MIN_WIDTH` wide): every view's slab is
//!   planned as in memory ([`crate::slab`]), each group combines the bands of its touched rows
//!   into the slabs of the views that cross it (a group no view crosses is not read), and each
//!   view is then sampled from its slab by the in-memory sampler.
//! - Tap by tap ([`one_pass`], narrower kernels): the slice samples of all views are planned
//!   and grouped by the groups their kernel taps fall in; every sample that needs a group takes
//!   its taps from it while it is decoded, one partial sum per group its taps straddle, the
//!   partials added into the view's slice afterwards, so the groups can be visited in parallel.

use crate::sampler::{as_floats, grid_coordinates, wrap_run, KernelTable, OneBandSum};
use crate::slab::{RowGroup, SlabScratch, SlabTarget};
use crate::{by_kernel_width, Isa, Projector, RenderError, Rendered, SliceParams, SLAB_MIN_WIDTH};
use fvr_core::VoxelModel;
use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_spectrum::SpectrumSource;
use rayon::prelude::*;
use rustfft::num_complex::Complex32;

/// Bytes a batch holds at its peak per planned slice sample, for sizing batches: the sample
/// (48, twice while the views' plans are joined), or the sample with its group entries and
/// partial sums (12 per group, ~3 groups per sample for es:7, ~1.3 for linear) and its slice
/// value (8). Measured: ~113 bytes per sample at the peak RSS of a 32-view 256³ es:7 batch.
pub const BATCH_BYTES_PER_SAMPLE: usize = 120;

/// One planned slice sample of a batch.
struct BatchSample {
    /// Stored-half grid coordinates.
    g: [f64; 3],
    /// Phase and scale.
    factor: Complex32,
    /// The value is the conjugate of the stored half's.
    conj: bool,
    /// Which view, and where in its slice.
    view: u32,
    index: u32,
}

/// Whether a batch over row groups takes the slab path: a kernel wide enough for the slab to
/// pay, as in memory. One band too: its slab is a copy of the touched points, but each
/// sample's weights are then computed once (not once per group its taps touch) and its taps
/// summed in registers (256³ X-ray, es:7, 32 views through a 128 MiB cache: 42 → 35 ms of
/// slice per view, BENCHMARKS.md "Batches of views through the slab").
fn batch_by_slab(meta: &fvr_spectrum::SpectrumMeta) -> bool {
    meta.kernel.width() >= SLAB_MIN_WIDTH
}

impl Projector {
    /// The bytes a batch holds for the view `basis` of `src` on `grid`: its planned samples
    /// ([`BATCH_BYTES_PER_SAMPLE`] each) or, by the slab path, the view's slab with its per-row
    /// ranges and its slice, planned here for the view (the plan alone: ~0.5 ms at 192³
    /// stored points, a tenth of the view). Views of one volume differ by orientation (the
    /// slab's points varied 0.62–1.0× of their largest over 68 directions, BENCHMARKS.md
    /// "Batches of views through the slab") and, with the linear model and pixels finer than
    /// the voxels, by how often the slice wraps.
    pub fn batch_bytes_per_view<S: SpectrumSource + ?Sized>(
        &self,
        src: &S,
        basis: &ViewBasis,
        grid: &ImageGrid,
    ) -> usize {
        let meta = src.meta();
        let samples = Self::samples_per_view(src, basis, grid);
        if !batch_by_slab(meta) {
            return samples * BATCH_BYTES_PER_SAMPLE;
        }
        let sp = SliceParams::new(src, basis, grid, self.model, &[]);
        let table = self.table(meta.kernel);
        let mut slab = SlabScratch::default();
        by_kernel_width!(
            meta.kernel.width(),
            plan_slab::<S>(&mut slab, src, &table, &sp)
        );
        slab.bytes() + samples * std::mem::size_of::<Complex32>()
    }

    /// The slice samples a view of `src` on `grid` needs, at most.
    pub fn samples_per_view<S: SpectrumSource + ?Sized>(
        src: &S,
        basis: &ViewBasis,
        grid: &ImageGrid,
    ) -> usize {
        let (mx, my) = crate::image_fft_sizes(src, basis, grid);
        (mx / 2 + 1) * my
    }

    /// Renders several views, each `(weights, basis)` as in [`Projector::render`].
    ///
    /// A source read through row groups (a mapped store's bricks) is read in one pass: each
    /// group is visited once for the whole batch, so a turntable larger than the brick cache
    /// decodes each brick once instead of once per view; even a batch of one view is faster
    /// this way than [`Projector::render`] through the cache (whole bricks are addressed
    /// directly, no cache lookup per tap row). The bands are combined over each view's slab
    /// as in memory (see the module docs), a kernel narrower than the slab pays for summed tap
    /// by tap per group. A source in memory renders the views one after another (the same
    /// result: there is no pass to save, and the in-memory slicer is faster).
    /// The slice and inverse-FFT times of a one-pass batch are its totals shared equally among
    /// the views.
    pub fn render_batch<S: SpectrumSource + ?Sized>(
        &self,
        src: &S,
        views: &[(Vec<f32>, ViewBasis)],
        grid: &ImageGrid,
    ) -> Result<Vec<Rendered>, RenderError> {
        for (w, _) in views {
            crate::check_weights(src, w)?;
        }
        // Samples and slice positions are indexed in u32.
        let images =
            crate::in_pool(|| self.render_batch_within(src, views, grid, u32::MAX as usize / 2));
        src.failure().map_err(RenderError::Source)?;
        Ok(images)
    }

    /// [`render_batch`](Self::render_batch) with at most `limit` slice samples per pass.
    fn render_batch_within<S: SpectrumSource + ?Sized>(
        &self,
        src: &S,
        views: &[(Vec<f32>, ViewBasis)],
        grid: &ImageGrid,
        limit: usize,
    ) -> Vec<Rendered> {
        if src.row_groups() <= 1 {
            return views
                .iter()
                .map(|(w, basis)| self.render_unchecked(src, w, basis, grid))
                .collect();
        }
        // Split a batch with more samples than `limit` (for u32 indices: only a caller asking
        // for terabytes of batch gets there).
        let per_view: Vec<usize> = views
            .iter()
            .map(|(_, basis)| Self::samples_per_view(src, basis, grid))
            .collect();
        if per_view.iter().sum::<usize>() > limit {
            if views.len() == 1 || per_view[0] > limit {
                // One view too large to index: through the cache row by row.
                let (w, basis) = &views[0];
                let mut out = vec![self.render_unchecked(src, w, basis, grid)];
                out.extend(self.render_batch_within(src, &views[1..], grid, limit));
                return out;
            }
            let mut sum = 0;
            let split = per_view
                .iter()
                .position(|&n| {
                    sum += n;
                    sum > limit
                })
                .unwrap_or(views.len())
                .max(1);
            let mut out = self.render_batch_within(src, &views[..split], grid, limit);
            out.extend(self.render_batch_within(src, &views[split..], grid, limit));
            return out;
        }
        let meta = src.meta();
        let started = std::time::Instant::now();
        let params: Vec<SliceParams> = views
            .iter()
            .map(|(w, basis)| {
                assert_eq!(w.len(), meta.band_count(), "one weight per band");
                SliceParams::new(src, basis, grid, self.model, w)
            })
            .collect();
        let weights: Vec<&[f32]> = views.iter().map(|(w, _)| w.as_slice()).collect();
        let table = self.table(meta.kernel);
        let by_slab = batch_by_slab(meta);
        let (slices, slab_seconds) = if by_slab {
            by_kernel_width!(
                meta.kernel.width(),
                slab_pass::<S>(src, &table, &weights, &params, self.isa)
            )
        } else {
            let slices = by_kernel_width!(
                meta.kernel.width(),
                one_pass::<S>(src, &table, &weights, &params)
            );
            (slices, [0.0; 2])
        };
        let share = views.len() as f64;
        let slice_seconds = started.elapsed().as_secs_f64() / share;
        slices
            .into_iter()
            .zip(&params)
            .map(|((slice, points), sp)| {
                let mut image = self.finish(slice, sp, grid, slice_seconds);
                image.slab_seconds = slab_seconds.map(|s| s / share);
                image.slab_points = points;
                image
            })
            .collect()
    }
}

/// Plans `sp`'s slab into `slab` (for [`Projector::batch_bytes_per_view`]).
fn plan_slab<S: SpectrumSource + ?Sized, const W: usize>(
    slab: &mut SlabScratch,
    src: &S,
    table: &KernelTable,
    sp: &SliceParams,
) {
    slab.plan_for_groups::<S, W>(src, table, sp);
}

/// Fills the half slices of all views of a source by the bands combined over each view's
/// slab first, as in memory ([`crate::slab`]), visiting each row group of `src` once:
/// every view's slab is planned, then each group combines its touched rows into the slabs of
/// all the views that touch it, and every view is then sampled from its slab in memory. Also
/// returns each view's slab points, and the seconds spent planning and combining (totals).
fn slab_pass<S: SpectrumSource + ?Sized, const W: usize>(
    src: &S,
    table: &KernelTable,
    weights: &[&[f32]],
    params: &[SliceParams],
    isa: Isa,
) -> (Vec<(Vec<Complex32>, usize)>, [f64; 2]) {
    let meta = src.meta();
    let started = std::time::Instant::now();
    let mut slabs: Vec<SlabScratch> = params
        .iter()
        .map(|sp| {
            let mut slab = SlabScratch::default();
            slab.plan_for_groups::<S, W>(src, table, sp);
            slab
        })
        .collect();
    let planned = started.elapsed().as_secs_f64();
    let bands = meta.band_count();
    let row_values = meta.row_len() * bands;
    let n1 = meta.padded[1];
    {
        let targets: Vec<_> = slabs
            .iter_mut()
            .zip(weights)
            .map(|(slab, w)| slab.target(w))
            .collect();
        (0..src.row_groups())
            .into_par_iter()
            .with_min_len(4)
            .for_each(|group| {
                let (ys, zs) = src.group_rows(group);
                let touched = |t: &&SlabTarget| t.touches(ys.clone(), zs.clone(), n1);
                if !targets.iter().any(|t| touched(&t)) {
                    return; // no view's slab crosses it: not read at all
                }
                let data = src.group(group);
                let rows = RowGroup {
                    data: &data,
                    ys: ys.clone(),
                    zs: zs.clone(),
                    n1,
                    bands,
                    row_values,
                };
                for t in targets.iter().filter(touched) {
                    // SAFETY: each group is visited by one thread, and groups tile the rows
                    // (`SpectrumSource::group_extent`): no two calls share a row.
                    unsafe { t.combine_group(&rows, isa) };
                }
            });
    }
    let combined = started.elapsed().as_secs_f64() - planned;
    let slices = slabs
        .iter()
        .zip(params)
        .map(|(slab, sp)| {
            let mut slice = vec![Complex32::new(0.0, 0.0); sp.half_columns() * sp.my];
            crate::fill_slice::<S, W>(src, table, &[], Some(slab.slab()), sp, &mut slice, isa);
            (slice, slab.slab().values.len())
        })
        .collect();
    (slices, [planned, combined])
}

/// Fills the half slices of all views, visiting each row group of `src` once.
fn one_pass<S: SpectrumSource + ?Sized, const W: usize>(
    src: &S,
    table: &KernelTable,
    weights: &[&[f32]],
    params: &[SliceParams],
) -> Vec<(Vec<Complex32>, usize)> {
    let meta = src.meta();
    let spacing = meta.spacing;
    let padded = meta.padded.map(|n| n as f64);
    let (n1, n2) = (meta.padded[1] as i64, meta.padded[2] as i64);
    let model = params
        .first()
        .map_or(VoxelModel::BandLimited, |sp| sp.model);

    // 1. Plan every sample of every view.
    let per_view: Vec<Vec<BatchSample>> = params
        .par_iter()
        .enumerate()
        .map(|(v, sp)| {
            let mut out = Vec::with_capacity(sp.half_columns() * sp.my);
            for a in 0..sp.half_columns() {
                sp.column_samples(a, sp.col_phase(a), 0..sp.my, |k, b, factor| {
                    if let Some((g, conj, weight)) = grid_coordinates(k, spacing, padded, model) {
                        out.push(BatchSample {
                            g,
                            factor: factor * weight,
                            conj,
                            view: v as u32,
                            index: (a * sp.my + b) as u32,
                        });
                    }
                });
            }
            out
        })
        .collect();
    let samples: Vec<BatchSample> = per_view.into_iter().flatten().collect();

    // The tap rows of a sample: y and z indices, wrapped.
    let tap_rows = |s: &BatchSample| -> ([usize; W], [usize; W]) {
        let fy = table.first_tap::<W>(s.g[1]);
        let fz = table.first_tap::<W>(s.g[2]);
        (wrap_run(fy, n1), wrap_run(fz, n2))
    };
    // Group rows and columns of every ky and kz (groups tile the rows on a grid).
    let (ey, ez) = src.group_extent();
    let y_block: Vec<usize> = (0..meta.padded[1]).map(|y| y / ey).collect();
    let z_block: Vec<usize> = (0..meta.padded[2]).map(|z| z / ez).collect();
    // 2. The (group, sample) pairs, found in parallel, then counting-sorted by group into
    //    `start` / `entries` (sample order kept within a group, so the sums are deterministic).
    let pairs: Vec<(u32, u32)> = samples
        .par_iter()
        .enumerate()
        .flat_map_iter(|(i, s)| {
            let (ys, zs) = tap_rows(s);
            let (yb, ny) = distinct_blocks(&ys, &y_block);
            let (zb, nz) = distinct_blocks(&zs, &z_block);
            (0..ny * nz).map(move |k| (src.group_at(yb[k / nz], zb[k % nz]) as u32, i as u32))
        })
        .collect();
    let groups = src.row_groups();
    let mut start = vec![0usize; groups + 1];
    for &(g, _) in &pairs {
        start[g as usize + 1] += 1;
    }
    for g in 0..groups {
        start[g + 1] += start[g];
    }
    let mut fill = start.clone();
    let mut entries = vec![0u32; pairs.len()];
    for &(g, i) in &pairs {
        entries[fill[g as usize]] = i;
        fill[g as usize] += 1;
    }
    drop(pairs);

    // 3. Visit the groups in storage order, each once: the partial sum of every entry's taps
    //    that lie in the group, band weights applied per tap.
    let bands = meta.band_count();
    let row_values = meta.row_len() * bands;
    let halo = meta.halo() as i64;
    let partials: Vec<Vec<Complex32>> = (0..groups)
        .into_par_iter()
        .with_min_len(8)
        .map(|group| {
            let members = &entries[start[group]..start[group + 1]];
            if members.is_empty() {
                return Vec::new();
            }
            let (yr, zr) = src.group_rows(group);
            let (gy, gz) = src.group_blocks(group);
            let data = src.group(group);
            members
                .iter()
                .map(|&i| {
                    let s = &samples[i as usize];
                    let w = weights[s.view as usize];
                    let (mut wx, mut wy, mut wz) = ([0.0f32; W], [0.0f32; W], [0.0f32; W]);
                    let fx = table.weights::<W>(s.g[0], &mut wx);
                    table.weights::<W>(s.g[1], &mut wy);
                    table.weights::<W>(s.g[2], &mut wz);
                    let col = (fx + halo) as usize * bands;
                    let (ys, zs) = tap_rows(s);
                    // The group's tap rows of the sample: (offset in `data`, wy·wz).
                    let rows = zs
                        .iter()
                        .zip(&wz)
                        .filter(|(&z, _)| z_block[z] == gz)
                        .flat_map(|(&z, &wzv)| {
                            let zo = (z - zr.start) * yr.len();
                            ys.iter().zip(&wy).filter(|(&y, _)| y_block[y] == gy).map(
                                move |(&y, &wyv)| {
                                    ((zo + y - yr.start) * row_values + col, wyv * wzv)
                                },
                            )
                        });
                    if bands == 1 {
                        // X-ray: the band weight is applied once, at the end.
                        let mut sum = OneBandSum::<W>::new();
                        for (off, wyz) in rows {
                            sum.add_row(&data[off..off + W], &wx, wyz);
                        }
                        return sum.total(&wx) * w[0];
                    }
                    let mut acc = Complex32::new(0.0, 0.0);
                    for (off, wyz) in rows {
                        let taps = as_floats(&data[off..off + W * bands]);
                        let mut r = Complex32::new(0.0, 0.0);
                        for (tap, &wxv) in taps.chunks_exact(2 * bands).zip(&wx) {
                            let mut v = Complex32::new(0.0, 0.0);
                            for (pair, &c) in tap.chunks_exact(2).zip(w) {
                                v.re += pair[0] * c;
                                v.im += pair[1] * c;
                            }
                            r += v * wxv;
                        }
                        acc += r * wyz;
                    }
                    acc
                })
                .collect()
        })
        .collect();

    // 4. Add the partials into the slices.
    let mut slices: Vec<Vec<Complex32>> = params
        .iter()
        .map(|sp| vec![Complex32::new(0.0, 0.0); sp.half_columns() * sp.my])
        .collect();
    for (group, part) in partials.iter().enumerate() {
        for (&i, &p) in entries[start[group]..start[group + 1]].iter().zip(part) {
            let s = &samples[i as usize];
            let v = if s.conj { p.conj() } else { p };
            slices[s.view as usize][s.index as usize] += v * s.factor;
        }
    }
    slices.into_iter().map(|s| (s, 0)).collect()
}

/// The distinct blocks of a sample's tap rows along one axis (`block[row]` is a row's block),
/// and how many there are: taps are consecutive rows (wrapped), so a few at most.
#[inline]
fn distinct_blocks<const W: usize>(rows: &[usize; W], block: &[usize]) -> ([usize; W], usize) {
    let mut out = [0; W];
    let mut n = 0;
    for &r in rows {
        let b = block[r];
        if !out[..n].contains(&b) {
            out[n] = b;
            n += 1;
        }
    }
    (out, n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use fvr_spectrum::{forward_volume, HalfSpectrum, KernelChoice, SpectrumMeta};

    /// An in-memory spectrum that hands out its rows in groups of ey × ez rows, as a store's
    /// bricks: the batch path without a file.
    struct Bricked {
        inner: HalfSpectrum,
        extent: (usize, usize),
        /// Groups handed out so far.
        reads: std::sync::atomic::AtomicUsize,
    }

    impl Bricked {
        fn new(inner: HalfSpectrum, extent: (usize, usize)) -> Self {
            Bricked {
                inner,
                extent,
                reads: Default::default(),
            }
        }
    }

    impl SpectrumSource for Bricked {
        type Row<'a> = &'a [Complex32];
        type Group<'a> = Vec<Complex32>;
        fn meta(&self) -> &SpectrumMeta {
            self.inner.meta()
        }
        fn row(&self, ky: usize, kz: usize) -> &[Complex32] {
            self.inner.row(ky, kz)
        }
        fn group_extent(&self) -> (usize, usize) {
            self.extent
        }
        fn group(&self, g: usize) -> Vec<Complex32> {
            self.reads
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let (ys, zs) = self.group_rows(g);
            let mut out = Vec::new();
            for z in zs {
                for y in ys.clone() {
                    out.extend_from_slice(self.inner.row(y, z));
                }
            }
            out
        }
    }

    /// One pass, split passes and view-by-view rendering give the same images, for bricks
    /// that do not divide the grid and kernels of widths 2 and 7.
    #[test]
    fn batches_match_view_by_view_rendering() {
        let dims = [13, 11, 9];
        let sp = [1.0, 1.1, 0.9];
        let vol = fvr_phantom::GaussianMixture::seeded(dims, sp, 4)
            .sample(dims, sp)
            .unwrap();
        let grid = ImageGrid::default_for(vol.extent(), sp, None).unwrap();
        let views: Vec<(Vec<f32>, ViewBasis)> = (0..5)
            .map(|i| {
                let a = i as f64 * 1.3;
                (
                    vec![1.0],
                    ViewBasis::new([a.cos(), 0.4, a.sin()], None).unwrap(),
                )
            })
            .collect();
        for interp in [KernelChoice::Linear, fvr_spectrum::DEFAULT_KERNEL] {
            let src = Bricked::new(forward_volume(&vol, 2.0, interp).unwrap(), (3, 5));
            assert!(src.row_groups() > 1);
            let p = Projector::new();
            let want: Vec<Vec<f32>> = views
                .iter()
                .map(|(w, b)| p.render(&src.inner, w, b, &grid).unwrap().data)
                .collect();
            let one = Projector::samples_per_view(&src, &views[0].1, &grid);
            // One pass; passes of about two views; and a limit below one view (row by row).
            for limit in [usize::MAX, 2 * one + one / 2, one / 2] {
                let got = p.render_batch_within(&src, &views, &grid, limit);
                assert_eq!(got.len(), views.len());
                for (a, b) in got.iter().zip(&want) {
                    let peak = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                    let worst = a
                        .data
                        .iter()
                        .zip(b)
                        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
                    assert!(
                        worst <= 2e-6 * peak,
                        "{interp} limit {limit}: {worst} / {peak}"
                    );
                }
            }
        }
    }

    /// Batches over row groups (the slab pass) give the images of the per-tap sum in memory
    /// (an independent path: every band of every tap, then weighted), for bricks that do not
    /// divide the grid, band counts from 1 to 28, kernels from cubic to es:8 and
    /// Kaiser–Bessel, both voxel models and a grid with an axis of 2; a one-view batch reads
    /// only the groups its slab crosses.
    #[test]
    fn multi_band_batches_match_the_per_tap_sum() {
        use crate::slab::tests::random_spectrum;
        use crate::BandPath;
        use fvr_spectrum::Kernel;
        use fvr_testkit::{rel_l2, Rng};
        let mut rng = Rng::new(29);
        let kernels = [
            Kernel::Cubic,
            Kernel::exp_semicircle(5, 1.5),
            Kernel::exp_semicircle(8, 2.0),
            Kernel::kaiser_bessel(6, 2.0),
        ];
        let mut checked = 0;
        for kernel in kernels {
            for (bands, dims, padded) in [
                (15, [12, 9, 10], [24, 18, 20]),
                (1, [12, 9, 10], [24, 18, 20]),
                (3, [9, 8, 7], [18, 16, 15]),
                (28, [5, 2, 9], [10, 4, 18]),
            ] {
                let spec = random_spectrum(dims, padded, kernel, bands, &mut rng);
                let src = Bricked::new(spec, (4, 3));
                assert!(src.row_groups() > 1);
                let views: Vec<(Vec<f32>, ViewBasis)> = [
                    [0.4, -1.0, 0.7],
                    [1.0, 0.2, 0.1],
                    [0.0, 0.0, 1.0],
                    [-0.3, 0.9, -0.5],
                ]
                .into_iter()
                .map(|d| {
                    let w = (0..bands).map(|_| rng.range_f32(-1.0, 1.0)).collect();
                    (w, ViewBasis::new(d, None).unwrap())
                })
                .collect();
                for model in [VoxelModel::BandLimited, VoxelModel::Linear] {
                    let p = Projector::with_voxel_model(model);
                    for grid in [ImageGrid::new(27, 22, 0.8), ImageGrid::new(16, 19, 0.45)] {
                        let grid = grid.unwrap();
                        let got = p.render_batch_within(&src, &views, &grid, usize::MAX);
                        for ((w, basis), img) in views.iter().zip(&got) {
                            let (want, _) =
                                p.render_by(&src.inner, w, basis, &grid, BandPath::PerTap);
                            let norm: f64 = want.data.iter().map(|&v| (v as f64).powi(2)).sum();
                            assert!(norm > 0.0);
                            assert!(img.slab_points > 0, "the slab path was taken");
                            let err = rel_l2(&img.data, &want.data);
                            assert!(err < 1e-6, "{kernel} {bands} bands {model}: {err:e}");
                            checked += 1;
                        }
                    }
                }
                // One thin view: only the groups its slab crosses are read.
                src.reads.store(0, std::sync::atomic::Ordering::Relaxed);
                let grid = ImageGrid::new(27, 22, 0.8).unwrap();
                let one = [(views[2].0.clone(), views[2].1)];
                let p = Projector::new();
                let _ = p.render_batch_within(&src, &one, &grid, usize::MAX);
                let reads = src.reads.load(std::sync::atomic::Ordering::Relaxed);
                if kernel.width() < padded[2] / 2 {
                    assert!(
                        reads < src.row_groups(),
                        "{kernel}: {reads} of {} groups read",
                        src.row_groups()
                    );
                }
            }
        }
        assert_eq!(checked, 4 * 4 * 4 * 2 * 2);
    }

    /// What a batch plans per view ([`Projector::batch_bytes_per_view`]) is what its slab
    /// pass holds for the view: the slab and per-row ranges it builds, and the slice; it grows
    /// with the kernel's width and the pad, and with the slice's wrapping under the linear
    /// model at pixels finer than the voxels.
    #[test]
    fn the_batch_plans_what_it_holds() {
        use crate::slab::tests::random_spectrum;
        use fvr_spectrum::Kernel;
        use fvr_testkit::Rng;
        let mut rng = Rng::new(43);
        let basis = ViewBasis::new([0.3, -0.8, 0.5], None).unwrap();
        let mut planned_by = Vec::new();
        for (pad, width) in [(1.5, 4), (1.5, 7), (2.0, 7)] {
            let n = (12.0 * pad) as usize;
            let kernel = Kernel::exp_semicircle(width, pad);
            let spec = random_spectrum([12, 11, 10], [n, n, n], kernel, 3, &mut rng);
            let src = Bricked::new(spec, (4, 4));
            for pixel in [1.0, 0.5] {
                let grid =
                    ImageGrid::default_for([12.0, 11.0, 10.0], [1.0; 3], Some(pixel)).unwrap();
                let mut by_model = Vec::new();
                for model in [VoxelModel::BandLimited, VoxelModel::Linear] {
                    let p = Projector::with_voxel_model(model);
                    let planned = p.batch_bytes_per_view(&src, &basis, &grid);
                    let sp = SliceParams::new(&src, &basis, &grid, model, &[1.0, 0.5, 0.2]);
                    let table = KernelTable::new(kernel);
                    let (slices, _) = by_kernel_width!(
                        width,
                        slab_pass::<Bricked>(
                            &src,
                            &table,
                            &[&[1.0, 0.5, 0.2]],
                            &[sp],
                            Isa::Portable
                        )
                    );
                    let (slice, points) = &slices[0];
                    let rows = n * n;
                    let held = points * 8 + rows * 16 + slice.len() * 8;
                    assert_eq!(planned, held, "pad {pad} es:{width} pixel {pixel} {model}");
                    by_model.push(planned);
                }
                // Wrapping adds to the linear model's slab at fine pixels, never takes away.
                assert!(by_model[1] >= by_model[0], "{by_model:?}");
                planned_by.push(by_model[0]);
            }
        }
        // Wider kernels and larger pads hold more.
        assert!(
            planned_by[2] > planned_by[0] && planned_by[4] > planned_by[2],
            "{planned_by:?}"
        );
    }
}
