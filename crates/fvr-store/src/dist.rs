//! One store prepared by several cooperating processes (the ranks of an MPI job, or threads
//! in tests): a slab-decomposed forward transform and a shared store file.
//!
//! The transform is the out-of-core one ([`crate::forward_out_of_core`]) with its temporary
//! file replaced by an all-to-all exchange (the scheme of FFTW-MPI and heFFTe):
//!
//! 1. **Slabs.** Rank r owns the voxel planes `planes[r]` (Nz split evenly), reads them (a
//!    `.fvol` input: only those planes and the gradient's halo), fills every band and
//!    transforms each plane along x (two bands per complex FFT) and y (c2c) with
//!    [`PlaneTransform`] (through `transform_slab`), the same code as the single-process
//!    transforms.
//! 2. **All-to-all**, one per band: rank s sends rank r, for each of its planes, the rows
//!    `rows[r]` (⌊n0/2⌋ + 1 columns) and the few columns of the mirrored rows (n1 − ky) mod n1
//!    that halo columns take (`mirror_cols`). Per band that is Nz·n1·(⌊n0/2⌋ + 1 + m) complex
//!    f32 values over all ranks (≈ N³·8 bytes per band at pad 2: only the Nz voxel planes
//!    travel, the zero-padded ones stay zero).
//! 3. **Pencils.** Rank r transforms its ky rows along z (all n2 planes) and assembles the
//!    bricks of those rows, which are whole brick rows (`rows[r]` is a run of brick heights),
//!    encodes them and writes each at its **fixed slot** in the one shared temporary file:
//!    brick b starts at 16 + Σ_{b' < b} align8(bound(b')), bound the brick's raw length
//!    (uncompressed stores: exactly where the single-process writer puts it, so the bricks
//!    are byte for byte those of a single-process out-of-core prepare) or zstd's compress
//!    bound (zero bytes, file holes, fill what compression saves).
//! 4. **Manifest last.** Every rank fsyncs its bricks and reports success or its error, with
//!    its index entries, to every rank ([`Communicator::all_gather`]); only if every rank
//!    succeeded does rank 0 write index, manifest and footer, fsync, and rename the file to
//!    its final name. Otherwise rank 0 removes the temporary file and every rank returns
//!    [`StoreError::Distributed`] naming the failed ranks and their errors.
//!
//! Whole bands per rank were rejected: a brick interleaves every band, so the bands would
//! have to be exchanged all the same, padded (2× the slab scheme's volume at pad 2), and they
//! balance only when R divides the band count. Errors between the steps are agreed on
//! collectively, so a rank that fails stops every rank at the next step; a rank that dies is
//! the launcher's to report (`mpirun` ends the job naming the rank) and leaves only the
//! temporary file, whose writer (rank 0's process id) is then dead, so `fvr cache gc` or the
//! next write of the same output removes it.
//!
//! A `.fvol` input is checked before any transform: each rank computes the CRC-32 of its
//! share of the file's bytes and every rank checks their combination against the footer.
//!
//! Memory: each rank holds its slab's transformed planes and its rows' pencils at once (about
//! 2/R of the single-process in-core transform), checked against the budget before any work
//! ([`DistPlan::new`]); a rank that would need more is refused with the size it needs.

use crate::brick::{encode_tile, BandGroups, BrickGrid, EncodedBrick};
use crate::error::{Result, StoreError};
use crate::format::{
    encode_header, Codec, Footer, IndexEntry, Manifest, Precision, BRICK_ALIGN, HEADER_LEN,
    INDEX_ENTRY_LEN,
};
use crate::ooc::{fft_pencils, halo_tables, mirror_columns, transform_slab, Pencils};
use crate::prepare::{fill_planes, manifest_for, validate, value_scale, Input, PrepareOptions};
use crate::Transform;
use fvr_core::try_filled;
use fvr_spectrum::{x_fft_groups, Band, Kernel, PaddedLayout, PlaneTransform};
use rayon::prelude::*;
use rustfft::num_complex::Complex32;
use std::fs::OpenOptions;
use std::ops::Range;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::time::Instant;

const ZERO: Complex32 = Complex32::new(0.0, 0.0);
const C32: u64 = std::mem::size_of::<Complex32>() as u64;

/// What the ranks of a distributed prepare need from their transport (MPI in the `fvr`
/// binary, [`thread_communicators`] in tests). Every method is collective: every rank calls
/// it, in the same order.
pub trait Communicator {
    /// This process's rank, 0 ≤ rank < size.
    fn rank(&self) -> usize;
    /// The number of ranks.
    fn size(&self) -> usize;
    /// Personalised all-to-all: the blocks of `send` (`send_counts[r]` values each, in rank
    /// order) go to rank r; block s of `recv` (`recv_counts[s]` values) comes from rank s.
    fn all_to_all(
        &self,
        send: &[f32],
        send_counts: &[usize],
        recv: &mut [f32],
        recv_counts: &[usize],
    ) -> Result<()>;
    /// Every rank's `mine`, in rank order.
    fn all_gather(&self, mine: &[u8]) -> Result<Vec<Vec<u8>>>;
}

/// The even split of `n` items over `parts`: part `i`.
fn split(n: usize, parts: usize, i: usize) -> Range<usize> {
    n * i / parts..n * (i + 1) / parts
}

/// How the work is shared among the ranks.
#[derive(Clone, Debug, PartialEq)]
pub struct DistPlan {
    pub layout: PaddedLayout,
    pub bands: usize,
    pub ranks: usize,
    /// The voxel planes each rank reads and transforms along x and y.
    pub planes: Vec<Range<usize>>,
    /// The ky rows each rank transforms along z and writes as bricks (runs of whole brick
    /// rows).
    pub rows: Vec<Range<usize>>,
    /// Brick extent (ky, kz).
    pub brick: [usize; 2],
    pub row_len: usize,
    pub halo: usize,
    /// The columns kx whose conjugates fill halo columns.
    pub mirror_cols: Vec<usize>,
    /// Estimated peak bytes of each rank.
    pub rank_bytes: Vec<u64>,
    /// Bytes one band's all-to-all moves between different ranks (all pairs together).
    pub exchange_bytes_per_band: u64,
}

impl DistPlan {
    /// Plans `bands` bands of `layout` over `ranks` ranks; `gradient_radius` as for
    /// [`crate::OocPlan::new`], `input_plane_bytes` what the input adds per plane read.
    pub fn new(
        layout: PaddedLayout,
        kernel: &Kernel,
        bands: usize,
        ranks: usize,
        brick: [usize; 2],
        gradient_radius: Option<usize>,
        input_plane_bytes: u64,
    ) -> Result<Self> {
        if ranks == 0 {
            return Err(StoreError::Invalid(
                "a distributed prepare needs a rank".into(),
            ));
        }
        let [nx, ny, nz] = layout.dims;
        let [n0, n1, n2] = layout.padded;
        let hx = n0 / 2 + 1;
        let halo = kernel.halo();
        let row_len = hx + 2 * halo;
        let mirror_cols = mirror_columns(n0, halo, row_len);
        let m = mirror_cols.len();
        let brick = [brick[0].clamp(1, n1), brick[1].clamp(1, n2)];
        let nby = n1.div_ceil(brick[0]);
        let planes: Vec<Range<usize>> = (0..ranks).map(|r| split(nz, ranks, r)).collect();
        let rows: Vec<Range<usize>> = (0..ranks)
            .map(|r| {
                let b = split(nby, ranks, r);
                (b.start * brick[0]).min(n1)..(b.end * brick[0]).min(n1)
            })
            .collect();
        let (b, nxy, cols) = (bands as u64, (nx * ny) as u64, (hx + m) as u64);
        let threads = rayon::current_num_threads().max(1) as u64;
        let brick_bytes = (brick[0] * brick[1] * row_len) as u64 * b * C32 * 2;
        let rank_bytes = (0..ranks)
            .map(|r| {
                let (zs, yn) = (planes[r].len() as u64, rows[r].len() as u64);
                let sh = match gradient_radius {
                    Some(rad) => 48 * nxy * zs + (24 * nxy + input_plane_bytes) * 2 * rad as u64,
                    None => 0,
                };
                let slab = b * nxy * zs * 4 + zs * b * n1 as u64 * cols * C32;
                let input = input_plane_bytes * zs;
                let pencils = b * yn * n2 as u64 * cols * C32;
                let exchange = zs * n1 as u64 * cols * C32 + nz as u64 * yn * cols * C32;
                slab + sh + input + pencils + exchange + 2 * threads * brick_bytes
            })
            .collect();
        let own: u64 = (0..ranks)
            .map(|r| (planes[r].len() * rows[r].len()) as u64)
            .sum();
        let exchange_bytes_per_band = ((nz * n1) as u64 - own) * cols * C32;
        Ok(DistPlan {
            layout,
            bands,
            ranks,
            planes,
            rows,
            brick,
            row_len,
            halo,
            mirror_cols,
            rank_bytes,
            exchange_bytes_per_band,
        })
    }
}

/// Seconds one rank spent in each step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseSeconds {
    /// Reading its planes and filling the bands.
    pub fill: f64,
    /// The plane transforms along x and y.
    pub plane_fft: f64,
    /// Inside the all-to-all calls (waiting for slower ranks included).
    pub exchange: f64,
    /// Packing and unpacking the exchanged blocks.
    pub pack: f64,
    /// The transforms along z and assembling the bricks' values.
    pub z_fft: f64,
    /// Encoding the bricks.
    pub encode: f64,
    /// Writing the bricks (page cache) and fsyncing them; on rank 0 also the index, manifest,
    /// footer and rename.
    pub write: f64,
}

impl PhaseSeconds {
    fn to_bytes(self) -> Vec<u8> {
        [
            self.fill,
            self.plane_fft,
            self.exchange,
            self.pack,
            self.z_fft,
            self.encode,
            self.write,
        ]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect()
    }

    fn from_bytes(b: &[u8]) -> Option<Self> {
        let v: Vec<f64> = b
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect();
        let [fill, plane_fft, exchange, pack, z_fft, encode, write] = v[..] else {
            return None;
        };
        Some(PhaseSeconds {
            fill,
            plane_fft,
            exchange,
            pack,
            z_fft,
            encode,
            write,
        })
    }

    /// The compute steps together (fill, the three transforms' FFTs, packing, encoding).
    pub fn compute(&self) -> f64 {
        self.fill + self.plane_fft + self.pack + self.z_fft + self.encode
    }
}

/// What [`prepare_distributed`] did (the same on every rank, but for `rank`).
#[derive(Clone, Debug)]
pub struct DistReport {
    pub rank: usize,
    pub path: PathBuf,
    pub manifest: Manifest,
    pub plan: DistPlan,
    /// Every rank's step timings, in rank order.
    pub seconds: Vec<PhaseSeconds>,
    /// Wall time of the whole prepare on this rank.
    pub total_seconds: f64,
    /// Bytes of the store file.
    pub file_bytes: u64,
}

/// A hidden test hook: `FVR_TEST_RANK_FAULT=R:abort` makes rank R abort (as if killed)
/// after its slab transforms, `R:error` makes it report an error there.
fn injected_fault(rank: usize) -> Result<()> {
    let Ok(v) = std::env::var("FVR_TEST_RANK_FAULT") else {
        return Ok(());
    };
    match v.split_once(':') {
        Some((r, how)) if r.parse() == Ok(rank) => match how {
            "abort" => {
                eprintln!("fvr: rank {rank}: FVR_TEST_RANK_FAULT: aborting after the slabs");
                std::process::abort()
            }
            "error" => Err(StoreError::Invalid(
                "FVR_TEST_RANK_FAULT: an error injected after the slabs".into(),
            )),
            _ => Ok(()),
        },
        _ => Ok(()),
    }
}

/// Every rank learns whether every rank's `local` succeeded: an error anywhere becomes the
/// same [`StoreError::Distributed`] on every rank, naming each failed rank and its error.
/// `extra` travels with a success (what rank 0 needs from every rank).
fn agree<T>(
    comm: &dyn Communicator,
    step: &str,
    local: Result<T>,
    extra: &[u8],
) -> Result<(T, Vec<Vec<u8>>)> {
    let mut msg = Vec::new();
    match &local {
        Ok(_) => {
            msg.push(0);
            msg.extend_from_slice(extra);
        }
        Err(e) => {
            msg.push(1);
            msg.extend_from_slice(e.to_string().as_bytes());
        }
    }
    let all = comm.all_gather(&msg)?;
    let failed: Vec<String> = all
        .iter()
        .enumerate()
        .filter(|(_, m)| m.first() != Some(&0))
        .map(|(r, m)| {
            format!(
                "rank {r}: {}",
                String::from_utf8_lossy(m.get(1..).unwrap_or(&[]))
            )
        })
        .collect();
    if !failed.is_empty() {
        return Err(StoreError::Distributed(format!(
            "distributed prepare failed {step} on {} of {} ranks; no store was written: {}",
            failed.len(),
            comm.size(),
            failed.join("; ")
        )));
    }
    let extras = all.into_iter().map(|mut m| m.split_off(1)).collect();
    Ok((local?, extras))
}

/// The byte offset of every brick's slot (in index order: tile by tile, each tile's band
/// groups in turn), and the end of the last slot.
fn slots(grid: &BrickGrid, m: &Manifest) -> (Vec<u64>, u64) {
    let groups = BandGroups::of(m);
    let all = m.bands.len();
    let mut at = HEADER_LEN as u64;
    let offsets = (0..grid.count() * groups.count())
        .map(|id| {
            let (tile, g) = groups.tile_and_group(id);
            let bands = groups.range(g).len() as u64;
            let values = (grid.values(tile) / all) as u64 * bands;
            let raw = match m.precision {
                Precision::F32 => 8 * values,
                Precision::F16 => 4 * bands + 4 * values,
            };
            let bound = match m.codec {
                Codec::None => raw,
                Codec::Zstd { .. } => zstd::zstd_safe::compress_bound(raw as usize) as u64,
            };
            let here = at;
            at += bound.next_multiple_of(BRICK_ALIGN);
            here
        })
        .collect();
    (offsets, at)
}

/// Removes the temporary file when dropped unless disarmed.
struct Temp(Option<PathBuf>);

impl Drop for Temp {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Prepares the store of `input` with `opts` at `output` on every rank of `comm` together
/// (a collective call: every rank calls it with the same arguments; the input must be
/// readable and `output`'s directory shared by every rank). Returns the same report on every
/// rank, or the same [`StoreError::Distributed`] when any rank failed, in which case no file
/// is left under `output`.
pub fn prepare_distributed(
    comm: &dyn Communicator,
    input: &Input,
    opts: &PrepareOptions,
    content_hash: [u8; 32],
    output: &Path,
) -> Result<DistReport> {
    let start = Instant::now();
    let (rank, ranks) = (comm.rank(), comm.size());
    let mut secs = PhaseSeconds::default();

    // Step 0: plan, check the budget, rank 0 creates the file.
    let setup = || -> Result<(Vec<Band>, DistPlan, Manifest)> {
        let bands = validate(opts)?;
        let layout = PaddedLayout::new(input.dims(), opts.pad)?;
        let kernel = opts.kernel.kernel(opts.pad);
        let radius = bands
            .iter()
            .any(Band::needs_gradient)
            .then(|| opts.gradient.radius());
        let plan = DistPlan::new(
            layout,
            &kernel,
            bands.len(),
            ranks,
            opts.brick,
            radius,
            input.plane_bytes(),
        )?;
        let need = plan.rank_bytes[rank];
        if need > opts.memory {
            return Err(StoreError::Budget {
                budget: opts.memory,
                what: format!(
                    "with {ranks} rank(s) this rank's share of the transform (planes {:?}, \
                     rows {:?}) needs about {need} bytes; give a larger budget or more ranks",
                    plan.planes[rank], plan.rows[rank]
                ),
            });
        }
        let mut manifest =
            manifest_for(input, opts, content_hash, plan.brick, Transform::OutOfCore)?;
        manifest.transform = "distributed".into();
        Ok((bands, plan, manifest))
    };
    // A `.fvol`'s checksum: each rank reads its share of the file, the shares' CRCs combined.
    let planned = setup().and_then(|p| match input {
        Input::Fvol(f) => {
            let part = f.body_part(rank, ranks);
            let crc = f.body_crc(part.clone())?;
            let mut b = crc.to_le_bytes().to_vec();
            b.extend_from_slice(&(part.end - part.start).to_le_bytes());
            Ok((p, b))
        }
        Input::Memory(_) => Ok((p, Vec::new())),
    });
    let extra = planned.as_ref().map(|p| p.1.clone()).unwrap_or_default();
    let (((bands, plan, manifest), _), crcs) = agree(comm, "planning", planned, &extra)?;
    if let Input::Fvol(f) = input {
        let parts: Vec<(u32, u64)> = crcs
            .iter()
            .map(|b| {
                (
                    u32::from_le_bytes(b[..4].try_into().expect("4 bytes")),
                    u64::from_le_bytes(b[4..12].try_into().expect("8 bytes")),
                )
            })
            .collect();
        // The same verdict on every rank (the same bytes): an error every rank returns.
        f.verify_parts(&parts)
            .map_err(|e| StoreError::Distributed(format!("distributed prepare refused: {e}")))?;
    }
    let create = || -> Result<PathBuf> {
        let tmp = fvr_core::atomic::temp_name(output);
        fvr_core::remove_dead_temps(output);
        let f = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|e| StoreError::io(&tmp, e))?;
        f.write_all_at(&encode_header(manifest.format_version), 0)
            .map_err(|e| StoreError::io(&tmp, e))?;
        Ok(tmp)
    };
    let created = if rank == 0 {
        create().map(Some)
    } else {
        Ok(None)
    };
    let path_bytes = match &created {
        Ok(Some(p)) => p.to_string_lossy().into_owned().into_bytes(),
        _ => Vec::new(),
    };
    let (created, paths) = agree(comm, "creating the store file", created, &path_bytes)?;
    let mut guard = Temp(created);
    let tmp = PathBuf::from(String::from_utf8_lossy(&paths[0]).into_owned());
    let opened = OpenOptions::new().write(true).open(&tmp).map_err(|e| {
        StoreError::Distributed(format!(
            "{}: rank {rank} cannot open the store file rank 0 created ({e}); the \
                 output's directory must be on a filesystem every rank sees",
            tmp.display()
        ))
    });
    let file = agree(comm, "opening the store file", opened, &[])?.0;

    // Step 1: the slab.
    let scale = value_scale(input, opts)?;
    let layout = plan.layout;
    let [nx, ny, _] = layout.dims;
    let [n0, n1, n2] = layout.padded;
    let hx = n0 / 2 + 1;
    let nb = bands.len();
    let nxy = nx * ny;
    let m = plan.mirror_cols.len();
    let kernel = opts.kernel.kernel(opts.pad);
    let pt = PlaneTransform::new(layout, kernel, opts.deapodization);
    let plane_len = pt.plane_len();
    let side_len = (n1 * m).max(1);
    let z = plan.planes[rank].clone();
    let zs = z.len();
    let mut slab = || -> Result<(Vec<Complex32>, Vec<Complex32>)> {
        let clock = Instant::now();
        let mut vox = try_filled((nb * nxy * zs) as u64, 0.0f32, "the voxel slab")?;
        if zs > 0 {
            fill_planes(input, opts, &bands, scale, z.clone(), &mut vox)?;
        }
        secs.fill = clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        let mut out = try_filled((zs * nb * plane_len) as u64, ZERO, "the plane transforms")?;
        let mut side = try_filled((zs * nb * side_len) as u64, ZERO, "the mirrored columns")?;
        // Progress (where a caller installed it: rank 0 of `fvr prepare` under mpirun) is
        // this rank's share, the ranks' shares being of one size within a plane.
        let step = fvr_volume::progress::Step::begin(
            &format!("distributed 1/4: x, y FFTs of this rank's {zs} plane(s) of {nb} band(s)"),
            (zs * nb) as u64,
        );
        transform_slab(
            &pt,
            z.start,
            &x_fft_groups(&bands),
            &vox,
            &mut out,
            &mut side,
            &plan.mirror_cols,
            |n| step.advance(n),
        );
        drop(step);
        secs.plane_fft = clock.elapsed().as_secs_f64();
        injected_fault(rank)?;
        Ok((out, side))
    };
    let (out, side) = agree(comm, "transforming the slabs", slab(), &[])?.0;

    // Step 2: one all-to-all per band into this rank's pencils.
    let yr = plan.rows[rank].clone();
    let (y0, yn) = (yr.start, yr.len());
    let cols = hx + m;
    let pencils = || -> Result<(Vec<Complex32>, Vec<Complex32>)> {
        let a = try_filled((nb * yn * n2 * hx) as u64, ZERO, "the z-transform block")?;
        let mb = try_filled((nb * yn * n2 * m) as u64, ZERO, "the mirrored block")?;
        Ok((a, mb))
    };
    let (mut a, mut mb) = agree(comm, "allocating the pencils", pencils(), &[])?.0;
    let send_counts: Vec<usize> = (0..ranks)
        .map(|r| 2 * zs * plan.rows[r].len() * cols)
        .collect();
    let recv_counts: Vec<usize> = (0..ranks)
        .map(|s| 2 * plan.planes[s].len() * yn * cols)
        .collect();
    let mut send = vec![ZERO; send_counts.iter().sum::<usize>() / 2];
    let mut recv = vec![ZERO; recv_counts.iter().sum::<usize>() / 2];
    let step = fvr_volume::progress::Step::begin(
        &format!("distributed 2/4: all-to-all of {nb} band(s) over {ranks} rank(s)"),
        nb as u64,
    );
    for b in 0..nb {
        let clock = Instant::now();
        let mut at = 0;
        for r in 0..ranks {
            let rows = plan.rows[r].clone();
            for zl in 0..zs {
                let p = (zl * nb + b) * plane_len;
                let len = rows.len() * hx;
                send[at..at + len].copy_from_slice(&out[p + rows.start * hx..][..len]);
                at += len;
                let s = (zl * nb + b) * side_len;
                for ky in rows.clone() {
                    let mir = (n1 - ky) % n1;
                    send[at..at + m].copy_from_slice(&side[s + mir * m..][..m]);
                    at += m;
                }
            }
        }
        secs.pack += clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        comm.all_to_all(
            bytemuck::cast_slice(&send),
            &send_counts,
            bytemuck::cast_slice_mut(&mut recv),
            &recv_counts,
        )?;
        secs.exchange += clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        let mut at = 0;
        for s in 0..ranks {
            for k in plan.planes[s].clone() {
                let gz = layout.grid_index(2, k);
                for yl in 0..yn {
                    let d = ((b * yn + yl) * n2 + gz) * hx;
                    a[d..d + hx].copy_from_slice(&recv[at..at + hx]);
                    at += hx;
                }
                for yl in 0..yn {
                    let d = ((b * yn + yl) * n2 + gz) * m;
                    mb[d..d + m].copy_from_slice(&recv[at..at + m]);
                    at += m;
                }
            }
        }
        secs.pack += clock.elapsed().as_secs_f64();
        step.advance(1);
    }
    drop(step);
    drop((out, side, send, recv));

    // Step 3: z transforms, bricks at their slots.
    let grid = BrickGrid::new(n1, n2, plan.brick[0], plan.brick[1], plan.row_len * nb);
    let (offsets, _) = slots(&grid, &manifest);
    let enc = crate::writer::encoding_of(&manifest);
    let groups = BandGroups::of(&manifest);
    let mut entries: Vec<(usize, IndexEntry)> = Vec::new();
    let mut write = |secs: &mut PhaseSeconds,
                     entries: &mut Vec<(usize, IndexEntry)>|
     -> Result<()> {
        let clock = Instant::now();
        let fft_z = rustfft::FftPlanner::<f32>::new().plan_fft_forward(n2);
        let step = fvr_volume::progress::Step::begin(
            &format!("distributed 3/4: z FFTs of this rank's {yn} row(s) of {nb} band(s)"),
            2,
        );
        fft_pencils(&mut a, hx, n2, fft_z.as_ref());
        step.advance(1);
        fft_pencils(&mut mb, m, n2, fft_z.as_ref());
        step.advance(1);
        drop(step);
        secs.z_fft = clock.elapsed().as_secs_f64();
        let p = Pencils {
            a: &a,
            mb: &mb,
            y0,
            yn,
            n2,
            hx,
            m,
            bands: nb,
        };
        let (halo_tab, mirror_index) = halo_tables(n0, plan.halo, plan.row_len, &plan.mirror_cols);
        let ids: Vec<usize> = if yn == 0 {
            Vec::new()
        } else {
            (y0 / grid.by..yr.end.div_ceil(grid.by))
                .flat_map(|yb| (0..grid.nbz()).map(move |zb| (yb, zb)))
                .map(|(yb, zb)| grid.index(yb, zb))
                .collect()
        };
        let inflight = 2 * rayon::current_num_threads().max(1);
        let step = fvr_volume::progress::Step::begin(
            &format!(
                "distributed 4/4: this rank's {} brick(s) encoded and written",
                ids.len()
            ),
            ids.len() as u64,
        );
        for chunk in ids.chunks(inflight) {
            let clock = Instant::now();
            let groups = &groups;
            let encoded: Vec<(usize, EncodedBrick)> = chunk
                .par_iter()
                .map(|&t| encode_tile(&p.brick(&grid, t, &halo_tab, &mirror_index), groups, &enc))
                .collect::<Result<Vec<Vec<EncodedBrick>>>>()?
                .into_iter()
                .zip(chunk)
                .flat_map(|(bricks, &t)| {
                    bricks
                        .into_iter()
                        .enumerate()
                        .map(move |(g, e)| (groups.brick(t, g), e))
                })
                .collect();
            secs.encode += clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            for (id, e) in encoded {
                let slot_end = offsets.get(id + 1).copied();
                let offset = offsets[id];
                if slot_end.is_some_and(|end| offset + e.bytes.len() as u64 > end) {
                    return Err(StoreError::Invalid(format!(
                        "brick {id} encoded to {} bytes, beyond its bound",
                        e.bytes.len()
                    )));
                }
                file.write_all_at(&e.bytes, offset)
                    .map_err(|err| StoreError::io(&tmp, err))?;
                entries.push((
                    id,
                    IndexEntry {
                        offset,
                        stored_len: u32::try_from(e.bytes.len())
                            .map_err(|_| StoreError::Invalid("brick larger than 4 GiB".into()))?,
                        raw_len: e.raw_len,
                        crc32: e.crc32,
                    },
                ));
            }
            secs.write += clock.elapsed().as_secs_f64();
            step.advance(chunk.len() as u64);
        }
        drop(step);
        let clock = Instant::now();
        file.sync_data().map_err(|e| StoreError::io(&tmp, e))?;
        secs.write += clock.elapsed().as_secs_f64();
        Ok(())
    };
    let written = write(&mut secs, &mut entries);
    drop((a, mb));
    let mut extra = secs.to_bytes();
    for (id, e) in &entries {
        extra.extend_from_slice(&(*id as u64).to_le_bytes());
        e.write(&mut extra);
    }
    let (_, reports) = agree(comm, "writing the bricks", written, &extra)?;
    let seconds: Vec<PhaseSeconds> = reports
        .iter()
        .map(|r| PhaseSeconds::from_bytes(&r[..56]).unwrap_or_default())
        .collect();

    // Step 4: rank 0 writes the index, manifest and footer and renames the file.
    let mut finish = || -> Result<u64> {
        let clock = Instant::now();
        let mut index: Vec<Option<IndexEntry>> = vec![None; grid.count() * groups.count()];
        for r in &reports {
            for e in r[56..].chunks_exact(8 + INDEX_ENTRY_LEN) {
                let id = u64::from_le_bytes(e[..8].try_into().expect("8 bytes")) as usize;
                let entry = IndexEntry::read(&e[8..]);
                if index.get(id).is_none_or(|s| s.is_some()) {
                    return Err(StoreError::Invalid(format!(
                        "brick {id} reported twice or out of range"
                    )));
                }
                index[id] = Some(entry);
            }
        }
        let mut bytes = Vec::with_capacity(index.len() * INDEX_ENTRY_LEN);
        let mut end = HEADER_LEN as u64;
        for (i, e) in index.iter().enumerate() {
            let e = e.ok_or_else(|| StoreError::Invalid(format!("brick {i} was never written")))?;
            end = end.max(e.offset + e.stored_len as u64);
            e.write(&mut bytes);
        }
        let index_offset = end.next_multiple_of(BRICK_ALIGN);
        let encoded = manifest.encode();
        let footer = Footer {
            index_offset,
            brick_count: index.len() as u64,
            manifest_offset: index_offset + bytes.len() as u64,
            manifest_len: encoded.len() as u64,
            index_crc32: crc32fast::hash(&bytes),
            manifest_crc32: crc32fast::hash(&encoded),
            version: manifest.format_version,
        };
        bytes.extend_from_slice(&encoded);
        bytes.extend_from_slice(&footer.encode());
        let f = OpenOptions::new()
            .write(true)
            .open(&tmp)
            .map_err(|e| StoreError::io(&tmp, e))?;
        f.write_all_at(&bytes, index_offset)
            .map_err(|e| StoreError::io(&tmp, e))?;
        let len = index_offset + bytes.len() as u64;
        f.set_len(len).map_err(|e| StoreError::io(&tmp, e))?;
        f.sync_all().map_err(|e| StoreError::io(&tmp, e))?;
        drop(f);
        fvr_core::atomic::rename_into_place(&tmp, output)?;
        secs.write += clock.elapsed().as_secs_f64();
        Ok(len)
    };
    let done = if rank == 0 {
        finish().map(Some)
    } else {
        Ok(None)
    };
    let len_bytes = match &done {
        Ok(Some(l)) => l.to_le_bytes().to_vec(),
        _ => Vec::new(),
    };
    if matches!(done, Ok(Some(_))) {
        guard.0 = None;
    }
    let (_, lens) = agree(comm, "finishing the store", done, &len_bytes)?;
    let file_bytes = lens[0]
        .get(..8)
        .map_or(0, |b| u64::from_le_bytes(b.try_into().expect("8 bytes")));
    let mut seconds = seconds;
    // This rank's own, with rank 0's finishing step.
    seconds[rank] = secs;
    Ok(DistReport {
        rank,
        path: output.to_path_buf(),
        manifest,
        plan,
        seconds,
        total_seconds: start.elapsed().as_secs_f64(),
        file_bytes,
    })
}

/// `size` in-process communicators (threads as ranks), for tests and for checking the
/// distributed transform without MPI. Every rank must make the same collective calls.
pub fn thread_communicators(size: usize) -> Vec<ThreadCommunicator> {
    let shared = std::sync::Arc::new(Shared {
        barrier: std::sync::Barrier::new(size),
        slots: std::sync::Mutex::new(vec![Vec::new(); size * size]),
    });
    (0..size)
        .map(|rank| ThreadCommunicator {
            rank,
            size,
            shared: shared.clone(),
        })
        .collect()
}

struct Shared {
    barrier: std::sync::Barrier,
    /// Slot s·size + r: what rank s sends rank r.
    slots: std::sync::Mutex<Vec<Vec<u8>>>,
}

/// One rank of [`thread_communicators`].
pub struct ThreadCommunicator {
    rank: usize,
    size: usize,
    shared: std::sync::Arc<Shared>,
}

impl ThreadCommunicator {
    /// Posts `blocks[r]` for rank r, then takes what every rank posted for this one.
    fn exchange(&self, blocks: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        {
            let mut s = self.shared.slots.lock().unwrap_or_else(|e| e.into_inner());
            for (r, b) in blocks.into_iter().enumerate() {
                s[self.rank * self.size + r] = b;
            }
        }
        self.shared.barrier.wait();
        let got = {
            let s = self.shared.slots.lock().unwrap_or_else(|e| e.into_inner());
            (0..self.size)
                .map(|src| s[src * self.size + self.rank].clone())
                .collect()
        };
        self.shared.barrier.wait();
        got
    }
}

impl Communicator for ThreadCommunicator {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.size
    }

    fn all_to_all(
        &self,
        send: &[f32],
        send_counts: &[usize],
        recv: &mut [f32],
        recv_counts: &[usize],
    ) -> Result<()> {
        let mut blocks = Vec::with_capacity(self.size);
        let mut at = 0;
        for &c in send_counts {
            blocks.push(bytemuck::cast_slice(&send[at..at + c]).to_vec());
            at += c;
        }
        let got = self.exchange(blocks);
        let mut at = 0;
        for (b, &c) in got.iter().zip(recv_counts) {
            if b.len() != 4 * c {
                return Err(StoreError::Invalid(format!(
                    "all-to-all: {} bytes received where {} were expected",
                    b.len(),
                    4 * c
                )));
            }
            bytemuck::cast_slice_mut(&mut recv[at..at + c]).copy_from_slice(b);
            at += c;
        }
        Ok(())
    }

    fn all_gather(&self, mine: &[u8]) -> Result<Vec<Vec<u8>>> {
        Ok(self.exchange(vec![mine.to_vec(); self.size]))
    }
}
