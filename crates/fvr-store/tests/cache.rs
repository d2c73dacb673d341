//! The cache directory: lookup (exact and superset), crash safety, concurrent prepares, gc.

mod common;

use common::*;
use fvr_render::RenderMode;
use fvr_sh::GradientOperator;
use fvr_spectrum::Band;
use fvr_store::{
    find_in_dir, gc_cache, list_cache, prepare_cached_in, CacheRequest, Input, Precision,
    PrepareOptions, SpectrumStore, Transform,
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
    let f16 = PrepareOptions {
        precision: Precision::F16,
        ..opts(vec![Band::Density])
    };
    assert_eq!(find(&f16), None);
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
    // A complete store under a temporary name (a prepare killed just before its rename).
    let tmp = fvr_store::temp_name(&dir.path().join(&name));
    std::fs::write(&tmp, &bytes).unwrap();
    assert_eq!(find_in_dir(dir.path(), &req), None);
    // A truncated file under the final name (cannot come from fvr, but never trusted).
    std::fs::write(dir.path().join(&name), &bytes[..bytes.len() / 2]).unwrap();
    assert_eq!(find_in_dir(dir.path(), &req), None);
    // gc removes stale temporary files only.
    assert_eq!(
        gc_cache(dir.path(), u64::MAX, Duration::from_secs(3600))
            .unwrap()
            .files,
        0
    );
    let r = gc_cache(dir.path(), u64::MAX, Duration::ZERO).unwrap();
    assert_eq!(r.files, 1);
    assert!(!tmp.exists());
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
    prepare_cached_in(Path::new(&dir), &Input::Memory(&vol), &o).unwrap();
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
    // A stale and a fresh temporary file.
    let stale = dir.path().join(".x.fvrs.tmp-1-2-3");
    std::fs::write(&stale, b"partial").unwrap();
    std::fs::OpenOptions::new()
        .append(true)
        .open(&stale)
        .unwrap()
        .set_modified(now - Duration::from_secs(7200))
        .unwrap();
    let fresh = dir.path().join(".y.fvrs.tmp-1-2-4");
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
