//! The out-of-core forward transform: two passes over temporary files, the second writing
//! straight into the store's brick layout.
//!
//! * **Pass 1** (z-slabs): for a slab of `slab` voxel planes, the bands are generated
//!   (`fill_slab`, band-major, e.g. [`fvr_sh::sh_volume_slab`]), and every plane of every band
//!   is deapodized, transformed along x (two bands through one complex FFT) and c2c along y
//!   ([`transform_slab`] and [`PlaneTransform`], the same code as the in-core
//!   [`fvr_spectrum::forward_bands`]). Each plane is written to temporary file
//!   T1 (layout `[k][band][gy][kx]`, k the voxel plane, ⌊n0/2⌋+1 columns), and its few columns
//!   that halo columns mirror (`mirror_cols`) to T2 (`[k][band][gy][m]`). Only the Nz voxel
//!   planes are stored: the zero-padded planes stay zero under x and y transforms.
//! * **Pass 2** (pencils): for a block of `block_rows` ky rows (a multiple of the brick height),
//!   the block's rows of every plane and band are read from T1 (one contiguous read of
//!   `block_rows · (⌊n0/2⌋+1)` values per plane and band), scattered into z-contiguous
//!   pencils with the padding planes zero, and transformed along z. The halo columns of row
//!   (ky, kz) mirror row (−ky, −kz); the mirrored rows' few needed columns come from T2 and are
//!   transformed along z as well. The block's bricks are then assembled (all kz, halo
//!   included), encoded in parallel and handed to `write` in index order — there is no third
//!   pass.
//!
//! Memory: pass 1 holds one slab (voxels, gradient work, transformed planes), pass 2 one block
//! of pencils plus a few bricks in flight; both are sized from the budget by [`OocPlan::new`].
//! The input volume is not counted (the caller holds it). T1 and T2 are unlinked right after
//! creation, so a killed process leaves no temporary data behind.

use crate::error::{Result, StoreError};
use fvr_core::try_filled;
use fvr_spectrum::{
    halo_source, x_fft_groups, Band, Deapodization, Kernel, PaddedLayout, PlaneTransform,
};
use rayon::prelude::*;
use rustfft::num_complex::Complex32;
use rustfft::FftPlanner;
use std::fs::File;
use std::ops::Range;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::time::Instant;

const ZERO: Complex32 = Complex32::new(0.0, 0.0);
const C32: u64 = std::mem::size_of::<Complex32>() as u64;
/// Columns gathered per z-FFT in pass 2 (DESIGN-NOTES: 4–16 columns are best here).
const Z_TILE: usize = fvr_spectrum::COLUMN_TILE;

/// How the transform is split to fit a memory budget.
#[derive(Clone, Debug, PartialEq)]
pub struct OocPlan {
    pub layout: PaddedLayout,
    /// Interleaved bands.
    pub bands: usize,
    /// Voxel planes per pass-1 slab.
    pub slab: usize,
    /// ky rows per pass-2 block (a multiple of `brick[0]` unless it covers all rows).
    pub block_rows: usize,
    /// Brick extent (ky, kz) the store gets (the requested one, its height reduced when the
    /// budget cannot hold that many rows of pencils).
    pub brick: [usize; 2],
    /// Stored columns per row (⌊n0/2⌋ + 1 + 2·halo).
    pub row_len: usize,
    /// Halo columns on each side.
    pub halo: usize,
    /// The columns kx whose conjugates fill halo columns, ascending.
    pub mirror_cols: Vec<usize>,
    /// Estimated peak bytes of pass 1 and pass 2 (the budget bounds both).
    pub pass1_bytes: u64,
    pub pass2_bytes: u64,
    /// Bytes of the temporary files T1 + T2.
    pub temp_bytes: u64,
}

/// Extra memory of gradient-based bands per slab voxel and per halo plane voxel (from the
/// `fvr_sh::gradient` documentation: 24 bytes of f64 gradient per slab voxel and 24 bytes per
/// voxel of the filtered slices, slab plus 2·radius planes).
const SH_BYTES_PER_VOXEL: u64 = 48;

impl OocPlan {
    /// Plans the passes for `bands` bands of a `dims` volume within `budget` bytes.
    /// `gradient_radius` is `Some(r)` when the bands are computed from gradients of radius r.
    ///
    /// `input_plane_bytes` is what the input adds per voxel plane read (0 for a volume in
    /// memory, 4·Nx·Ny for one streamed from a file; the gradient's halo planes are read too).
    pub fn new(
        layout: PaddedLayout,
        kernel: &Kernel,
        bands: usize,
        gradient_radius: Option<usize>,
        input_plane_bytes: u64,
        budget: u64,
        brick: [usize; 2],
    ) -> Result<Self> {
        let [nx, ny, nz] = layout.dims;
        let [n0, n1, n2] = layout.padded;
        let hx = (n0 / 2 + 1) as u64;
        let halo = kernel.halo();
        let row_len = n0 / 2 + 1 + 2 * halo;
        let mirror_cols = mirror_columns(n0, halo, row_len);
        let m = mirror_cols.len() as u64;
        let b = bands as u64;
        let nxy = (nx * ny) as u64;
        let threads = rayon::current_num_threads().max(1) as u64;
        let too_small = |what: String| StoreError::Budget { budget, what };

        // Pass 1: per voxel plane, the band samples, the transformed planes, the mirrored
        // columns, and the gradient work; per slab, the gradient halo planes and scratch.
        let per_plane =
            b * nxy * 4 + b * hx * n1 as u64 * C32 + b * n1 as u64 * m * C32 + input_plane_bytes;
        let (sh_plane, sh_fixed) = match gradient_radius {
            Some(r) => (
                SH_BYTES_PER_VOXEL * nxy,
                (24 * nxy + input_plane_bytes) * 2 * r as u64,
            ),
            None => (0, 0),
        };
        let scratch = threads * (8 * n1 as u64 * C32 + n0 as u64 * 4 + 2 * hx * C32);
        let fixed1 = sh_fixed + scratch;
        let per1 = per_plane + sh_plane;
        if budget < fixed1 + per1 {
            return Err(too_small(format!(
                "pass 1 needs at least {} bytes for one plane",
                fixed1 + per1
            )));
        }
        let slab = (((budget - fixed1) / per1) as usize).clamp(1, nz);
        let pass1_bytes = fixed1 + per1 * slab as u64;

        // Pass 2: per ky row, all z-planes of all columns and of the mirrored columns, plus
        // the read buffers (one plane's rows, as values and as bytes); per thread an FFT tile
        // and scratch; per brick in flight, its values and its encoding.
        let per_row = b * (hx + m) * n2 as u64 * C32 + 2 * (hx + m) * C32;
        let inflight = 2 * threads;
        let bz = brick[1].clamp(1, n2);
        let brick_bytes = |by: usize| (by * bz * row_len) as u64 * b * C32 * 2;
        let mut by = brick[0].clamp(1, n1);
        let fixed2 = threads * n2 as u64 * C32 * (Z_TILE as u64 + 2);
        let rows_fit = |by: usize| {
            budget
                .saturating_sub(fixed2 + inflight * brick_bytes(by))
                .checked_div(per_row)
                .unwrap_or(0) as usize
        };
        while rows_fit(by) < by && by > 1 {
            by = rows_fit(by).max(1).min(by - 1);
        }
        let fit = rows_fit(by);
        if fit < by {
            return Err(too_small(format!(
                "pass 2 needs at least {} bytes for one row of pencils",
                fixed2 + inflight * brick_bytes(1) + per_row
            )));
        }
        let block_rows = if fit >= n1 { n1 } else { fit / by * by };
        let pass2_bytes = fixed2 + inflight * brick_bytes(by) + per_row * block_rows as u64;
        let temp_bytes = nz as u64 * b * n1 as u64 * (hx + m) * C32;
        Ok(OocPlan {
            layout,
            bands,
            slab,
            block_rows,
            brick: [by, bz],
            row_len,
            halo,
            mirror_cols,
            pass1_bytes,
            pass2_bytes,
            temp_bytes,
        })
    }

    /// Number of pass-1 slabs.
    pub fn slabs(&self) -> usize {
        self.layout.dims[2].div_ceil(self.slab)
    }

    /// Number of pass-2 blocks.
    pub fn blocks(&self) -> usize {
        self.layout.padded[1].div_ceil(self.block_rows)
    }
}

/// The columns kx whose mirrored values fill halo columns (see [`halo_source`]).
pub(crate) fn mirror_columns(n0: usize, halo: usize, row_len: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (0..row_len)
        .filter_map(|c| match halo_source(n0, halo, c) {
            (kx, true) => Some(kx),
            _ => None,
        })
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// What the transform did.
#[derive(Clone, Debug, Default)]
pub struct OocStats {
    pub pass1_seconds: f64,
    pub pass2_seconds: f64,
    /// Bytes written to and read from the temporary files.
    pub temp_written: u64,
    pub temp_read: u64,
}

/// A temporary file that is unlinked as soon as it is created (on Unix the data live as long
/// as the handle; nothing is left behind if the process dies).
struct TempFile {
    file: File,
    path: PathBuf,
}

impl TempFile {
    fn new(dir: &Path, tag: &str) -> Result<Self> {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let path = dir.join(format!(
            ".fvr-ooc-{tag}{}{}-{nanos}",
            crate::writer::TEMP_MARKER,
            std::process::id()
        ));
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(|e| StoreError::io(&path, e))?;
        let _ = std::fs::remove_file(&path);
        Ok(TempFile { file, path })
    }

    fn write_at(&self, v: &[Complex32], offset_values: u64) -> Result<()> {
        self.file
            .write_all_at(&crate::bytes::complex_le(v), offset_values * C32)
            .map_err(|e| StoreError::io(&self.path, e))
    }

    fn read_at(&self, v: &mut [Complex32], offset_values: u64) -> Result<()> {
        crate::bytes::read_complex_le(v, |b| self.file.read_exact_at(b, offset_values * C32))
            .map_err(|e| StoreError::io(&self.path, e))
    }
}

/// Runs the two passes of `plan` for `bands` (as many as the plan was made for; their kinds
/// decide which go through the x FFT together, [`fvr_spectrum::x_fft_groups`]).
///
/// `fill_slab(z_range, out)` writes the voxel planes `z_range` of every band, band-major
/// (`bands` blocks of Nx·Ny·len samples, x fastest), as [`fvr_sh::bands::fill_bands`] does.
/// `encode(brick, values)` turns the values of brick `brick` (rows in brick order, see
/// [`crate::BrickGrid`]) into whatever `write` appends; it runs in parallel, `write` in brick
/// index order.
#[allow(clippy::too_many_arguments)]
pub fn forward_out_of_core<E, F, C, W>(
    plan: &OocPlan,
    bands: &[Band],
    kernel: Kernel,
    deapodization: Deapodization,
    fill_slab: F,
    temp_dir: &Path,
    encode: C,
    mut write: W,
) -> Result<OocStats>
where
    E: Send,
    F: Fn(Range<usize>, &mut [f32]) -> Result<()> + Sync,
    C: Fn(usize, &[Complex32]) -> Result<E> + Sync,
    W: FnMut(usize, E) -> Result<()>,
{
    let layout = plan.layout;
    let [nx, ny, nz] = layout.dims;
    let [n0, n1, n2] = layout.padded;
    let hx = n0 / 2 + 1;
    let nb = plan.bands;
    assert_eq!(bands.len(), nb, "the plan's band count");
    let groups = x_fft_groups(bands);
    let nxy = nx * ny;
    let mcols = &plan.mirror_cols;
    let m = mcols.len();
    let mut stats = OocStats::default();
    let t1 = TempFile::new(temp_dir, "t1")?;
    let t2 = TempFile::new(temp_dir, "t2")?;

    // Pass 1. Buffers are allocated once and reused: first touches of fresh memory are
    // costly (page faults), far more than the copies.
    let clock = Instant::now();
    let pt = PlaneTransform::new(layout, kernel, deapodization);
    let plane_len = pt.plane_len();
    // (One dummy value per plane when no column is mirrored, so the zip below still visits
    // every plane.)
    let side_len = (n1 * m).max(1);
    let mut vox = try_filled((nb * nxy * plan.slab) as u64, 0.0f32, "the voxel slab")?;
    let mut out = try_filled(
        (plan.slab * nb * plane_len) as u64,
        ZERO,
        "the plane transforms",
    )?;
    let mut side = try_filled(
        (plan.slab * nb * side_len) as u64,
        ZERO,
        "the mirrored columns",
    )?;
    let step = fvr_volume::progress::Step::begin(
        &format!("out-of-core pass 1/2: x, y FFTs of {nb} band(s)"),
        (nz * nb) as u64,
    );
    for z0 in (0..nz).step_by(plan.slab) {
        let z1 = (z0 + plan.slab).min(nz);
        let zs = z1 - z0;
        let vox = &mut vox[..nb * nxy * zs];
        fill_slab(z0..z1, vox)?;
        let vox = &*vox;
        let out = &mut out[..zs * nb * plane_len];
        let side = &mut side[..zs * nb * side_len];
        transform_slab(&pt, z0, &groups, vox, out, side, mcols, |n| step.advance(n));
        t1.write_at(out, (z0 * nb * plane_len) as u64)?;
        stats.temp_written += out.len() as u64 * C32;
        if m > 0 {
            t2.write_at(side, (z0 * nb * n1 * m) as u64)?;
            stats.temp_written += side.len() as u64 * C32;
        }
    }
    drop(step);
    drop((vox, out, side));
    stats.pass1_seconds = clock.elapsed().as_secs_f64();

    // Pass 2.
    let clock = Instant::now();
    let fft_z = FftPlanner::<f32>::new().plan_fft_forward(n2);
    let grid = crate::BrickGrid::new(n1, n2, plan.brick[0], plan.brick[1], plan.row_len * nb);
    let (halo_tab, mirror_index) = halo_tables(n0, plan.halo, plan.row_len, mcols);
    let gz_of: Vec<usize> = (0..nz).map(|k| layout.grid_index(2, k)).collect();
    let padding: Vec<usize> = (0..n2)
        .filter(|&g| layout.voxel_index(2, g).is_none())
        .collect();
    let inflight = 2 * rayon::current_num_threads().max(1);
    let br = plan.block_rows;
    let mut rows = vec![ZERO; br * hx];
    let mut mrows = vec![ZERO; br * m];
    // The block's planes, row-major like the stored rows: [band][yl][gz][kx], and the
    // mirrored rows' columns [band][yl][gz][mi].
    let mut a_buf = try_filled((nb * br * n2 * hx) as u64, ZERO, "the z-transform block")?;
    let mut mb_buf = try_filled(
        (nb * br * n2 * m) as u64,
        ZERO,
        "the mirrored z-transform block",
    )?;
    let step = fvr_volume::progress::Step::begin(
        &format!("out-of-core pass 2/2: z FFTs and bricks of {nb} band(s)"),
        grid.count() as u64,
    );
    for y0 in (0..n1).step_by(br) {
        let y1 = (y0 + br).min(n1);
        let yn = y1 - y0;
        let a = &mut a_buf[..nb * yn * n2 * hx];
        let mb = &mut mb_buf[..nb * yn * n2 * m];
        // Padding planes are zero (the previous block's FFT left data there).
        a.par_chunks_mut(n2 * hx).for_each(|p| {
            for &g in &padding {
                p[g * hx..(g + 1) * hx].fill(ZERO);
            }
        });
        if m > 0 {
            mb.par_chunks_mut(n2 * m).for_each(|p| {
                for &g in &padding {
                    p[g * m..(g + 1) * m].fill(ZERO);
                }
            });
        }
        // The mirrored rows (n1 − ky) mod n1 of the block, as runs of consecutive rows:
        // (first row, count).
        let runs: Vec<(usize, usize)> = if y0 == 0 {
            let mut r = vec![(0, 1)];
            if y1 > 1 {
                r.push((n1 - y1 + 1, y1 - 1));
            }
            r
        } else {
            vec![(n1 - y1 + 1, yn)]
        };
        for (k, &gz) in gz_of.iter().enumerate() {
            for b in 0..nb {
                let plane = (k * nb + b) as u64;
                let r = &mut rows[..yn * hx];
                t1.read_at(r, plane * plane_len as u64 + (y0 * hx) as u64)?;
                for (yl, row) in r.chunks_exact(hx).enumerate() {
                    let d = ((b * yn + yl) * n2 + gz) * hx;
                    a[d..d + hx].copy_from_slice(row);
                }
                if m == 0 {
                    continue;
                }
                for &(first, count) in &runs {
                    let r = &mut mrows[..count * m];
                    t2.read_at(r, plane * (n1 * m) as u64 + (first * m) as u64)?;
                    for (j, row) in r.chunks_exact(m).enumerate() {
                        let yl = (n1 - (first + j)) % n1 - y0;
                        let d = ((b * yn + yl) * n2 + gz) * m;
                        mb[d..d + m].copy_from_slice(row);
                    }
                }
            }
        }
        stats.temp_read += (nz * nb * yn * (hx + m)) as u64 * C32;
        fft_pencils(a, hx, n2, fft_z.as_ref());
        fft_pencils(mb, m, n2, fft_z.as_ref());
        let pencils = Pencils {
            a,
            mb,
            y0,
            yn,
            n2,
            hx,
            m,
            bands: nb,
        };

        // The block's bricks, in index order (yb-major, so blocks follow each other).
        let bricks: Vec<usize> = (y0 / grid.by..y1.div_ceil(grid.by))
            .flat_map(|yb| (0..grid.nbz()).map(move |zb| (yb, zb)))
            .map(|(yb, zb)| grid.index(yb, zb))
            .collect();
        for ids in bricks.chunks(inflight) {
            let encoded: Vec<E> = ids
                .par_iter()
                .map(|&id| encode(id, &pencils.brick(&grid, id, &halo_tab, &mirror_index)))
                .collect::<Result<_>>()?;
            for (&id, e) in ids.iter().zip(encoded) {
                write(id, e)?;
            }
            step.advance(ids.len() as u64);
        }
    }
    drop(step);
    stats.pass2_seconds = clock.elapsed().as_secs_f64();
    Ok(stats)
}

/// Pass 1 of a slab of voxel planes from `z0`, shared by the out-of-core and the distributed
/// transforms: every plane of the bands in `vox` (band-major: band b's plane zl at
/// (b·zs + zl)·nx·ny) is transformed into `out` (plane-major: plane zl's band b at
/// (zl·nb + b)·plane_len), a group of [`fvr_spectrum::x_fft_groups`] at a time
/// ([`PlaneTransform::transform_bands`]), and its mirrored columns `mcols` are copied into its
/// share of `side` (`side.len() / (zs·nb)` values a plane, rows of `mcols.len()`). `done(n)` is
/// called as n more planes are finished.
#[allow(clippy::too_many_arguments)]
pub(crate) fn transform_slab(
    pt: &PlaneTransform,
    z0: usize,
    groups: &[Range<usize>],
    vox: &[f32],
    out: &mut [Complex32],
    side: &mut [Complex32],
    mcols: &[usize],
    done: impl Fn(u64) + Sync,
) {
    let [nx, ny, _] = pt.layout().dims;
    let (nxy, n1, hx, m) = (nx * ny, pt.layout().padded[1], pt.half_x(), mcols.len());
    let nb = groups.last().map_or(0, |g| g.end);
    let plane_len = pt.plane_len();
    let zs = out.len() / (nb * plane_len).max(1);
    let side_len = side.len() / (zs * nb).max(1);
    // One task per group of bands of a plane, so that even a slab of one plane keeps every
    // thread busy.
    let mut tasks = Vec::with_capacity(zs * groups.len());
    let planes = out
        .chunks_mut(nb * plane_len)
        .zip(side.chunks_mut(nb * side_len));
    for (zl, (mut o, mut sd)) in planes.enumerate() {
        for g in groups {
            let (go, rest) = std::mem::take(&mut o).split_at_mut(g.len() * plane_len);
            let (gs, rest_side) = std::mem::take(&mut sd).split_at_mut(g.len() * side_len);
            (o, sd) = (rest, rest_side);
            tasks.push((zl, g.clone(), go, gs));
        }
    }
    tasks.into_par_iter().for_each_init(
        || pt.scratch(),
        |s, (zl, g, o, sd)| {
            let voxels: Vec<&[f32]> = g
                .clone()
                .map(|b| &vox[(b * zs + zl) * nxy..][..nxy])
                .collect();
            let mut planes: Vec<&mut [Complex32]> = o.chunks_mut(plane_len).collect();
            let whole = 0..g.len();
            pt.transform_bands(
                z0 + zl,
                std::slice::from_ref(&whole),
                &voxels,
                &mut planes,
                s,
            );
            for (p, sd) in planes.iter().zip(sd.chunks_mut(side_len)) {
                for gy in 0..n1 {
                    for (mi, &c) in mcols.iter().enumerate() {
                        sd[gy * m + mi] = p[gy * hx + c];
                    }
                }
            }
            done(g.len() as u64);
        },
    );
}

/// Where each stored column comes from ([`halo_source`]), and the position of each mirrored
/// column kx in `mirror_cols` (`usize::MAX` for the others).
pub(crate) fn halo_tables(
    n0: usize,
    halo: usize,
    row_len: usize,
    mirror_cols: &[usize],
) -> (Vec<(usize, bool)>, Vec<usize>) {
    let tab = (0..row_len).map(|c| halo_source(n0, halo, c)).collect();
    let mut index = vec![usize::MAX; n0 / 2 + 1];
    for (mi, &c) in mirror_cols.iter().enumerate() {
        index[c] = mi;
    }
    (tab, index)
}

/// The FFT along z of every `[gz][col]` plane of `v` (planes of `n2 · cols` values), in
/// tiles of columns gathered contiguous.
pub(crate) fn fft_pencils(
    v: &mut [Complex32],
    cols: usize,
    n2: usize,
    fft_z: &dyn rustfft::Fft<f32>,
) {
    if cols == 0 {
        return;
    }
    v.par_chunks_mut(n2 * cols).for_each_init(
        || {
            (
                vec![ZERO; Z_TILE * n2],
                vec![ZERO; fft_z.get_inplace_scratch_len()],
            )
        },
        |(tile, scratch), p| {
            fvr_spectrum::fft_columns(p, cols, n2, fft_z, tile, scratch);
        },
    );
}

/// A block of ky rows transformed along z: `a` holds every column kx < ⌊n0/2⌋ + 1 as
/// `[band][yl][gz][kx]`, `mb` the mirrored rows' columns `[band][yl][gz][mi]` (row yl of `mb`
/// is row (n1 − ky) mod n1 of the spectrum, ky = y0 + yl).
pub(crate) struct Pencils<'a> {
    pub a: &'a [Complex32],
    pub mb: &'a [Complex32],
    pub y0: usize,
    pub yn: usize,
    pub n2: usize,
    pub hx: usize,
    pub m: usize,
    pub bands: usize,
}

impl Pencils<'_> {
    /// The values of brick `id` (rows in brick order, halo columns included), which must lie
    /// in the block's rows.
    pub fn brick(
        &self,
        grid: &crate::BrickGrid,
        id: usize,
        halo_tab: &[(usize, bool)],
        mirror_index: &[usize],
    ) -> Vec<Complex32> {
        let (yr, zr) = grid.ranges(id);
        let (n2, hx, m, nb) = (self.n2, self.hx, self.m, self.bands);
        let mut v = vec![ZERO; grid.values(id)];
        let mut out_rows = v.chunks_exact_mut(halo_tab.len() * nb);
        for kz in zr {
            let mz = (n2 - kz) % n2;
            for ky in yr.clone() {
                let yl = ky - self.y0;
                let out = out_rows.next().expect("one row per (ky, kz)");
                for b in 0..nb {
                    let p = (b * self.yn + yl) * n2;
                    let row = &self.a[(p + kz) * hx..(p + kz + 1) * hx];
                    let mrow = &self.mb[(p + mz) * m..(p + mz + 1) * m];
                    for (c, &(src, mirrored)) in halo_tab.iter().enumerate() {
                        out[c * nb + b] = if mirrored {
                            mrow[mirror_index[src]].conj()
                        } else {
                            row[src]
                        };
                    }
                }
            }
        }
        v
    }
}
