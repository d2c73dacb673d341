//! `fvr view` in a real window under Xvfb: a replayed drag on the 128³ Shepp–Logan phantom in
//! contour mode, its frame log, a saved view against `fvr render` of the logged view, closing
//! mid-prepare, and screenshots. Skipped, saying so, where Xvfb is not installed
//! (`tools/test.sh` installs it as root; `FVR_REQUIRE_XVFB=1` makes its absence a failure).

mod common;

use common::{fvr, phantom, s, scratch, shared_data};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// An X server of the test's own on a free display number, killed on drop.
struct Xvfb {
    child: Child,
    display: String,
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts Xvfb, or None (printing why) where it is not installed.
fn xvfb() -> Option<Xvfb> {
    let found = Command::new("Xvfb")
        .arg("-help")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok();
    if !found {
        assert!(
            std::env::var_os("FVR_REQUIRE_XVFB").is_none(),
            "FVR_REQUIRE_XVFB is set but Xvfb is not installed"
        );
        eprintln!("SKIPPED: Xvfb is not installed (Debian: apt install xvfb): fvr view untested");
        return None;
    }
    // A display number of this test's own: the tests of this binary run in parallel, so each
    // takes the next number of a counter (from a base of this process's), skips numbers whose
    // lock file exists, and keeps a server only if it is still running once its socket is
    // there (an Xvfb that found its display taken exits, while the socket is another's).
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let base = 100 + (std::process::id() as usize % 100) * 8;
    for _ in 0..50 {
        let num = base + NEXT.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        if Path::new(&format!("/tmp/.X{num}-lock")).exists() {
            continue;
        }
        let display = format!(":{num}");
        let mut child = Command::new("Xvfb")
            .args([&display, "-screen", "0", "1024x768x24", "-nolisten", "tcp"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb starts");
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(10) {
            if let Ok(Some(_)) = child.try_wait() {
                break;
            }
            if Path::new(&format!("/tmp/.X11-unix/X{num}")).exists() {
                std::thread::sleep(Duration::from_millis(200));
                if let Ok(None) = child.try_wait() {
                    return Some(Xvfb { child, display });
                }
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = child.kill();
        let _ = child.wait();
    }
    panic!("Xvfb did not start on any of 50 display numbers");
}

/// `fvr view ARGS…` on `display`, in `dir`, with the tests' cache; its output.
fn view(x: &Xvfb, dir: &Path, args: &[&str]) -> Output {
    let out = fvr()
        .arg("view")
        .args(args)
        .env("DISPLAY", &x.display)
        .current_dir(dir)
        .output()
        .expect("fvr view runs");
    assert!(
        out.status.success(),
        "fvr view {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A replay: wait for the first frame, drag across the middle for `ms`, then `tail`.
fn drag_replay(path: &Path, ms: f64, tail: &[&str]) {
    let mut lines = vec!["ready".to_string(), "0 press 60 111".to_string()];
    let n = (ms / 8.0) as usize;
    for i in 1..=n {
        let f = i as f64 / n as f64;
        lines.push(format!(
            "{:.1} move {:.2} {:.2}",
            f * ms,
            60.0 + 100.0 * f,
            111.0 + 30.0 * f
        ));
    }
    lines.push(format!("{ms} release"));
    let mut t = ms;
    for e in tail {
        t += 400.0;
        lines.push(format!("{t} {e}"));
    }
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
}

fn field<'a>(line: &'a str, key: &str) -> &'a str {
    fvr_view::field(line, key).unwrap_or_else(|| panic!("no {key}= in {line}"))
}

fn demo_phantom(dir: &Path) -> PathBuf {
    let p = dir.join("sl128.nrrd");
    phantom(&p, "shepp-logan", &["--size", "128"]);
    p
}

#[test]
fn a_replayed_drag_drafts_then_shows_the_exact_frame_and_saves_what_render_writes() {
    let Some(x) = xvfb() else { return };
    let dir = scratch("e2e-view-drag");
    let input = demo_phantom(&dir);
    let replay = dir.join("drag.txt");
    drag_replay(&replay, 1500.0, &["key s", "close"]);
    let out = view(
        &x,
        &dir,
        &[
            s(&input),
            "--mode",
            "contour",
            "--log",
            "--replay",
            s(&replay),
        ],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let frames: Vec<&str> = stdout.lines().filter(|l| l.starts_with("frame=")).collect();
    // The first frame: the exact still frame of the starting view.
    assert_eq!(field(frames[0], "tier"), "still", "{}", frames[0]);
    assert_eq!(field(frames[0], "quality"), "exact");
    assert_eq!(field(frames[0], "kernel"), "es:8");
    assert_eq!(field(frames[0], "mode"), "contour");
    // Drafts while the drag moves, each a different view, es:5 f16.
    let drafts: Vec<&&str> = frames
        .iter()
        .filter(|l| field(l, "tier") == "draft")
        .collect();
    assert!(
        drafts.len() >= 20,
        "{} drafts in 1.5 s:\n{stdout}",
        drafts.len()
    );
    for d in &drafts {
        assert_eq!(
            (
                field(d, "quality"),
                field(d, "kernel"),
                field(d, "precision")
            ),
            ("draft", "es:5", "f16")
        );
    }
    assert_ne!(
        field(drafts[0], "dir"),
        field(drafts[drafts.len() - 1], "dir")
    );
    // Then the still frame of the last draft's view, exact.
    let last = frames.last().unwrap();
    assert_eq!(field(last, "tier"), "still", "{last}");
    assert_eq!(field(last, "quality"), "exact");
    assert_eq!(field(last, "dir"), field(drafts[drafts.len() - 1], "dir"));
    // The saved view's paste-back line renders the same pixels and the same attributes.
    let command = stdout
        .lines()
        .find(|l| l.starts_with("fvr render "))
        .unwrap_or_else(|| panic!("no paste-back line:\n{stdout}"));
    assert!(
        command.contains(&format!("--dir {}", field(last, "dir"))),
        "{command}"
    );
    assert!(
        command.contains(&format!("--pixel {} ", field(last, "pixel"))),
        "{command}"
    );
    let saved = dir.join("view-0001.exr");
    let again = dir.join("render.exr");
    let words: Vec<String> = command
        .split_whitespace()
        .skip(2) // fvr render
        .map(|w| {
            if w == "./view-0001.exr" {
                s(&again).to_string()
            } else {
                w.to_string()
            }
        })
        .collect();
    assert!(words.iter().any(|w| w == s(&again)), "{command}");
    let r = fvr()
        .arg("render")
        .args(&words)
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let (a, attrs_a) = fvr_exr::read_exr(&saved).unwrap();
    let (b, attrs_b) = fvr_exr::read_exr(&again).unwrap();
    assert_eq!((a.width, a.height), (b.width, b.height));
    assert!(
        a.data
            .iter()
            .zip(&b.data)
            .all(|(x, y)| x.to_bits() == y.to_bits()),
        "the saved view differs from fvr render of its line"
    );
    assert_eq!(attrs_a, attrs_b, "the same attributes");
}

#[test]
fn closing_the_window_mid_prepare_leaves_no_partial_store() {
    let Some(x) = xvfb() else { return };
    let dir = scratch("e2e-view-close");
    // 192³: its contour draft store takes ~4 s to prepare here (the 128³ demo's ~1.3 s in
    // core is too close to the close below).
    let input = dir.join("sl192.nrrd");
    phantom(&input, "shepp-logan", &["--size", "192"]);
    let cache = dir.join("cache");
    std::fs::create_dir_all(&cache).unwrap();
    let replay = dir.join("close.txt");
    // 1.5 s after the window opens, mid-prepare.
    std::fs::write(&replay, "1500 close\n").unwrap();
    let out = fvr()
        .args([
            "view",
            s(&input),
            "--mode",
            "contour",
            "--replay",
            s(&replay),
        ])
        .env("DISPLAY", &x.display)
        .env("FVR_CACHE", &cache)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("closed while preparing: 1 unfinished store file(s) removed"),
        "{err}"
    );
    let left: Vec<String> = std::fs::read_dir(&cache)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        left.iter().all(|n| n.starts_with(".lock-")),
        "the cache holds more than lock files: {left:?}"
    );
    // And the next render prepares a complete store there.
    let o = fvr()
        .args([
            "render",
            s(&input),
            "-o",
            s(&dir.join("x.exr")),
            "--mode",
            "contour",
            "--quality",
            "draft",
        ])
        .env("FVR_CACHE", &cache)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn without_a_display_the_viewer_says_so() {
    let dir = scratch("e2e-view-nodisplay");
    let input = demo_phantom(&dir);
    let out = fvr()
        .args(["view", s(&input)])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("fvr view needs a display"), "{err}");
}

/// The README's screenshots: the Shepp–Logan phantom in contour mode and the CT chest in
/// X-ray and contour modes, each the still frame after a short turn. Written to
/// `target/…/e2e-view-shots/` (copied into docs/images/ by hand).
#[test]
fn screenshots_of_the_phantom_and_the_ct_chest() {
    let Some(x) = xvfb() else { return };
    let dir = scratch("e2e-view-shots");
    let input = demo_phantom(&dir);
    let replay = dir.join("turn.txt");
    drag_replay(&replay, 400.0, &["close"]);
    let shot = dir.join("viewer-shepp-logan.png");
    view(
        &x,
        &dir,
        &[
            s(&input),
            "--mode",
            "contour",
            "--replay",
            s(&replay),
            "--screenshot",
            s(&shot),
        ],
    );
    let png = std::fs::read(&shot).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let chest = shared_data().map(|d| d.join("ctchest/CTChest4.nrrd"));
    let Some(chest) = chest.filter(|p| p.exists()) else {
        eprintln!(
            "SKIPPED: ../shared/data/ctchest/CTChest4.nrrd is absent: no CT chest screenshot"
        );
        return;
    };
    // The first frame of each: the exact still frame of the AP view.
    for mode in ["xray", "contour"] {
        let shot = dir.join(format!("viewer-ctchest-{mode}.png"));
        view(
            &x,
            &dir,
            &[
                s(&chest),
                "--view",
                "ap",
                "--mode",
                mode,
                "--exit-after",
                "1",
                "--screenshot",
                s(&shot),
            ],
        );
        assert!(shot.exists());
    }
}

/// Runs `xdotool ARGS…` on `display` (its stderr, which warns about the missing window
/// manager, dropped).
fn xdotool(x: &Xvfb, args: &[&str]) -> String {
    let o = Command::new("xdotool")
        .args(args)
        .env("DISPLAY", &x.display)
        .stderr(Stdio::null())
        .output()
        .expect("xdotool runs");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The window's own events, not a replay: xdotool drags with the real pointer (XTest) and
/// types `q`; the log shows drafts, then the exact frame, and the viewer quits cleanly.
#[test]
fn a_drag_with_the_x_pointer_turns_the_volume_and_q_quits() {
    let Some(x) = xvfb() else { return };
    if Command::new("xdotool").arg("version").output().is_err() {
        assert!(
            std::env::var_os("FVR_REQUIRE_XDOTOOL").is_none(),
            "FVR_REQUIRE_XDOTOOL is set but xdotool is not installed"
        );
        eprintln!("SKIPPED: xdotool is not installed (Debian: apt install xdotool): the window's own input is untested");
        return;
    }
    let dir = scratch("e2e-view-xdotool");
    let input = demo_phantom(&dir);
    let log = dir.join("log.txt");
    let mut child = fvr()
        .args(["view", s(&input), "--mode", "contour", "--log"])
        .env("DISPLAY", &x.display)
        .current_dir(&dir)
        .stdout(std::fs::File::create(&log).unwrap())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let wait_for = |what: &dyn Fn(&str) -> bool| {
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(120) {
            if what(&std::fs::read_to_string(&log).unwrap_or_default()) {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!(
            "timed out:\n{}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
    };
    wait_for(&|l| l.contains("tier=still"));
    let window = xdotool(&x, &["search", "--name", "fvr view"]);
    let window = window
        .lines()
        .next()
        .expect("the viewer's window")
        .to_string();
    xdotool(&x, &["mousemove", "--window", &window, "100", "200"]);
    xdotool(&x, &["mousedown", "1"]);
    for i in 1..=20 {
        let px = (100 + 8 * i).to_string();
        xdotool(&x, &["mousemove", "--window", &window, &px, "200"]);
        std::thread::sleep(Duration::from_millis(20));
    }
    xdotool(&x, &["mouseup", "1"]);
    wait_for(&|l| {
        let frames: Vec<&str> = l.lines().filter(|l| l.starts_with("frame=")).collect();
        frames.len() > 2 && frames.last().is_some_and(|f| f.contains("tier=still"))
    });
    xdotool(&x, &["key", "--window", &window, "q"]);
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if t0.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("q did not quit the viewer");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success());
    let text = std::fs::read_to_string(&log).unwrap();
    let frames: Vec<&str> = text.lines().filter(|l| l.starts_with("frame=")).collect();
    let drafts: Vec<&&str> = frames
        .iter()
        .filter(|l| field(l, "tier") == "draft")
        .collect();
    assert!(!drafts.is_empty(), "{text}");
    assert_ne!(
        field(frames[0], "dir"),
        field(frames[frames.len() - 1], "dir"),
        "the drag turned the view"
    );
    assert_eq!(field(frames[frames.len() - 1], "quality"), "exact");
}
