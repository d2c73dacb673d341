//! Pieces shared by the subcommands: flag groups mapped onto the library's types, output
//! paths, timing. The policy behind them lives in the `fvr` library crate.

use anyhow::{bail, Context, Result};
use fvr::KernelChoice;
use fvr::{DegreeRequest, ImageSize, ModeKind, ModeRequest, ResolvedMode, ViewBasis};
use fvr_exr::Compression;
use fvr_geometry::parse_vec3;
use fvr_sh::GradientOperator;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The input formats every command that reads a volume accepts (named in each `--help`).
pub const INPUT_FORMATS: &str = "NRRD (.nrrd, .nhdr), NIfTI-1 (.nii, .nii.gz, .hdr/.img), \
MetaImage (.mha, .mhd), a DICOM series (a folder, or a .dcm file), a raw file via `fvr ingest`, \
or an fvr volume store (.fvol)";

/// How volume files are read: what to do with NaN and ±Inf voxels, and whether a header may
/// name data files outside its folder. Every command that reads a volume takes these.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ReadArgs {
    /// Replace NaN and ±Inf voxels (and finite values beyond f32's range) by VALUE. Without
    /// it such a volume is refused, with the count and the first voxel: a projection through
    /// one is NaN or Inf.
    #[arg(long, value_name = "VALUE", allow_negative_numbers = true)]
    pub nan_as: Option<f32>,
    /// Read data files that a header (NRRD `data file`, MetaImage `ElementDataFile`) names
    /// outside the header's own folder; refused otherwise.
    #[arg(long)]
    pub allow_external_data: bool,
    #[command(flatten)]
    pub values: ValueArgs,
}

/// What the voxel values mean: `--window`, `--rescale` and `--hu`, the same on every command
/// that reads a volume (`render`, `reference`, `prepare`, `bench`, `ingest`); the policy is
/// the library's [`fvr::ValueOptions`].
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ValueArgs {
    /// Clamp samples to MIN,MAX (before --rescale). An explicit --window or --rescale turns
    /// the automatic HU conversion off.
    #[arg(long, value_name = "MIN,MAX", allow_hyphen_values = true, value_parser = parse_window)]
    pub window: Option<(f32, f32)>,
    /// Map every sample v to SLOPE·v + INTERCEPT after --window: e.g. CT Hounsfield units to
    /// attenuation relative to water with `--window -1000,3000 --rescale 0.001,1`, so air is 0
    /// and X-ray projections integrate attenuation, not HU.
    #[arg(long, value_name = "SLOPE,INTERCEPT", allow_hyphen_values = true, value_parser = parse_rescale)]
    pub rescale: Option<(f64, f64)>,
    /// CT in Hounsfield units → attenuation relative to water, μ/μ_water = (max(HU, −1000) +
    /// 1000)/1000: `auto` converts a volume that is plainly CT in HU (DICOM Modality CT, a
    /// rescale intercept in [−1100, −900], or values reaching air, −900 or below, with at
    /// most 2 % below −1100 besides one padding value, and a maximum above 100) and says so;
    /// `on` converts any volume; `off` keeps the values as stored. A .fvrs store, or a .fvol
    /// (streamed as stored), refuses `on`, --window and --rescale. formats/geometry.md,
    /// "Voxel values".
    #[arg(long, value_name = "auto|on|off", default_value = "auto")]
    pub hu: fvr::HuMode,
}

impl ValueArgs {
    /// The library's options.
    pub fn options(&self) -> fvr::ValueOptions {
        fvr::ValueOptions {
            window: self.window,
            rescale: self.rescale,
            hu: self.hu,
        }
    }
}

/// Parses `--window MIN,MAX`.
fn parse_window(s: &str) -> Result<(f32, f32), String> {
    let (a, b) = parse_pair("--window", s, "MIN,MAX").map_err(|e| e.to_string())?;
    let (a, b) = (a as f32, b as f32);
    if !(a.is_finite() && b.is_finite() && a < b) {
        return Err(format!("--window {s:?}: expected MIN,MAX with MIN < MAX"));
    }
    Ok((a, b))
}

/// Parses `--rescale SLOPE,INTERCEPT`.
fn parse_rescale(s: &str) -> Result<(f64, f64), String> {
    parse_pair("--rescale", s, "SLOPE,INTERCEPT").map_err(|e| e.to_string())
}

impl ReadArgs {
    /// The reader options these flags ask for.
    pub fn options(&self) -> fvr_volume::OpenOptions {
        fvr_volume::OpenOptions {
            non_finite: match self.nan_as {
                Some(v) => fvr_volume::NonFiniteVoxels::Replace(v),
                None => fvr_volume::NonFiniteVoxels::Refuse,
            },
            allow_external_data: self.allow_external_data,
            ..Default::default()
        }
    }

    /// The options of the `fvr` library's [`fvr::open_with`].
    pub fn input_options(&self) -> fvr::OpenOptions {
        fvr::OpenOptions {
            volume: self.options(),
            values: self.values.options(),
            ..Default::default()
        }
    }
}

/// Prints what opening an input noticed: the reader's warnings (those `fvr info` lists, also
/// the ones a `.fvol` recorded when it was made) always, and unless `quiet` what was done to
/// the values (CT in HU converted, ...).
pub fn print_input_notes(path: &Path, input: &fvr::Input, quiet: bool) {
    print_read_warnings(path, input.warnings());
    if !quiet {
        for n in input.notes() {
            eprintln!("fvr: {n}");
        }
    }
}

/// Prints a reader's warnings as `fvr: warning: FILE: …`.
pub fn print_read_warnings(path: &Path, warnings: &[String]) {
    for w in warnings {
        eprintln!("fvr: warning: {}: {w}", path.display());
    }
}

/// Opens any supported volume file (a `.fvol` read whole) in the patient frame of
/// `formats/geometry.md`, its values as `read` asks (CT in HU converted by default), printing
/// the reader's warnings and, unless `quiet`, what was done to the values.
pub fn load_volume(path: &Path, read: &ReadArgs, quiet: bool) -> Result<fvr::Volume> {
    let opts = fvr::OpenOptions {
        load_fvol: true,
        ..read.input_options()
    };
    let input = fvr::open_with(path, &opts)?;
    print_input_notes(path, &input, quiet);
    match input {
        fvr::Input::Volume { volume, .. } => Ok(volume),
        _ => bail!(
            "{}: a spectrum store (.fvrs) has no voxels; give the volume it was prepared from",
            path.display()
        ),
    }
}

/// The view arguments every rendering command takes.
#[derive(clap::Args, Clone, Debug)]
pub struct ViewArgs {
    /// A named view in the patient (LPS) frame: ap, pa, lat-left, lat-right (rays as the
    /// radiographic name says: a left lateral's rays travel from the patient's right to the
    /// left; head up), axial (seen from the feet, as CT is read: anterior up, the patient's
    /// left on the right) or axial-superior (seen from above). formats/geometry.md, "Named
    /// views". Instead of --dir and --up.
    #[arg(long, conflicts_with_all = ["dir", "up"])]
    pub view: Option<fvr::NamedView>,
    /// Direction the rays travel, X,Y,Z (normalised internally). The default looks down from
    /// the head with posterior at the top; --view names the radiographic views.
    #[arg(long, default_value = "0,0,-1", allow_hyphen_values = true)]
    pub dir: String,
    /// Up hint X,Y,Z (default +y; +z when dir is parallel to it).
    #[arg(long, allow_hyphen_values = true)]
    pub up: Option<String>,
    /// Image size: W (square) or WxH. Default: fits the whole volume in every view.
    #[arg(long)]
    pub size: Option<ImageSize>,
    /// Pixel side in world units. Default: the smallest voxel spacing.
    #[arg(long)]
    pub pixel: Option<f64>,
}

impl ViewArgs {
    /// The camera basis.
    pub fn basis(&self) -> Result<ViewBasis> {
        if let Some(v) = self.view {
            return Ok(v.basis());
        }
        let dir = parse_vec3(&self.dir, "--dir")?;
        let up = self
            .up
            .as_deref()
            .map(|u| parse_vec3(u, "--up"))
            .transpose()?;
        ViewBasis::new(dir, up).context("bad view")
    }

    /// The pixel grid for a volume of `dims` voxels of `spacing`.
    pub fn grid_for(&self, dims: [usize; 3], spacing: [f64; 3]) -> Result<fvr::ImageGrid> {
        Ok(fvr::image_grid(dims, spacing, self.size, self.pixel)?)
    }
}

/// The degree of a spherical-harmonic transfer series: `--lmax L` or `--tolerance T`
/// (shared by `render`, `reference`, `bench`, `prepare` and `coeffs`).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct DegreeArgs {
    /// Highest spherical-harmonic degree L of the contour or shading series.
    #[arg(long, conflicts_with = "tolerance")]
    pub lmax: Option<usize>,
    /// Choose the smallest L whose series captures ≥ 1 − T of the transfer function's L2
    /// norm, i.e. ≥ (1 − T)² of its energy (default: 0.1 for contours, which is L = 4 at
    /// k = 8; L = 2 for shading).
    #[arg(long, allow_negative_numbers = true)]
    pub tolerance: Option<f64>,
}

impl DegreeArgs {
    /// The library's request.
    pub fn request(&self) -> DegreeRequest {
        DegreeRequest {
            lmax: self.lmax,
            tolerance: self.tolerance,
        }
    }
}

/// Logs a series' degree as `fvr: <mode> series to degree L = …`.
pub fn log_degree(mode: &str, d: &fvr::Degree) {
    eprintln!("fvr: {mode} series to degree {}", d.summary());
}

/// What a pixel measures.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Line integral of the density (an X-ray-like projection).
    Xray,
    /// Contours: boundaries seen edge-on, weighted by |∇ρ|² (Nagy, Novotni & Klein).
    Contour,
    /// Diffuse shading of boundaries by a directional light, weighted by |∇ρ|².
    Shaded,
}

impl From<Mode> for ModeKind {
    fn from(m: Mode) -> Self {
        match m {
            Mode::Xray => ModeKind::Xray,
            Mode::Contour => ModeKind::Contour,
            Mode::Shaded => ModeKind::Shaded,
        }
    }
}

/// Mode parameters shared by `render`, `reference` and `bench`.
#[derive(clap::Args, Clone, Debug)]
pub struct ModeArgs {
    /// What the pixels measure. `fvr render` takes several, comma-separated
    /// (`xray,contour,shaded`): rendered in one pass over the store into the layers of one
    /// EXR (`xray.Y`, `contour.Y`, …).
    #[arg(long, value_enum, default_value = "xray", value_delimiter = ',')]
    pub mode: Vec<Mode>,
    /// Contour sharpness k of sin^{2k}θ (contour mode; default 8). Like every flag below that
    /// only some modes read, refused where no mode given reads it (not by `fvr view`, whose
    /// keys switch modes).
    #[arg(long)]
    pub k: Option<u32>,
    #[command(flatten)]
    pub degree: DegreeArgs,
    /// Direction toward the light, X,Y,Z (shaded mode; default: from the camera, −dir).
    #[arg(long, allow_hyphen_values = true)]
    pub light: Option<String>,
    /// Depth cueing A,B (xray mode): weight every sample by A + B·s, s its signed distance
    /// along the view from the plane through the origin (world units).
    #[arg(long, allow_hyphen_values = true)]
    pub depth_cue: Option<String>,
    /// Gradient operator: central (the default), sobel or gaussian:σ (σ in voxels). A .fvrs
    /// input is rendered with the operator it was prepared with, and refused if another is
    /// asked.
    #[arg(long)]
    pub gradient: Option<GradientOperator>,
    /// The continuous model of the voxels whose projection the image is: band-limited (sinc;
    /// exact for smooth, finely sampled volumes, rings at sharp edges and cut faces) or linear
    /// (trilinear tents, as a spatial ray march; no ringing).
    #[arg(long, default_value_t = fvr::DEFAULT_VOXEL_MODEL)]
    pub voxel_model: fvr::VoxelModel,
    /// Window on the contour or shading series' degrees: none (the paper's plain truncation,
    /// which has negative lobes), lanczos (σ-factors) or fejer (non-negative; broader lobes).
    /// `fvr coeffs --sh-window` prints each one's minimum and captured norm. Default: none.
    #[arg(long)]
    pub sh_window: Option<fvr::ShWindow>,
}

impl ModeArgs {
    /// The library's parameter set from the flags.
    fn params(&self) -> Result<fvr::ModeParams> {
        Ok(fvr::ModeParams {
            k: self.k,
            lmax: self.degree.lmax,
            tolerance: self.degree.tolerance,
            light: self
                .light
                .as_deref()
                .map(|l| parse_vec3(l, "--light"))
                .transpose()?,
            depth_cue: self
                .depth_cue
                .as_deref()
                .map(|t| parse_pair("--depth-cue", t, "A,B (two numbers)"))
                .transpose()?,
            gradient: self.gradient,
            voxel_model: Some(self.voxel_model),
            sh_window: self.sh_window,
        })
    }

    fn build(&self, keep_all: bool) -> Result<Vec<ModeRequest>> {
        let kinds: Vec<ModeKind> = self.mode.iter().map(|&m| m.into()).collect();
        Ok(self
            .params()?
            .requests(&kinds, fvr::ParamStyle::Flag, keep_all)?)
    }

    /// The library's requests, one per mode given, from the flags; a flag none of the modes
    /// reads is refused ([`fvr::refuse_unread`]): `--depth-cue` applies to the X-ray mode,
    /// `--k` to contours, `--light` to shading, the degree, gradient and window to both.
    pub fn requests(&self) -> Result<Vec<ModeRequest>> {
        self.build(false)
    }

    /// The one mode of a command that renders one (several are refused: `fvr render` writes
    /// them as layers).
    pub fn request(&self) -> Result<ModeRequest> {
        Self::one(self.requests()?)
    }

    /// [`Self::request`] without refusing the flags the mode does not read: for the viewer,
    /// whose keys switch to the modes that read them.
    pub fn request_keeping_all(&self) -> Result<ModeRequest> {
        Self::one(self.build(true)?)
    }

    fn one(mut r: Vec<ModeRequest>) -> Result<ModeRequest> {
        if r.len() > 1 {
            bail!(
                "--mode: this command renders one mode at a time; `fvr render` renders several \
                 into the layers of one EXR"
            );
        }
        Ok(r.remove(0))
    }

    /// The resolved mode (one), its degree logged unless `quiet`.
    pub fn resolve(&self, quiet: bool) -> Result<ResolvedMode> {
        let r = self.request()?.resolve()?;
        if let (Some(d), false) = (&r.degree, quiet) {
            log_degree(r.request.kind.name(), d);
        }
        Ok(r)
    }

    /// Every mode given, resolved, each degree logged unless `quiet`.
    pub fn resolve_all(&self, quiet: bool) -> Result<Vec<ResolvedMode>> {
        let mut out = Vec::new();
        for r in self.requests()? {
            let r = r.resolve()?;
            if let (Some(d), false) = (&r.degree, quiet) {
                log_degree(r.request.kind.name(), d);
            }
            out.push(r);
        }
        Ok(out)
    }
}

/// Parses two finite numbers `A,B` given to `flag` (`expected` names them in the error).
pub fn parse_pair(flag: &str, text: &str, expected: &str) -> Result<(f64, f64)> {
    let v: Vec<f64> = text
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()
        .filter(|v: &Vec<f64>| v.len() == 2 && v.iter().all(|x| x.is_finite()))
        .with_context(|| format!("{flag} {text:?}: expected {expected}"))?;
    Ok((v[0], v[1]))
}

/// Output arguments shared by the rendering commands.
#[derive(clap::Args, Clone, Debug)]
pub struct OutputArgs {
    /// Output EXR file (one float32 channel `Y`; several modes: a layer `MODE.Y` each), ending in .exr. A sequence (--turntable,
    /// --views) numbers it: `out.exr` → out.0000.exr, …; `out.####.exr` or `out.%04d.exr` set
    /// the place and the padding of the frame number.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also write a tone-mapped 16-bit PNG preview here (ending in .png; numbered as -o).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// EXR compression: none, rle, zips, zip (default, lossless), piz, pxr24 (lossy), b44.
    #[arg(long, default_value = "zip")]
    pub exr_compression: Compression,
    /// Frame number of the first view of a sequence (e.g. 1001).
    #[arg(long, default_value_t = 0)]
    pub start_frame: u64,
    /// Delete frames of the same name outside this sequence's frame range (left by an
    /// earlier, longer render) instead of refusing to mix them with the new ones.
    #[arg(long)]
    pub overwrite: bool,
    /// PNG preview window: `first` (the first frame's, for the whole sequence: no flicker),
    /// `auto` (each frame its own, from its 99.9th percentile) or LO,HI (values shown black
    /// and white).
    #[arg(long, default_value = "first", allow_hyphen_values = true)]
    pub preview_window: fvr::PreviewWindow,
    /// PNG preview gamma: out = t^gamma (1 is linear).
    #[arg(long, default_value_t = 1.0 / 2.2)]
    pub preview_gamma: f64,
    /// Add a coverage alpha channel `A`: per pixel the fraction of its 4×4 rays that meet the
    /// volume's box (the volume's shadow), for compositing over a background.
    #[arg(long)]
    pub alpha: bool,
    /// Which pixels the EXR stores: `full` (every pixel) or `shadow` (the bounding box of the
    /// volume's shadow as the data window; the display window stays the whole image).
    #[arg(long, default_value = "full")]
    pub data_window: fvr::DataWindow,
}

impl OutputArgs {
    /// The frames' file names for `count` views (`sequence`: a turntable or view list),
    /// refusing a name with the wrong extension and, before anything is rendered, stale
    /// frames of the same name (removed with --overwrite, saying so).
    pub fn sequence(&self, count: usize, sequence: bool, quiet: bool) -> Result<fvr::Sequence> {
        let seq = self.sequence_unchecked(count, sequence)?;
        let removed = seq.clear_stale(self.overwrite)?;
        if !removed.is_empty() && !quiet {
            eprintln!(
                "fvr: --overwrite: removed {} stale frame(s) of the same name ({}{})",
                removed.len(),
                removed[0].display(),
                if removed.len() > 1 { ", …" } else { "" }
            );
        }
        Ok(seq)
    }

    /// [`OutputArgs::sequence`] without looking for stale frames (a rank of a shared render
    /// other than the first, which removes them).
    pub fn sequence_unchecked(&self, count: usize, sequence: bool) -> Result<fvr::Sequence> {
        check_output_path(&self.output)?;
        if let Some(png) = &self.png {
            check_output_path(png)?;
        }
        Ok(fvr::Sequence::new(
            &self.output,
            self.png.as_deref(),
            self.start_frame,
            count,
            sequence,
        )?)
    }

    /// How frames become EXR files, with the provenance each header states.
    pub fn exr_options(&self, provenance: fvr::Provenance) -> fvr::ExrOptions {
        fvr::ExrOptions {
            compression: self.exr_compression,
            alpha: self.alpha,
            data_window: self.data_window,
            provenance,
        }
    }

    /// The previews' window policy.
    pub fn preview(&self) -> Result<fvr::SequencePreview> {
        let options = fvr::PreviewOptions {
            gamma: self.preview_gamma,
            ..Default::default()
        };
        fvr::SequencePreview::new(self.preview_window, options)
            .map_err(|e| anyhow::anyhow!("--preview-gamma: {e}"))
    }
}

/// Checks an output path before any work is done, so a bad path fails fast.
pub fn check_output_path(path: &Path) -> Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        bail!(
            "{}: output directory {} does not exist",
            path.display(),
            dir.display()
        );
    }
    if path.is_dir() {
        bail!("{}: is a directory", path.display());
    }
    Ok(())
}

/// Prints how long a stage took, to stderr.
pub struct Stopwatch {
    start: Instant,
    quiet: bool,
}

impl Stopwatch {
    pub fn new(quiet: bool) -> Self {
        Stopwatch {
            start: Instant::now(),
            quiet,
        }
    }

    /// Logs `what` with the time since the last lap, and restarts.
    pub fn lap(&mut self, what: &str) -> f64 {
        let s = self.lap_quiet();
        if !self.quiet {
            eprintln!("fvr: {what}: {:.1} ms", s * 1e3);
        }
        s
    }

    /// Restarts and returns the seconds since the last lap, without logging.
    pub fn lap_quiet(&mut self) -> f64 {
        let s = self.start.elapsed().as_secs_f64();
        self.start = Instant::now();
        s
    }
}

/// The speed/accuracy trade: a named setting, an error bound, or a kernel and pad.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct AccuracyArgs {
    /// A named point on the speed/accuracy trade: draft (≤ 2e-2 relative L2), balanced
    /// (≤ 1e-3) or exact (≤ 1e-5): the fastest measured kernel and pad within it (BENCHMARKS.md).
    #[arg(long, conflicts_with_all = ["max_error", "pad", "interp"])]
    pub quality: Option<fvr::Quality>,
    /// The largest relative L2 error acceptable against the exact image of the voxel model:
    /// the fastest measured kernel and pad predicted within it.
    #[arg(long, conflicts_with_all = ["pad", "interp"])]
    pub max_error: Option<f64>,
    /// Zero-padding factor of the 3D FFT (≥ 1; non-integers allowed). Default: 2.
    #[arg(long)]
    pub pad: Option<f64>,
    /// Frequency-domain interpolation: nearest, linear, cubic, kaiser-bessel[:W] or es[:W]
    /// (exponential of semicircle, the default, width 7), each with its deapodization.
    #[arg(long)]
    pub interp: Option<KernelChoice>,
}

impl AccuracyArgs {
    /// The library's request.
    pub fn request(&self) -> fvr::AccuracyRequest {
        match (self.quality, self.max_error) {
            (Some(q), _) => fvr::AccuracyRequest::Quality(q),
            (None, Some(e)) => fvr::AccuracyRequest::MaxError(e),
            (None, None) => fvr::AccuracyRequest::Explicit {
                kernel: self.interp,
                pad: self.pad,
            },
        }
    }

    /// The kernel and pad chosen, logged unless `quiet` when a bound chose them.
    pub fn resolve(&self, quiet: bool) -> Result<fvr::AccuracyChoice> {
        let c = self.request().resolve()?;
        if c.bound.is_some() && !quiet {
            eprintln!("fvr: {}", c.summary());
        }
        Ok(c)
    }
}
