//! `fvr ingest`: any supported input → a `.fvol` volume store (see formats/volume.md).
//!
//! Stages, in order: read (any format; raw via `--raw-*`), orient to LPS (oblique scans
//! resampled), the values (CT in HU → μ/μ_water by default, or `--window`, `--rescale`;
//! `fvr::ValueOptions`), `--crop`, `--downsample` / `--resize`, write. Reader warnings (DICOM
//! gaps, uneven spacing, ...) are printed to stderr and recorded in the store.

use crate::common::check_output_path;
use crate::common::INPUT_FORMATS;
use crate::progress::Bars;
use anyhow::{bail, Context, Result};
use fvr::{Crop, VolumeOps};
use fvr_volume::fvol::{self, StoreInfo};
use fvr_volume::{Endian, LpsPlacement, OpenOptions, ScalarType, Scan};
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(clap::Args)]
#[command(after_help = format!("Inputs: {INPUT_FORMATS}."))]
pub struct IngestArgs {
    /// Input: a volume file (NRRD, NIfTI-1, MetaImage, .fvol, DICOM), a folder of DICOM files,
    /// several DICOM files, or a raw file with the --raw-* flags.
    #[arg(required = true, num_args = 1..)]
    pub input: Vec<PathBuf>,
    #[command(flatten)]
    pub read: crate::common::ReadArgs,
    /// Output volume store (.fvol).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Box-filter downsampling by an integer factor F (mean of F×F×F blocks).
    #[arg(long, conflicts_with = "resize")]
    pub downsample: Option<usize>,
    /// Resize so that the longest side has N voxels (antialiasing tent filter, same extent).
    #[arg(long)]
    pub resize: Option<usize>,
    /// Crop: `auto` (bounding box of the voxels above the background threshold) or
    /// X0:X1,Y0:Y1,Z0:Z1 (half-open voxel ranges in LPS order, after --window).
    #[arg(long)]
    pub crop: Option<String>,
    /// Background threshold of --crop auto (default: minimum + 1 % of the value range).
    #[arg(long, allow_hyphen_values = true)]
    pub crop_threshold: Option<f32>,
    /// DICOM: the SeriesInstanceUID to read when the folder holds several series.
    #[arg(long)]
    pub series: Option<String>,
    /// Raw input: dimensions X,Y,Z.
    #[arg(long)]
    pub raw_dims: Option<String>,
    /// Raw input: sample type (u8, i8, i16, u16, i32, u32, i64, u64, f32, f64).
    #[arg(long)]
    pub raw_type: Option<ScalarType>,
    /// Raw input: byte order (little or big; default little).
    #[arg(long)]
    pub raw_endian: Option<Endian>,
    /// Raw input: voxel spacing SX,SY,SZ (default 1,1,1).
    #[arg(long)]
    pub raw_spacing: Option<String>,
    /// Raw input: bytes to skip at the start (-1: the samples are the file's last bytes).
    #[arg(long, default_value_t = 0, allow_hyphen_values = true)]
    pub raw_skip: i64,
    /// No progress bars or messages (errors and warnings are still printed).
    #[arg(short, long)]
    pub quiet: bool,
}

fn parse_list<T: std::str::FromStr>(s: &str, flag: &str, what: &str) -> Result<[T; 3]> {
    let v: Vec<T> = s
        .split(',')
        .map(|p| p.trim().parse::<T>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("{flag} {s:?}: expected {what}"))?;
    match <[T; 3]>::try_from(v) {
        Ok(a) => Ok(a),
        Err(_) => bail!("{flag} {s:?}: expected {what}"),
    }
}

fn parse_crop(s: &str, threshold: Option<f32>) -> Result<Crop> {
    if s.trim().eq_ignore_ascii_case("auto") {
        return Ok(Crop::Auto { threshold });
    }
    let bad = || anyhow::anyhow!("--crop {s:?}: expected auto or X0:X1,Y0:Y1,Z0:Z1");
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 3 {
        return Err(bad());
    }
    let mut b = [[0usize; 2]; 3];
    for (a, p) in parts.iter().enumerate() {
        let (lo, hi) = p.split_once(':').ok_or_else(bad)?;
        b[a] = [
            lo.trim().parse().map_err(|_| bad())?,
            hi.trim().parse().map_err(|_| bad())?,
        ];
    }
    Ok(Crop::Box(b))
}

impl IngestArgs {
    /// The volume operations the flags ask for but the values' (`ValueOptions::plan` adds
    /// them once the volume is read).
    fn ops(&self) -> Result<VolumeOps> {
        self.read.values.options().validate()?;
        let ops = VolumeOps {
            crop: self
                .crop
                .as_deref()
                .map(|c| parse_crop(c, self.crop_threshold))
                .transpose()?,
            downsample: self.downsample,
            resize: self.resize,
            ..Default::default()
        };
        ops.validate()?;
        Ok(ops)
    }
}

fn read_input(a: &IngestArgs, progress: Arc<Bars>) -> Result<Scan> {
    let raw = a.raw_dims.is_some()
        || a.raw_type.is_some()
        || a.raw_endian.is_some()
        || a.raw_spacing.is_some();
    for p in &a.input {
        if !p.exists() {
            bail!("{}: no such file or directory", p.display());
        }
    }
    if raw {
        let [path] = a.input.as_slice() else {
            bail!("raw input (--raw-*) takes exactly one input file");
        };
        let dims_s = a
            .raw_dims
            .as_deref()
            .context("raw input needs --raw-dims X,Y,Z")?;
        let ty = a
            .raw_type
            .context("raw input needs --raw-type (u8, i16, u16, i32, f32, f64, ...)")?;
        let dims: [usize; 3] = parse_list(dims_s, "--raw-dims", "X,Y,Z positive integers")?;
        if dims.contains(&0) {
            bail!("--raw-dims {dims_s:?}: every dimension must be positive");
        }
        let spacing: [f64; 3] = match &a.raw_spacing {
            Some(s) => parse_list(s, "--raw-spacing", "SX,SY,SZ")?,
            None => [1.0; 3],
        };
        if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            bail!("--raw-spacing: spacings must be positive");
        }
        let endian = a.raw_endian.unwrap_or(Endian::Little);
        let mut scan = fvr_volume::progress::with_progress(progress, || {
            fvr_volume::read_raw(path, dims, ty, endian, spacing, a.raw_skip)
        })?;
        scan.apply_non_finite(a.read.options().non_finite)?;
        return Ok(scan);
    }
    if a.input.len() > 1 {
        let mut scan = fvr_volume::progress::with_progress(progress, || {
            fvr_volume::dicom::read_files(&a.input, a.series.as_deref())
        })?;
        scan.apply_non_finite(a.read.options().non_finite)?;
        return Ok(scan);
    }
    let opts = OpenOptions {
        series: a.series.clone(),
        progress: Some(progress),
        ..a.read.options()
    };
    fvr_volume::open_with(&a.input[0], &opts).map_err(anyhow::Error::from)
}

fn names(paths: &[PathBuf]) -> String {
    let n: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    if n.len() > 3 {
        format!("{} … {} ({} files)", n[0], n[n.len() - 1], n.len())
    } else {
        n.join(", ")
    }
}

pub fn run(a: IngestArgs) -> Result<()> {
    check_output_path(&a.output)?;
    let ops = a.ops()?;
    let bars = Bars::new(a.quiet)?;
    let say = |m: String| {
        if !a.quiet {
            eprintln!("fvr: {m}");
        }
    };
    let scan = read_input(&a, bars.clone())?;
    for w in &scan.warnings {
        eprintln!("fvr: warning: {}: {w}", a.input[0].display());
    }
    say(format!(
        "read {} ({}, {}x{}x{} {}, spacing {:?})",
        names(&scan.files),
        scan.reader,
        scan.volume.dims()[0],
        scan.volume.dims()[1],
        scan.volume.dims()[2],
        scan.scalar_type,
        scan.volume.spacing()
    ));
    let mut info = StoreInfo::from_scan(&scan);
    // CT in HU → μ/μ_water by default, or the window and rescale given.
    let facts = fvr::ValueFacts::from_fields(&scan.fields, Some(&scan.volume));
    let plan = a
        .read
        .values
        .options()
        .plan(&facts, &a.input[0].display().to_string());
    if let Some(n) = &plan.note {
        say(n.clone());
    }
    let ops = VolumeOps {
        hu_to_mu: plan.ops.hu_to_mu,
        window: plan.ops.window,
        rescale: plan.ops.rescale,
        ..ops
    };
    // Axis-aligned scans move into LPS without a copy when already in LPS order.
    let (vol, placement) = if scan.is_oblique() {
        scan.lps_volume(bars.as_ref())?
    } else {
        let map = scan.lps_mapping()?;
        (scan.into_lps()?, LpsPlacement::Exact(map))
    };
    if let LpsPlacement::Resampled(r) = &placement {
        let m = format!(
            "resampled oblique scan ({:.2}°) onto an LPS grid: trilinear, {} mm isotropic, {}x{}x{}",
            r.obliquity_degrees, r.spacing, r.dims[0], r.dims[1], r.dims[2]
        );
        eprintln!("fvr: note: {m}");
        info.metadata.push(("operation".into(), m));
    }
    let (vol, done) = ops.apply(vol, bars.as_ref())?;
    for m in done {
        if m.starts_with("crop") {
            say(m.clone());
        }
        info.metadata.push(("operation".into(), m));
    }
    info.metadata.push((
        "tool".into(),
        format!("fvr {} ingest", env!("CARGO_PKG_VERSION")),
    ));
    let out: &Path = &a.output;
    let h = fvr_volume::progress::with_progress(bars.clone(), || fvol::write(out, &vol, &info))?;
    say(format!(
        "wrote {} ({}x{}x{} voxels, spacing {:?}, content {})",
        out.display(),
        h.dims[0],
        h.dims[1],
        h.dims[2],
        h.spacing,
        &h.hash_hex()[..16]
    ));
    Ok(())
}
