//! Preparing a store from a volume: band generation, in-core or out-of-core transform, brick
//! encoding, atomic write.

use crate::brick::encode_tile;
use crate::error::{Result, StoreError};
use crate::format::{band_groups, version_for, Codec, KernelSpec, Manifest, Precision};
use crate::ooc::{forward_out_of_core, OocPlan, OocStats};
use crate::writer::{write_atomically, write_spectrum, Plain, Sink, StoreWriter};
use fvr_core::{Combination, NoProgress, ValueScale};
use fvr_sh::GradientOperator;
use fvr_spectrum::{
    forward_bands_into, forward_meta, spectrum_meta, Band, Deapodization, KernelChoice,
    PaddedLayout, DEFAULT_KERNEL,
};
use fvr_volume::fvol::FvolReader;
use fvr_volume::Volume;
use std::io::Write;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Brick extent (ky, kz) in rows. Chosen by measurement (BENCHMARKS.md, "Brick shape"): of
/// 2×2 … 32×32, 8 × 8 was the fastest on axis-aligned views (first and warm) and within 16 % of
/// the best on oblique ones; a brick is then 64 rows (≈ 270 KiB per band at 512³, pad 2).
pub const DEFAULT_BRICK: [usize; 2] = [8, 8];

/// Default zstd level: 0, bricks stored uncompressed. Measured (BENCHMARKS.md, "Store size,
/// speed and added image error"): zstd takes only ~7 % off float spectra at any level (with
/// `shuffle`, 11–15 % for f32), while encoding and decoding run 2–3× slower than
/// uncompressed; level 1 with shuffle is the trade to pick when disk matters more.
pub const DEFAULT_ZSTD_LEVEL: i32 = 0;

/// Which forward transform to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Transform {
    /// In core when it fits the memory budget, else out of core.
    Auto,
    /// [`fvr_spectrum::forward_bands`]: the whole padded spectrum in memory.
    InCore,
    /// [`crate::forward_out_of_core`]: slabs and pencils through temporary files.
    OutOfCore,
}

impl std::str::FromStr for Transform {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Transform::Auto),
            "in-core" => Ok(Transform::InCore),
            "out-of-core" => Ok(Transform::OutOfCore),
            _ => Err(format!(
                "unknown transform {s:?}: expected auto, in-core or out-of-core"
            )),
        }
    }
}

impl std::fmt::Display for Transform {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Transform::Auto => "auto",
            Transform::InCore => "in-core",
            Transform::OutOfCore => "out-of-core",
        })
    }
}

/// Every parameter of a store.
#[derive(Clone, Debug, PartialEq)]
pub struct PrepareOptions {
    /// Zero-padding factor (≥ 1).
    pub pad: f64,
    /// Interpolation kernel the spectrum is deapodized for.
    pub kernel: KernelChoice,
    /// Which of the kernel's transforms the voxels are divided by (default: the transform of
    /// its integer taps, which keeps the image's integral exact).
    pub deapodization: Deapodization,
    /// A store shaped by its views: `bands` must then be the combination's
    /// ([`Combination::bands`]), each filled as its row's combination of the SH sources.
    pub combination: Option<Combination>,
    /// Bands to store (sorted and deduplicated by [`canonical_bands`]).
    pub bands: Vec<Band>,
    /// Gradient operator of the SH bands.
    pub gradient: GradientOperator,
    pub precision: Precision,
    /// Byte-shuffle brick values before compression.
    pub shuffle: bool,
    /// zstd level of the bricks (1..=22, or negative fast levels); 0 stores them uncompressed.
    pub zstd_level: i32,
    /// Memory budget of the transform's buffers in bytes (the input volume is not counted).
    pub memory: u64,
    /// Requested brick extent (ky, kz) in rows.
    pub brick: [usize; 2],
    pub transform: Transform,
    /// Where the out-of-core transform puts its (immediately unlinked) temporary files;
    /// default: the output's directory (not /tmp, which may be memory-backed).
    pub temp_dir: Option<PathBuf>,
    /// Where the volume came from (fvr: the input file's absolute path; may be empty): with
    /// it the manifest records it and the creation time (version 4, [`Manifest::source`]);
    /// without, neither (the lowest version that holds the rest).
    pub source: Option<String>,
}

impl Default for PrepareOptions {
    fn default() -> Self {
        PrepareOptions {
            pad: 2.0,
            kernel: DEFAULT_KERNEL,
            deapodization: Deapodization::default(),
            combination: None,
            bands: vec![Band::Density],
            gradient: GradientOperator::default(),
            precision: Precision::F32,
            shuffle: false,
            zstd_level: DEFAULT_ZSTD_LEVEL,
            memory: default_memory(),
            brick: DEFAULT_BRICK,
            transform: Transform::Auto,
            temp_dir: None,
            source: None,
        }
    }
}

impl PrepareOptions {
    /// The brick codec.
    pub fn codec(&self) -> Codec {
        if self.zstd_level == 0 {
            Codec::None
        } else {
            Codec::Zstd {
                level: self.zstd_level,
            }
        }
    }
}

/// What [`prepare`] did.
#[derive(Clone, Debug)]
pub struct PrepareReport {
    pub path: PathBuf,
    pub manifest: Manifest,
    /// The transform that ran (never `Auto`).
    pub transform: Transform,
    /// The out-of-core plan and its timings, when it ran out of core.
    pub plan: Option<OocPlan>,
    pub ooc: Option<OocStats>,
    /// Seconds: hashing the input; the forward transform with band generation (in core: the
    /// FFT alone; out of core: both passes, which include encoding and writing the bricks);
    /// encoding and writing the bricks to the page cache (in core only); flushing, fsync and
    /// rename (disk-bound); and in all.
    pub hash_seconds: f64,
    pub transform_seconds: f64,
    pub encode_seconds: f64,
    pub sync_seconds: f64,
    pub total_seconds: f64,
    /// Bytes of the store file.
    pub file_bytes: u64,
    /// Whether the in-core transform wrote the bricks in place, into the file's mapped brick
    /// section (then `encode_seconds` is their checksums alone).
    pub bricks_mapped: bool,
}

/// A quarter of the machine's memory (`MemTotal` of /proc/meminfo), or 1 GiB if unknown.
pub fn default_memory() -> u64 {
    fvr_core::alloc::physical_memory().map_or(1 << 30, |b| b / 4)
}

pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let value: f64 = num
        .parse()
        .map_err(|_| format!("{s:?} is not a size (expected e.g. 512MiB, 2GiB, 1000000)"))?;
    let mult: f64 = match unit.trim() {
        "" | "B" | "b" => 1.0,
        "K" | "k" | "KiB" | "kiB" => 1024.0,
        "M" | "MiB" => 1024f64.powi(2),
        "G" | "GiB" => 1024f64.powi(3),
        "T" | "TiB" => 1024f64.powi(4),
        "kB" | "KB" => 1e3,
        "MB" => 1e6,
        "GB" => 1e9,
        "TB" => 1e12,
        u => {
            return Err(format!(
                "unknown size unit {u:?} in {s:?} (use KiB, MiB, GiB)"
            ))
        }
    };
    let v = value * mult;
    if !v.is_finite() || v < 0.0 || v > u64::MAX as f64 {
        return Err(format!("size {s:?} is out of range"));
    }
    Ok(v.round() as u64)
}

/// Formats a byte count with a binary suffix.
pub fn format_size(b: u64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{b} B")
    } else {
        format!("{v:.1} {}", units[u])
    }
}

use fvr_core::content_hash;

/// The volume a store is prepared from.
pub enum Input<'a> {
    /// A volume in memory. The memory budget does not count it.
    Memory(&'a Volume),
    /// A `.fvol` volume store (`formats/volume.md`), read slab by slab from the file (plus the
    /// gradient operator's halo planes) by the one `.fvol` reader
    /// ([`fvr_volume::fvol::FvolReader`]), so the input is never held whole: the budget counts
    /// the planes read.
    Fvol(&'a FvolReader),
}

impl Input<'_> {
    /// Voxels per axis.
    pub fn dims(&self) -> [usize; 3] {
        match self {
            Input::Memory(v) => v.dims(),
            Input::Fvol(f) => f.header().dims,
        }
    }

    /// Voxel spacing.
    pub fn spacing(&self) -> [f64; 3] {
        match self {
            Input::Memory(v) => v.spacing(),
            Input::Fvol(f) => f.header().spacing,
        }
    }

    /// [`content_hash`] of the volume (a `.fvol` header already records it).
    pub fn content_hash(&self) -> [u8; 32] {
        match self {
            Input::Memory(v) => content_hash(v),
            Input::Fvol(f) => f.header().content_hash,
        }
    }

    /// The largest |ρ| (a `.fvol` header records the stored samples' range).
    pub fn max_abs(&self) -> f64 {
        let (lo, hi) = match self {
            Input::Memory(v) => {
                let (lo, hi) = v.value_range();
                (lo as f64, hi as f64)
            }
            Input::Fvol(f) => (f.header().sample_range[0], f.header().sample_range[1]),
        };
        lo.abs().max(hi.abs())
    }

    /// Bytes the input itself adds per voxel plane of a slab (the planes read from a file).
    pub(crate) fn plane_bytes(&self) -> u64 {
        match self {
            Input::Memory(_) => 0,
            Input::Fvol(f) => 4 * (f.header().dims[0] * f.header().dims[1]) as u64,
        }
    }

    /// Planes `z` of `bands` (canonical order), band-major, by the one band rule
    /// ([`fvr_sh::bands::fill_bands_at`]); a `.fvol` input reads the planes it needs (with the
    /// gradient's halo) from its file.
    pub fn fill(
        &self,
        op: &GradientOperator,
        scale: ValueScale,
        bands: &[Band],
        z: Range<usize>,
        out: &mut [f32],
    ) -> Result<()> {
        match self {
            Input::Memory(v) => Ok(fvr_sh::bands::fill_bands(v, op, scale, bands, z, out)?),
            Input::Fvol(f) => {
                let r = fvr_sh::bands::halo_planes(bands, op);
                let [nx, ny, nz] = f.header().dims;
                let a = z.start.saturating_sub(r);
                let b = (z.end + r).min(nz);
                let mut planes = vec![0f32; nx * ny * (b - a)];
                f.read_planes(a..b, &mut planes)?;
                let sub = Volume::new([nx, ny, b - a], f.header().spacing, planes)
                    .map_err(fvr_volume::VolumeError::from)?;
                Ok(fvr_sh::bands::fill_bands_at(
                    &sub,
                    a,
                    nz,
                    op,
                    scale,
                    bands,
                    z.start - a..z.end - a,
                    out,
                )?)
            }
        }
    }
}

pub use fvr_core::{canonical_bands, hex};

/// Peak resident bytes of the in-core transform for `bands` bands
/// ([`fvr_spectrum::forward_bands_with_progress`]): pass 1 keeps each band's nz planes (the
/// volume's; the padding's planes are zero and not stored), the z pass writes every band into
/// the interleaved output; both are held until it ends. Huge pages may round each band's
/// planes and the output up by 2 MiB at each end.
pub fn in_core_bytes(layout: &PaddedLayout, row_len: usize, bands: usize) -> u64 {
    const HUGE_PAGE: u64 = 2 << 20;
    let [n0, n1, n2] = layout.padded;
    let nz = layout.dims[2].min(n2) as u64;
    let plane = (n1 * (n0 / 2 + 1)) as u64;
    let (bands, rows) = (bands as u64, (n1 * n2) as u64);
    (bands * nz * plane + rows * bands * row_len as u64) * 8 + (bands + 1) * 2 * HUGE_PAGE
}

pub(crate) fn validate(opts: &PrepareOptions) -> Result<Vec<Band>> {
    let bad = |s: String| Err(StoreError::Invalid(s));
    if !opts.pad.is_finite() || opts.pad < 1.0 {
        return bad(format!("pad must be a number ≥ 1, got {}", opts.pad));
    }
    let bands = canonical_bands(&opts.bands);
    if bands.is_empty() {
        return bad("no bands requested".into());
    }
    if let Some(b) = bands.iter().find(|b| !b.is_valid()) {
        return bad(format!("invalid band {b}"));
    }
    match &opts.combination {
        Some(c) => {
            if let Some(p) = c.problem() {
                return bad(format!("invalid band combination: {p}"));
            }
            if bands != c.bands() {
                return bad("a combined store holds exactly its combination's bands".into());
            }
        }
        None => {
            if bands.iter().any(|b| matches!(b, Band::Combined { .. })) {
                return bad("combined bands need their combination".into());
            }
        }
    }
    opts.gradient
        .validate()
        .map_err(|e| StoreError::Invalid(e.to_string()))?;
    let levels = zstd::compression_level_range();
    if opts.zstd_level != 0 && !levels.contains(&opts.zstd_level) {
        return bad(format!(
            "zstd level {} is outside {}..={} (0: uncompressed)",
            opts.zstd_level,
            levels.start(),
            levels.end()
        ));
    }
    if opts.brick.contains(&0) {
        return bad("brick extents must be positive".into());
    }
    Ok(bands)
}

/// Fills planes `z` of the combined bands of `c`, band-major as [`Input::fill`]: the sources
/// are filled, then each combined band is its row's combination of them (in f64, rounded once).
fn fill_combined(
    input: &Input,
    op: &GradientOperator,
    scale: ValueScale,
    c: &Combination,
    z: Range<usize>,
    out: &mut [f32],
) -> Result<()> {
    let block = out.len() / c.rank();
    let mut sources = vec![0f32; block * c.sources.len()];
    input.fill(op, scale, &c.sources, z, &mut sources)?;
    let mut acc = vec![0f64; block];
    for (row, o) in c.rows.iter().zip(out.chunks_mut(block)) {
        acc.iter_mut().for_each(|a| *a = 0.0);
        for (&cs, src) in row.iter().zip(sources.chunks(block)) {
            if cs != 0.0 {
                for (a, &v) in acc.iter_mut().zip(src) {
                    *a += cs * v as f64;
                }
            }
        }
        for (o, a) in o.iter_mut().zip(&acc) {
            *o = *a as f32;
        }
    }
    Ok(())
}

/// Planes `z` of the store's `bands` (canonical, [`validate`]d), band-major as [`Input::fill`]:
/// the bands themselves, or the combined bands of a store shaped by its views.
pub(crate) fn fill_planes(
    input: &Input,
    opts: &PrepareOptions,
    bands: &[Band],
    scale: ValueScale,
    z: Range<usize>,
    out: &mut [f32],
) -> Result<()> {
    match &opts.combination {
        None => input.fill(&opts.gradient, scale, bands, z, out),
        Some(c) => fill_combined(input, &opts.gradient, scale, c, z, out),
    }
}

/// The scale the bands of `input` are filled with ([`fvr_sh::bands::value_scale_for`]): the
/// combination's sources and its largest absolute row sum for a store shaped by its views.
pub fn value_scale(input: &Input, opts: &PrepareOptions) -> Result<ValueScale> {
    let bands = validate(opts)?;
    let layout = PaddedLayout::new(input.dims(), opts.pad)?;
    let points = layout.padded.iter().map(|&n| n as f64).product();
    let (sources, amplify) = match &opts.combination {
        None => (bands, 1.0),
        Some(c) => (
            c.sources.clone(),
            c.rows
                .iter()
                .map(|r| r.iter().map(|a| a.abs()).sum::<f64>())
                .fold(1.0, f64::max),
        ),
    };
    Ok(fvr_sh::bands::value_scale_for(
        &sources,
        &opts.gradient,
        input.dims(),
        input.spacing(),
        input.max_abs(),
        points,
        amplify,
    )?)
}

/// The manifest of a store of `input` with `opts` (brick extent as given).
pub fn manifest_for(
    input: &Input,
    opts: &PrepareOptions,
    content_hash: [u8; 32],
    brick: [usize; 2],
    transform: Transform,
) -> Result<Manifest> {
    let scale = value_scale(input, opts)?;
    manifest_scaled(input, opts, content_hash, brick, transform, scale)
}

/// [`manifest_for`] with the value scale already known (one pass over the volume for it).
fn manifest_scaled(
    input: &Input,
    opts: &PrepareOptions,
    content_hash: [u8; 32],
    brick: [usize; 2],
    transform: Transform,
    scale: ValueScale,
) -> Result<Manifest> {
    let bands = validate(opts)?;
    let dims = input.dims();
    let layout = PaddedLayout::new(dims, opts.pad)?;
    let kernel = opts.kernel.kernel(opts.pad);
    let halo = kernel.halo();
    Ok(Manifest {
        format_version: version_for(
            scale.exponent(),
            opts.source.is_some(),
            !band_groups(&bands).is_empty(),
        ),
        groups: band_groups(&bands),
        value_exponent: scale.exponent(),
        source: opts.source.clone().unwrap_or_default(),
        // A clock before 1970 records "unknown" (0), never a panic.
        created_unix: match &opts.source {
            Some(_) => std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs().max(1)),
            None => 0,
        },
        fvr_version: env!("CARGO_PKG_VERSION").to_string(),
        content_hash,
        dims: dims.map(|d| d as u64),
        spacing: input.spacing(),
        pad: opts.pad,
        padded: layout.padded.map(|d| d as u64),
        kernel: KernelSpec::of(&kernel),
        deapodization: opts.deapodization.name().to_string(),
        combination: opts.combination.clone(),
        gradient: bands
            .iter()
            .any(Band::needs_gradient)
            .then(|| opts.gradient.to_string()),
        bands: bands.clone(),
        precision: opts.precision,
        shuffle: opts.shuffle,
        codec: opts.codec(),
        brick: [
            brick[0].min(layout.padded[1]) as u32,
            brick[1].min(layout.padded[2]) as u32,
        ],
        row_len: (layout.padded[0] / 2 + 1 + 2 * halo) as u64,
        halo: halo as u32,
        transform: transform.to_string(),
    })
}

/// Which transform `opts` selects for a volume of `dims`: in core when its buffers
/// ([`in_core_bytes`]) fit the memory budget.
pub fn choose_transform(dims: [usize; 3], opts: &PrepareOptions) -> Result<Transform> {
    let bands = validate(opts)?;
    let layout = PaddedLayout::new(dims, opts.pad)?;
    let kernel = opts.kernel.kernel(opts.pad);
    let row_len = layout.padded[0] / 2 + 1 + 2 * kernel.halo();
    Ok(match opts.transform {
        Transform::Auto => {
            if in_core_bytes(&layout, row_len, bands.len()) <= opts.memory {
                Transform::InCore
            } else {
                Transform::OutOfCore
            }
        }
        t => t,
    })
}

/// Builds the store of `volume` with `opts` at `output` (atomically: a temporary file in the
/// same directory, fsynced and renamed when complete).
pub fn prepare(volume: &Volume, opts: &PrepareOptions, output: &Path) -> Result<PrepareReport> {
    prepare_input(&Input::Memory(volume), opts, output)
}

/// [`prepare`] from any [`Input`].
pub fn prepare_input(input: &Input, opts: &PrepareOptions, output: &Path) -> Result<PrepareReport> {
    let start = Instant::now();
    let hash = input.content_hash();
    let hash_seconds = start.elapsed().as_secs_f64();
    let mut report = prepare_with_hash(input, opts, hash, output)?;
    report.hash_seconds = hash_seconds;
    report.total_seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

/// [`prepare_input`] with the content hash already known.
pub fn prepare_with_hash(
    input: &Input,
    opts: &PrepareOptions,
    content_hash: [u8; 32],
    output: &Path,
) -> Result<PrepareReport> {
    let start = Instant::now();
    let dir = match output.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let temp_dir = opts.temp_dir.clone().unwrap_or(dir);
    let mut written = start;
    let b = write_atomically(output, |w| -> Result<Built<()>> {
        let b = build(input, opts, content_hash, &temp_dir, w).map_err(|e| e.naming(output))?;
        written = Instant::now();
        Ok(b.map_out(|_| ()))
    })?;
    let file_bytes = std::fs::metadata(output)
        .map_err(|e| StoreError::io(output, e))?
        .len();
    Ok(PrepareReport {
        path: output.to_path_buf(),
        manifest: b.manifest,
        transform: b.transform,
        plan: b.plan,
        ooc: b.ooc,
        hash_seconds: 0.0,
        transform_seconds: b.transform_seconds,
        encode_seconds: b.encode_seconds,
        sync_seconds: written.elapsed().as_secs_f64(),
        total_seconds: start.elapsed().as_secs_f64(),
        file_bytes,
        bricks_mapped: b.bricks_mapped,
    })
}

/// What [`prepare_into`] returns.
pub struct Built<W> {
    /// The writer, after the store's last byte.
    pub out: W,
    pub manifest: Manifest,
    /// The transform that ran (never `Auto`).
    pub transform: Transform,
    pub plan: Option<OocPlan>,
    pub ooc: Option<OocStats>,
    /// See [`PrepareReport`].
    pub transform_seconds: f64,
    pub encode_seconds: f64,
    /// See [`PrepareReport::bricks_mapped`].
    pub bricks_mapped: bool,
}

impl<W> Built<W> {
    /// The same report with the writer replaced by `f` of it.
    fn map_out<V>(self, f: impl FnOnce(W) -> V) -> Built<V> {
        Built {
            out: f(self.out),
            manifest: self.manifest,
            transform: self.transform,
            plan: self.plan,
            ooc: self.ooc,
            transform_seconds: self.transform_seconds,
            encode_seconds: self.encode_seconds,
            bricks_mapped: self.bricks_mapped,
        }
    }
}

/// Builds a store into any writer (an in-memory `Vec<u8>` in tests). `temp_dir` holds the
/// out-of-core transform's temporary files. The stages (the transform's passes, the bricks'
/// encoding) report to the progress installed by [`fvr_volume::with_progress`], if any.
pub fn prepare_into<W: Write>(
    input: &Input,
    opts: &PrepareOptions,
    content_hash: [u8; 32],
    temp_dir: &Path,
    out: W,
) -> Result<Built<W>> {
    Ok(build(input, opts, content_hash, temp_dir, Plain(out))?.map_out(|p| p.0))
}

/// [`prepare_into`] into any [`Sink`]: where the sink is a store file and the bricks are the
/// spectrum's values as they stand, the in-core transform fills the file's mapped brick
/// section itself ([`StoreWriter::write_spectrum_mapped`]), so the spectrum is written once,
/// not computed into memory and then copied brick by brick into the page cache. The bytes
/// are the same either way.
fn build<S: Sink>(
    input: &Input,
    opts: &PrepareOptions,
    content_hash: [u8; 32],
    temp_dir: &Path,
    out: S,
) -> Result<Built<S>> {
    let start = Instant::now();
    let bands = validate(opts)?;
    if let Input::Fvol(f) = input {
        f.verify()?;
    }
    let dims = input.dims();
    let transform = choose_transform(dims, opts)?;
    let layout = PaddedLayout::new(dims, opts.pad)?;
    let kernel = opts.kernel.kernel(opts.pad);
    let op = opts.gradient;
    let scale = value_scale(input, opts)?;
    let fill = |z: Range<usize>, o: &mut [f32]| fill_planes(input, opts, &bands, scale, z, o);
    match transform {
        Transform::InCore | Transform::Auto => {
            let progress = fvr_volume::progress::current();
            let progress: &(dyn fvr_core::Progress + Sync) =
                progress.as_deref().map_or(&NoProgress, |p| p);
            let manifest = manifest_scaled(
                input,
                opts,
                content_hash,
                opts.brick,
                Transform::InCore,
                scale,
            )?;
            let meta = spectrum_meta(
                dims,
                input.spacing(),
                opts.pad,
                kernel,
                opts.deapodization,
                &bands,
            )?;
            let fill_plane = |k: usize, o: &mut [f32]| fill(k..k + 1, o);
            let mut w = StoreWriter::new(out, manifest.clone())?;
            let mut transform_seconds = 0.0;
            let mapped = w.write_spectrum_mapped(|values, order| {
                forward_bands_into(&meta, fill_plane, progress, values, order)?;
                transform_seconds = start.elapsed().as_secs_f64();
                Ok(())
            })?;
            if !mapped {
                let spec = forward_meta(meta, fill_plane, progress)?.with_value_scale(scale);
                transform_seconds = start.elapsed().as_secs_f64();
                write_spectrum(&mut w, &spec)?;
            }
            Ok(Built {
                out: w.finish()?,
                manifest,
                transform: Transform::InCore,
                plan: None,
                ooc: None,
                transform_seconds,
                encode_seconds: start.elapsed().as_secs_f64() - transform_seconds,
                bricks_mapped: mapped,
            })
        }
        Transform::OutOfCore => {
            let radius = bands.iter().any(Band::needs_gradient).then(|| op.radius());
            let plan = OocPlan::new(
                layout,
                &kernel,
                bands.len(),
                radius,
                input.plane_bytes(),
                opts.memory,
                opts.brick,
            )?;
            let manifest = manifest_scaled(
                input,
                opts,
                content_hash,
                plan.brick,
                Transform::OutOfCore,
                scale,
            )?;
            let mut w = StoreWriter::new(out, manifest.clone())?;
            let enc = w.encoding();
            let groups = w.groups().clone();
            let stats = forward_out_of_core(
                &plan,
                &bands,
                kernel,
                opts.deapodization,
                fill,
                temp_dir,
                |_, v| encode_tile(v, &groups, &enc),
                |tile, e| w.write_tile(tile, &e),
            )?;
            Ok(Built {
                out: w.finish()?,
                manifest,
                transform: Transform::OutOfCore,
                plan: Some(plan),
                ooc: Some(stats),
                transform_seconds: start.elapsed().as_secs_f64(),
                encode_seconds: 0.0,
                bricks_mapped: false,
            })
        }
    }
}
