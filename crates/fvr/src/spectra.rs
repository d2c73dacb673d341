//! Finding or preparing the spectra an input needs: a cached store (reused, or prepared in
//! the cache within the memory budget, in or out of core), a store given directly, or an
//! in-memory transform for one use.
//!
//! # Damaged and mismatched stores
//!
//! A cached store is chosen by key, so fvr answers for it: one that fails its checks — its
//! header, manifest, index or a brick checksum, when it is looked up, when it is loaded, or
//! while a render reads it ([`Spectra::render_healing`]) — is quarantined (moved to the
//! hidden name `.quarantine-<name>-<pid>` in the cache, which `fvr cache gc` removes;
//! [`fvr_store::quarantine`]), reported in [`Spectra::quarantined`], and prepared again. A
//! store given as the input is the user's: damage to it is an error naming the file and
//! what failed, and it is left as it is. So is a request it cannot honour (another gradient
//! operator, kernel or pad asked for explicitly, or a bound its kernel, pad and precision
//! are not predicted to meet), while the cache prepares a store for any such request.

use crate::error::{invalid, Error, Result};
use crate::input::Input;
use crate::quality::AccuracyRequest;
use fvr_core::{Band, Combination, RANK_TOLERANCE};
use fvr_geometry::{ImageGrid, ImageSize, ViewBasis};
use fvr_render::RenderMode;
use fvr_sh::GradientOperator;
use fvr_spectrum::{HalfSpectrum, KernelChoice, SpectrumMeta, SpectrumSource, DEFAULT_KERNEL};
use fvr_store::{Manifest, PrepareOptions, PrepareReport, Quarantined, Reuse, Spectrum};
use std::path::{Path, PathBuf};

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

/// How spectra are made when they must be made, and what a store given as the input must
/// hold.
#[derive(Clone, Debug, PartialEq)]
pub struct SpectraOptions {
    /// Zero-padding factor of the 3D FFT (≥ 1) of spectra made now (resolved from
    /// `accuracy`, [`AccuracyRequest::resolve`]).
    pub pad: f64,
    /// The interpolation kernel spectra made now are deapodized for (resolved from
    /// `accuracy`).
    pub kernel: KernelChoice,
    /// The accuracy as the user stated it: a store given as the input is checked against it
    /// ([`AccuracyRequest::check_store`]: an explicit kernel or pad other than the store's,
    /// or a bound the store's kernel, pad and precision are not predicted to meet, is
    /// refused). The default asks nothing of a store.
    pub accuracy: AccuracyRequest,
    /// Gradient operator of the SH bands: None for the default (central) when spectra are
    /// made, and a store input's own; Some(g) asked for explicitly, which a store input whose
    /// SH bands were made with another operator refuses.
    pub gradient: Option<GradientOperator>,
    /// Memory for spectra in bytes: a store that fits is decoded into memory, a larger one
    /// is read through a brick cache of this size; preparing stays within it.
    pub memory: u64,
    pub cache: Cache,
    /// Prepare (or reuse) a store of these combined bands instead of the mode's bands
    /// ([`combination_for`]); used only when the spectra go through a store (not with
    /// [`Cache::Off`]) and never for a store given as the input.
    pub combination: Option<Combination>,
    /// How many views the caller will render from these spectra, if known: a store read for
    /// at most [`LAZY_VIEWS`] views of one band (X-ray), or [`LAZY_VIEWS_BANDS`] of several,
    /// is not decoded whole but mapped, each batch of views decoding only the bricks its
    /// slices touch (within `memory`); more views, or None, load a store that fits `memory`
    /// whole.
    pub views: Option<usize>,
    /// The sample precision of a store prepared now (a cached f32 store also serves f16):
    /// [`AccuracyChoice::precision`](crate::AccuracyChoice::precision) gives f16 where the
    /// bound allows it.
    pub precision: fvr_store::Precision,
}

/// Views of one band (X-ray) up to which a store is read lazily (see
/// [`SpectraOptions::views`]). Measured (BENCHMARKS.md, "First view from a warm cache"): one
/// view of a 3.4 GB contour store takes 0.98 s lazily against 7.2 s loaded whole; and, after
/// the batches took the slab ("Batches of views through the slab", "How many views read
/// lazily, again"), a 16-view X-ray turntable of a 256³ store (531 MB) 0.78 s lazily against
/// 0.66 s loaded whole.
pub const LAZY_VIEWS: usize = 8;

/// Views of several bands (contours, shading, a turntable's combined volumes) up to which a
/// store is read lazily. Measured (BENCHMARKS.md, "How many views read lazily, again"): a
/// 3.4 GB contour store, turntables of 16–128 views, 2.1–4.3 s lazily against 3.9–5.3 s
/// loaded whole, 256 views 6.0 against 5.5 s; a 435 MB one, 32–64 views 0.41–0.58 s against
/// 0.55–0.67 s, 128 views a tie (0.91–0.97 against 0.92–0.94 s).
pub const LAZY_VIEWS_BANDS: usize = 128;

impl SpectraOptions {
    /// The options of a request as a user states it (`fvr render`, the viewer, Python's
    /// `prepare`): the kernel and pad `accuracy` resolves to ([`AccuracyRequest::resolve`]),
    /// f16 samples where its bound allows them ([`crate::AccuracyChoice::precision`]), the
    /// rest as given; no views known ([`Self::for_views`] sets them).
    pub fn for_request(
        accuracy: AccuracyRequest,
        gradient: Option<GradientOperator>,
        memory: u64,
        cache: Cache,
    ) -> Result<SpectraOptions> {
        let choice = accuracy.resolve()?;
        Ok(SpectraOptions {
            pad: choice.pad,
            kernel: choice.kernel,
            accuracy,
            gradient,
            memory,
            cache,
            combination: None,
            views: None,
            precision: choice.precision(None)?,
        })
    }

    /// These options for rendering `views` of `modes` from `input`: the store read as for
    /// that many views, and, where a store is prepared for them (not for a store given as
    /// the input, nor with [`Cache::Off`]) and `general` is false, the store of their
    /// combined bands when they have few ([`combination_for_modes`]).
    pub fn for_views(
        self,
        input: &Input,
        modes: &[crate::ResolvedMode],
        views: &[ViewBasis],
        general: bool,
    ) -> SpectraOptions {
        let prepared = !matches!(input, Input::Store { .. }) && self.cache != Cache::Off;
        SpectraOptions {
            combination: (prepared && !general)
                .then(|| combination_for_modes(modes, views))
                .flatten(),
            views: Some(views.len()),
            ..self
        }
    }

    /// The options a store of `bands` is prepared with for these options (the combined
    /// bands instead where [`Self::combination`] is set), recording `source`.
    pub fn prepare_options(&self, bands: &[Band], source: Option<String>) -> PrepareOptions {
        PrepareOptions {
            pad: self.pad,
            kernel: self.kernel,
            bands: match &self.combination {
                Some(c) => c.bands(),
                None => fvr_store::canonical_bands(bands),
            },
            combination: self.combination.clone(),
            gradient: self.gradient.unwrap_or_default(),
            memory: self.memory,
            source,
            precision: self.precision,
            ..Default::default()
        }
    }

    /// How a store is read for these options, rendering `bands` bands.
    fn load(&self, bands: usize) -> fvr_store::Load {
        let lazy = if bands > 1 {
            LAZY_VIEWS_BANDS
        } else {
            LAZY_VIEWS
        };
        match self.views {
            Some(n) if n <= lazy => fvr_store::Load::Lazy,
            _ => fvr_store::Load::Auto,
        }
    }
}

impl Default for SpectraOptions {
    fn default() -> Self {
        SpectraOptions {
            pad: crate::DEFAULT_PAD,
            kernel: DEFAULT_KERNEL,
            accuracy: AccuracyRequest::Default,
            gradient: None,
            memory: fvr_store::default_memory(),
            cache: Cache::Default,
            combination: None,
            views: None,
            precision: fvr_store::Precision::F32,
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

/// The combined bands a store prepared to render `views` in `modes` holds (`fvr render`, and
/// Python's `prepare` given its views): [`combination_for`] for one mode; None for several
/// (each reads the bands themselves). Callers keep the general store where no store is
/// prepared (a store input, spectra built in memory) or all bands are asked for.
pub fn combination_for_modes(
    modes: &[crate::ResolvedMode],
    views: &[ViewBasis],
) -> Option<Combination> {
    match modes {
        [mode] => combination_for(mode, views),
        _ => None,
    }
}

/// The store `fvr prepare` makes for a set of views it is given (`--turntable`, `--views`):
/// the combined bands of [`combination_for`] when `modes` is one contour or shaded mode whose
/// views' weights have low rank; None when their rank is not low (the general store serves
/// them, and is what to prepare). Refused for X-ray or several modes: a store shaped by views
/// holds one SH mode's combinations, so the views could not shape it.
pub fn combination_to_prepare(
    modes: &[crate::ResolvedMode],
    views: &[ViewBasis],
) -> Result<Option<Combination>> {
    match modes {
        [mode] if mode.request.kind != crate::ModeKind::Xray => Ok(combination_for(mode, views)),
        [_] => Err(invalid(
            "a store shaped by views holds the combined bands of one contour or shaded mode; \
             an X-ray store has one band already (prepare it without the views)",
        )),
        _ => Err(invalid(format!(
            "a store shaped by views holds the combined bands of one mode, not {} (prepare \
             the general store of the modes without the views, or one store per mode)",
            modes.len()
        ))),
    }
}

/// A line for logs: what a combination does for `views` views.
pub fn combination_note(c: &Combination, views: usize) -> String {
    format!(
        "the {views} views' weights span {} of the mode's {} bands: a store of {} combined \
         bands serves them",
        c.rank(),
        c.sources.len(),
        c.rank()
    )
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

/// What a cached store is prepared again from.
struct Recipe {
    dir: PathBuf,
    options: PrepareOptions,
    memory: u64,
    load: fvr_store::Load,
}

/// Spectra ready to render from.
pub struct Spectra {
    body: Body,
    origin: Origin,
    /// The gradient operator of the SH bands (None when no band depends on gradients).
    gradient: Option<GradientOperator>,
    /// For spectra from the cache: how to prepare them again.
    recipe: Option<Recipe>,
    quarantined: Vec<Quarantined>,
}

/// The gradient operator a store's SH bands were made with, if any band depends on one.
fn store_gradient(m: &Manifest) -> Option<GradientOperator> {
    m.gradient.as_deref().and_then(|g| g.parse().ok())
}

/// Err when the store `path` (given as the input, `m` its manifest) cannot honour `opts` for
/// `bands`: a gradient operator asked for explicitly that its SH bands were not made with,
/// or an accuracy it does not have ([`AccuracyRequest::check_store`]). The message names the
/// file, what the store holds and what was asked.
fn check_store_input(
    path: &Path,
    m: &Manifest,
    bands: &[Band],
    opts: &SpectraOptions,
) -> Result<()> {
    let file = path.display();
    let needs_gradient = bands.iter().any(|b| matches!(b, Band::Sh { .. }));
    if let (Some(asked), true) = (opts.gradient, needs_gradient) {
        let held = store_gradient(m);
        if held != Some(asked) {
            let held = m.gradient.as_deref().unwrap_or("no");
            return Err(invalid(format!(
                "{file}: the store's SH bands were made with the {held} gradient: --gradient \
                 {asked} cannot be honoured (prepare a store with it, or leave --gradient out \
                 to render with the store's)"
            )));
        }
    }
    let meta = m.meta(&file.to_string())?;
    opts.accuracy
        .check_store(
            meta.kernel.family(),
            meta.pad,
            meta.deapodization,
            m.precision,
        )
        .map_err(|e| invalid(format!("{file}: {e}")))
}

/// The cached store of `recipe` for `input`, checked as `reuse` asks (damaged stores met are
/// quarantined by the lookup), and opened; when loading it whole meets a corrupt brick, the
/// lookup is repeated with every brick verified, which quarantines it and prepares a new
/// store. Quarantined stores are appended to `quarantined`.
fn open_cached(
    input: &Input,
    recipe: &Recipe,
    mut reuse: Reuse,
    quarantined: &mut Vec<Quarantined>,
) -> Result<(Spectrum, Origin)> {
    let prep = input.prepare_input().expect("not a store");
    loop {
        let cached = fvr_store::prepare_in_cache(&recipe.dir, &prep, &recipe.options, reuse)?;
        quarantined.extend(cached.quarantined);
        // Only the band groups the request needs (a combined store's X-ray band alone).
        let bands = Some(&recipe.options.bands[..]);
        match Spectrum::open_for(&cached.path, recipe.memory, recipe.load, bands) {
            Ok(s) => {
                let origin = match cached.built {
                    None => Origin::Reused(cached.path),
                    Some(r) => Origin::Prepared(Box::new(r)),
                };
                return Ok((s, origin));
            }
            // Loading it whole checksums every brick: a damaged one is found (and the store
            // quarantined) by the verifying lookup.
            Err(e) if e.is_damage() && reuse != Reuse::Verified => reuse = Reuse::Verified,
            Err(e) => return Err(e.into()),
        }
    }
}

impl Spectra {
    /// The spectra of `bands` for `input`: the input itself when it is a store (refused when
    /// it cannot honour `opts`: see [`SpectraOptions::accuracy`] and
    /// [`SpectraOptions::gradient`]); else a cached store that serves the request (the same
    /// kernel and pad, gradient operator and precision, a superset of the bands) and passes
    /// the checks of opening it, or one prepared into the cache (a `.fvol` input is streamed
    /// from its file, out of core when it exceeds the budget); or, with [`Cache::Off`], an
    /// in-memory transform of exactly these bands. A cached store that fails its checks is
    /// quarantined ([`Spectra::quarantined`]) and prepared again.
    pub fn obtain(input: &Input, bands: &[Band], opts: &SpectraOptions) -> Result<Spectra> {
        crate::check_pad(opts.pad)?;
        let has_sh = bands.iter().any(|b| matches!(b, Band::Sh { .. }));
        let gradient = opts.gradient.unwrap_or_default();
        // The bands a view reads: a turntable's combined volumes, or these.
        let rendered = opts
            .combination
            .as_ref()
            .map_or(bands.len(), |c| c.bands().len());
        if let Input::Store { path, manifest } = input {
            check_store_input(path, manifest, bands, opts)?;
            let s = Spectrum::open_for(path, opts.memory, opts.load(rendered), Some(bands))?;
            return Ok(Spectra {
                gradient: store_gradient(s.manifest()),
                body: Body::Store(Box::new(s)),
                origin: Origin::Opened(path.clone()),
                recipe: None,
                quarantined: Vec::new(),
            });
        }
        let dir = match &opts.cache {
            Cache::Off => {
                let volume = match input {
                    Input::Volume { volume, .. } => volume,
                    // A streamed .fvol is read whole only when asked for no store.
                    Input::Fvol { reader, .. } => &reader.read_volume()?,
                    Input::Store { .. } => unreachable!("handled above"),
                };
                let h = fvr_spectrum::forward_spectrum(
                    volume,
                    &gradient,
                    bands,
                    opts.pad,
                    opts.kernel,
                )?;
                return Ok(Spectra {
                    body: Body::InCore(h),
                    origin: Origin::Built,
                    gradient: has_sh.then_some(gradient),
                    recipe: None,
                    quarantined: Vec::new(),
                });
            }
            Cache::Default => fvr_store::cache_dir(),
            Cache::Dir(d) => d.clone(),
        };
        let recipe = Recipe {
            dir,
            options: opts.prepare_options(bands, Some(source_of(input))),
            memory: opts.memory,
            load: opts.load(rendered),
        };
        let mut quarantined = Vec::new();
        let (s, origin) = open_cached(input, &recipe, Reuse::Opened, &mut quarantined)?;
        Ok(Spectra {
            gradient: store_gradient(s.manifest()),
            body: Body::Store(Box::new(s)),
            origin,
            recipe: Some(recipe),
            quarantined,
        })
    }

    /// Wraps an in-memory spectrum (its gradient operator unknown: images state the mode's).
    pub fn in_memory(h: HalfSpectrum) -> Spectra {
        Spectra {
            body: Body::InCore(h),
            origin: Origin::Built,
            gradient: None,
            recipe: None,
            quarantined: Vec::new(),
        }
    }

    /// How they were obtained.
    pub fn origin(&self) -> &Origin {
        &self.origin
    }

    /// What images rendered from these spectra came from: the store (none for spectra built
    /// in memory) and the volume's content hash a store records; the caller adds the input's
    /// name and the value operations.
    pub fn provenance(&self) -> crate::Provenance {
        let store = match &self.origin {
            Origin::Built => None,
            Origin::Opened(p) | Origin::Reused(p) => Some(p.display().to_string()),
            Origin::Prepared(r) => Some(r.path.display().to_string()),
        };
        crate::Provenance {
            store,
            content_hash: self
                .store()
                .map(|s| fvr_core::hex(&s.manifest().content_hash)),
            combined_bands: self.combination().map(|c| (c.rank(), c.sources.len())),
            ..Default::default()
        }
    }

    /// The gradient operator the SH bands were made with (None when no band depends on
    /// gradients): what an image's `fvrGradient` states.
    pub fn gradient(&self) -> Option<GradientOperator> {
        self.gradient
    }

    /// The cached stores that failed their checks while these spectra were obtained or
    /// [healed](Self::heal), in the order found, each moved aside (a warning for the user).
    pub fn quarantined(&self) -> &[Quarantined] {
        &self.quarantined
    }

    /// After `err` from rendering these spectra: when they are a cached store and `err` is
    /// damage found in it (a brick that fails its checksum), the store is looked up again
    /// with every brick verified — quarantined when it fails ([`Spectra::quarantined`]), and
    /// prepared again from `input` — and these spectra are replaced by the store found or
    /// prepared: Ok, render again. Any other error (a store given as the input among them)
    /// is returned as it is.
    pub fn heal(&mut self, input: &Input, err: Error) -> Result<()> {
        let damaged = matches!(&err, Error::Store(e) if e.is_damage());
        let (Some(recipe), true) = (&self.recipe, damaged) else {
            return Err(err);
        };
        let (s, origin) = open_cached(input, recipe, Reuse::Verified, &mut self.quarantined)?;
        self.gradient = store_gradient(s.manifest());
        self.body = Body::Store(Box::new(s));
        self.origin = origin;
        Ok(())
    }

    /// Runs `render` on these spectra; when it fails with damage to the cached store they
    /// read, [heals](Self::heal) them (`warn` is handed each store quarantined) and runs
    /// `render` once more, from the start, on the store found or prepared anew. `render` must
    /// be repeatable: frames it handed on before the failure are handed on again.
    pub fn render_healing<T>(
        &mut self,
        input: &Input,
        mut warn: impl FnMut(&Quarantined),
        mut render: impl FnMut(&Spectra) -> Result<T>,
    ) -> Result<T> {
        match render(self) {
            Err(e) => {
                let before = self.quarantined.len();
                self.heal(input, e)?;
                self.quarantined[before..].iter().for_each(&mut warn);
                render(self)
            }
            done => done,
        }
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

    /// [`Self::check_serves`] for every mode and view, before any is rendered (so a sequence
    /// is refused whole, never written in part); the error names the view when there are
    /// several.
    pub fn check_serves_all(
        &self,
        modes: &[crate::ResolvedMode],
        views: &[ViewBasis],
    ) -> Result<()> {
        for (i, basis) in views.iter().enumerate() {
            for mode in modes {
                self.check_serves(&mode.for_view(basis), basis)
                    .map_err(|e| match views.len() {
                        1 => e,
                        n => invalid(format!(
                            "view {i} of {n} (direction {:?}): {e}",
                            basis.forward
                        )),
                    })?;
            }
        }
        Ok(())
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
    fn batch_bytes_per_view(
        &self,
        p: &fvr_render::Projector,
        basis: &fvr_geometry::ViewBasis,
        grid: &ImageGrid,
    ) -> usize;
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
    fn batch_bytes_per_view(
        &self,
        p: &fvr_render::Projector,
        basis: &fvr_geometry::ViewBasis,
        grid: &ImageGrid,
    ) -> usize {
        p.batch_bytes_per_view(self, basis, grid)
    }
}

/// Where [`prepare`] puts a store.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StoreTarget {
    /// This file (replaced atomically).
    File(PathBuf),
    /// The cache in `dir` (see [`fvr_store::cache_dir`]): an existing store that serves the
    /// request and whose every brick passes its checksum is reused unless `force`; one that
    /// fails its checks is quarantined and prepared again.
    Cache { dir: PathBuf, force: bool },
}

/// What [`prepare`] did.
#[derive(Debug)]
pub struct Prepared {
    pub path: PathBuf,
    /// None when the cache already held a store that serves the request.
    pub report: Option<Box<PrepareReport>>,
    /// Cached stores of the input that failed their checks, moved aside.
    pub quarantined: Vec<Quarantined>,
}

/// What a store's manifest records as its source: the input file's absolute path (as given
/// when it cannot be resolved), empty for a volume built in memory.
fn source_of(input: &Input) -> String {
    input.path().map_or_else(String::new, |p| {
        std::fs::canonicalize(p)
            .unwrap_or_else(|_| p.to_path_buf())
            .display()
            .to_string()
    })
}

/// [`prepare`] into the file `out` by the ranks of `comm` together (each rank calls it with
/// the same arguments; `out`'s directory must be shared by every rank): the slab-decomposed
/// transform of [`fvr_store::prepare_distributed`], the manifest written by rank 0 only
/// after every rank reported success. The store records the same source as [`prepare`]'s.
pub fn prepare_distributed(
    comm: &dyn fvr_store::Communicator,
    input: &Input,
    opts: &PrepareOptions,
    out: &Path,
) -> Result<fvr_store::DistReport> {
    let opts = PrepareOptions {
        source: opts.source.clone().or_else(|| Some(source_of(input))),
        ..opts.clone()
    };
    let Some(source) = input.prepare_input() else {
        return Err(invalid(format!(
            "{}: is a spectrum store already",
            input
                .path()
                .map(|p| p.display().to_string())
                .unwrap_or_default()
        )));
    };
    let hash = source.content_hash();
    Ok(fvr_store::prepare_distributed(
        comm, &source, &opts, hash, out,
    )?)
}

/// Prepares the store of `input` with `opts` at `target` (`fvr prepare`), recording its
/// source and the time unless `opts` names a source already.
pub fn prepare(input: &Input, opts: &PrepareOptions, target: &StoreTarget) -> Result<Prepared> {
    let with_source;
    let opts = if opts.source.is_none() {
        with_source = PrepareOptions {
            source: Some(source_of(input)),
            ..opts.clone()
        };
        &with_source
    } else {
        opts
    };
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
                quarantined: Vec::new(),
            }
        }
        StoreTarget::Cache { dir, force } => {
            let reuse = if *force {
                Reuse::Never
            } else {
                Reuse::Verified
            };
            let c = fvr_store::prepare_in_cache(dir, &source, opts, reuse)?;
            Prepared {
                path: c.path,
                quarantined: c.quarantined,
                report: c.built.map(Box::new),
            }
        }
    })
}
