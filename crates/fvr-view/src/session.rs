//! The viewer without its window: stores obtained on a background thread (as `fvr render`
//! obtains them: the cache, reused or prepared), two render workers (draft and still) fed by
//! one-slot mailboxes, the scheduler's decisions, the frame log, saving, and the framebuffer
//! a window shows. A window's loop calls [`Session::input`], [`Session::tick`] and
//! [`Session::compose`]; none of them waits for a render.

use crate::event::{Event, Pointer};
use crate::log::{render_command, FrameLog};
use crate::schedule::{Mailbox, Request, Scheduler, Tier};
use crate::view::ViewState;
use fvr::{Frame, ModeKind, Quality, ResolvedMode, Spectra, SpectraOptions};
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What a session is started with.
#[derive(Clone, Debug)]
pub struct SessionOptions {
    /// The input as the user named it (stated in saved EXRs and paste-back lines).
    pub input_name: String,
    /// What the viewer does not change of a mode: gradient, voxel model, SH window.
    pub base_mode: fvr::ModeRequest,
    /// The still frames' setting (default exact).
    pub still: Quality,
    /// Memory for spectra, as `fvr render --memory`.
    pub memory: u64,
    pub cache: fvr::Cache,
    /// Where saved views go (`view-0001.exr`, …).
    pub save_dir: PathBuf,
    pub settle: Duration,
    pub draft_budget_ms: f64,
}

impl SessionOptions {
    pub fn new(input_name: &str) -> SessionOptions {
        SessionOptions {
            input_name: input_name.to_string(),
            base_mode: fvr::ModeRequest::default(),
            still: Quality::Exact,
            memory: fvr_store::default_memory(),
            cache: fvr::Cache::Default,
            save_dir: PathBuf::from("."),
            settle: crate::schedule::DEFAULT_SETTLE,
            draft_budget_ms: crate::schedule::DEFAULT_DRAFT_BUDGET_MS,
        }
    }

    /// The quality of a tier.
    pub fn quality(&self, tier: Tier) -> Quality {
        match tier {
            Tier::Draft => Quality::Draft,
            Tier::Still => self.still,
        }
    }
}

/// The spectra options `fvr render --quality Q` uses for `views` views of one mode (no
/// combined store for a single view, and none for the viewer, whose views are unknown).
pub fn spectra_options(
    quality: Quality,
    gradient: Option<fvr::GradientOperator>,
    memory: u64,
    cache: &fvr::Cache,
    views: Option<usize>,
) -> fvr::Result<SpectraOptions> {
    let request = fvr::AccuracyRequest::Quality(quality);
    Ok(SpectraOptions {
        views,
        ..SpectraOptions::for_request(request, gradient, memory, cache.clone())?
    })
}

/// The store's setting and its predicted error.
#[derive(Clone, Debug, PartialEq)]
pub struct StoreSetting {
    pub kernel: String,
    pub pad: f64,
    pub precision: String,
    pub predicted_error: Option<f64>,
}

impl StoreSetting {
    pub fn of(spectra: &Spectra) -> StoreSetting {
        let m = spectra.meta();
        let precision = spectra
            .store()
            .map_or(fvr_store::Precision::F32, |s| s.manifest().precision);
        let setting = match precision {
            fvr_store::Precision::F16 => fvr::f16_setting_of(m.kernel.family(), m.pad),
            _ => fvr::setting_of(m.kernel.family(), m.pad),
        };
        StoreSetting {
            kernel: m.kernel.family().to_string(),
            pad: m.pad,
            precision: precision.to_string(),
            predicted_error: setting.map(|s| s.predicted_error),
        }
    }
}

/// Jobs of the background thread that owns the input.
enum Job {
    Obtain {
        kind: ModeKind,
        quality: Quality,
        mode: Box<ResolvedMode>,
    },
    Save {
        frame: Box<FrameLog>,
        mode: ResolvedMode,
        out: PathBuf,
    },
}

/// What the background thread reports.
pub enum Note {
    /// A line for the user (stderr).
    Say(String),
    Ready {
        kind: ModeKind,
        quality: Quality,
        spectra: Arc<Spectra>,
    },
    Saved {
        exr: PathBuf,
        command: String,
    },
    /// The stores of a mode cannot be had (a store given as the input without its bands).
    Unavailable {
        kind: ModeKind,
        error: String,
    },
    Failed(String),
}

/// A render for a worker.
struct RenderJob {
    request: Request,
    spectra: Arc<Spectra>,
    mode: ResolvedMode,
    state: ViewState,
    quality: Quality,
}

/// A finished render.
struct Rendered {
    request: Request,
    frame: Result<Frame, String>,
    ms: f64,
    state: ViewState,
    quality: Quality,
    setting: StoreSetting,
}

/// The image on screen and what it is.
pub struct OnScreen {
    pub image: fvr::Image,
    pub log: FrameLog,
    /// Framebuffer pixels per image pixel (the draft scale).
    pub scale: usize,
}

/// What one [`Session::tick`] did.
#[derive(Default)]
pub struct Tick {
    /// A new frame is shown (its log line).
    pub frame: Option<FrameLog>,
    /// The display changed (a new frame, or pan / tone mapping): compose again.
    pub redraw: bool,
    /// Lines for the user.
    pub messages: Vec<String>,
    /// Saved views: the EXR and its paste-back line.
    pub saved: Vec<(PathBuf, String)>,
}

/// A running viewer (see the module docs).
pub struct Session {
    pub state: ViewState,
    /// The stage of the store being prepared (the title shows it).
    stage: Arc<StageProgress>,
    pub options: SessionOptions,
    pointer: Pointer,
    scheduler: Scheduler,
    started: Instant,
    stores: HashMap<(ModeKind, Quality), Arc<Spectra>>,
    asked: HashSet<(ModeKind, Quality)>,
    jobs: Sender<Job>,
    notes: Receiver<Note>,
    draft_box: Arc<Mailbox<RenderJob>>,
    still_box: Arc<Mailbox<RenderJob>>,
    results: Receiver<Rendered>,
    results_tx: Sender<Rendered>,
    workers: Vec<JoinHandle<()>>,
    background: Option<JoinHandle<()>>,
    /// Jobs sent to the background thread and not finished.
    outstanding: Arc<AtomicUsize>,
    shown: Option<OnScreen>,
    frames: u64,
    saves: u32,
    /// Saves asked for and not yet reported.
    saves_pending: usize,
    quit: bool,
    pending_redraw: bool,
    /// Displayed draft frames' times, for the fps of the title.
    draft_times: Vec<Instant>,
    failed: Option<String>,
}

/// The degree of `kind` a store is prepared for: the state's store L.
fn resolved(
    state: &ViewState,
    base: &fvr::ModeRequest,
    kind: ModeKind,
) -> fvr::Result<ResolvedMode> {
    let mut s = state.clone();
    s.mode = kind;
    let mut r = s.mode_request(base);
    r.degree.lmax = s.degree().map(|d| d.store);
    r.resolve()
}

impl Session {
    /// Starts the background thread (which owns `input`) and the render workers, and asks for
    /// the stores of the state's mode (draft first).
    pub fn start(input: fvr::Input, state: ViewState, options: SessionOptions) -> Session {
        let (jobs, job_rx) = channel::<Job>();
        let (note_tx, notes) = channel::<Note>();
        let bg_options = options.clone();
        let outstanding = Arc::new(AtomicUsize::new(0));
        let bg_outstanding = outstanding.clone();
        let stage = Arc::new(StageProgress::default());
        let bg_stage = stage.clone();
        let background = std::thread::spawn(move || {
            background(
                input,
                bg_options,
                job_rx,
                note_tx,
                &bg_outstanding,
                bg_stage,
            )
        });
        let (results_tx, results) = channel();
        let draft_box = Arc::new(Mailbox::new());
        let still_box = Arc::new(Mailbox::new());
        let workers = [draft_box.clone(), still_box.clone()]
            .into_iter()
            .map(|m| {
                let tx = results_tx.clone();
                std::thread::spawn(move || worker(&m, &tx))
            })
            .collect();
        let mut s = Session {
            stage,
            scheduler: Scheduler::new(options.settle, options.draft_budget_ms),
            state,
            options,
            pointer: Pointer::default(),
            started: Instant::now(),
            stores: HashMap::new(),
            asked: HashSet::new(),
            jobs,
            notes,
            draft_box,
            still_box,
            results,
            results_tx,
            workers,
            background: Some(background),
            outstanding,
            shown: None,
            frames: 0,
            saves: 0,
            saves_pending: 0,
            quit: false,
            pending_redraw: false,
            draft_times: Vec::new(),
            failed: None,
        };
        s.ask_stores();
        s
    }

    /// Milliseconds since the session started.
    pub fn elapsed_ms(&self) -> f64 {
        self.started.elapsed().as_secs_f64() * 1e3
    }

    /// Whether the viewer should close (a quit key, the window closed, a fatal error).
    pub fn quit(&self) -> bool {
        self.quit
    }

    /// The error that stopped the viewer, if any.
    pub fn failure(&self) -> Option<&str> {
        self.failed.as_deref()
    }

    /// Saves asked for whose EXR is not written yet.
    pub fn saves_pending(&self) -> usize {
        self.saves_pending
    }

    /// Frames displayed so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Whether a store the current mode needs is still being obtained.
    pub fn preparing(&self) -> bool {
        [Tier::Draft, Tier::Still].into_iter().any(|t| {
            !self
                .stores
                .contains_key(&(self.state.mode, self.options.quality(t)))
        })
    }

    /// Render requests replaced in a mailbox before a worker took them (dropped, not queued).
    pub fn dropped(&self) -> u64 {
        self.draft_box.dropped() + self.still_box.dropped()
    }

    /// What is on screen.
    pub fn shown(&self) -> Option<&OnScreen> {
        self.shown.as_ref()
    }

    fn ask_stores(&mut self) {
        let kind = self.state.mode;
        for tier in [Tier::Draft, Tier::Still] {
            let quality = self.options.quality(tier);
            if self.stores.contains_key(&(kind, quality)) || !self.asked.insert((kind, quality)) {
                continue;
            }
            match resolved(&self.state, &self.options.base_mode, kind) {
                Ok(mode) => {
                    self.outstanding.fetch_add(1, Ordering::SeqCst);
                    let _ = self.jobs.send(Job::Obtain {
                        kind,
                        quality,
                        mode: Box::new(mode),
                    });
                }
                Err(e) => self.failed = Some(e.to_string()),
            }
        }
    }

    /// Applies one input event at `now`.
    pub fn input(&mut self, event: &Event, now: Instant) {
        let effect = self.pointer.apply(&mut self.state, event);
        if effect.render {
            self.scheduler.changed(now);
            self.ask_stores();
        }
        if effect.redisplay {
            self.pending_redraw = true;
        }
        if effect.quit {
            self.quit = true;
        }
        if effect.save {
            self.save();
        }
    }

    /// Saves the view on screen (if it is a still frame; else when it becomes one): the
    /// background thread renders it as `fvr render` of the paste-back line would.
    fn save(&mut self) {
        let Some(shown) = &self.shown else {
            return;
        };
        let mut log = shown.log.clone();
        // The current view, mode and parameters at the still setting and the framebuffer's
        // grid (the state may be ahead of the frame on screen).
        let st = &self.state;
        log.tier = Tier::Still;
        log.quality = self.options.still;
        log.mode = st.mode;
        log.k = (st.mode == ModeKind::Contour).then_some(st.k);
        log.lmax = st.degree().map(|d| d.shown);
        log.light = st.light.filter(|_| st.mode == ModeKind::Shaded);
        log.dir = st.dir;
        log.up = st.up;
        let g = self.state.grid(1);
        (log.width, log.height, log.pixel, log.scale) = (g.width, g.height, g.pixel, 1);
        let mode = match self.state.mode_request(&self.options.base_mode).resolve() {
            Ok(m) => m,
            Err(e) => {
                self.failed = Some(e.to_string());
                return;
            }
        };
        self.saves += 1;
        self.saves_pending += 1;
        let out = self
            .options
            .save_dir
            .join(format!("view-{:04}.exr", self.saves));
        self.outstanding.fetch_add(1, Ordering::SeqCst);
        let _ = self.jobs.send(Job::Save {
            frame: Box::new(log),
            mode,
            out,
        });
    }

    /// Handles what the threads reported and asks for the renders due at `now`, waiting at
    /// most `wait` for a finished render. Never waits for a render to finish.
    pub fn tick(&mut self, now: Instant, wait: Duration) -> Tick {
        let mut tick = Tick {
            redraw: std::mem::take(&mut self.pending_redraw),
            ..Default::default()
        };
        while let Ok(note) = self.notes.try_recv() {
            match note {
                Note::Say(m) => tick.messages.push(m),
                Note::Ready {
                    kind,
                    quality,
                    spectra,
                } => {
                    self.stores.insert((kind, quality), spectra);
                    self.scheduler.restart();
                }
                Note::Saved { exr, command } => {
                    self.saves_pending = self.saves_pending.saturating_sub(1);
                    tick.saved.push((exr, command));
                }
                // A mode whose stores cannot be had: back to the mode on screen, or, before
                // the first frame, the end.
                Note::Unavailable { kind, error } => match &self.shown {
                    Some(on) if on.log.mode != kind => {
                        tick.messages.push(format!(
                            "error: {error}; back to {} mode",
                            on.log.mode.name()
                        ));
                        self.asked.retain(|(k, _)| *k != kind);
                        if self.state.mode == kind {
                            self.state.mode = on.log.mode;
                            self.scheduler.changed(now);
                        }
                    }
                    _ => {
                        tick.messages.push(format!("error: {error}"));
                        self.failed = Some(error);
                        self.quit = true;
                    }
                },
                Note::Failed(e) => {
                    tick.messages.push(format!("error: {e}"));
                    self.failed = Some(e);
                    self.quit = true;
                }
            }
        }
        for request in self.scheduler.poll(now) {
            let quality = self.options.quality(request.tier);
            let Some(spectra) = self.stores.get(&(self.state.mode, quality)) else {
                continue;
            };
            let mode = match self.state.mode_request(&self.options.base_mode).resolve() {
                Ok(m) => m,
                Err(e) => {
                    tick.messages.push(format!("error: {e}"));
                    continue;
                }
            };
            let job = RenderJob {
                request,
                spectra: spectra.clone(),
                mode,
                state: self.state.clone(),
                quality,
            };
            match request.tier {
                Tier::Draft => self.draft_box.put(job),
                Tier::Still => self.still_box.put(job),
            };
        }
        let first = self.results.recv_timeout(wait).ok();
        let mut newest: Option<Rendered> = None;
        for r in first.into_iter().chain(self.results.try_iter()) {
            if r.request.tier == Tier::Draft {
                self.scheduler.draft.record(r.request.scale, r.ms);
            }
            match &r.frame {
                Err(e) => tick.messages.push(format!("error: {e}")),
                Ok(_) => {
                    if self.scheduler.accept(r.request.generation, r.request.tier) {
                        newest = Some(r);
                    }
                }
            }
        }
        if let Some(r) = newest {
            let shown_at = Instant::now();
            let since = self
                .scheduler
                .changed_at()
                .map(|t| shown_at.saturating_duration_since(t).as_secs_f64() * 1e3);
            let frame = r.frame.expect("accepted frames are images");
            let st = &r.state;
            let log = FrameLog {
                index: self.frames,
                t_ms: shown_at.duration_since(self.started).as_secs_f64() * 1e3,
                tier: r.request.tier,
                quality: r.quality,
                kernel: r.setting.kernel.clone(),
                pad: r.setting.pad,
                precision: r.setting.precision.clone(),
                predicted_error: r.setting.predicted_error,
                mode: st.mode,
                k: (st.mode == ModeKind::Contour).then_some(st.k),
                lmax: st.degree().map(|d| d.shown),
                light: st.light.filter(|_| st.mode == ModeKind::Shaded),
                dir: st.dir,
                up: st.up,
                width: frame.image.width,
                height: frame.image.height,
                pixel: frame.attributes.pixel,
                scale: r.request.scale,
                render_ms: r.ms,
                since_input_ms: since,
            };
            if r.request.tier == Tier::Draft {
                self.draft_times.push(shown_at);
            }
            self.frames += 1;
            self.shown = Some(OnScreen {
                image: frame.image,
                log: log.clone(),
                scale: r.request.scale,
            });
            tick.frame = Some(log);
            tick.redraw = true;
        }
        tick
    }

    /// Draft frames shown per second over the last second.
    pub fn draft_fps(&mut self) -> f64 {
        let now = Instant::now();
        self.draft_times
            .retain(|t| now.saturating_duration_since(*t) < Duration::from_secs(1));
        self.draft_times.len() as f64
    }

    /// The window title: mode, k, L, kernel, fps, and the predicted error of what is shown.
    pub fn title(&mut self) -> String {
        let fps = self.draft_fps();
        let st = &self.state;
        let mut t = format!("fvr view — {}", st.mode.name());
        if st.mode == ModeKind::Contour {
            t.push_str(&format!(" k={}", st.k));
        }
        if let Some(d) = st.degree() {
            t.push_str(&format!(" L={}/{}", d.shown, d.store));
        }
        match &self.shown {
            Some(s) => {
                let l = &s.log;
                t.push_str(&format!(
                    " — {} {} pad {} {}",
                    l.tier.name(),
                    l.kernel,
                    l.pad,
                    l.precision
                ));
                if l.scale > 1 {
                    t.push_str(&format!(" ×{}", l.scale));
                }
                match l.predicted_error {
                    Some(e) => t.push_str(&format!(" err≤{e:.0e}")),
                    None => t.push_str(" err unmodelled"),
                }
                t.push_str(&format!(" — {fps:.0} fps, {:.1} ms", l.render_ms));
            }
            None => t.push_str(" — no frame yet"),
        }
        if self.preparing() {
            match self.stage.text() {
                Some(st) => t.push_str(&format!(" — preparing the store: {st}")),
                None => t.push_str(" — preparing the store…"),
            }
        }
        t
    }

    /// Paints the image on screen into `fb` (`width` × `height`, 0RGB): tone-mapped by the
    /// display's window/level and gamma, each framebuffer pixel the image pixel under it
    /// (draft frames are coarser), shifted by the pan; outside the image black.
    pub fn compose(&mut self, fb: &mut [u32], width: usize, height: usize) {
        fb.iter_mut().for_each(|p| *p = 0);
        let Some(shown) = &self.shown else { return };
        let map = self.state.display.map_for(&shown.image);
        let img = &shown.image;
        let s = shown.scale.max(1) as f64;
        // The image's centre sits at the framebuffer's centre plus the pan.
        let cx = (width as f64 - 1.0) / 2.0 + self.state.pan[0];
        let cy = (height as f64 - 1.0) / 2.0 + self.state.pan[1];
        let (icx, icy) = (
            (img.width as f64 - 1.0) / 2.0,
            (img.height as f64 - 1.0) / 2.0,
        );
        let lut: Vec<u32> = (0..=255u32).map(|v| (v << 16) | (v << 8) | v).collect();
        for y in 0..height {
            let iy = ((y as f64 - cy) / s + icy).round();
            if iy < 0.0 || iy >= img.height as f64 {
                continue;
            }
            let row = &img.data[iy as usize * img.width..][..img.width];
            let out = &mut fb[y * width..][..width];
            for (x, o) in out.iter_mut().enumerate() {
                let ix = ((x as f64 - cx) / s + icx).round();
                if ix >= 0.0 && ix < img.width as f64 {
                    *o = lut[(map.apply(row[ix as usize]) >> 8) as usize];
                }
            }
        }
    }

    /// Stops the workers and the background thread. With `abandon`, a job the background
    /// thread is still running (a store being prepared, a view being saved) is not waited
    /// for: its temporary file is removed and its write refused ([`fvr_core::abandon_temps`]),
    /// so closing the window mid-prepare leaves no partial store (the process then ends the
    /// thread); without, it is waited for.
    ///
    /// Returns how many unfinished files were removed (None: nothing was abandoned).
    pub fn close(mut self, abandon: bool) -> Option<usize> {
        self.draft_box.close();
        self.still_box.close();
        let (tx, _) = channel();
        drop(std::mem::replace(&mut self.results_tx, tx));
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
        let (tx, _) = channel();
        drop(std::mem::replace(&mut self.jobs, tx));
        if let Some(b) = self.background.take() {
            // The background thread ends after its jobs: a prepare still running is abandoned.
            if abandon && self.outstanding.load(Ordering::SeqCst) > 0 {
                return Some(fvr_core::abandon_temps());
            }
            let _ = b.join();
        }
        None
    }
}

/// A render worker: takes the latest job, renders, reports; ends when its mailbox closes.
fn worker(jobs: &Mailbox<RenderJob>, results: &Sender<Rendered>) {
    while let Some(job) = jobs.take() {
        let t = Instant::now();
        let basis = job.state.basis();
        let grid = job.state.grid(job.request.scale);
        let mut out = None;
        let r = fvr::render_views(
            &job.spectra,
            &job.mode,
            &[basis],
            &grid,
            fvr::DEFAULT_BATCH_MEMORY,
            false,
            |f| {
                out = Some(f);
                Ok(false)
            },
        );
        let frame = match (r, out) {
            (Ok(_), Some(f)) => Ok(f),
            (Err(e), _) => Err(e.to_string()),
            (Ok(_), None) => Err("the render returned no frame".into()),
        };
        let done = Rendered {
            request: job.request,
            frame,
            ms: t.elapsed().as_secs_f64() * 1e3,
            setting: StoreSetting::of(&job.spectra),
            state: job.state,
            quality: job.quality,
        };
        if results.send(done).is_err() {
            return;
        }
    }
}

/// The stage of a store being prepared, as the title shows it: what the library reports
/// through [`fvr::Progress`] on the background thread, read by the window's thread.
#[derive(Default)]
pub struct StageProgress(std::sync::Mutex<Option<(String, u64, u64)>>);

impl StageProgress {
    /// "WHAT 45 %" (or "WHAT" when its total is unknown) while a step runs.
    pub fn text(&self) -> Option<String> {
        let g = self.0.lock().ok()?;
        let (what, total, done) = g.as_ref()?;
        Some(match total {
            0 => what.clone(),
            t => format!(
                "{what} {:.0} %",
                100.0 * (*done as f64 / *t as f64).min(1.0)
            ),
        })
    }
}

impl fvr::Progress for StageProgress {
    fn begin(&self, what: &str, total: u64) {
        if let Ok(mut g) = self.0.lock() {
            *g = Some((what.to_string(), total, 0));
        }
    }
    fn advance(&self, n: u64) {
        if let Ok(mut g) = self.0.lock() {
            if let Some(s) = g.as_mut() {
                s.2 += n;
            }
        }
    }
    fn end(&self) {
        if let Ok(mut g) = self.0.lock() {
            *g = None;
        }
    }
}

/// The background thread: obtains stores and saves views, one job at a time.
fn background(
    input: fvr::Input,
    options: SessionOptions,
    jobs: Receiver<Job>,
    notes: Sender<Note>,
    outstanding: &AtomicUsize,
    stage: Arc<StageProgress>,
) {
    for job in jobs {
        let note = match job {
            Job::Obtain {
                kind,
                quality,
                mode,
            } => {
                let bands = mode.bands();
                let _ = notes.send(Note::Say(format!(
                    "obtaining the {} store of {} mode ({} bands)…",
                    quality,
                    kind.name(),
                    bands.len()
                )));
                // A store given as the input is read as it is: refused here when it lacks the
                // mode's bands, not frame by frame.
                let basis = fvr::NamedView::Ap.basis();
                let obtained = spectra_options(quality, None, options.memory, &options.cache, None)
                    .and_then(|o| {
                        fvr::with_progress(stage.clone(), || Spectra::obtain(&input, &bands, &o))
                    })
                    .and_then(|s| s.check_serves(&mode.for_view(&basis), &basis).map(|()| s))
                    .and_then(|s| match s.combination() {
                        // The viewer turns to any view; such a store serves a few.
                        Some(c) => Err(fvr::Error::Invalid(format!(
                            "the store holds {} bands combined for a set of views (a \
                             turntable's), and the viewer renders any view: give the volume, \
                             or a store prepared without --turntable / --views",
                            c.rank()
                        ))),
                        None => Ok(s),
                    });
                match obtained {
                    Ok(s) => {
                        for q in s.quarantined() {
                            let _ = notes.send(Note::Say(format!("warning: {q}")));
                        }
                        let _ = notes.send(Note::Say(origin_line(&s)));
                        Note::Ready {
                            kind,
                            quality,
                            spectra: Arc::new(s),
                        }
                    }
                    Err(e) => Note::Unavailable {
                        kind,
                        error: format!("{}: {e}", options.input_name),
                    },
                }
            }
            Job::Save { frame, mode, out } => {
                match save_view(&input, &options, &frame, &mode, &out) {
                    Ok(command) => Note::Saved { exr: out, command },
                    Err(e) => Note::Failed(format!("saving {}: {e}", out.display())),
                }
            }
        };
        outstanding.fetch_sub(1, Ordering::SeqCst);
        if notes.send(note).is_err() {
            return;
        }
    }
}

/// Where spectra came from, for the user.
pub fn origin_line(s: &Spectra) -> String {
    let st = StoreSetting::of(s);
    let what = format!("kernel {} pad {} {}", st.kernel, st.pad, st.precision);
    match s.origin() {
        fvr::Origin::Built => format!("spectra built in memory ({what})"),
        fvr::Origin::Opened(p) => format!("rendering the store {} ({what})", p.display()),
        fvr::Origin::Reused(p) => format!("reusing the cached store {} ({what})", p.display()),
        fvr::Origin::Prepared(r) => format!(
            "prepared {} ({} transform, {:.2} s; {what})",
            r.path.display(),
            r.transform,
            r.total_seconds
        ),
    }
}

/// Renders the view of `frame` (a still frame's log) as `fvr render` of its paste-back line
/// does — the same store lookup for one view, the same render, the same EXR attributes and
/// provenance — into `out`, and returns the paste-back line.
pub fn save_view(
    input: &fvr::Input,
    options: &SessionOptions,
    frame: &FrameLog,
    mode: &ResolvedMode,
    out: &Path,
) -> fvr::Result<String> {
    let opts = spectra_options(frame.quality, None, options.memory, &options.cache, Some(1))?;
    let spectra = Spectra::obtain(input, &mode.bands(), &opts)?;
    let basis = fvr::ViewBasis::new(frame.dir, Some(frame.up))
        .map_err(|e| fvr::Error::Invalid(format!("the view: {e}")))?;
    let grid = fvr::ImageGrid {
        width: frame.width,
        height: frame.height,
        pixel: frame.pixel,
    };
    let mut provenance = spectra.provenance();
    provenance.input = Some(options.input_name.clone());
    provenance.value_ops = input.value_provenance();
    let exr = fvr::ExrOptions {
        provenance,
        ..Default::default()
    };
    let mut written = None;
    fvr::render_views(
        &spectra,
        mode,
        &[basis],
        &grid,
        fvr::DEFAULT_BATCH_MEMORY,
        false,
        |f| {
            written = Some(fvr::write_frames(
                std::slice::from_ref(&f),
                out,
                None,
                &mut fvr::SequencePreview::default(),
                &exr,
            ));
            Ok(false)
        },
    )?;
    written.unwrap_or_else(|| Err(fvr::Error::Invalid("the render returned no frame".into())))?;
    Ok(render_command(
        &options.input_name,
        &out.display().to_string(),
        frame,
    ))
}

/// Writes the framebuffer `fb` (`width` × `height`, 0RGB) as an 8-bit RGB PNG, atomically.
pub fn write_screenshot(path: &Path, fb: &[u32], width: usize, height: usize) -> fvr::Result<()> {
    let mut rgb = Vec::with_capacity(fb.len() * 3);
    for p in fb {
        rgb.extend_from_slice(&[(p >> 16) as u8, (p >> 8) as u8, *p as u8]);
    }
    let fail = |e: png::EncodingError| fvr::Error::Invalid(format!("{}: {e}", path.display()));
    let (w, h) = (
        u32::try_from(width).map_err(|_| fvr::Error::Invalid("framebuffer too wide".into()))?,
        u32::try_from(height).map_err(|_| fvr::Error::Invalid("framebuffer too tall".into()))?,
    );
    let mut bytes = Vec::new();
    {
        let mut e = png::Encoder::new(&mut bytes, w, h);
        e.set_color(png::ColorType::Rgb);
        e.set_depth(png::BitDepth::Eight);
        let mut wr = e.write_header().map_err(fail)?;
        wr.write_image_data(&rgb).map_err(fail)?;
        wr.finish().map_err(fail)?;
    }
    fvr_core::write_atomically(path, |out| {
        use std::io::Write;
        out.write_all(&bytes)
            .map_err(|source| fvr_core::AtomicWriteError {
                path: path.to_path_buf(),
                what: "write",
                source,
            })
    })
    .map_err(|e| fvr::Error::Invalid(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::StageProgress;
    use fvr::Progress;

    #[test]
    fn the_stage_shown_follows_the_reports() {
        let p = StageProgress::default();
        assert_eq!(p.text(), None);
        p.begin("transform 1/2: x, y FFTs of 15 band(s)", 8);
        p.advance(2);
        assert_eq!(
            p.text().as_deref(),
            Some("transform 1/2: x, y FFTs of 15 band(s) 25 %")
        );
        p.advance(10);
        assert!(p.text().unwrap().ends_with(" 100 %"));
        p.begin("syncing", 0);
        assert_eq!(p.text().as_deref(), Some("syncing"));
        p.end();
        assert_eq!(p.text(), None);
    }
}
