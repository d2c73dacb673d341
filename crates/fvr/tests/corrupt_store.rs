//! One brick that fails its checksum is an error returned to whoever asked for the image —
//! never NaN in an image, and no frame reaches the caller.

use fvr::{Cache, Error, ModeKind, ModeRequest, Spectra, SpectraOptions};
use fvr_testkit::TempDir;

/// Flips one byte in the middle of brick 0, which holds the DC row every view reads.
fn corrupt(path: &std::path::Path) {
    let at = fvr_store::SpectrumStore::open(path)
        .unwrap()
        .brick_bytes(0)
        .unwrap();
    let mut b = std::fs::read(path).unwrap();
    b[((at.start + at.end) / 2) as usize] ^= 0x5a;
    std::fs::write(path, b).unwrap();
}

fn options(memory: u64) -> SpectraOptions {
    SpectraOptions {
        memory,
        cache: Cache::Off,
        combination: None,
        ..Default::default()
    }
}

#[test]
fn a_corrupt_brick_is_an_error_not_an_image() {
    let dir = TempDir::new("corrupt");
    let vol = fvr_phantom::shepp_logan([24; 3], [1.0; 3]).unwrap();
    let store = dir.join("s.fvrs");
    let popts = fvr_store::PrepareOptions {
        brick: [2, 2],
        ..Default::default()
    };
    fvr_store::prepare(&vol, &popts, &store).unwrap();
    // Intact, it renders.
    let mode = ModeRequest::new(ModeKind::Xray).resolve().unwrap();
    let views = fvr::turntable(3, [0.0, 0.0, 1.0], 15.0).unwrap();
    for memory in [1u64 << 30, 64 << 10] {
        let input = fvr::open(&store).unwrap();
        let opts = options(memory);
        let s = Spectra::obtain(&input, &mode.bands(), &opts).unwrap();
        let grid = s.grid(None, None).unwrap();
        let mut n = 0;
        fvr::render_views(&s, &mode, &views, &grid, 1 << 20, true, |f| {
            assert!(f.image.data.iter().all(|v| v.is_finite()));
            n += 1;
            Ok(true)
        })
        .unwrap();
        assert_eq!(n, 3);
    }
    corrupt(&store);
    // Decoded into memory: the open fails. Through the brick cache: the render fails.
    for memory in [1u64 << 30, 64 << 10] {
        let input = fvr::open(&store).unwrap();
        let opts = options(memory);
        let err = match Spectra::obtain(&input, &mode.bands(), &opts) {
            Err(e) => e,
            Ok(s) => {
                assert!(!s.all_in_memory(), "a whole-store load checks every brick");
                let grid = s.grid(None, None).unwrap();
                let mut frames = 0;
                let r = fvr::render_views(&s, &mode, &views, &grid, 1 << 20, true, |_| {
                    frames += 1;
                    Ok(true)
                });
                assert_eq!(frames, 0, "no frame of a corrupt store reaches the caller");
                r.unwrap_err()
            }
        };
        let msg = err.to_string();
        assert!(
            matches!(
                err,
                Error::Store(fvr_store::StoreError::CorruptBrick { .. })
            ),
            "{err:?}"
        );
        assert!(msg.contains("s.fvrs") && msg.contains("brick"), "{msg}");
    }
}

/// Every frame of `views` rendered from `s`, or the error.
fn frames(
    s: &Spectra,
    mode: &fvr::ResolvedMode,
    views: &[fvr::ViewBasis],
) -> fvr::Result<Vec<Vec<f32>>> {
    let grid = s.grid(None, None)?;
    let mut out = Vec::new();
    fvr::render_views(s, mode, views, &grid, 1 << 20, true, |f| {
        out.push(f.image.data);
        Ok(true)
    })?;
    Ok(out)
}

/// The files in `dir` whose names start with `prefix` (the per-key lock files aside).
fn named(dir: &std::path::Path, prefix: &str) -> Vec<std::path::PathBuf> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let name = p.file_name().unwrap().to_string_lossy();
            name.starts_with(prefix) && !name.starts_with(fvr_store::LOCK_PREFIX)
        })
        .collect()
}

/// ISSUE 14 finding 4: a cached store with a corrupt brick no longer blocks rendering. Loaded
/// into memory, the damage is found on obtaining; read through the brick cache, it is found
/// by the render, which heals and renders again. Either way the store is quarantined (moved
/// to a hidden name, reported with the file and the brick), prepared again, and the frames
/// are the intact store's.
#[test]
fn a_corrupt_cached_store_is_quarantined_and_prepared_again() {
    let dir = TempDir::new("corrupt-cache");
    let vol = fvr_phantom::shepp_logan([20; 3], [1.0; 3]).unwrap();
    let input = fvr::Input::from_volume(vol);
    let mode = ModeRequest::new(ModeKind::Xray).resolve().unwrap();
    let views = fvr::turntable(3, [0.0, 0.0, 1.0], 15.0).unwrap();
    let opts = |memory| SpectraOptions {
        memory,
        cache: Cache::Dir(dir.path().to_path_buf()),
        ..Default::default()
    };
    let first = Spectra::obtain(&input, &mode.bands(), &opts(1 << 30)).unwrap();
    assert!(matches!(first.origin(), fvr::Origin::Prepared(_)));
    let want = frames(&first, &mode, &views).unwrap();
    let stores = named(dir.path(), "");
    assert_eq!(stores.len(), 1);
    let store = stores[0].clone();
    let name = store.file_name().unwrap().to_string_lossy().into_owned();
    drop(first);

    // Decoded into memory: obtaining finds the damage, quarantines and prepares again.
    corrupt(&store);
    let s = Spectra::obtain(&input, &mode.bands(), &opts(1 << 30)).unwrap();
    assert!(
        matches!(s.origin(), fvr::Origin::Prepared(_)),
        "{:?}",
        s.origin()
    );
    assert_eq!(s.quarantined().len(), 1);
    let msg = s.quarantined()[0].to_string();
    assert!(
        msg.contains(&name) && msg.contains("brick 0") && msg.contains("quarantined"),
        "{msg}"
    );
    assert_eq!(frames(&s, &mode, &views).unwrap(), want);
    drop(s);

    // Through the brick cache: opening passes, the render meets the brick.
    corrupt(&store);
    let mut s = Spectra::obtain(&input, &mode.bands(), &opts(64 << 10)).unwrap();
    assert!(!s.all_in_memory());
    assert!(matches!(s.origin(), fvr::Origin::Reused(_)));
    let err = frames(&s, &mode, &views).unwrap_err();
    assert!(
        matches!(
            err,
            Error::Store(fvr_store::StoreError::CorruptBrick { .. })
        ),
        "{err:?}"
    );
    let mut warned = Vec::new();
    let mut attempts = 0;
    let healed = s
        .render_healing(
            &input,
            |q| warned.push(q.to_string()),
            |s| {
                attempts += 1;
                frames(s, &mode, &views)
            },
        )
        .unwrap();
    assert_eq!(attempts, 2, "rendered again once");
    // Through the brick cache the sums run in another order: the same frames to rounding.
    assert_eq!(healed.len(), want.len());
    for (a, b) in healed.iter().zip(&want) {
        let err = fvr_testkit::rel_l2(a, b);
        assert!(err < 1e-6, "{err:e}");
    }
    assert_eq!(warned.len(), 1);
    assert!(
        warned[0].contains(&name) && warned[0].contains("brick 0"),
        "{warned:?}"
    );
    assert!(matches!(s.origin(), fvr::Origin::Prepared(_)));
    // The store is whole again; the damaged one is kept under a hidden name only.
    fvr_store::SpectrumStore::open(&store)
        .unwrap()
        .verify()
        .unwrap();
    assert_eq!(named(dir.path(), fvr_store::QUARANTINE_PREFIX).len(), 1);
    assert_eq!(named(dir.path(), "").len(), 2);
}

/// A store given as the input is the user's: damage to it is an error naming the file and the
/// brick, through the healing render too, and the file is left untouched.
#[test]
fn a_corrupt_input_store_fails_and_is_left_alone() {
    let dir = TempDir::new("corrupt-input");
    let vol = fvr_phantom::shepp_logan([20; 3], [1.0; 3]).unwrap();
    let store = dir.join("mine.fvrs");
    let popts = fvr_store::PrepareOptions {
        brick: [2, 2],
        ..Default::default()
    };
    fvr_store::prepare(&vol, &popts, &store).unwrap();
    corrupt(&store);
    let bytes = std::fs::read(&store).unwrap();
    let mode = ModeRequest::new(ModeKind::Xray).resolve().unwrap();
    let views = fvr::turntable(2, [0.0, 0.0, 1.0], 0.0).unwrap();
    let input = fvr::open(&store).unwrap();
    let mut s = Spectra::obtain(&input, &mode.bands(), &options(64 << 10)).unwrap();
    let mut attempts = 0;
    let err = s
        .render_healing(
            &input,
            |q| panic!("nothing is quarantined: {q}"),
            |s| {
                attempts += 1;
                frames(s, &mode, &views)
            },
        )
        .unwrap_err();
    assert_eq!(attempts, 1);
    let msg = err.to_string();
    assert!(
        msg.contains("mine.fvrs") && msg.contains("brick 0"),
        "{msg}"
    );
    assert_eq!(std::fs::read(&store).unwrap(), bytes);
    assert_eq!(dir.listing(), vec!["mine.fvrs".to_string()]);
}
