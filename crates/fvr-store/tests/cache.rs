//! The cache directory: lookup (exact and superset), crash safety, concurrent prepares, gc,
//! quarantine of damaged stores.

mod common;

use common::*;
use fvr_render::RenderMode;
use fvr_sh::GradientOperator;
use fvr_spectrum::Band;
use fvr_store::{
    find_in_dir, gc_cache, list_cache, prepare_cached_in, prepare_in_cache, CacheRequest, Input,
    Precision, PrepareOptions, Reuse, SpectrumStore, Transform, QUARANTINE_PREFIX,
};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, SystemTime};

fn opts(bands: Vec<Band>) -> PrepareOptions {
    PrepareOptions {
        bands,
        memory: 1 << 30,
        ..Default::default()
    }
}

fn contour(lmax: usize) -> Vec<Band> {
    RenderMode::Contour {
        k: 8,
        lmax,
        window: fvr_sh::ShWindow::None,
    }
    .bands()
}

#[test]
fn finds_exact_and_superset_stores() {
    let dir = TempDir::new("lookup");
    let vol = volume([12, 11, 10], [1.0, 1.0, 1.5], 1);
    let big = [vec![Band::Density], contour(6)].concat();
    let built = prepare_cached_in(dir.path(), &Input::Memory(&vol), &opts(big.clone())).unwrap();
    assert!(built.built.is_some());
    // The same request again: found, not rebuilt.
    let again = prepare_cached_in(dir.path(), &Input::Memory(&vol), &opts(big)).unwrap();
    assert!(again.built.is_none());
    assert_eq!(again.path, built.path);

    let find = |o: &PrepareOptions| find_in_dir(dir.path(), &CacheRequest::new(&vol, o));
    // Supersets serve smaller requests: L = 6 serves L = 4, the density band serves X-ray.
    assert_eq!(find(&opts(contour(4))), Some(built.path.clone()));
    // And render what a store of just those bands renders, to rounding: the x pass pairs
    // each band with a neighbour of its kind, which differs between the two stores (Sh(4, 4)
    // and Sh(6, −6) in the L = 6 store; Sh(4, 4) alone in the L = 4 one), so not bit for bit.
    let l4 = RenderMode::Contour {
        k: 8,
        lmax: 4,
        window: fvr_sh::ShWindow::None,
    };
    let small_dir = TempDir::new("lookup-l4");
    let small =
        prepare_cached_in(small_dir.path(), &Input::Memory(&vol), &opts(contour(4))).unwrap();
    let image = |path: &Path| {
        use fvr_spectrum::SpectrumSource;
        let store = SpectrumStore::open(path).unwrap();
        let basis = fvr_geometry::ViewBasis::new([0.3, -0.5, 0.8], None).unwrap();
        let grid = fvr_geometry::ImageGrid::default_for(vol.extent(), vol.spacing(), None).unwrap();
        let weights = l4.weights(&basis, &store.meta().bands).unwrap();
        fvr_render::Projector::new()
            .render(&store, &weights, &basis, &grid)
            .unwrap()
            .data
    };
    let (from_big, from_small) = (image(&built.path), image(&small.path));
    assert!(from_small.iter().any(|v| *v != 0.0));
    let err = fvr_testkit::rel_l2(&from_big, &from_small);
    assert!(err < 1e-6, "the L = 6 store's L = 4 image is {err:e} off");
    assert_eq!(find(&opts(vec![Band::Density])), Some(built.path.clone()));
    // X-ray does not care about the gradient operator; contours do.
    let sobel = |b| PrepareOptions {
        gradient: GradientOperator::Sobel,
        ..opts(b)
    };
    assert_eq!(find(&sobel(vec![Band::Density])), Some(built.path.clone()));
    assert_eq!(find(&sobel(contour(4))), None);
    // Anything else that changes the samples does not match.
    assert_eq!(find(&opts(contour(8))), None);
    // f32 samples serve a request for f16 ones (at least as accurate), never the reverse.
    let f16 = PrepareOptions {
        precision: Precision::F16,
        ..opts(vec![Band::Density])
    };
    assert_eq!(find(&f16), Some(built.path.clone()));
    let half_dir = TempDir::new("lookup-f16");
    let half = prepare_cached_in(half_dir.path(), &Input::Memory(&vol), &f16).unwrap();
    let in_half = |o: &PrepareOptions| find_in_dir(half_dir.path(), &CacheRequest::new(&vol, o));
    assert_eq!(in_half(&f16), Some(half.path.clone()));
    assert_eq!(in_half(&opts(vec![Band::Density])), None);
    let pad = PrepareOptions {
        pad: 1.5,
        ..opts(vec![Band::Density])
    };
    assert_eq!(find(&pad), None);
    let lin = PrepareOptions {
        kernel: fvr_spectrum::KernelChoice::Linear,
        ..opts(vec![Band::Density])
    };
    assert_eq!(find(&lin), None);
    let other = volume([12, 11, 10], [1.0, 1.0, 1.5], 2);
    assert_eq!(
        find_in_dir(
            dir.path(),
            &CacheRequest::new(&other, &opts(vec![Band::Density]))
        ),
        None
    );

    // With an exact X-ray store present, X-ray requests prefer it (fewest bands).
    let xray =
        prepare_cached_in(dir.path(), &Input::Memory(&vol), &opts(vec![Band::Density])).unwrap();
    assert!(xray.built.is_none(), "served by the superset");
    let o = opts(vec![Band::Density]);
    let hash = fvr_core::content_hash(&vol);
    let m = fvr_store::manifest_for(&Input::Memory(&vol), &o, hash, o.brick, Transform::InCore)
        .unwrap();
    let path = dir.path().join(fvr_store::store_file_name(&m));
    let xray_only = fvr_store::prepare_with_hash(&Input::Memory(&vol), &o, hash, &path).unwrap();
    assert_eq!(find(&opts(vec![Band::Density])), Some(xray_only.path));
}

#[test]
fn partial_and_temporary_files_are_never_trusted() {
    let dir = TempDir::new("partial");
    let vol = volume([10, 10, 10], [1.0; 3], 3);
    let o = opts(vec![Band::Density]);
    let bytes = store_bytes(&vol, &o, dir.path());
    let req = CacheRequest::new(&vol, &o);
    let m = SpectrumStore::from_bytes(bytes.clone(), "m", 1 << 20)
        .unwrap()
        .manifest()
        .clone();
    let name = fvr_store::store_file_name(&m);
    // A complete store under a temporary name (a prepare killed just before its rename: its
    // pid is no longer alive; 2^22 + 903 is above Linux's largest pid).
    let tmp = dir
        .path()
        .join(format!(".{name}.tmp-4195207-1765000000000000000-0"));
    std::fs::write(&tmp, &bytes).unwrap();
    // The temporary file of a prepare running now (this process), two hours old.
    let live = fvr_store::temp_name(&dir.path().join(&name));
    std::fs::write(&live, &bytes).unwrap();
    std::fs::File::options()
        .write(true)
        .open(&live)
        .unwrap()
        .set_modified(std::time::SystemTime::now() - Duration::from_secs(7200))
        .unwrap();
    assert_eq!(find_in_dir(dir.path(), &req), None);
    // A truncated file under the final name (cannot come from fvr, but never trusted): the
    // lookup quarantines it.
    std::fs::write(dir.path().join(&name), &bytes[..bytes.len() / 2]).unwrap();
    assert_eq!(find_in_dir(dir.path(), &req), None);
    assert!(!dir.path().join(&name).exists());
    let quarantined = format!("{QUARANTINE_PREFIX}{name}-{}", std::process::id());
    assert!(dir.path().join(&quarantined).exists());
    // gc removes quarantined stores and a dead writer's temporary file at once, however fresh,
    // and never a live writer's, however old (ISSUE 14 finding 3: gc deleted a running
    // prepare's temporary file by its mtime).
    let linux = cfg!(target_os = "linux");
    let r = gc_cache(dir.path(), u64::MAX, Duration::from_secs(3600)).unwrap();
    assert_eq!(r.files, if linux { 2 } else { 1 });
    assert!(!dir.path().join(&quarantined).exists());
    if linux {
        assert!(!tmp.exists());
        let r = gc_cache(dir.path(), u64::MAX, Duration::ZERO).unwrap();
        assert_eq!(r.files, 0);
        assert!(live.exists());
        assert_eq!(fvr_store::clear_cache(dir.path(), true).unwrap().files, 0);
        assert!(live.exists());
    }
}

/// Flips one byte at `at` of the file `path`.
fn flip(path: &Path, at: u64) {
    let mut b = std::fs::read(path).unwrap();
    b[at as usize] ^= 0x5a;
    std::fs::write(path, b).unwrap();
}

/// ISSUE 14 finding 4, in the store crate: a cached store that fails its checks is moved aside
/// to a hidden name (reported with the file and the problem) and prepared again, whatever
/// failed — a brick (found when every brick is verified), the index or the manifest (found on
/// opening). gc and clear remove the quarantined files, and `list_cache` marks them.
#[test]
fn a_damaged_cached_store_is_quarantined_and_prepared_again() {
    let dir = TempDir::new("quarantine");
    let vol = volume([16, 16, 16], [1.0; 3], 7);
    let o = PrepareOptions {
        brick: [4, 4],
        ..opts(vec![Band::Density])
    };
    let input = Input::Memory(&vol);
    let first = prepare_in_cache(dir.path(), &input, &o, Reuse::Opened).unwrap();
    assert!(first.built.is_some() && first.quarantined.is_empty());
    let path = first.path.clone();
    let name = path.file_name().unwrap().to_str().unwrap().to_string();
    let pristine = std::fs::read(&path).unwrap();
    let moved = dir.join(format!("{QUARANTINE_PREFIX}{name}-{}", std::process::id()));
    let brick = SpectrumStore::open(&path).unwrap().brick_bytes(3).unwrap();
    let footer = |b: &[u8], field: usize| {
        let at = b.len() - fvr_store::FOOTER_LEN + 8 * field;
        u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
    };
    let (index, manifest) = (footer(&pristine, 0), footer(&pristine, 2));
    // (where the damage is, whether opening finds it, what the error says)
    let cases = [
        ((brick.start + brick.end) / 2, false, "brick 3"),
        (index + 3, true, "index checksum mismatch"),
        (manifest + 5, true, "manifest checksum mismatch"),
    ];
    for (at, on_open, what) in cases {
        std::fs::write(&path, &pristine).unwrap();
        flip(&path, at);
        if !on_open {
            // Opening does not read the bricks: the store is reused by an `Opened` lookup
            // (a render meets the damage later and heals then).
            let r = prepare_in_cache(dir.path(), &input, &o, Reuse::Opened).unwrap();
            assert!(r.built.is_none() && r.quarantined.is_empty(), "{what}");
        }
        let reuse = if on_open {
            Reuse::Opened
        } else {
            Reuse::Verified
        };
        let r = prepare_in_cache(dir.path(), &input, &o, reuse).unwrap();
        assert!(r.built.is_some(), "{what}: prepared again");
        assert_eq!(r.path, path);
        assert_eq!(r.quarantined.len(), 1, "{what}");
        let q = &r.quarantined[0];
        assert!(q.error.is_damage(), "{what}: {:?}", q.error);
        assert_eq!(q.path, path);
        assert_eq!(q.moved_to.as_deref(), Some(moved.as_path()));
        let msg = q.to_string();
        assert!(
            msg.contains(&name) && msg.contains(what) && msg.contains("quarantined"),
            "{msg}"
        );
        // The damaged bytes were moved aside; the new store is whole.
        let mut damaged = pristine.clone();
        damaged[at as usize] ^= 0x5a;
        assert_eq!(std::fs::read(&moved).unwrap(), damaged, "{what}");
        SpectrumStore::open(&path).unwrap().verify().unwrap();
        let entries = list_cache(dir.path()).unwrap();
        let marked: Vec<_> = entries.iter().filter(|e| e.quarantined).collect();
        assert_eq!(marked.len(), 1, "{entries:?}");
        assert!(!marked[0].temporary && marked[0].manifest.is_none());
        // Another lookup reuses the new store and finds nothing to quarantine.
        let again = prepare_in_cache(dir.path(), &input, &o, Reuse::Verified).unwrap();
        assert!(again.built.is_none() && again.quarantined.is_empty());
    }
    let r = gc_cache(dir.path(), u64::MAX, fvr_store::STALE_TEMP_AGE).unwrap();
    assert_eq!(r.files, 1, "the quarantined store");
    assert!(!moved.exists() && path.exists());
    // `Never` prepares even over a good store; clear removes a quarantined store too.
    let forced = prepare_in_cache(dir.path(), &input, &o, Reuse::Never).unwrap();
    assert!(forced.built.is_some());
    flip(&path, index + 3);
    assert_eq!(find_in_dir(dir.path(), &CacheRequest::new(&vol, &o)), None);
    assert!(moved.exists());
    assert_eq!(fvr_store::clear_cache(dir.path(), false).unwrap().files, 1);
    assert!(list_cache(dir.path()).unwrap().is_empty());
}

/// Test-binary re-entry: when FVR_STORE_CHILD names a directory, this "test" prepares a store
/// there (the parent tests run it as separate processes).
#[test]
fn child_prepare() {
    let Ok(dir) = std::env::var("FVR_STORE_CHILD") else {
        return;
    };
    let n: usize = std::env::var("FVR_STORE_CHILD_N").unwrap().parse().unwrap();
    let level: i32 = std::env::var("FVR_STORE_CHILD_LEVEL")
        .unwrap()
        .parse()
        .unwrap();
    let vol = volume([n, n, n], [1.0; 3], 42);
    let o = PrepareOptions {
        zstd_level: level,
        memory: 8 << 20,
        transform: Transform::OutOfCore,
        ..opts(vec![Band::Density])
    };
    let c = prepare_cached_in(Path::new(&dir), &Input::Memory(&vol), &o).unwrap();
    if c.built.is_some() {
        // Not a store name: the cache ignores it.
        std::fs::write(
            Path::new(&dir).join(format!("built-{}", std::process::id())),
            b"",
        )
        .unwrap();
    }
}

fn spawn_child(dir: &Path, n: usize, level: i32) -> std::process::Child {
    Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_prepare", "--test-threads", "1"])
        .env("FVR_STORE_CHILD", dir)
        .env("FVR_STORE_CHILD_N", n.to_string())
        .env("FVR_STORE_CHILD_LEVEL", level.to_string())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap()
}

#[test]
fn two_processes_preparing_the_same_key_do_not_collide() {
    let dir = TempDir::new("race");
    let mut a = spawn_child(dir.path(), 40, 1);
    let mut b = spawn_child(dir.path(), 40, 1);
    assert!(a.wait().unwrap().success());
    assert!(b.wait().unwrap().success());
    let entries = list_cache(dir.path()).unwrap();
    assert_eq!(entries.len(), 1, "one store, no leftovers: {entries:?}");
    assert!(!entries[0].temporary);
    // ISSUE 14 finding 3: one of them transformed, the other waited for its lock and reused
    // the store (before the lock each ran the whole FFT).
    let built = std::fs::read_dir(dir.path())
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.file_name().to_string_lossy().starts_with("built-"))
        })
        .count();
    if cfg!(unix) {
        assert_eq!(built, 1, "exactly one process prepared the store");
    }
    let store = SpectrumStore::open(&entries[0].path).unwrap();
    store.verify().unwrap();
    let vol = volume([40, 40, 40], [1.0; 3], 42);
    let req = CacheRequest::new(&vol, &opts(vec![Band::Density]));
    assert_eq!(find_in_dir(dir.path(), &req), Some(entries[0].path.clone()));
}

#[test]
fn a_killed_prepare_leaves_nothing_trusted() {
    let dir = TempDir::new("kill");
    // Slow enough (zstd level 19) to be caught mid-way.
    let mut child = spawn_child(dir.path(), 64, 19);
    let start = std::time::Instant::now();
    let mut saw_temp = false;
    while start.elapsed() < Duration::from_secs(20) {
        if list_cache(dir.path()).unwrap().iter().any(|e| e.temporary) {
            saw_temp = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(saw_temp, "the child never started writing");
    let entries = list_cache(dir.path()).unwrap();
    if entries.iter().all(|e| e.temporary) {
        eprintln!("killed mid-way; left {} temporary file(s)", entries.len());
        let vol = volume([64, 64, 64], [1.0; 3], 42);
        let req = CacheRequest::new(&vol, &opts(vec![Band::Density]));
        assert_eq!(find_in_dir(dir.path(), &req), None);
        assert!(
            gc_cache(dir.path(), u64::MAX, Duration::ZERO)
                .unwrap()
                .files
                >= 1
        );
        assert!(list_cache(dir.path()).unwrap().is_empty());
    } else {
        // Finished before the kill landed: then the store must be complete.
        eprintln!("the child finished before the kill");
        for e in entries.iter().filter(|e| !e.temporary) {
            SpectrumStore::open(&e.path).unwrap().verify().unwrap();
        }
    }
}

#[test]
fn gc_removes_least_recently_used_stores_first() {
    let dir = TempDir::new("gc");
    let vol = volume([10, 10, 10], [1.0; 3], 5);
    let mut paths = Vec::new();
    for pad in [1.5, 2.0, 2.5] {
        let o = PrepareOptions {
            pad,
            ..opts(vec![Band::Density])
        };
        paths.push(
            prepare_cached_in(dir.path(), &Input::Memory(&vol), &o)
                .unwrap()
                .path,
        );
    }
    // Ages: the pad-2.0 store is the oldest, then 1.5, then 2.5.
    let now = SystemTime::now();
    for (p, age) in paths.iter().zip([200, 300, 100]) {
        let f = std::fs::OpenOptions::new().append(true).open(p).unwrap();
        f.set_modified(now - Duration::from_secs(age)).unwrap();
    }
    // A stale and a fresh temporary file whose names hold no pid (the age rule decides; a
    // pid's liveness decides where there is one, `partial_and_temporary_files_are_never_trusted`).
    let stale = dir.path().join(".x.fvrs.tmp-old");
    std::fs::write(&stale, b"partial").unwrap();
    std::fs::OpenOptions::new()
        .append(true)
        .open(&stale)
        .unwrap()
        .set_modified(now - Duration::from_secs(7200))
        .unwrap();
    let fresh = dir.path().join(".y.fvrs.tmp-new");
    std::fs::write(&fresh, b"partial").unwrap();
    let size = |p: &Path| std::fs::metadata(p).unwrap().len();
    let keep = size(&paths[2]) + size(&paths[0]);
    let r = gc_cache(dir.path(), keep, fvr_store::STALE_TEMP_AGE).unwrap();
    assert_eq!(r.files, 2, "the oldest store and the stale temporary file");
    assert!(!paths[1].exists() && !stale.exists());
    assert!(paths[0].exists() && paths[2].exists() && fresh.exists());
    assert_eq!(r.kept_bytes, keep);
    // Using a store (a lookup) makes it the most recent.
    let o = PrepareOptions {
        pad: 1.5,
        ..opts(vec![Band::Density])
    };
    assert_eq!(
        find_in_dir(dir.path(), &CacheRequest::new(&vol, &o)),
        Some(paths[0].clone())
    );
    gc_cache(dir.path(), size(&paths[0]), fvr_store::STALE_TEMP_AGE).unwrap();
    assert!(paths[0].exists() && !paths[2].exists());
    let r = fvr_store::clear_cache(dir.path(), true).unwrap();
    assert_eq!(r.files, 2);
    assert!(list_cache(dir.path()).unwrap().is_empty());
}

/// The age limit removes stores unused for longer, the size limit then the least recently
/// used; a dry run names the same files with the same reasons and removes nothing.
#[test]
fn gc_policy_ages_sizes_and_dry_runs() {
    use fvr_store::{gc_cache_with, GcPolicy, GcReason};
    let dir = TempDir::new("gc-policy");
    let vol = volume([10, 10, 10], [1.0; 3], 6);
    let mut paths = Vec::new();
    for pad in [1.5, 2.0, 2.5] {
        let o = PrepareOptions {
            pad,
            ..opts(vec![Band::Density])
        };
        paths.push(
            prepare_cached_in(dir.path(), &Input::Memory(&vol), &o)
                .unwrap()
                .path,
        );
    }
    let day = 86_400;
    let now = SystemTime::now();
    // Unused for 40 days, 2 days and 1 hour.
    for (p, age) in paths.iter().zip([40 * day, 2 * day, 3600]) {
        let f = std::fs::OpenOptions::new().append(true).open(p).unwrap();
        f.set_modified(now - Duration::from_secs(age)).unwrap();
    }
    let size = |p: &Path| std::fs::metadata(p).unwrap().len();
    let policy = GcPolicy {
        max_bytes: Some(size(&paths[2])),
        max_unused: Some(Duration::from_secs(30 * day)),
        dry_run: true,
        ..GcPolicy::default()
    };
    let dry = gc_cache_with(dir.path(), &policy).unwrap();
    let want = vec![
        (paths[0].clone(), size(&paths[0]), GcReason::Unused),
        (paths[1].clone(), size(&paths[1]), GcReason::OverSize),
    ];
    assert_eq!(dry.files, want);
    assert_eq!(dry.removed.files, 2);
    assert_eq!(dry.removed.kept_bytes, size(&paths[2]));
    assert!(
        paths.iter().all(|p| p.exists()),
        "a dry run removes nothing"
    );
    let real = gc_cache_with(
        dir.path(),
        &GcPolicy {
            dry_run: false,
            ..policy
        },
    )
    .unwrap();
    assert_eq!(
        real.files, want,
        "the dry run named what the real one removed"
    );
    assert!(!paths[0].exists() && !paths[1].exists() && paths[2].exists());
    // No limits: nothing more to remove.
    let none = GcPolicy {
        max_bytes: None,
        max_unused: None,
        ..GcPolicy::default()
    };
    assert!(gc_cache_with(dir.path(), &none).unwrap().files.is_empty());
    // The defaults keep a fresh, small store.
    assert!(gc_cache_with(dir.path(), &GcPolicy::default())
        .unwrap()
        .files
        .is_empty());
    assert!(paths[2].exists());
}

#[test]
fn cache_dir_follows_the_environment() {
    // The only test that touches these variables.
    let saved: Vec<_> = ["FVR_CACHE", "XDG_CACHE_HOME", "HOME"]
        .iter()
        .map(|k| (k, std::env::var_os(k)))
        .collect();
    std::env::set_var("FVR_CACHE", "/a/b");
    assert_eq!(fvr_store::cache_dir(), Path::new("/a/b"));
    std::env::remove_var("FVR_CACHE");
    std::env::set_var("XDG_CACHE_HOME", "/x");
    assert_eq!(fvr_store::cache_dir(), Path::new("/x/fvr"));
    std::env::remove_var("XDG_CACHE_HOME");
    std::env::set_var("HOME", "/home/u");
    assert_eq!(fvr_store::cache_dir(), Path::new("/home/u/.cache/fvr"));
    for (k, v) in saved {
        match v {
            Some(v) => std::env::set_var(k, v),
            None => std::env::remove_var(k),
        }
    }
}

/// The per-key lock files a prepare leaves are removed by `gc` once no process holds them,
/// and a held one is kept (ISSUE 14: lock files were never removed).
#[cfg(unix)]
#[test]
fn gc_removes_idle_lock_files_and_keeps_held_ones() {
    use std::os::unix::io::AsRawFd;
    let dir = TempDir::new("locks");
    let vol = volume([8, 8, 8], [1.0; 3], 3);
    let built = prepare_in_cache(
        dir.path(),
        &Input::Memory(&vol),
        &opts(vec![Band::Density]),
        Reuse::Opened,
    )
    .unwrap();
    let name = built
        .path
        .file_name()
        .unwrap()
        .to_str()
        .unwrap()
        .to_string();
    let lock = dir.join(format!("{}{name}", fvr_store::LOCK_PREFIX));
    assert!(lock.exists(), "a prepare leaves its key's lock file");
    // Held by "another process" (another open file description): kept.
    let held = std::fs::OpenOptions::new().write(true).open(&lock).unwrap();
    // SAFETY: flock on a descriptor this test owns.
    assert_eq!(unsafe { libc::flock(held.as_raw_fd(), libc::LOCK_EX) }, 0);
    gc_cache(dir.path(), u64::MAX, Duration::from_secs(3600)).unwrap();
    assert!(lock.exists(), "a held lock file is kept");
    drop(held);
    let r = gc_cache(dir.path(), u64::MAX, Duration::from_secs(3600)).unwrap();
    assert!(!lock.exists(), "an idle lock file is removed");
    assert_eq!((r.files, r.locks), (0, 1));
    assert!(built.path.exists(), "the store itself stays");
    // And the key can be locked (prepared) again afterwards.
    let again = prepare_in_cache(
        dir.path(),
        &Input::Memory(&vol),
        &opts(vec![Band::Density]),
        Reuse::Opened,
    )
    .unwrap();
    assert!(again.built.is_none(), "reused");
}
