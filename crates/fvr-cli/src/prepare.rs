//! `fvr prepare`: compute a volume's spectra once and keep them in a store file.

use crate::common::AccuracyArgs;
use crate::common::{check_output_path, DegreeArgs, INPUT_FORMATS};
use anyhow::{Context, Result};
use fvr_sh::GradientOperator;
use fvr_store::{
    format_size, parse_size, Precision, PrepareOptions, PrepareReport, Transform, DEFAULT_BRICK,
    DEFAULT_ZSTD_LEVEL,
};
use std::path::PathBuf;
use std::time::Instant;

/// Which spectra a store carries.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrepareMode {
    /// The density (X-ray projections).
    Xray,
    /// The SH bands of the contour series sin^{2k}θ.
    Contour,
    /// The SH bands of the clamped cosine (diffuse shading; includes l = 1).
    Shaded,
}

#[derive(clap::Args)]
#[command(after_help = format!("Inputs: {INPUT_FORMATS}."))]
pub struct PrepareArgs {
    /// Input volume (see below for the formats). A .fvol store is streamed slab by slab; any
    /// other format is read into memory first.
    pub input: PathBuf,
    #[command(flatten)]
    pub read: crate::common::ReadArgs,
    /// Modes the store must serve; the union of their bands is stored.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "xray")]
    pub modes: Vec<PrepareMode>,
    /// Contour sharpness k (contour mode; default 8). Refused, as --lmax, --tolerance and
    /// --gradient are, when no mode of --modes reads it.
    #[arg(long)]
    pub k: Option<u32>,
    // --lmax / --tolerance: the degree of the contour and shaded bands (each mode's own L
    // with --tolerance).
    #[command(flatten)]
    pub degree: DegreeArgs,
    /// Gradient operator of the SH bands: central (the default), sobel or gaussian:σ (σ in
    /// voxels).
    #[arg(long)]
    pub gradient: Option<GradientOperator>,
    // The views the store will serve (--turntable N with --axis and --elevation, or --views
    // FILE): for one contour or shaded mode whose views' weights span few dimensions, the
    // store holds only those combinations of the bands (e.g. L + 1 of the (L + 1)(L + 2)/2
    // contour bands for a turntable at elevation 0), and serves those views only. X-ray or
    // several modes are refused; views that do not shape a store of at most half the bands
    // (one view, or random directions) prepare the general store (said so).
    #[command(flatten)]
    pub view_set: crate::render::ViewSetArgs,
    /// Direction toward the light, X,Y,Z, of the shaded views a store is shaped for (with
    /// --turntable or --views; default: a headlight, −dir of each view). A fixed light gives
    /// every view the same weights: a store of one combined band.
    #[arg(long, allow_hyphen_values = true)]
    pub light: Option<String>,
    /// The kernel the spectrum is deapodized for and its pad: --quality, --max-error, or
    /// --interp and --pad (as `render`).
    #[command(flatten)]
    pub accuracy: AccuracyArgs,
    /// Sample precision in the store: f32, or f16 (half the size). Default: f32, or f16 where
    /// --quality / --max-error allow it.
    #[arg(long)]
    pub precision: Option<Precision>,
    /// Byte-shuffle brick values before compression.
    #[arg(long)]
    pub shuffle: bool,
    /// zstd level of the bricks (0: uncompressed).
    #[arg(long, default_value_t = DEFAULT_ZSTD_LEVEL, allow_negative_numbers = true)]
    pub zstd_level: i32,
    /// Memory budget of the transform, e.g. 512MiB, 4GiB (default: a quarter of RAM). A volume
    /// read into memory is not counted; a streamed .fvol is.
    #[arg(long, value_parser = parse_size)]
    pub memory: Option<u64>,
    /// Brick extent in rows, BYxBZ.
    #[arg(long, value_parser = parse_brick)]
    pub brick: Option<[usize; 2]>,
    /// auto (in core when it fits the budget), in-core or out-of-core.
    #[arg(long, default_value = "auto")]
    pub transform: Transform,
    /// Directory of the out-of-core temporary files (default: the store's directory).
    #[arg(long)]
    pub temp_dir: Option<PathBuf>,
    /// Output store (default: the cache, see `fvr cache`).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Build even if the cache already holds a store that serves the request. Without it a
    /// cached store is reused only once every brick passes its checksum; one that fails is
    /// quarantined and prepared again.
    #[arg(long)]
    pub force: bool,
    /// No progress messages (the store's path is still printed).
    #[arg(long, short)]
    pub quiet: bool,
}

fn parse_brick(s: &str) -> Result<[usize; 2], String> {
    let parts: Vec<&str> = s.split(['x', 'X']).collect();
    match parts.as_slice() {
        [a, b] => {
            let a: usize = a.trim().parse().map_err(|_| format!("bad brick {s:?}"))?;
            let b: usize = b.trim().parse().map_err(|_| format!("bad brick {s:?}"))?;
            if a == 0 || b == 0 || a > 4096 || b > 4096 {
                return Err(format!("brick {s:?}: extents must be in 1..=4096"));
            }
            Ok([a, b])
        }
        _ => Err(format!("brick {s:?}: expected BYxBZ, e.g. 8x8")),
    }
}

impl PrepareArgs {
    /// Each mode, resolved by the library (its series' degree chosen).
    pub fn modes(&self) -> Result<Vec<fvr::ResolvedMode>> {
        let kinds: Vec<fvr::ModeKind> = self
            .modes
            .iter()
            .map(|m| match m {
                PrepareMode::Xray => fvr::ModeKind::Xray,
                PrepareMode::Contour => fvr::ModeKind::Contour,
                PrepareMode::Shaded => fvr::ModeKind::Shaded,
            })
            .collect();
        let light = self
            .light
            .as_deref()
            .map(|l| fvr_geometry::parse_vec3(l, "--light"))
            .transpose()?;
        if light.is_some() && self.view_set.turntable.is_none() && self.view_set.views.is_none() {
            anyhow::bail!(
                "--light shapes only a store made for a set of views (--turntable or --views): \
                 the shaded bands themselves do not depend on the light"
            );
        }
        let params = fvr::ModeParams {
            k: self.k,
            lmax: self.degree.lmax,
            tolerance: self.degree.tolerance,
            gradient: self.gradient,
            light,
            ..Default::default()
        };
        params
            .requests(&kinds, fvr::ParamStyle::ModesFlag, false)?
            .iter()
            .map(|r| Ok(r.resolve()?))
            .collect()
    }

    /// The gradient operator asked for, or the default (central).
    fn gradient(&self) -> GradientOperator {
        self.gradient.unwrap_or_default()
    }

    /// The combined bands the views of --turntable / --views need for `modes` (None: no views
    /// given, or views that do not shape a store of at most half the bands).
    fn combination(&self, modes: &[fvr::ResolvedMode]) -> Result<Option<fvr::Combination>> {
        let Some(views) = self.view_set.views()? else {
            return Ok(None);
        };
        let c = fvr::combination_to_prepare(modes, &views)?;
        if !self.quiet {
            match &c {
                Some(c) => eprintln!("fvr: {}", fvr::combination_note(c, views.len())),
                None => eprintln!(
                    "fvr: {} view(s) do not shape a store of at most half the mode's bands (a \
                     single view, or weights spanning more): the general store serves them",
                    views.len()
                ),
            }
        }
        Ok(c)
    }

    /// The library options.
    pub fn options(&self) -> Result<PrepareOptions> {
        let choice = self.accuracy.resolve(self.quiet)?;
        self.gradient().validate().context("--gradient")?;
        let modes = self.modes()?;
        let combination = self.combination(&modes)?;
        Ok(PrepareOptions {
            pad: choice.pad,
            kernel: choice.kernel,
            // The union of the modes' bands, or their combinations for the views.
            bands: match &combination {
                Some(c) => c.bands(),
                None => fvr_store::canonical_bands(&fvr::bands_of(&modes)),
            },
            combination,
            gradient: self.gradient(),
            precision: choice.precision(self.precision)?,
            shuffle: self.shuffle,
            zstd_level: self.zstd_level,
            memory: self.memory.unwrap_or_else(fvr_store::default_memory),
            brick: self.brick.unwrap_or(DEFAULT_BRICK),
            transform: self.transform,
            temp_dir: self.temp_dir.clone(),
            ..PrepareOptions::default()
        })
    }
}

fn log_report(r: &PrepareReport, voxels: u64) {
    let m = &r.manifest;
    eprintln!(
        "fvr: prepared {} band(s) of {}x{}x{} (padded {}x{}x{}) {}: {:.2} s, {:.1} Mvoxel/s \
         (hash {:.2} s, transform {:.2} s, bricks {:.2} s, fsync {:.2} s{})",
        m.bands.len(),
        m.dims[0],
        m.dims[1],
        m.dims[2],
        m.padded[0],
        m.padded[1],
        m.padded[2],
        r.transform,
        r.total_seconds,
        voxels as f64 / r.total_seconds / 1e6,
        r.hash_seconds,
        r.transform_seconds,
        r.encode_seconds,
        r.sync_seconds,
        if r.bricks_mapped {
            "; the transform wrote the bricks in place"
        } else {
            ""
        },
    );
    if let (Some(p), Some(o)) = (&r.plan, &r.ooc) {
        eprintln!(
            "fvr: out of core: {} slab(s) of {} plane(s) ({:.2} s), {} block(s) of {} rows \
             ({:.2} s), buffers ≤ {} / {}, temporary data {}",
            p.slabs(),
            p.slab,
            o.pass1_seconds,
            p.blocks(),
            p.block_rows,
            o.pass2_seconds,
            format_size(p.pass1_bytes),
            format_size(p.pass2_bytes),
            format_size(p.temp_bytes),
        );
    }
    let raw = (m.row_len * m.padded[1] * m.padded[2]) as f64 * m.bands.len() as f64 * 8.0;
    eprintln!(
        "fvr: store {}: {} ({:.3} of the f32 half spectrum), {} precision, {}{}, bricks {}x{}",
        r.path.display(),
        format_size(r.file_bytes),
        r.file_bytes as f64 / raw,
        m.precision,
        m.codec,
        if m.shuffle { " + shuffle" } else { "" },
        m.brick[0],
        m.brick[1]
    );
}

pub fn run(a: PrepareArgs) -> Result<()> {
    let opts = a.options()?;
    if !a.quiet {
        for mode in a.modes()? {
            if let Some(d) = &mode.degree {
                crate::common::log_degree(mode.request.kind.name(), d);
            }
        }
    }
    if let Some(o) = &a.output {
        check_output_path(o)?;
    }
    let start = Instant::now();
    let bars = crate::progress::Bars::new(a.quiet)?;
    let mut read = a.read.input_options();
    read.volume.progress = Some(bars.clone());
    let source = fvr::open_with(&a.input, &read)?;
    crate::common::print_input_notes(&a.input, &source, a.quiet);
    let d = source.dims();
    let voxels = (d[0] * d[1] * d[2]) as u64;
    if !a.quiet {
        eprintln!(
            "fvr: read {} ({}x{}x{}): {:.2} s; {} band(s), budget {}",
            a.input.display(),
            d[0],
            d[1],
            d[2],
            start.elapsed().as_secs_f64(),
            opts.bands.len(),
            format_size(opts.memory)
        );
    }
    let target = match &a.output {
        Some(out) => fvr::StoreTarget::File(out.clone()),
        None => fvr::StoreTarget::Cache {
            dir: fvr_store::cache_dir(),
            force: a.force,
        },
    };
    let done = fvr_volume::with_progress(bars, || fvr::prepare(&source, &opts, &target))?;
    done.quarantined
        .iter()
        .for_each(crate::render::warn_quarantined);
    match &done.report {
        Some(r) if !a.quiet => log_report(r, voxels),
        None if !a.quiet => {
            eprintln!(
                "fvr: the cache already holds a store that serves this request (every brick \
                 checked)"
            )
        }
        _ => {}
    }
    let path = done.path;
    println!("{}", path.display());
    Ok(())
}
