//! `fvr render` and `fvr reference`.

use crate::common::{
    check_output_path, check_pad, load_volume, view_attributes, write_outputs, DegreeArgs,
    OutputArgs, Stopwatch, ViewArgs, MAX_RENDER_LMAX,
};
use anyhow::{bail, Context, Result};
use fvr_exr::{AttrValue, Image};
use fvr_geometry::{parse_vec3, ViewBasis};
use fvr_render::{Projector, RenderMode};
use fvr_sh::{GradientOperator, Transfer};
use fvr_spectrum::{
    forward_sh_bands, forward_volume, KernelChoice, SpectrumSource, DEFAULT_KERNEL,
};
use fvr_volume::Volume;
use std::path::PathBuf;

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

/// Mode parameters shared by `render` and `reference`.
#[derive(clap::Args, Clone, Debug)]
pub struct ModeArgs {
    #[arg(long, value_enum, default_value = "xray")]
    pub mode: Mode,
    /// Contour sharpness k of sin^{2k}θ (contour mode).
    #[arg(long, default_value_t = 8)]
    pub k: u32,
    #[command(flatten)]
    pub degree: DegreeArgs,
    /// Direction toward the light, X,Y,Z (shaded mode; default: from the camera, −dir).
    #[arg(long, allow_hyphen_values = true)]
    pub light: Option<String>,
    /// Depth cueing A,B (xray mode): weight every sample by A + B·s, s its signed distance
    /// along the view from the plane through the origin (world units).
    #[arg(long, allow_hyphen_values = true)]
    pub depth_cue: Option<String>,
    /// Gradient operator: central, sobel or gaussian:σ (σ in voxels).
    #[arg(long, default_value = "central")]
    pub gradient: GradientOperator,
}

impl ModeArgs {
    /// The render mode, its degree chosen and logged.
    pub fn mode(&self, basis: &ViewBasis, quiet: bool) -> Result<RenderMode> {
        crate::common::check_k(self.k)?;
        // Bad values fail in every mode, not only where they are used.
        self.degree.validate(MAX_RENDER_LMAX)?;
        self.gradient.validate().context("--gradient")?;
        if self.depth_cue.is_some() && self.mode != Mode::Xray {
            bail!("--depth-cue applies to --mode xray only");
        }
        let mut degree = None;
        let mode = match self.mode {
            Mode::Xray => match &self.depth_cue {
                None => RenderMode::Xray,
                Some(text) => {
                    let parts: Vec<f64> = text
                        .split(',')
                        .map(|p| p.trim().parse::<f64>())
                        .collect::<Result<_, _>>()
                        .ok()
                        .filter(|v: &Vec<f64>| v.len() == 2 && v.iter().all(|x| x.is_finite()))
                        .with_context(|| {
                            format!("--depth-cue {text:?}: expected A,B (two numbers)")
                        })?;
                    RenderMode::DepthCued {
                        a: parts[0],
                        b: parts[1],
                    }
                }
            },
            Mode::Contour => {
                let d = self
                    .degree
                    .resolve(Transfer::Contour { k: self.k }, MAX_RENDER_LMAX)?;
                degree = Some(d);
                RenderMode::Contour {
                    k: self.k,
                    lmax: d.lmax,
                }
            }
            Mode::Shaded => {
                let light = match &self.light {
                    Some(l) => parse_vec3(l, "--light")?,
                    None => [-basis.forward[0], -basis.forward[1], -basis.forward[2]],
                };
                let n = fvr_geometry::norm(light);
                if !(n.is_finite() && n > 0.0) {
                    bail!("--light must be a non-zero direction, got {light:?}");
                }
                let d = self
                    .degree
                    .resolve(Transfer::ClampedCosine, MAX_RENDER_LMAX)?;
                degree = Some(d);
                RenderMode::Shaded {
                    light: [light[0] / n, light[1] / n, light[2] / n],
                    lmax: d.lmax,
                }
            }
        };
        if let (Some(d), false) = (degree, quiet) {
            d.log(mode.name());
        }
        Ok(mode)
    }

    /// EXR attributes naming the mode's parameters.
    pub fn attributes(&self, mode: &RenderMode) -> Vec<(String, AttrValue)> {
        let mut attrs = vec![("fvrMode".to_string(), AttrValue::Text(mode.name().into()))];
        match mode {
            RenderMode::Xray => {}
            RenderMode::DepthCued { a, b } => {
                attrs.push(("fvrDepthCue".into(), AttrValue::V2F([*a as f32, *b as f32])));
            }
            RenderMode::Contour { k, lmax } => {
                attrs.push(("fvrK".into(), AttrValue::I32(*k as i32)));
                attrs.push(("fvrLmax".into(), AttrValue::I32(*lmax as i32)));
                attrs.push((
                    "fvrGradient".into(),
                    AttrValue::Text(self.gradient.to_string()),
                ));
            }
            RenderMode::Shaded { light, lmax } => {
                attrs.push(("fvrLight".into(), AttrValue::V3F(light.map(|v| v as f32))));
                attrs.push(("fvrLmax".into(), AttrValue::I32(*lmax as i32)));
                attrs.push((
                    "fvrGradient".into(),
                    AttrValue::Text(self.gradient.to_string()),
                ));
            }
        }
        attrs
    }
}

/// Several views in one pass over the spectrum.
#[derive(clap::Args, Clone, Debug)]
pub struct BatchArgs {
    /// Render N views circling --axis (a turntable) into OUT.0000.exr, OUT.0001.exr, …
    #[arg(long, conflicts_with = "views")]
    pub turntable: Option<usize>,
    /// Turntable axis X,Y,Z (also the up hint of every frame); default +z (superior in LPS).
    #[arg(long, default_value = "0,0,1", allow_hyphen_values = true)]
    pub axis: String,
    /// Turntable elevation above the plane perpendicular to the axis, in degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub elevation: f64,
    /// A file of views, one `dx,dy,dz[,ux,uy,uz]` per line, rendered as an image sequence.
    #[arg(long)]
    pub views: Option<PathBuf>,
    /// Memory for the planned slice samples of one batch, when the views of a store read
    /// through its brick cache render in batches of one pass over the store each (about
    /// 120 bytes per slice sample, at most ~24 MB per 445×445 view); 0 renders one view at a
    /// time.
    #[arg(long, default_value = "512MiB")]
    pub batch_memory: String,
}

impl BatchArgs {
    /// The views of a batch, or None for a single view.
    pub fn views(&self) -> Result<Option<Vec<ViewBasis>>> {
        if let Some(n) = self.turntable {
            if n == 0 || n > 100_000 {
                bail!("--turntable must be in 1..=100000, got {n}");
            }
            let axis = parse_vec3(&self.axis, "--axis")?;
            return Ok(Some(fvr_geometry::turntable(n, axis, self.elevation)?));
        }
        self.views.as_deref().map(read_views_file).transpose()
    }
}

/// The views of a views file, one `dx,dy,dz[,ux,uy,uz]` per line.
pub fn read_views_file(path: &std::path::Path) -> Result<Vec<ViewBasis>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read the views file", path.display()))?;
    fvr_geometry::parse_views(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// `OUT.exr` → `OUT.0007.exr` (the numbering compositing tools expect for sequences).
pub fn frame_path(path: &std::path::Path, frame: usize) -> PathBuf {
    let ext = path.extension().map(|e| e.to_string_lossy().into_owned());
    let stem = match &ext {
        Some(_) => path.with_extension(""),
        None => path.to_path_buf(),
    };
    let mut name = stem.into_os_string();
    name.push(format!(".{frame:04}"));
    if let Some(e) = ext {
        name.push(format!(".{e}"));
    }
    PathBuf::from(name)
}

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Input volume (NRRD, NIfTI, MetaImage).
    pub input: PathBuf,
    #[command(flatten)]
    pub out: OutputArgs,
    #[command(flatten)]
    pub mode: ModeArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub batch: BatchArgs,
    /// Zero-padding factor of the 3D FFT (≥ 1; non-integers allowed).
    #[arg(long, default_value_t = 2.0)]
    pub pad: f64,
    /// Frequency-domain interpolation: nearest, linear, cubic, kaiser-bessel[:W] or es[:W]
    /// (exponential of semicircle, the default, width 7), each with its deapodization.
    #[arg(long, default_value_t = DEFAULT_KERNEL)]
    pub interp: KernelChoice,
    /// Build the spectrum in memory for this render only: no store, no cache.
    #[arg(long)]
    pub no_cache: bool,
    /// Memory for spectra in bytes (suffixes KiB, MiB, GiB): a store that fits is decoded
    /// into memory, a larger one is read through a brick cache of this size; preparing a new
    /// store stays within it (out of core when needed). Default: a quarter of RAM.
    #[arg(long)]
    pub memory: Option<String>,
    /// No timing messages.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Whether `path` is a spectrum store (by its magic, whatever its name).
fn is_spectrum_store(path: &std::path::Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .map(|_| magic == fvr_store::MAGIC)
        .unwrap_or(false)
}

/// The spectra a render reads: built in memory (`--no-cache`), or a store (found in or added
/// to the cache, or given directly).
enum Spectra {
    InCore(fvr_spectrum::HalfSpectrum),
    Store(Box<fvr_store::Spectrum>),
}

/// The in-core spectrum a mode needs: exactly its bands, nothing more.
pub fn build_spectrum(
    vol: &Volume,
    mode: &RenderMode,
    gradient: &GradientOperator,
    pad: f64,
    interp: KernelChoice,
) -> Result<fvr_spectrum::HalfSpectrum> {
    Ok(match mode {
        RenderMode::Xray => forward_volume(vol, pad, interp)?,
        RenderMode::DepthCued { .. } => fvr_spectrum::forward_moment_bands(vol, pad, interp)?,
        _ => forward_sh_bands(vol, gradient, &mode.sh_pairs(), pad, interp)?,
    })
}

/// One finished frame on its way to disk.
struct Frame {
    exr: PathBuf,
    png: Option<PathBuf>,
    image: Image,
    attrs: Vec<(String, AttrValue)>,
}

pub fn run_render(a: RenderArgs) -> Result<()> {
    check_pad(a.pad)?;
    let single = a.view.basis()?;
    let batch = a.batch.views()?;
    let mode = a.mode.mode(&single, a.quiet)?;
    check_output_path(&a.out.output)?;
    let memory = match &a.memory {
        Some(m) => fvr_store::parse_size(m).map_err(|e| anyhow::anyhow!("--memory: {e}"))?,
        None => fvr_store::default_memory(),
    };
    let mut clock = Stopwatch::new(a.quiet);
    let say = |m: String| {
        if !a.quiet {
            eprintln!("fvr: {m}");
        }
    };
    let spectra = if is_spectrum_store(&a.input) {
        let s = fvr_store::Spectrum::open(&a.input, memory)?;
        say(format!(
            "rendering the store {} ({})",
            a.input.display(),
            if s.in_memory() {
                "decoded into memory"
            } else {
                "through a brick cache"
            }
        ));
        Spectra::Store(Box::new(s))
    } else {
        let opts = fvr_store::PrepareOptions {
            pad: a.pad,
            kernel: a.interp,
            bands: mode.bands(),
            gradient: a.mode.gradient,
            memory,
            ..Default::default()
        };
        // Find the store in the cache, or prepare it there.
        let cached_store = |input: &fvr_store::Input| -> Result<Spectra> {
            let cached = fvr_store::prepare_cached_in(&fvr_store::cache_dir(), input, &opts)?;
            match &cached.built {
                None => say(format!(
                    "reusing the cached store {} (no FFT)",
                    cached.path.display()
                )),
                Some(r) => say(format!(
                    "prepared {} ({} transform, {:.2} s)",
                    cached.path.display(),
                    r.transform,
                    r.total_seconds
                )),
            }
            Ok(Spectra::Store(Box::new(fvr_store::Spectrum::open(
                &cached.path,
                memory,
            )?)))
        };
        if !a.no_cache && fvr_volume::fvol::is_fvol(&a.input) {
            // A .fvol header records the volume's content hash: the cache is searched without
            // reading the samples, and a miss prepares out of core from the file, as
            // `fvr prepare` does, so a volume larger than memory renders.
            let input = fvr_store::Input::Fvol(fvr_store::FvolStream::open(&a.input)?);
            clock.lap(&format!(
                "read the header of {} (samples not loaded)",
                a.input.display()
            ));
            cached_store(&input)?
        } else {
            let vol = load_volume(&a.input)?;
            clock.lap(&format!("read {}", a.input.display()));
            if a.no_cache {
                Spectra::InCore(build_spectrum(
                    &vol,
                    &mode,
                    &a.mode.gradient,
                    a.pad,
                    a.interp,
                )?)
            } else {
                cached_store(&fvr_store::Input::Memory(&vol))?
            }
        }
    };
    let meta = match &spectra {
        Spectra::InCore(h) => h.meta().clone(),
        Spectra::Store(s) => s.meta().clone(),
    };
    if mode.weights(&single, &meta.bands).is_none() {
        let have: Vec<String> = meta.bands.iter().map(|b| b.to_string()).collect();
        bail!(
            "{}: the spectra hold {} but {} mode needs {}",
            a.input.display(),
            have.join(", "),
            mode.name(),
            mode.bands()
                .iter()
                .map(|b| b.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let grid = a.view.grid_for(meta.dims, meta.spacing)?;
    let p = meta.padded;
    clock.lap(&format!(
        "spectra of {} band(s), {}x{}x{}, kernel {}",
        meta.band_count(),
        p[0],
        p[1],
        p[2],
        meta.kernel
    ));
    let views = batch.clone().unwrap_or_else(|| vec![single]);
    let count = views.len();
    let projector = Projector::new();
    // Frames are written on their own thread while the next ones render, so EXR compression
    // does not add to the render time of a sequence.
    let (tx, rx) = std::sync::mpsc::sync_channel::<Frame>(2);
    let compression = a.out.exr_compression;
    let writer = std::thread::spawn(move || -> Result<f64> {
        let mut seconds = 0.0;
        for f in rx {
            let t = std::time::Instant::now();
            fvr_exr::write_exr(&f.exr, &f.image, &f.attrs, compression)?;
            if let Some(png) = &f.png {
                fvr_exr::write_png_preview(png, &f.image, &fvr_exr::PreviewOptions::default())?;
            }
            seconds += t.elapsed().as_secs_f64();
        }
        Ok(seconds)
    });
    let (mut slice_s, mut ifft_s) = (0.0, 0.0);
    // Views of a store read through its brick cache render in batches, each in one pass over
    // the store (every brick decoded once per batch, however small the cache); a batch holds
    // its planned slice samples in at most --batch-memory bytes.
    let batch_memory = fvr_store::parse_size(&a.batch.batch_memory)
        .map_err(|e| anyhow::anyhow!("--batch-memory: {e}"))?;
    let per_batch = match &spectra {
        Spectra::Store(s) if !s.in_memory() => {
            let per_view = Projector::samples_per_view(s.as_ref(), &views[0], &grid)
                * fvr_render::BATCH_BYTES_PER_SAMPLE;
            usize::try_from(batch_memory / per_view.max(1) as u64)
                .unwrap_or(usize::MAX)
                .max(1)
        }
        _ => 1,
    };
    if per_batch > 1 && count > 1 {
        say(format!(
            "{count} views in batches of up to {per_batch}, each in one pass over the store"
        ));
    }
    'frames: for (c, chunk) in views.chunks(per_batch).enumerate() {
        let modes: Vec<RenderMode> = chunk
            .iter()
            .map(|basis| match (&mode, &a.mode.light) {
                // A headlight follows the camera from frame to frame.
                (RenderMode::Shaded { lmax, .. }, None) => RenderMode::Shaded {
                    light: basis.forward.map(|v| -v),
                    lmax: *lmax,
                },
                _ => mode.clone(),
            })
            .collect();
        let requests: Vec<(Vec<f32>, ViewBasis)> = chunk
            .iter()
            .zip(&modes)
            .map(|(basis, mode)| {
                let weights = mode.weights(basis, &meta.bands).expect("checked above");
                (weights, *basis)
            })
            .collect();
        let images = match &spectra {
            Spectra::InCore(h) => projector.render_batch(h, &requests, &grid),
            Spectra::Store(s) => {
                let images = projector.render_batch(s.as_ref(), &requests, &grid);
                // A corrupt brick is an error naming the file and brick, never a wrong image.
                s.check()?;
                images
            }
        };
        for (j, ((basis, mode), img)) in chunk.iter().zip(&modes).zip(images).enumerate() {
            let i = c * per_batch + j;
            slice_s += img.slice_seconds;
            ifft_s += img.ifft_seconds;
            let mut attrs = view_attributes(basis, &grid);
            attrs.extend(a.mode.attributes(mode));
            attrs.push(("fvrPad".into(), AttrValue::F64(meta.pad)));
            attrs.push((
                "fvrInterp".into(),
                AttrValue::Text(meta.kernel.family().to_string()),
            ));
            attrs.push(("fvrMethod".into(), AttrValue::Text("fourier".into())));
            let (exr, png) = if batch.is_some() {
                attrs.push(("fvrFrame".into(), AttrValue::I32(i as i32)));
                attrs.push(("fvrFrameCount".into(), AttrValue::I32(count as i32)));
                (
                    frame_path(&a.out.output, i),
                    a.out.png.as_ref().map(|p| frame_path(p, i)),
                )
            } else {
                (a.out.output.clone(), a.out.png.clone())
            };
            let frame = Frame {
                exr,
                png,
                image: Image {
                    width: img.width,
                    height: img.height,
                    data: img.data,
                },
                attrs,
            };
            if tx.send(frame).is_err() {
                break 'frames; // the writer stopped on an error, reported below
            }
        }
    }
    drop(tx);
    let write_s = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the EXR writer thread panicked"))??;
    clock.lap(&format!(
        "{count} view(s) of {}x{}: {:.2} ms slice + {:.2} ms inverse FFT per view; writing {:.2} ms per view (overlapped)",
        grid.width,
        grid.height,
        slice_s * 1e3 / count as f64,
        ifft_s * 1e3 / count as f64,
        write_s * 1e3 / count as f64
    ));
    if let Spectra::Store(s) = &spectra {
        if let Some(store) = s.store() {
            let c = store.cache_stats();
            say(format!(
                "brick cache of {} MiB: {} decodes of {} bricks",
                c.budget_bytes >> 20,
                c.decodes,
                store.grid().count()
            ));
        }
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct ReferenceArgs {
    /// Input volume.
    pub input: PathBuf,
    #[command(flatten)]
    pub out: OutputArgs,
    #[command(flatten)]
    pub mode: ModeArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    /// Integrate the untruncated transfer function (|∇ρ|²·sin^{2k}θ or the exact clamped
    /// cosine) instead of the series the Fourier path uses.
    #[arg(long)]
    pub exact: bool,
    /// Ray-marching step in voxels of the smallest spacing (at most 0.25).
    #[arg(long, default_value_t = 0.25)]
    pub step: f64,
    #[arg(long, short)]
    pub quiet: bool,
}

/// The per-voxel field whose line integral a mode renders, for one view.
fn mode_field(
    vol: &Volume,
    mode: &RenderMode,
    op: &GradientOperator,
    basis: &ViewBasis,
    exact: bool,
) -> Result<Volume> {
    if let RenderMode::DepthCued { a, b } = *mode {
        let dims = vol.dims();
        return Ok(Volume::from_fn(dims, vol.spacing(), |i, j, k| {
            let s = fvr_geometry::dot(vol.voxel_centre(i, j, k), basis.forward);
            ((a + b * s) * vol.get(i, j, k) as f64) as f32
        })?);
    }
    let Some(series) = mode.series() else {
        return Ok(vol.clone());
    };
    let field = match mode {
        RenderMode::Shaded { light, .. } => {
            fvr_reference::transfer_field(vol, op, &series, *light, true, exact)?
        }
        _ => fvr_reference::transfer_field(vol, op, &series, basis.forward, false, exact)?,
    };
    Ok(field)
}

pub fn run_reference(a: ReferenceArgs) -> Result<()> {
    if !(a.step > 0.0 && a.step <= fvr_reference::MAX_STEP_VOXELS) {
        bail!(
            "--step must be in (0, {}] voxels, got {}",
            fvr_reference::MAX_STEP_VOXELS,
            a.step
        );
    }
    let basis = a.view.basis()?;
    let mode = a.mode.mode(&basis, a.quiet)?;
    check_output_path(&a.out.output)?;
    let mut clock = Stopwatch::new(a.quiet);
    let vol = load_volume(&a.input)?;
    let grid = a.view.grid(&vol)?;
    clock.lap(&format!("read {}", a.input.display()));
    let field = mode_field(&vol, &mode, &a.mode.gradient, &basis, a.exact)?;
    let img = fvr_reference::project(&field, &basis, &grid, a.step);
    clock.lap(&format!("ray marching {}x{}", grid.width, grid.height));
    let mut attrs = view_attributes(&basis, &grid);
    attrs.extend(a.mode.attributes(&mode));
    attrs.push((
        "fvrMethod".into(),
        AttrValue::Text(
            if a.exact {
                "reference-exact"
            } else {
                "reference"
            }
            .into(),
        ),
    ));
    attrs.push(("fvrStep".into(), AttrValue::F64(a.step)));
    let data = img.iter().map(|&v| v as f32).collect();
    write_outputs(
        &a.out,
        Image {
            width: grid.width,
            height: grid.height,
            data,
        },
        &attrs,
    )?;
    clock.lap(&format!("wrote {}", a.out.output.display()));
    Ok(())
}
