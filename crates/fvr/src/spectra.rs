//! Finding or preparing the spectra an input needs: a cached store (reused, or prepared in
//! the cache within the memory budget, in or out of core), a store given directly, or an
//! in-memory transform for one use.

use crate::error::{invalid, Result};
use crate::input::Input;
use fvr_core::{Band, Combination, RANK_TOLERANCE};
use fvr_geometry::{ImageGrid, ImageSize, ViewBasis};
use fvr_render::RenderMode;
use fvr_sh::GradientOperator;
use fvr_spectrum::{HalfSpectrum, KernelChoice, SpectrumMeta, SpectrumSource, DEFAULT_KERNEL};
use fvr_store::{PrepareOptions, PrepareReport, Spectrum};
use std::path::PathBuf;

/// Where spectra are kept.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Cache {
    /// The user's cache directory (`$FVR_CACHE`, else `~/.cache/fvr`).
    #[default]
    Default,
    /// A cache in this directory.
    Dir(PathBuf),
    /// No store: the spectra are built in memory for this use only.
    Off,
}

/// How spectra are made when they must be made.
#[derive(Clone, Debug, PartialEq)]
pub struct SpectraOptions {
    /// Zero-padding factor of the 3D FFT (≥ 1).
    pub pad: f64,
    /// The interpolation kernel the spectra are deapodized for.
    pub kernel: KernelChoice,
    /// Gradient operator of the SH bands.
    pub gradient: GradientOperator,
    /// Memory for spectra in bytes: a store that fits is decoded into memory, a larger one
    /// is read through a brick cache of this size; preparing stays within it.
    pub memory: u64,
    pub cache: Cache,
    /// Prepare (or reuse) a store of these combined bands instead of the mode's bands
    /// ([`combination_for`]); used only when the spectra go through a store (not with
    /// [`Cache::Off`]) and never for a store given as the input.
    pub combination: Option<Combination>,
}

impl Default for SpectraOptions {
    fn default() -> Self {
        SpectraOptions {
            pad: crate::DEFAULT_PAD,
            kernel: DEFAULT_KERNEL,
            gradient: GradientOperator::Central,
            memory: fvr_store::default_memory(),
            cache: Cache::Default,
            combination: None,
        }
    }
}

/// A view is served by a store shaped by views when the combination reproduces its weights to
/// this fraction of their norm (the combination itself keeps ~1e-7, [`RANK_TOLERANCE`]).
pub const VIEW_TOLERANCE: f64 = 1e-5;

/// The combined bands that serve exactly `views` in `mode`, when the views' weights span at
/// most half as many dimensions as the mode has bands (so the store is at most half the size
/// and each view reads at most half the bands; rendering and storage cost are proportional to
/// the bands, BENCHMARKS.md "Turntable stores"). None for X-ray modes, a single view, or
/// weights of full rank (random directions).
///
/// A turntable in contour mode at degree L has rank 2L + 1 (L + 1 at elevation 0) of the
/// (L + 1)(L + 2)/2 bands; shading with a fixed light has rank 1.
pub fn combination_for(mode: &crate::ResolvedMode, views: &[ViewBasis]) -> Option<Combination> {
    let sources = mode.bands();
    if views.len() < 2 || !sources.iter().all(|b| matches!(b, Band::Sh { .. })) {
        return None;
    }
    let weights: Vec<Vec<f64>> = views
        .iter()
        .map(|b| mode.for_view(b).weights_f64(b, &sources))
        .collect::<Option<_>>()?;
    let c = Combination::spanning(&sources, &weights, RANK_TOLERANCE)?;
    (2 * c.rank() <= sources.len()).then_some(c)
}

/// How the spectra were obtained (for logs).
#[derive(Debug)]
pub enum Origin {
    /// Transformed in memory for this use (no store).
    Built,
    /// A store given as the input.
    Opened(PathBuf),
    /// A cached store that already served the request: no FFT.
    Reused(PathBuf),
    /// Prepared into the cache now.
    Prepared(Box<PrepareReport>),
}

enum Body {
    InCore(HalfSpectrum),
    Store(Box<Spectrum>),
}

/// Spectra ready to render from.
pub struct Spectra {
    body: Body,
    origin: Origin,
}

impl Spectra {
    /// The spectra of `bands` for `input`: the input itself when it is a store; else a
    /// cached store that serves the request (the same kernel family and pad, a superset of
    /// the bands), or one prepared into the cache (a `.fvol` input is streamed from its file,
    /// out of core when it exceeds the budget); or, with [`Cache::Off`], an in-memory
    /// transform of exactly these bands.
    pub fn obtain(input: &Input, bands: &[Band], opts: &SpectraOptions) -> Result<Spectra> {
        crate::check_pad(opts.pad)?;
        if let Input::Store { path, .. } = input {
            let s = Spectrum::open(path, opts.memory)?;
            return Ok(Spectra {
                body: Body::Store(Box::new(s)),
                origin: Origin::Opened(path.clone()),
            });
        }
        let dir = match &opts.cache {
            Cache::Off => {
                let volume = match input {
                    Input::Volume { volume, .. } => volume,
                    // A streamed .fvol is read whole only when asked for no store.
                    Input::Fvol(f) => &f.read_volume()?,
                    Input::Store { .. } => unreachable!("handled above"),
                };
                let h = fvr_spectrum::forward_spectrum(
                    volume,
                    &opts.gradient,
                    bands,
                    opts.pad,
                    opts.kernel,
                )?;
                return Ok(Spectra {
                    body: Body::InCore(h),
                    origin: Origin::Built,
                });
            }
            Cache::Default => fvr_store::cache_dir(),
            Cache::Dir(d) => d.clone(),
        };
        let prep = input.prepare_input().expect("not a store");
        let popts = PrepareOptions {
            pad: opts.pad,
            kernel: opts.kernel,
            bands: match &opts.combination {
                Some(c) => c.bands(),
                None => bands.to_vec(),
            },
            combination: opts.combination.clone(),
            gradient: opts.gradient,
            memory: opts.memory,
            ..Default::default()
        };
        let cached = fvr_store::prepare_cached_in(&dir, &prep, &popts)?;
        let s = Spectrum::open(&cached.path, opts.memory)?;
        let origin = match cached.built {
            None => Origin::Reused(cached.path),
            Some(r) => Origin::Prepared(Box::new(r)),
        };
        Ok(Spectra {
            body: Body::Store(Box::new(s)),
            origin,
        })
    }

    /// Wraps an in-memory spectrum.
    pub fn in_memory(h: HalfSpectrum) -> Spectra {
        Spectra {
            body: Body::InCore(h),
            origin: Origin::Built,
        }
    }

    /// How they were obtained.
    pub fn origin(&self) -> &Origin {
        &self.origin
    }

    /// Layout and provenance.
    pub fn meta(&self) -> &SpectrumMeta {
        match &self.body {
            Body::InCore(h) => h.meta(),
            Body::Store(s) => s.meta(),
        }
    }

    /// The store, when the spectra come from one.
    pub fn store(&self) -> Option<&Spectrum> {
        match &self.body {
            Body::Store(s) => Some(s),
            Body::InCore(_) => None,
        }
    }

    /// Err when spectra from a store given as the input cannot honour `req` (an explicit
    /// kernel or pad other than the store's, or a bound the store is not predicted to meet).
    /// Spectra prepared or found for the request were made with its kernel and pad.
    pub fn check_accuracy(&self, req: &crate::AccuracyRequest) -> Result<()> {
        match self.origin {
            Origin::Opened(_) => {
                let m = self.meta();
                req.check_store(m.kernel.family(), m.pad, m.deapodization)
            }
            _ => Ok(()),
        }
    }

    /// Whether every sample is in memory (no brick cache between the slicer and them).
    pub fn all_in_memory(&self) -> bool {
        match &self.body {
            Body::InCore(_) => true,
            Body::Store(s) => s.in_memory(),
        }
    }

    /// The combination of a store shaped by its views (None for every other spectrum).
    pub fn combination(&self) -> Option<&Combination> {
        match &self.body {
            Body::Store(s) => s.manifest().combination.as_ref(),
            Body::InCore(_) => None,
        }
    }

    /// The per-band weights of `mode` for the view `basis`, aligned with the spectra's bands:
    /// for a store shaped by views, the mode's weights over the combined sources projected
    /// onto the combined bands. None when the spectra cannot serve the view (a band is
    /// missing, or the view's weights lie outside the combination by more than
    /// [`VIEW_TOLERANCE`]).
    pub fn weights(&self, mode: &RenderMode, basis: &ViewBasis) -> Option<Vec<f32>> {
        match self.combination() {
            None => mode.weights(basis, &self.meta().bands),
            Some(c) => {
                let w = mode.weights_f64(basis, &c.sources)?;
                let (u, residual) = c.project(&w);
                (residual <= VIEW_TOLERANCE).then(|| u.into_iter().map(|u| u as f32).collect())
            }
        }
    }

    /// Err naming what the spectra hold and what `mode` needs, when they cannot serve it.
    pub fn check_serves(&self, mode: &RenderMode, basis: &ViewBasis) -> Result<()> {
        if self.weights(mode, basis).is_some() {
            return Ok(());
        }
        let meta = self.meta();
        if self.combination().is_some() {
            return Err(invalid(format!(
                "the store holds {} bands combined for a set of views and this view is not \
                 among them: render it from the volume, not from this store",
                meta.band_count()
            )));
        }
        let list = |b: &[Band]| {
            b.iter()
                .map(|b| b.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        };
        Err(invalid(format!(
            "the spectra hold {} but {} mode needs {}",
            list(&meta.bands),
            mode.name(),
            list(&mode.bands())
        )))
    }

    /// The image grid for these spectra's volume: `size` (default: holds the whole volume
    /// in every view) and `pixel` (default: the smallest voxel spacing).
    pub fn grid(&self, size: Option<ImageSize>, pixel: Option<f64>) -> Result<ImageGrid> {
        let m = self.meta();
        image_grid(m.dims, m.spacing, size, pixel)
    }

    pub(crate) fn source(&self) -> &dyn SourceRender {
        match &self.body {
            Body::InCore(h) => h,
            Body::Store(s) => s.as_ref(),
        }
    }
}

/// The image grid for a volume of `dims` voxels of `spacing`: `size` (default: holds the
/// whole volume in every view) and `pixel` (default: the smallest voxel spacing).
pub fn image_grid(
    dims: [usize; 3],
    spacing: [f64; 3],
    size: Option<ImageSize>,
    pixel: Option<f64>,
) -> Result<ImageGrid> {
    let extent: [f64; 3] = std::array::from_fn(|d| dims[d] as f64 * spacing[d]);
    let mut grid = ImageGrid::default_for(extent, spacing, pixel)?;
    if let Some(s) = size {
        grid = ImageGrid::new(s.width, s.height, grid.pixel)?;
    }
    Ok(grid)
}

/// Object-safe rendering over either kind of source (the projector is generic).
pub(crate) trait SourceRender {
    fn render_batch(
        &self,
        p: &fvr_render::Projector,
        views: &[(Vec<f32>, fvr_geometry::ViewBasis)],
        grid: &ImageGrid,
    ) -> Result<Vec<fvr_render::Rendered>>;
    fn samples_per_view(&self, basis: &fvr_geometry::ViewBasis, grid: &ImageGrid) -> usize;
}

impl<S: SpectrumSource> SourceRender for S {
    fn render_batch(
        &self,
        p: &fvr_render::Projector,
        views: &[(Vec<f32>, fvr_geometry::ViewBasis)],
        grid: &ImageGrid,
    ) -> Result<Vec<fvr_render::Rendered>> {
        Ok(p.render_batch(self, views, grid)?)
    }
    fn samples_per_view(&self, basis: &fvr_geometry::ViewBasis, grid: &ImageGrid) -> usize {
        fvr_render::Projector::samples_per_view(self, basis, grid)
    }
}

/// Where [`prepare`] puts a store.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StoreTarget {
    /// This file (replaced atomically).
    File(PathBuf),
    /// The cache in `dir` (see [`fvr_store::cache_dir`]): an existing store that serves the
    /// request is reused unless `force`.
    Cache { dir: PathBuf, force: bool },
}

/// What [`prepare`] did.
#[derive(Debug)]
pub struct Prepared {
    pub path: PathBuf,
    /// None when the cache already held a store that serves the request.
    pub report: Option<Box<PrepareReport>>,
}

/// Prepares the store of `input` with `opts` at `target` (`fvr prepare`).
pub fn prepare(input: &Input, opts: &PrepareOptions, target: &StoreTarget) -> Result<Prepared> {
    let Some(source) = input.prepare_input() else {
        return Err(invalid(format!(
            "{}: is a spectrum store already",
            input
                .path()
                .map(|p| p.display().to_string())
                .unwrap_or_default()
        )));
    };
    Ok(match target {
        StoreTarget::File(out) => {
            let r = fvr_store::prepare_input(&source, opts, out)?;
            Prepared {
                path: r.path.clone(),
                report: Some(Box::new(r)),
            }
        }
        StoreTarget::Cache { dir, force } => {
            let c = fvr_store::prepare_in_cache(dir, &source, opts, *force)?;
            Prepared {
                path: c.path,
                report: c.built.map(Box::new),
            }
        }
    })
}
