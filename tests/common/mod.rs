//! Helpers shared by the end-to-end tests: running the binary, scratch directories, the
//! optional `../shared` data.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `fvr` binary cargo built for these tests, with its store cache inside the target
/// directory (never the user's ~/.cache).
pub fn fvr() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fvr"));
    c.env(
        "FVR_CACHE",
        Path::new(env!("CARGO_TARGET_TMPDIR")).join("fvr-cache"),
    );
    c
}

/// Runs `fvr` with `args`; returns the output.
pub fn run(args: &[&str]) -> Output {
    fvr().args(args).output().expect("the fvr binary runs")
}

/// A finished command's stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs `fvr` and panics with its stderr unless it succeeds.
pub fn run_ok(args: &[&str]) -> Output {
    let out = run(args);
    assert!(
        out.status.success(),
        "fvr {:?} failed:\n{}",
        args,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A fresh scratch directory under the target directory, removed and recreated per call.
pub fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[allow(unused_imports)]
pub use fvr_testkit::{rel_l2, shared_data};

pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs `fvr phantom KIND ARGS… -o PATH` (a NRRD).
pub fn phantom(path: &Path, kind: &str, args: &[&str]) {
    let mut all = vec!["phantom", kind];
    all.extend_from_slice(args);
    all.extend_from_slice(&["-o", s(path)]);
    run_ok(&all);
}

/// `fvr phantom gaussians --size SIZE --seed SEED` to `path`; SIZE is `N` or `XxYxZ`.
pub fn gaussians_nrrd(path: &Path, size: &str, seed: u64) {
    phantom(
        path,
        "gaussians",
        &["--size", size, "--seed", &seed.to_string()],
    );
}

/// Whether any frame `OUT.NNNN.ext` of a sequence named after `out` exists.
pub fn frame_exists(out: &Path) -> bool {
    (0..16).any(|i| fvr::frame_path(out, i).exists())
}

/// Whether PyPI OpenEXR can check files (python3 imports OpenEXR and numpy). `tools/test.sh`
/// installs it and sets FVR_REQUIRE_OPENEXR=1: there a missing module fails the test instead
/// of skipping it.
pub fn openexr_available() -> bool {
    let required = std::env::var("FVR_REQUIRE_OPENEXR").as_deref() == Ok("1");
    let available = Command::new("python3")
        .args(["-c", "import OpenEXR, numpy"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(
        available || !required,
        "FVR_REQUIRE_OPENEXR=1 but python3 cannot import OpenEXR and numpy"
    );
    if !available {
        eprintln!("skipping the PyPI OpenEXR check: python3 OpenEXR is not installed");
    }
    available
}

/// Peak resident set of the largest child waited for so far, in bytes (Linux reports KiB).
/// A test reading it must be alone in its binary: any other child would disturb it.
#[cfg(target_os = "linux")]
pub fn children_peak_rss() -> u64 {
    // SAFETY: getrusage writes one `rusage` into the zeroed struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut u) };
    assert_eq!(rc, 0, "getrusage failed");
    u.ru_maxrss as u64 * 1024
}
