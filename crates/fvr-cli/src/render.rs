//! `fvr render` and `fvr reference`: flags mapped onto the `fvr` library, and logging.

use crate::common::AccuracyArgs;
use crate::common::{load_volume, ModeArgs, OutputArgs, Stopwatch, ViewArgs, INPUT_FORMATS};
use anyhow::{bail, Context, Result};
use fvr::{Cache, Frame, Origin, Spectra, SpectraOptions, ViewBasis};
use fvr_geometry::parse_vec3;
use std::path::PathBuf;

/// A set of views: a turntable or a views file (`render`, `bench`'s batches, and `prepare`,
/// which shapes a store by them).
#[derive(clap::Args, Clone, Debug)]
pub struct ViewSetArgs {
    /// N views circling --axis (a turntable): `render` writes them to OUT.0000.exr,
    /// OUT.0001.exr, …; `prepare` makes the store they need (of one contour or shaded mode:
    /// only the combinations of its bands the views use, a store that serves those views only;
    /// refused for X-ray or several modes)
    #[arg(long, conflicts_with = "views")]
    pub turntable: Option<usize>,
    /// Turntable axis X,Y,Z (also the up hint of every frame); default +z (superior in LPS).
    #[arg(long, default_value = "0,0,1", allow_hyphen_values = true)]
    pub axis: String,
    /// Turntable elevation above the plane perpendicular to the axis, in degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub elevation: f64,
    /// A file of views, one `dx,dy,dz[,ux,uy,uz]` per line (`render`: an image sequence;
    /// `prepare`: the store they need, as for --turntable).
    #[arg(long)]
    pub views: Option<PathBuf>,
}

impl ViewSetArgs {
    /// The views of the set, or None where no set is given.
    pub fn views(&self) -> Result<Option<Vec<ViewBasis>>> {
        if let Some(n) = self.turntable {
            if n == 0 || n > 100_000 {
                bail!("--turntable must be in 1..=100000, got {n}");
            }
            let axis = parse_vec3(&self.axis, "--axis")?;
            return Ok(Some(fvr::turntable(n, axis, self.elevation)?));
        }
        self.views.as_deref().map(read_views_file).transpose()
    }
}

/// Several views in one pass over the spectrum.
#[derive(clap::Args, Clone, Debug)]
pub struct BatchArgs {
    #[command(flatten)]
    pub set: ViewSetArgs,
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
        self.set.views()
    }
}

/// The views of a views file, one `dx,dy,dz[,ux,uy,uz]` per line.
pub fn read_views_file(path: &std::path::Path) -> Result<Vec<ViewBasis>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read the views file", path.display()))?;
    fvr::parse_views(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// Parses a `--memory`-style size.
pub fn size_arg(flag: &str, text: &str) -> Result<u64> {
    fvr_store::parse_size(text).map_err(|e| anyhow::anyhow!("{flag}: {e}"))
}

#[derive(clap::Args)]
#[command(after_help = format!("Inputs: {INPUT_FORMATS}, or an fvr spectrum store (.fvrs)."))]
pub struct RenderArgs {
    /// Input: a volume (see below for the formats), a .fvol volume store, or a .fvrs
    /// spectrum store.
    pub input: PathBuf,
    #[command(flatten)]
    pub read: crate::common::ReadArgs,
    #[command(flatten)]
    pub out: OutputArgs,
    #[command(flatten)]
    pub mode: ModeArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub batch: BatchArgs,
    #[command(flatten)]
    pub accuracy: AccuracyArgs,
    /// Build the spectrum in memory for this render only: no store, no cache.
    #[arg(long)]
    pub no_cache: bool,
    /// Keep every band of the mode in the cached store, even when the views (a turntable,
    /// --views) need only a few combinations of them.
    #[arg(long)]
    pub general_store: bool,
    /// Memory for spectra in bytes (suffixes KiB, MiB, GiB): a store that fits is decoded
    /// into memory, a larger one is read through a brick cache of this size (its mapped pages
    /// released as they are decoded, so the process's peak stays near this); preparing a new
    /// store stays within it (out of core when needed). Default: a quarter of RAM.
    #[arg(long)]
    pub memory: Option<String>,
    /// No timing messages.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Prints a quarantined cached store (never silenced: the cache healed itself).
pub fn warn_quarantined(q: &fvr::Quarantined) {
    eprintln!("fvr: warning: {q}");
}

/// How a store is read: whole, or lazily through its brick cache.
fn read_as(s: &Spectra) -> &'static str {
    if s.all_in_memory() {
        "decoded into memory"
    } else {
        "through a brick cache: only the bricks the views touch are decoded"
    }
}

/// Logs where the spectra came from.
fn log_origin(s: &Spectra, say: &dyn Fn(String)) {
    match s.origin() {
        Origin::Built => {}
        Origin::Opened(p) => say(format!(
            "rendering the store {} ({})",
            p.display(),
            read_as(s)
        )),
        Origin::Reused(p) => say(format!(
            "reusing the cached store {} (no FFT; {})",
            p.display(),
            read_as(s)
        )),
        Origin::Prepared(r) => say(format!(
            "prepared {} ({} transform, {:.2} s; {} samples)",
            r.path.display(),
            r.transform,
            r.total_seconds,
            s.store()
                .map_or("f32".into(), |st| st.manifest().precision.to_string())
        )),
    }
}

/// One process's part of a render shared by several (the ranks of an MPI job, all given the
/// same arguments): its views, and how the processes agree that every one is ready.
pub struct Share<'a> {
    pub rank: usize,
    pub ranks: usize,
    /// Every rank's setup result before any frame is written (an empty message: ready).
    pub agree: &'a dyn Fn(Result<()>) -> Result<()>,
}

pub fn run_render(a: RenderArgs) -> Result<()> {
    run_render_shared(a, None)
}

/// [`run_render`], or with `share` one rank's contiguous run of the views
/// (`fvr_mpi::view_share`), each frame numbered and written as the whole sequence's.
pub fn run_render_shared(mut a: RenderArgs, share: Option<&Share>) -> Result<()> {
    if let Some(s) = share {
        a.quiet |= s.rank > 0;
    }
    // Refuses a bad request before anything is read, and logs the choice.
    a.accuracy.resolve(a.quiet)?;
    let single = a.view.basis()?;
    let batch = a.batch.views()?;
    let modes = a.mode.resolve_all(a.quiet)?;
    let count = batch.as_ref().map_or(1, Vec::len);
    // Only the first rank removes stale frames (the others write none of them).
    let frames = match share {
        Some(s) if s.rank > 0 => a.out.sequence_unchecked(count, batch.is_some()),
        _ => a.out.sequence(count, batch.is_some(), a.quiet),
    };
    let mut preview = a.out.preview()?;
    let memory = match &a.memory {
        Some(m) => size_arg("--memory", m)?,
        None => fvr_store::default_memory(),
    };
    let batch_memory = size_arg("--batch-memory", &a.batch.batch_memory)?;
    let mut clock = Stopwatch::new(a.quiet);
    let say = |m: String| {
        if !a.quiet {
            eprintln!("fvr: {m}");
        }
    };
    let bars = crate::progress::Bars::new(a.quiet)?;
    let mut read = a.read.input_options();
    read.volume.progress = Some(bars.clone());
    let input = fvr::open_with(&a.input, &read);
    let ready = match (share, &input, &frames) {
        (Some(_), Ok(i), Ok(_)) if !matches!(i, fvr::Input::Store { .. }) => Err(anyhow::anyhow!(
            "{}: under mpirun, render reads a prepared .fvrs store (make one with `mpirun … \
             fvr prepare INPUT -o STORE`); a volume would be prepared by every rank",
            a.input.display()
        )),
        (_, Err(e), _) => Err(anyhow::anyhow!("{e}")),
        (_, _, Err(e)) => Err(anyhow::anyhow!("{e:#}")),
        _ => Ok(()),
    };
    match share {
        Some(s) => (s.agree)(ready)?,
        None => ready?,
    }
    let (input, frames) = (input?, frames?);
    crate::common::print_input_notes(&a.input, &input, a.quiet);
    clock.lap(&match &input {
        fvr::Input::Fvol { .. } => format!(
            "read the header of {} (samples not loaded)",
            a.input.display()
        ),
        _ => format!("read {}", a.input.display()),
    });
    // Flags about building a store cannot apply to a store given as the input.
    if matches!(input, fvr::Input::Store { .. }) {
        for (given, flag, what) in [
            (
                a.no_cache,
                "--no-cache",
                "builds the spectrum in memory instead of a store",
            ),
            (
                a.general_store,
                "--general-store",
                "chooses the bands of a store to prepare",
            ),
        ] {
            if given {
                bail!(
                    "{}: {flag} {what}; this input is already a store, read as it is (give \
                     the volume instead)",
                    a.input.display()
                );
            }
        }
    }
    let sequence = batch.is_some();
    let views = batch.unwrap_or_else(|| vec![single]);
    let cache = if a.no_cache {
        Cache::Off
    } else {
        Cache::Default
    };
    let opts = SpectraOptions::for_request(a.accuracy.request(), a.mode.gradient, memory, cache)?
        .for_views(&input, &modes, &views, a.general_store);
    if let Some(c) = &opts.combination {
        say(format!(
            "{} (--general-store for all bands)",
            fvr::combination_note(c, views.len())
        ));
    }
    let mut spectra = fvr_volume::with_progress(bars, || {
        Spectra::obtain(&input, &fvr::bands_of(&modes), &opts)
    })?;
    spectra.quarantined().iter().for_each(warn_quarantined);
    log_origin(&spectra, &say);
    if let Err(e) = spectra.check_serves_all(&modes, &views) {
        bail!("{}: {e}", a.input.display());
    }
    if modes.len() > 1 {
        let names: Vec<&str> = modes.iter().map(|m| m.request.kind.name()).collect();
        say(format!(
            "{} modes in one pass over the spectra, as the layers {} of each EXR{}",
            modes.len(),
            names
                .iter()
                .map(|n| format!("{n}.Y"))
                .collect::<Vec<_>>()
                .join(", "),
            if a.out.png.is_some() {
                format!(" (the PNG previews show {})", names[0])
            } else {
                String::new()
            }
        ));
    }
    let grid = a
        .view
        .grid_for(spectra.meta().dims, spectra.meta().spacing)?;
    let (m, p) = (spectra.meta(), spectra.meta().padded);
    clock.lap(&format!(
        "spectra of {} band(s), {}x{}x{}, kernel {}",
        m.band_count(),
        p[0],
        p[1],
        p[2],
        m.kernel
    ));
    let part = match share {
        Some(s) => fvr_share(views.len(), s),
        None => 0..views.len(),
    };
    if let Some(s) = share {
        say(format!(
            "{} ranks render the {} views, about {} each (rank 0: views {:?})",
            s.ranks,
            views.len(),
            views.len().div_ceil(s.ranks),
            part
        ));
        // The previews of a sequence share the first frame's window: a rank without it
        // renders that view too, for its window only.
        if part.start > 0
            && !part.is_empty()
            && a.out.png.is_some()
            && a.out.preview_window == fvr::PreviewWindow::First
        {
            fvr::render_layered_part(
                &spectra,
                &modes,
                &views,
                0..1,
                &grid,
                batch_memory,
                sequence,
                |f| {
                    preview.map_for(&f[0].image);
                    Ok(false)
                },
            )?;
        }
    }
    let mut provenance = spectra.provenance();
    provenance.input = Some(a.input.display().to_string());
    provenance.value_ops = input.value_provenance();
    let exr_options = a.out.exr_options(provenance);
    let (tx, writer) = spawn_writer(a.out.clone(), frames, preview, exr_options);
    // A cached store found damaged while rendering is quarantined, prepared again and the
    // views rendered again (their frames written again).
    let healed = |q: &fvr::Quarantined| {
        warn_quarantined(q);
        say("rendering the views again".into());
    };
    let stats = spectra.render_healing(&input, healed, |s| {
        fvr::render_layered_part(
            s,
            &modes,
            &views,
            part.clone(),
            &grid,
            batch_memory,
            sequence,
            |f| {
                Ok(tx.send(f).is_ok()) // the writer stopped on an error, reported below
            },
        )
    });
    drop(tx);
    let write_s = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the EXR writer thread panicked"))??;
    let stats = stats?;
    log_render(&stats, &grid, write_s, &spectra, &mut clock, &say);
    Ok(())
}

/// The views of `count` rank `s.rank` renders.
#[cfg(feature = "mpi")]
fn fvr_share(count: usize, s: &Share) -> std::ops::Range<usize> {
    fvr_mpi::view_share(count, s.ranks, s.rank)
}

#[cfg(not(feature = "mpi"))]
fn fvr_share(count: usize, _: &Share) -> std::ops::Range<usize> {
    0..count
}

/// Frames are written on their own thread while the next ones render, so EXR compression
/// does not add to the render time of a sequence. Returns the sender and the thread, which
/// yields the seconds spent writing.
fn spawn_writer(
    out: OutputArgs,
    frames: fvr::Sequence,
    mut preview: fvr::SequencePreview,
    options: fvr::ExrOptions,
) -> (
    std::sync::mpsc::SyncSender<Vec<Frame>>,
    std::thread::JoinHandle<Result<f64>>,
) {
    let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<Frame>>(2);
    let writer = std::thread::spawn(move || -> Result<f64> {
        let mut seconds = 0.0;
        for f in rx {
            let t = std::time::Instant::now();
            let index = f.first().map_or(0, |f| f.index);
            let (exr, png) = frames.paths(index, &out.output, out.png.as_deref());
            fvr::write_frames(&f, &exr, png.as_deref(), &mut preview, &options)?;
            seconds += t.elapsed().as_secs_f64();
        }
        Ok(seconds)
    });
    (tx, writer)
}

/// The per-view timings and the brick cache's decodes.
fn log_render(
    stats: &fvr::RenderStats,
    grid: &fvr::ImageGrid,
    write_s: f64,
    spectra: &Spectra,
    clock: &mut Stopwatch,
    say: &dyn Fn(String),
) {
    let n = stats.views as f64;
    // The library sized the batches (fvr::batch_size, planning the views' slabs): said from
    // its stats rather than planned a second time here.
    if stats.batch > 1 && stats.views > 1 {
        say(format!(
            "{} views in batches of up to {}, each in one pass over the store",
            stats.views, stats.batch
        ));
    }
    clock.lap(&format!(
        "{} view(s) of {}x{}: {:.2} ms slice + {:.2} ms inverse FFT per view; writing {:.2} ms per view (overlapped)",
        stats.views,
        grid.width,
        grid.height,
        stats.slice_seconds * 1e3 / n,
        stats.ifft_seconds * 1e3 / n,
        write_s * 1e3 / n
    ));
    if let Some(store) = spectra.store().and_then(|s| s.store()) {
        let c = store.cache_stats();
        let groups = store.groups().count();
        let read = if store.selected_groups().len() < groups {
            format!(
                ", of band group(s) {:?} of the store's {groups}",
                store.selected_groups()
            )
        } else {
            String::new()
        };
        say(format!(
            "brick cache of {} MiB: {} decodes of {} bricks{read} ({} MiB decoded)",
            c.budget_bytes >> 20,
            c.decodes,
            store.grid().count(),
            c.decoded_bytes >> 20
        ));
    }
}

#[derive(clap::Args)]
#[command(after_help = format!("Inputs: {INPUT_FORMATS}."))]
pub struct ReferenceArgs {
    /// Input volume (see below for the formats).
    pub input: PathBuf,
    #[command(flatten)]
    pub read: crate::common::ReadArgs,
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

pub fn run_reference(a: ReferenceArgs) -> Result<()> {
    if !(a.step > 0.0 && a.step <= fvr_reference::MAX_STEP_VOXELS) {
        bail!(
            "--step must be in (0, {}] voxels, got {}",
            fvr_reference::MAX_STEP_VOXELS,
            a.step
        );
    }
    let basis = a.view.basis()?;
    let mode = a.mode.resolve(a.quiet)?;
    let frames = a.out.sequence(1, false, a.quiet)?;
    let mut preview = a.out.preview()?;
    let mut clock = Stopwatch::new(a.quiet);
    let vol = load_volume(&a.input, &a.read, a.quiet)?;
    let grid = a.view.grid_for(vol.dims(), vol.spacing())?;
    clock.lap(&format!("read {}", a.input.display()));
    let frame = fvr::reference_view(&vol, &mode, &basis, &grid, a.step, a.exact)?;
    clock.lap(&format!("ray marching {}x{}", grid.width, grid.height));
    let (exr, png) = frames.paths(0, &a.out.output, a.out.png.as_deref());
    let provenance = fvr::Provenance {
        input: Some(a.input.display().to_string()),
        ..Default::default()
    };
    let options = a.out.exr_options(provenance);
    let frame = std::slice::from_ref(&frame);
    fvr::write_frames(frame, &exr, png.as_deref(), &mut preview, &options)?;
    clock.lap(&format!("wrote {}", exr.display()));
    Ok(())
}
