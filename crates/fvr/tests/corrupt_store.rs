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
