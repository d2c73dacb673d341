//! Pieces shared by the subcommands: loading inputs, views, output files, timing.

use anyhow::{bail, Context, Result};
use fvr_exr::{AttrValue, Compression, Image, PreviewOptions};
use fvr_geometry::{parse_vec3, ImageGrid, ImageSize, Vec3, ViewBasis};
use fvr_volume::Volume;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Opens any supported volume file in the patient frame of `formats/geometry.md`.
pub fn load_volume(path: &Path) -> Result<Volume> {
    if !path.exists() {
        bail!("{}: no such file or directory", path.display());
    }
    fvr_volume::open_lps(path).map_err(anyhow::Error::from)
}

/// The view arguments every rendering command takes.
#[derive(clap::Args, Clone, Debug)]
pub struct ViewArgs {
    /// Direction the rays travel, X,Y,Z (normalised internally).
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
        let dir = parse_vec3(&self.dir, "--dir")?;
        let up = self
            .up
            .as_deref()
            .map(|u| parse_vec3(u, "--up"))
            .transpose()?;
        ViewBasis::new(dir, up).context("bad view")
    }

    /// The pixel grid for a volume.
    pub fn grid(&self, vol: &Volume) -> Result<ImageGrid> {
        self.grid_for(vol.dims(), vol.spacing())
    }

    /// The pixel grid for a volume of `dims` voxels of `spacing` (e.g. a store's).
    pub fn grid_for(&self, dims: [usize; 3], spacing: [f64; 3]) -> Result<ImageGrid> {
        let extent: [f64; 3] = std::array::from_fn(|d| dims[d] as f64 * spacing[d]);
        let mut grid = ImageGrid::default_for(extent, spacing, self.pixel)?;
        if let Some(s) = self.size {
            grid = ImageGrid::new(s.width, s.height, grid.pixel)?;
        }
        Ok(grid)
    }
}

/// Output arguments shared by the rendering commands.
#[derive(clap::Args, Clone, Debug)]
pub struct OutputArgs {
    /// Output EXR file (one float32 channel `Y`).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also write a tone-mapped 16-bit PNG preview here.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// EXR compression: none, rle, zips, zip (default, lossless), piz, pxr24 (lossy), b44.
    #[arg(long, default_value = "zip")]
    pub exr_compression: Compression,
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

/// The header attributes describing a view.
pub fn view_attributes(basis: &ViewBasis, grid: &ImageGrid) -> Vec<(String, AttrValue)> {
    let v = |a: Vec3| AttrValue::V3F([a[0] as f32, a[1] as f32, a[2] as f32]);
    vec![
        ("fvrDir".into(), v(basis.forward)),
        ("fvrUp".into(), v(basis.up_hint)),
        ("fvrRight".into(), v(basis.right)),
        ("fvrImageUp".into(), v(basis.up)),
        ("fvrPixelSize".into(), AttrValue::F64(grid.pixel)),
        (
            "fvrVersion".into(),
            AttrValue::Text(env!("CARGO_PKG_VERSION").into()),
        ),
    ]
}

/// Writes the EXR and, if asked, the PNG preview.
pub fn write_outputs(out: &OutputArgs, image: Image, attrs: &[(String, AttrValue)]) -> Result<()> {
    fvr_exr::write_exr(&out.output, &image, attrs, out.exr_compression)?;
    if let Some(png) = &out.png {
        fvr_exr::write_png_preview(png, &image, &PreviewOptions::default())?;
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
        let s = self.start.elapsed().as_secs_f64();
        if !self.quiet {
            eprintln!("fvr: {what}: {:.1} ms", s * 1e3);
        }
        self.start = Instant::now();
        s
    }
}

/// Validates `--pad`.
pub fn check_pad(pad: f64) -> Result<()> {
    if !pad.is_finite() || pad < 1.0 {
        bail!("--pad must be a number ≥ 1 (zero padding factor), got {pad}");
    }
    Ok(())
}

impl Stopwatch {
    /// Restarts and returns the seconds since the last lap, without logging.
    pub fn lap_quiet(&mut self) -> f64 {
        let s = self.start.elapsed().as_secs_f64();
        self.start = Instant::now();
        s
    }
}
