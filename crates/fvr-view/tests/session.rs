//! The viewer's session without a window: stores obtained in the background, drafts while a
//! drag moves the view, the still frame after it, saving, the framebuffer.

use fvr::{ModeKind, NamedView};
use fvr_testkit::TempDir;
use fvr_view::{Degree, Display, Event, Session, SessionOptions, Tier, ViewState};
use std::time::{Duration, Instant};

fn state(mode: ModeKind, size: usize) -> ViewState {
    let mut s = ViewState {
        dir: [0.0; 3],
        up: [0.0; 3],
        pixel: 1.0,
        width: size,
        height: size,
        pan: [0.0; 2],
        mode,
        k: 8,
        contour: Degree { store: 4, shown: 4 },
        shaded: Degree { store: 2, shown: 2 },
        light: None,
        display: Display::default(),
    };
    s.named(NamedView::Ap);
    s
}

/// Ticks until `done` holds for a shown frame (at most 120 s), returning every logged frame.
fn run_until(
    s: &mut Session,
    mut done: impl FnMut(&fvr_view::FrameLog) -> bool,
) -> Vec<fvr_view::FrameLog> {
    let t0 = Instant::now();
    let mut frames = Vec::new();
    while t0.elapsed() < Duration::from_secs(120) {
        let t = s.tick(Instant::now(), Duration::from_millis(2));
        assert!(s.failure().is_none(), "{:?} {:?}", s.failure(), t.messages);
        if let Some(f) = t.frame {
            let stop = done(&f);
            frames.push(f);
            if stop {
                return frames;
            }
        }
    }
    panic!("no such frame in 120 s: {frames:?}");
}

fn session(dir: &TempDir, mode: ModeKind) -> Session {
    let volume = fvr_phantom::shepp_logan([40; 3], [1.0; 3]).unwrap();
    let input = fvr::Input::from_volume(volume);
    let mut o = SessionOptions::new("phantom");
    o.cache = fvr::Cache::Dir(dir.join("cache"));
    o.save_dir = dir.path().to_path_buf();
    o.settle = Duration::from_millis(30);
    Session::start(input, state(mode, 71), o)
}

#[test]
fn a_drag_shows_drafts_then_the_exact_frame_of_the_last_view() {
    let dir = TempDir::new("view-session");
    let mut s = session(&dir, ModeKind::Contour);
    // The first frame is the still frame of the first view.
    let first = run_until(&mut s, |f| f.tier == Tier::Still);
    let f0 = first.last().unwrap();
    assert_eq!(
        (f0.quality, f0.kernel.as_str(), f0.pad),
        (fvr::Quality::Exact, "es:8", 1.5)
    );
    assert_eq!((f0.k, f0.lmax, f0.width), (Some(8), Some(4), 71));
    assert!(!s.preparing());
    // A drag: a move every 5 ms for 0.3 s.
    let t0 = Instant::now();
    s.input(
        &Event::Press {
            x: 20.0,
            y: 35.0,
            shift: false,
        },
        t0,
    );
    let mut drafts = 0;
    let mut i = 0;
    while t0.elapsed() < Duration::from_millis(300) {
        i += 1;
        s.input(
            &Event::Move {
                x: 20.0 + i as f64 * 0.5,
                y: 35.0,
            },
            Instant::now(),
        );
        let t = s.tick(Instant::now(), Duration::from_millis(5));
        if let Some(f) = t.frame {
            assert_eq!(f.tier, Tier::Draft, "no still frame while moving: {f}");
            assert_eq!(
                (f.quality, f.kernel.as_str(), f.precision.as_str()),
                (fvr::Quality::Draft, "es:5", "f16")
            );
            drafts += 1;
        }
    }
    s.input(&Event::Release, Instant::now());
    assert!(drafts > 0);
    let last_view = (s.state.dir, s.state.up);
    assert_ne!(last_view.0, f0.dir);
    let after = run_until(&mut s, |f| f.tier == Tier::Still);
    let still = after.last().unwrap();
    assert_eq!(
        (still.dir, still.up),
        last_view,
        "the still frame is of the last view"
    );
    assert!(
        still.since_input_ms.unwrap() >= 30.0,
        "after the settle time: {still}"
    );
    // The framebuffer shows it: a tone-mapped image, not black.
    let mut fb = vec![0u32; 71 * 71];
    s.compose(&mut fb, 71, 71);
    assert!(fb.iter().any(|&p| p != 0));
    // Panning moves it; pixels outside the image are black.
    s.state.pan = [100.0, 0.0];
    s.compose(&mut fb, 71, 71);
    assert!(fb.iter().all(|&p| p == 0));
    s.close(false);
}

#[test]
fn a_saved_view_is_what_the_paste_back_render_writes() {
    let dir = TempDir::new("view-save");
    let mut s = session(&dir, ModeKind::Xray);
    run_until(&mut s, |f| f.tier == Tier::Still);
    s.input(&Event::Key(fvr_view::Key::Save), Instant::now());
    assert_eq!(s.saves_pending(), 1);
    let t0 = Instant::now();
    let (exr, command) = loop {
        let t = s.tick(Instant::now(), Duration::from_millis(5));
        if let Some(saved) = t.saved.into_iter().next() {
            break saved;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "{:?}", s.failure());
    };
    assert_eq!(s.saves_pending(), 0);
    assert_eq!(exr, dir.join("view-0001.exr"));
    assert!(command.starts_with("fvr render phantom -o "), "{command}");
    assert!(
        command
            .contains("--mode xray --dir 0,1,0 --up 0,0,1 --size 71x71 --pixel 1 --quality exact"),
        "{command}"
    );
    let (img, attrs) = fvr_exr::read_exr(&exr).unwrap();
    assert_eq!((img.width, img.height), (71, 71));
    let names: Vec<&str> = attrs.iter().map(|(n, _)| n.as_str()).collect();
    for a in [
        "fvrMode",
        "fvrInterp",
        "fvrPad",
        "fvrInput",
        "fvrStore",
        "fvrDir",
    ] {
        assert!(names.contains(&a), "{a} missing from {names:?}");
    }
    s.close(false);
}

#[test]
fn switching_modes_obtains_their_stores_in_the_background() {
    let dir = TempDir::new("view-modes");
    let mut s = session(&dir, ModeKind::Xray);
    run_until(&mut s, |f| f.tier == Tier::Still);
    s.input(
        &Event::Key(fvr_view::Key::Mode(ModeKind::Shaded)),
        Instant::now(),
    );
    assert!(s.preparing());
    let f = run_until(&mut s, |f| {
        f.tier == Tier::Still && f.mode == ModeKind::Shaded
    });
    assert_eq!(f.last().unwrap().lmax, Some(2));
    assert!(
        s.title()
            .starts_with("fvr view — shaded L=2/2 — still es:8 pad 1.5 f32"),
        "{}",
        s.title()
    );
    s.close(false);
}

/// A session whose input is the store `name` in `dir`, prepared from a Shepp–Logan phantom of
/// `size`³ with `opts` at the exact setting's kernel and pad.
fn session_on_store(
    dir: &TempDir,
    size: usize,
    name: &str,
    opts: fvr_store::PrepareOptions,
    state: ViewState,
) -> Session {
    let volume = fvr_phantom::shepp_logan([size; 3], [1.0; 3]).unwrap();
    let exact = fvr::AccuracyRequest::Quality(fvr::Quality::Exact)
        .resolve()
        .unwrap();
    let opts = fvr_store::PrepareOptions {
        pad: exact.pad,
        kernel: exact.kernel,
        ..opts
    };
    let store = dir.join(name);
    fvr::prepare(
        &fvr::Input::from_volume(volume),
        &opts,
        &fvr::StoreTarget::File(store.clone()),
    )
    .unwrap();
    let mut o = SessionOptions::new(name);
    o.cache = fvr::Cache::Dir(dir.join("cache"));
    Session::start(fvr::open(&store).unwrap(), state, o)
}

/// A store shaped by a turntable serves its views only: the viewer, which turns to any view,
/// refuses it with a message naming the file, before any frame.
#[test]
fn a_store_shaped_by_views_is_refused_with_a_message() {
    let dir = TempDir::new("view-turntable-store");
    let mode = fvr::ModeRequest::new(ModeKind::Contour).resolve().unwrap();
    let views = fvr::turntable(24, [0.0, 0.0, 1.0], 0.0).unwrap();
    let c = fvr::combination_for(&mode, &views).expect("a turntable's few bands");
    let opts = fvr_store::PrepareOptions {
        bands: c.bands(),
        combination: Some(c),
        ..Default::default()
    };
    let mut s = session_on_store(
        &dir,
        24,
        "turntable.fvrs",
        opts,
        state(ModeKind::Contour, 41),
    );
    let t0 = Instant::now();
    while s.failure().is_none() && t0.elapsed() < Duration::from_secs(60) {
        let t = s.tick(Instant::now(), Duration::from_millis(5));
        assert!(t.frame.is_none(), "a frame from a turntable store");
    }
    let why = s.failure().expect("refused").to_string();
    assert!(
        why.contains("turntable.fvrs") && why.contains("combined for a set of views"),
        "{why}"
    );
    s.close(false);
}

#[test]
fn a_mode_the_input_store_cannot_serve_falls_back_to_the_mode_on_screen() {
    let dir = TempDir::new("view-store-input");
    let opts = fvr_store::PrepareOptions {
        bands: vec![fvr::Band::Density],
        ..Default::default()
    };
    let mut s = session_on_store(&dir, 40, "xray.fvrs", opts, state(ModeKind::Xray, 71));
    run_until(&mut s, |f| f.tier == Tier::Still);
    s.input(
        &Event::Key(fvr_view::Key::Mode(ModeKind::Contour)),
        Instant::now(),
    );
    let t0 = Instant::now();
    let mut said = Vec::new();
    while s.state.mode == ModeKind::Contour && t0.elapsed() < Duration::from_secs(60) {
        said.extend(s.tick(Instant::now(), Duration::from_millis(5)).messages);
    }
    assert_eq!(s.state.mode, ModeKind::Xray, "{said:?}");
    assert!(!s.quit() && s.failure().is_none());
    assert!(
        said.iter()
            .any(|m| m.contains("xray.fvrs") && m.ends_with("back to xray mode")),
        "{said:?}"
    );
    let f = run_until(&mut s, |f| f.tier == Tier::Still);
    assert_eq!(f.last().unwrap().mode, ModeKind::Xray);
    s.close(false);
}
