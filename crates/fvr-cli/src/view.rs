//! `fvr view`: the interactive viewer's window (minifb, which loads libX11 at run time, so
//! building needs no X development files), mapping its mouse and keys onto the `fvr-view`
//! library's events; everything else is the library's.

use crate::common::{ModeArgs, ReadArgs, ViewArgs, INPUT_FORMATS};
use anyhow::{bail, Context, Result};
use fvr::{ModeKind, NamedView};
use fvr_view::{Degree, Display, Event, Key, Replay, Session, SessionOptions, ViewState};
use minifb::{KeyRepeat, MouseButton, MouseMode, Scale, Window, WindowOptions};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
#[command(after_help = format!(
    "Inputs: {INPUT_FORMATS}, or an fvr spectrum store (.fvrs).\n\n\
     Mouse: drag turns the volume (an arcball about its centre), shift-drag pans, the wheel \
     zooms (the pixel side). Keys: 1 2 3 X-ray, contour, shaded; k K and l L lower and raise \
     k and L; arrows turn the light (shaded) or pan; a p e r x z the views ap, pa, lat-left, \
     lat-right, axial, axial-superior; [ ] level, {{ }} window, g G gamma, w automatic window, \
     0 centre; s saves the view as an EXR and prints the `fvr render` line that renders it \
     again; q or Escape quits."
))]
pub struct ViewCmdArgs {
    /// Input: a volume (see below for the formats), a .fvol volume store, or a .fvrs
    /// spectrum store.
    pub input: PathBuf,
    #[command(flatten)]
    pub read: ReadArgs,
    #[command(flatten)]
    pub mode: ModeArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    /// The setting of the frame shown when the view is still (draft frames while it moves).
    #[arg(long, default_value = "exact")]
    pub quality: fvr::Quality,
    /// Memory for spectra (as `fvr render --memory`). Default: a quarter of RAM.
    #[arg(long)]
    pub memory: Option<String>,
    /// Print one line per displayed frame to stdout: view, setting, render time.
    #[arg(long)]
    pub log: bool,
    /// Quit after N displayed frames.
    #[arg(long, value_name = "N")]
    pub exit_after: Option<u64>,
    /// Feed the input events of this file (formats/replay.md) as if typed and dragged.
    #[arg(long, value_name = "FILE")]
    pub replay: Option<PathBuf>,
    /// On quitting, write the framebuffer as shown to this PNG.
    #[arg(long, value_name = "FILE.png")]
    pub screenshot: Option<PathBuf>,
    /// Where `s` saves views (view-0001.exr, …).
    #[arg(long, default_value = ".")]
    pub save_dir: PathBuf,
    /// Milliseconds the view must stay unchanged before the still frame is rendered.
    #[arg(long, default_value_t = 40)]
    pub settle_ms: u64,
    /// The render time a draft frame is held to, in ms: a draft predicted slower is rendered
    /// at a coarser pixel (2×, 3×, … the framebuffer's), from the measured times.
    #[arg(long, default_value_t = fvr_view::schedule::DEFAULT_DRAFT_BUDGET_MS)]
    pub draft_budget_ms: f64,
    /// Window pixels per framebuffer pixel: 1, 2 or 4 (default: 2 for framebuffers under 400
    /// pixels, else 1).
    #[arg(long)]
    pub window_scale: Option<u32>,
}

/// The library's key for a key pressed in the window.
fn key_of(k: minifb::Key, shift: bool) -> Option<Key> {
    use minifb::Key as M;
    Some(match (k, shift) {
        (M::Key1, _) => Key::Mode(ModeKind::Xray),
        (M::Key2, _) => Key::Mode(ModeKind::Contour),
        (M::Key3, _) => Key::Mode(ModeKind::Shaded),
        (M::K, false) => Key::KDown,
        (M::K, true) => Key::KUp,
        (M::L, false) => Key::LDown,
        (M::L, true) => Key::LUp,
        (M::Left, _) => Key::Left,
        (M::Right, _) => Key::Right,
        (M::Up, _) => Key::Up,
        (M::Down, _) => Key::Down,
        (M::A, _) => Key::View(NamedView::Ap),
        (M::P, _) => Key::View(NamedView::Pa),
        (M::E, _) => Key::View(NamedView::LatLeft),
        (M::R, _) => Key::View(NamedView::LatRight),
        (M::X, _) => Key::View(NamedView::Axial),
        (M::Z, _) => Key::View(NamedView::AxialSuperior),
        (M::LeftBracket, false) => Key::LevelDown,
        (M::RightBracket, false) => Key::LevelUp,
        (M::LeftBracket, true) => Key::WindowNarrower,
        (M::RightBracket, true) => Key::WindowWider,
        (M::G, false) => Key::GammaDown,
        (M::G, true) => Key::GammaUp,
        (M::W, _) => Key::AutoWindow,
        (M::Key0, _) => Key::Centre,
        (M::S, _) => Key::Save,
        (M::Q | M::Escape, _) => Key::Quit,
        _ => return None,
    })
}

/// The window's mouse and keys since the last call, as events.
#[derive(Default)]
struct WindowInput {
    down: bool,
    last: Option<(f32, f32)>,
}

impl WindowInput {
    fn events(&mut self, w: &Window) -> Vec<Event> {
        let mut out = Vec::new();
        let shift = w.is_key_down(minifb::Key::LeftShift) || w.is_key_down(minifb::Key::RightShift);
        let pos = w.get_mouse_pos(MouseMode::Discard);
        let down = w.get_mouse_down(MouseButton::Left);
        if let Some((x, y)) = pos {
            let (x, y) = (x as f64, y as f64);
            if down && !self.down {
                out.push(Event::Press { x, y, shift });
            } else if down && self.last != pos {
                out.push(Event::Move { x, y });
            }
        }
        if !down && self.down {
            out.push(Event::Release);
        }
        self.down = down;
        self.last = pos;
        if let Some((_, dy)) = w.get_scroll_wheel() {
            if dy != 0.0 {
                out.push(Event::Wheel {
                    notches: dy.signum() as f64,
                });
            }
        }
        for k in w.get_keys_pressed(KeyRepeat::Yes) {
            if let Some(k) = key_of(k, shift) {
                out.push(Event::Key(k));
            }
        }
        out
    }
}

pub fn run(a: ViewCmdArgs) -> Result<()> {
    if a.mode.mode.len() != 1 {
        bail!("--mode: the viewer starts in one mode (keys 1, 2, 3 switch)");
    }
    if a.mode.depth_cue.is_some() {
        bail!("--depth-cue: the viewer renders plain X-ray projections");
    }
    let request = a.mode.request_keeping_all()?;
    let resolved = request.resolve()?;
    let replay = match &a.replay {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read the replay file", p.display()))?;
            Some(Replay::parse(&text, &p.display().to_string())?)
        }
        None => None,
    };
    if let Some(s) = &a.screenshot {
        crate::common::check_output_path(s)?;
    }
    if !a.save_dir.is_dir() {
        bail!("--save-dir {}: not a folder", a.save_dir.display());
    }
    let memory = match &a.memory {
        Some(m) => crate::render::size_arg("--memory", m)?,
        None => fvr_store::default_memory(),
    };
    let input = fvr::open_with(&a.input, &a.read.input_options())?;
    crate::common::print_input_notes(&a.input, &input, false);
    let grid = a.view.grid_for(input.dims(), input.spacing())?;
    let basis = a.view.basis()?;
    // The degrees: the starting mode's as asked, the others' defaults.
    let degree_of = |kind: ModeKind| -> Result<usize> {
        let r = if kind == request.kind {
            resolved.clone()
        } else {
            fvr::ModeRequest {
                kind,
                k: request.k,
                ..fvr::ModeRequest::new(kind)
            }
            .resolve()?
        };
        Ok(r.degree.map_or(0, |d| d.lmax))
    };
    let (lc, ls) = (degree_of(ModeKind::Contour)?, degree_of(ModeKind::Shaded)?);
    let state = ViewState {
        dir: basis.forward,
        up: basis.up,
        pixel: grid.pixel,
        width: grid.width,
        height: grid.height,
        pan: [0.0; 2],
        mode: request.kind,
        k: request.k,
        contour: Degree {
            store: lc,
            shown: lc,
        },
        shaded: Degree {
            store: ls,
            shown: ls,
        },
        light: request.light,
        display: Display::default(),
    };
    let scale = match a.window_scale {
        None if grid.width.max(grid.height) < 400 => Scale::X2,
        None | Some(1) => Scale::X1,
        Some(2) => Scale::X2,
        Some(4) => Scale::X4,
        Some(s) => bail!("--window-scale must be 1, 2 or 4, got {s}"),
    };
    let (w, h) = (grid.width, grid.height);
    let mut window = Window::new(
        "fvr view",
        w,
        h,
        WindowOptions {
            scale,
            ..Default::default()
        },
    )
    .map_err(|e| {
        anyhow::anyhow!(
            "fvr view needs a display and cannot open a window ({e}): is DISPLAY set? (without \
             a screen, run it under Xvfb: xvfb-run fvr view …)"
        )
    })?;
    window.set_target_fps(0);
    let mut options = SessionOptions::new(&a.input.display().to_string());
    options.base_mode = request.clone();
    options.still = a.quality;
    options.memory = memory;
    options.save_dir = a.save_dir.clone();
    options.settle = Duration::from_millis(a.settle_ms);
    if !(a.draft_budget_ms.is_finite() && a.draft_budget_ms > 0.0) {
        bail!("--draft-budget-ms must be a positive number of milliseconds");
    }
    options.draft_budget_ms = a.draft_budget_ms;
    let mut session = Session::start(input, state, options);
    let mut fb = vec![0u32; w * h];
    let started = Instant::now();
    let mut replay_origin = match &replay {
        Some(r) if !r.after_ready => Some(started),
        _ => None,
    };
    let mut replay = replay.unwrap_or_default();
    let mut cursor = 0;
    let mut mouse = WindowInput::default();
    let mut last_title = started - Duration::from_secs(1);
    let mut quitting: Option<Instant> = None;
    loop {
        let now = Instant::now();
        if !window.is_open() {
            session.input(&Event::Close, now);
        } else {
            for e in mouse.events(&window) {
                session.input(&e, now);
            }
        }
        if let Some(o) = replay_origin {
            let ms = now.duration_since(o).as_secs_f64() * 1e3;
            for e in replay.due(&mut cursor, ms) {
                session.input(&e, now);
            }
        }
        let tick = session.tick(now, Duration::from_millis(1));
        for m in &tick.messages {
            eprintln!("fvr: {m}");
        }
        for (exr, command) in &tick.saved {
            eprintln!("fvr: saved {}; to render it again:", exr.display());
            println!("{command}");
        }
        if let Some(f) = &tick.frame {
            if a.log {
                println!("{f}");
            }
            if replay_origin.is_none() && replay.after_ready {
                replay_origin = Some(Instant::now());
            }
        }
        if tick.redraw {
            session.compose(&mut fb, w, h);
            if window.is_open() {
                let _ = window.update_with_buffer(&fb, w, h);
            }
        } else if window.is_open() {
            window.update();
        }
        if now.duration_since(last_title) > Duration::from_millis(250) {
            window.set_title(&session.title());
            last_title = now;
        }
        if a.exit_after.is_some_and(|n| session.frames() >= n) || session.quit() {
            // Saves asked for are finished (they render on the background thread) unless
            // they take over a minute.
            let q = *quitting.get_or_insert(now);
            if session.saves_pending() == 0 || now.duration_since(q) > Duration::from_secs(60) {
                break;
            }
        }
    }
    if let Some(path) = &a.screenshot {
        session.compose(&mut fb, w, h);
        fvr_view::session::write_screenshot(path, &fb, w, h)?;
    }
    let failure = session.failure().map(str::to_string);
    eprintln!(
        "fvr: {} frames shown, {} render requests dropped (replaced before a worker took them)",
        session.frames(),
        session.dropped()
    );
    if let Some(n) = session.close(true) {
        eprintln!(
            "fvr: closed while preparing: {n} unfinished store file(s) removed, nothing left \
             half-written"
        );
    }
    match failure {
        Some(e) => bail!("{e}"),
        None => Ok(()),
    }
}
