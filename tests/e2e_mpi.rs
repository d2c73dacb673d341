//! `mpirun -n 2 fvr prepare|render` (the binary built with `--features mpi`): the store two
//! ranks prepare equals the single-process one, a render shared by two ranks writes the
//! single-process sequence, and a rank that dies or fails mid-prepare leaves no store a
//! render would trust. Skipped, saying why, where `mpirun` or the MPI build is missing
//! (`tools/test.sh` installs Open MPI as root and runs these with the MPI build).

mod common;

use common::*;
use std::path::Path;
use std::process::{Command, Output};

/// Why these tests cannot run here, if they cannot.
fn missing() -> Option<String> {
    let version = fvr().arg("--version").output().expect("fvr runs");
    if !String::from_utf8_lossy(&version.stdout).contains("features: mpi") {
        return Some(format!(
            "{} was built without MPI (cargo build --release --features mpi)",
            env!("CARGO_BIN_EXE_fvr")
        ));
    }
    match Command::new("mpirun").arg("--version").output() {
        Ok(o) if o.status.success() => None,
        _ => Some("mpirun is not installed (Debian: openmpi-bin libopenmpi-dev)".into()),
    }
}

macro_rules! require_mpi {
    () => {
        if let Some(why) = missing() {
            // tools/test.sh sets it where it installed MPI and built fvr with it.
            assert!(
                std::env::var_os("FVR_REQUIRE_MPI").is_none(),
                "FVR_REQUIRE_MPI is set but {why}"
            );
            eprintln!("skipped: {why}");
            return;
        }
    };
}

/// `mpirun --oversubscribe --allow-run-as-root`, without Open MPI's single-copy shared
/// memory (cross-memory attach needs ptrace rights that containers often deny; the tests
/// must not depend on them).
fn mpirun_command() -> Command {
    let mut c = Command::new("mpirun");
    c.args(["--oversubscribe", "--allow-run-as-root"])
        .env("OMPI_MCA_btl_vader_single_copy_mechanism", "none");
    c
}

/// `mpirun -n RANKS fvr ARGS…` in `dir`, with extra environment.
fn mpirun(ranks: usize, dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = mpirun_command();
    c.arg("-n")
        .arg(ranks.to_string())
        .arg(env!("CARGO_BIN_EXE_fvr"))
        .args(args)
        .current_dir(dir)
        .env(
            "FVR_CACHE",
            Path::new(env!("CARGO_TARGET_TMPDIR")).join("fvr-cache"),
        );
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("mpirun runs")
}

fn fvr_in(dir: &Path, args: &[&str]) -> Output {
    let out = fvr()
        .args(args)
        .current_dir(dir)
        .output()
        .expect("fvr runs");
    assert!(out.status.success(), "fvr {args:?}:\n{}", stderr(&out));
    out
}

fn ok(o: Output, what: &str) -> String {
    let e = stderr(&o);
    assert!(o.status.success(), "{what} failed:\n{e}");
    e
}

/// The header, bricks and index of a store file (everything before its manifest).
fn bricks_and_index(path: &Path) -> Vec<u8> {
    let b = std::fs::read(path).unwrap();
    let f = &b[b.len() - 64..];
    let index = u64::from_le_bytes(f[0..8].try_into().unwrap()) as usize;
    let count = u64::from_le_bytes(f[8..16].try_into().unwrap()) as usize;
    b[..index + 24 * count].to_vec()
}

/// Every file of `dir`, sorted, with its bytes.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .filter(|e| e.path().is_file())
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

const BANDS: [&str; 4] = ["--modes", "xray,contour", "--lmax", "2"];

/// A 128³ volume streamed from a `.fvol` (each rank reads its planes), X-ray and contour
/// bands, under a budget the single-process in-core transform (976 MB) does not fit, so the
/// single process runs out of core: the two-rank store's header, bricks and index are byte
/// for byte the single-process store's, and so its renders are bit for bit the same. A
/// turntable rendered by two ranks is the single-process sequence, file for file.
#[test]
fn two_ranks_prepare_the_single_process_store_and_render_its_sequence() {
    require_mpi!();
    let d = scratch("mpi-equal");
    phantom(
        &d.join("v.nrrd"),
        "gaussians",
        &["--size", "128", "--seed", "4"],
    );
    fvr_in(&d, &["ingest", "v.nrrd", "-o", "v.fvol"]);
    let (one, two) = (d.join("one"), d.join("two"));
    std::fs::create_dir_all(&one).unwrap();
    std::fs::create_dir_all(&two).unwrap();
    let memory = ["--memory", "600MiB"];
    let single = fvr_in(
        &d,
        &[
            &["prepare", "v.fvol", "-o", "one/s.fvrs"][..],
            &BANDS,
            &memory,
        ]
        .concat(),
    );
    assert!(
        stderr(&single).contains("out-of-core"),
        "{}",
        stderr(&single)
    );
    let log = ok(
        mpirun(
            2,
            &d,
            &[
                &["prepare", "v.fvol", "-o", "two/s.fvrs"][..],
                &BANDS,
                &memory,
            ]
            .concat(),
            &[],
        ),
        "mpirun -n 2 fvr prepare",
    );
    assert!(
        log.contains("on 2 rank(s), slab-decomposed") && log.contains("rank 1: planes 64..128"),
        "{log}"
    );
    let info = fvr_in(&two, &["info", "s.fvrs"]);
    assert!(
        String::from_utf8_lossy(&info.stdout).contains("distributed"),
        "{}",
        String::from_utf8_lossy(&info.stdout)
    );
    assert!(
        bricks_and_index(&one.join("s.fvrs")) == bricks_and_index(&two.join("s.fvrs")),
        "the two-rank store's bricks differ from the single-process store's"
    );
    // Renders of the two stores, each named s.fvrs in its own folder: identical files.
    for dir in [&one, &two] {
        fvr_in(dir, &["render", "s.fvrs", "-o", "ap.exr", "--view", "ap"]);
        fvr_in(
            dir,
            &[
                "render",
                "s.fvrs",
                "-o",
                "c.exr",
                "--mode",
                "contour",
                "--lmax",
                "2",
                "--turntable",
                "3",
                "--png",
                "c.png",
            ],
        );
    }
    let (a, b) = (files(&one), files(&two));
    assert_eq!(a.len(), 1 + 1 + 3 + 3);
    for ((na, ba), (nb, bb)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        if na.ends_with(".fvrs") {
            continue;
        }
        assert!(ba == bb, "{na} differs between the stores' renders");
    }
    // The same turntable rendered by two ranks: the single-process files, byte for byte.
    let shared = two.join("shared");
    std::fs::create_dir_all(&shared).unwrap();
    let log = ok(
        mpirun(
            2,
            &two,
            &[
                "render",
                "s.fvrs",
                "-o",
                "shared/c.exr",
                "--mode",
                "contour",
                "--lmax",
                "2",
                "--turntable",
                "3",
                "--png",
                "shared/c.png",
            ],
            &[],
        ),
        "mpirun -n 2 fvr render",
    );
    assert!(log.contains("2 ranks render the 3 views"), "{log}");
    let mine: Vec<(String, Vec<u8>)> = files(&two)
        .into_iter()
        .filter(|(n, _)| n.starts_with("c."))
        .collect();
    assert_eq!(files(&shared), mine);
}

/// A store shaped by a turntable (`prepare --turntable`), prepared by two ranks: its combined
/// bands are byte for byte those of the single process's out-of-core transform.
#[test]
fn two_ranks_prepare_the_turntable_store_of_one_process() {
    require_mpi!();
    let d = scratch("mpi-turntable");
    phantom(&d.join("v.nrrd"), "shepp-logan", &["--size", "24"]);
    let (one, two) = (d.join("one"), d.join("two"));
    std::fs::create_dir_all(&one).unwrap();
    std::fs::create_dir_all(&two).unwrap();
    let shape = [
        "--modes",
        "contour",
        "--lmax",
        "8",
        "--turntable",
        "24",
        "--elevation",
        "0",
    ];
    let single = fvr_in(
        &d,
        &[
            &["prepare", "v.nrrd", "-o", "one/t.fvrs"][..],
            &shape,
            &["--transform", "out-of-core"],
        ]
        .concat(),
    );
    assert!(
        stderr(&single).contains("prepared 9 band(s)"),
        "{}",
        stderr(&single)
    );
    let log = ok(
        mpirun(
            2,
            &d,
            &[&["prepare", "v.nrrd", "-o", "two/t.fvrs"][..], &shape].concat(),
            &[("FVR_PROGRESS_INTERVAL", "0")],
        ),
        "mpirun -n 2 fvr prepare --turntable",
    );
    assert!(log.contains("span 9 of the mode's 45 bands"), "{log}");
    // Progress, from rank 0 only: plain lines for each of the three steps.
    for step in [
        "distributed 1/4: x, y FFTs of this rank's",
        "distributed 3/4: z FFTs of this rank's",
        "distributed 2/4: all-to-all of 9 band(s) over 2 rank(s): done in",
        "distributed 4/4: this rank's",
    ] {
        assert!(log.contains(step), "{step}: {log}");
    }
    assert_eq!(
        log.matches("distributed 2/4: all-to-all of 9 band(s) over 2 rank(s): done in")
            .count(),
        1,
        "{log}"
    );
    assert!(
        bricks_and_index(&one.join("t.fvrs")) == bricks_and_index(&two.join("t.fvrs")),
        "the two-rank turntable store's bricks differ from the single-process store's"
    );
}

/// Rank 1 aborting (as if killed) after its slab transforms: the job fails naming rank 1, no
/// store is left under the name, a render of it fails, and `fvr cache gc` removes the
/// temporary file rank 0 had begun. Rank 1 reporting an error instead: the job fails with
/// its error, naming it, and rank 0 removes the temporary file itself.
#[test]
fn a_rank_that_dies_or_fails_mid_prepare_leaves_no_trusted_store() {
    require_mpi!();
    let d = scratch("mpi-fault");
    phantom(&d.join("v.nrrd"), "shepp-logan", &["--size", "48"]);
    let hidden = |d: &Path| -> Vec<String> {
        std::fs::read_dir(d)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect()
    };
    let args = [&["prepare", "v.nrrd", "-o", "s.fvrs"][..], &BANDS].concat();

    let died = mpirun(2, &d, &args, &[("FVR_TEST_RANK_FAULT", "1:abort")]);
    let e = stderr(&died);
    assert!(!died.status.success(), "{e}");
    assert!(e.contains("rank 1"), "{e}");
    assert!(!d.join("s.fvrs").exists(), "{e}");
    let render = fvr()
        .args(["render", "s.fvrs", "-o", "x.exr"])
        .current_dir(&d)
        .output()
        .unwrap();
    assert!(!render.status.success());
    let left = hidden(&d);
    if !left.is_empty() {
        // Its writer (rank 0) is dead: the cache's gc takes it.
        assert!(
            left.iter().all(|n| n.starts_with(".s.fvrs.tmp-")),
            "{left:?}"
        );
        // mpirun may return while it still ends rank 0, whose live temporary file gc keeps.
        for n in &left {
            let pid = n[".s.fvrs.tmp-".len()..].split('-').next().unwrap();
            let proc = Path::new("/proc").join(pid);
            for _ in 0..200 {
                if !proc.exists() {
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
        }
        let gc = fvr()
            .args(["cache", "gc"])
            .env("FVR_CACHE", &d)
            .output()
            .unwrap();
        assert!(gc.status.success(), "{}", stderr(&gc));
        assert!(
            hidden(&d).is_empty(),
            "{:?} after gc:\n{}",
            hidden(&d),
            stderr(&gc)
        );
    }

    let failed = mpirun(2, &d, &args, &[("FVR_TEST_RANK_FAULT", "1:error")]);
    let e = stderr(&failed);
    assert!(!failed.status.success(), "{e}");
    assert!(
        e.contains("on 1 of 2 ranks; no store was written: rank 1: ")
            && e.contains("FVR_TEST_RANK_FAULT"),
        "{e}"
    );
    assert!(
        !d.join("s.fvrs").exists() && hidden(&d).is_empty(),
        "{:?}",
        hidden(&d)
    );

    // kill -9 of rank 1 once rank 0 has begun the store file (a 96³ volume, so the ranks are
    // still transforming): the job fails naming rank 1, and no store is left.
    phantom(&d.join("w.nrrd"), "gaussians", &["--size", "96"]);
    let job = mpirun_command()
        .args(["-n", "2"])
        .arg(env!("CARGO_BIN_EXE_fvr"))
        .args([&["prepare", "w.nrrd", "-o", "k.fvrs"][..], &BANDS].concat())
        .current_dir(&d)
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut killed = None;
    for _ in 0..1200 {
        let begun = hidden(&d).iter().any(|n| n.starts_with(".k.fvrs.tmp-"));
        if let (true, Some(pid)) = (begun, rank_pid(job.id(), 1)) {
            Command::new("kill")
                .args(["-9", &pid.to_string()])
                .status()
                .unwrap();
            killed = Some(pid);
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let out = job.wait_with_output().unwrap();
    let e = stderr(&out);
    assert!(killed.is_some(), "rank 1 was never seen running:\n{e}");
    assert!(!out.status.success(), "{e}");
    // Open MPI: "mpirun noticed that process rank 1 with PID … exited on signal 9 (Killed)".
    assert!(e.contains("rank 1") && e.contains("signal 9"), "{e}");
    assert!(!d.join("k.fvrs").exists(), "{e}");

    // And without a fault the same command makes the store.
    ok(mpirun(2, &d, &args, &[]), "mpirun -n 2 fvr prepare");
    fvr_in(&d, &["render", "s.fvrs", "-o", "x.exr"]);
}

/// The process id of rank `rank` among the children of `mpirun` (Open MPI starts the ranks of
/// a local job as its children, with `OMPI_COMM_WORLD_RANK` in their environment).
fn rank_pid(mpirun: u32, rank: usize) -> Option<u32> {
    let want = format!("OMPI_COMM_WORLD_RANK={rank}");
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: u32 = e.file_name().to_str()?.parse().ok()?;
        let stat = std::fs::read_to_string(e.path().join("stat")).ok()?;
        // The parent is the 2nd field after the parenthesised command name.
        let ppid: u32 = stat
            .rsplit_once(')')?
            .1
            .split_whitespace()
            .nth(1)?
            .parse()
            .ok()?;
        let env = std::fs::read(e.path().join("environ")).ok()?;
        (ppid == mpirun && env.split(|&b| b == 0).any(|v| v == want.as_bytes())).then_some(pid)
    })
}
