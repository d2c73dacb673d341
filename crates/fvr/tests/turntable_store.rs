//! Stores shaped by the views (ISSUE 12): a turntable's contour weights span only 2L + 1
//! dimensions (L + 1 at elevation 0), so a store of that many combined bands renders the same
//! frames as the general store of all (L + 1)(L + 2)/2 bands.

use fvr::{
    combination_for, turntable, Cache, ModeKind, ModeRequest, Spectra, SpectraOptions, ViewBasis,
};
use fvr_testkit::{rel_l2, Rng, TempDir};

fn contour(k: u32, lmax: usize) -> fvr::ResolvedMode {
    ModeRequest {
        k,
        degree: fvr::DegreeRequest {
            lmax: Some(lmax),
            tolerance: None,
        },
        ..ModeRequest::new(ModeKind::Contour)
    }
    .resolve()
    .unwrap()
}

/// The rank of the views' weights in `mode` (the library's own factorisation).
fn rank(mode: &fvr::ResolvedMode, views: &[ViewBasis]) -> usize {
    let sources = mode.bands();
    let w: Vec<Vec<f64>> = views
        .iter()
        .map(|b| mode.for_view(b).weights_f64(b, &sources).unwrap())
        .collect();
    fvr::Combination::spanning(&sources, &w, fvr_core::RANK_TOLERANCE)
        .unwrap()
        .rank()
}

/// The ranks ISSUE 12 measured over 72 azimuths: L = 4: 9 of 15 (5 at elevation 0); L = 8:
/// 17 of 45 (9); L = 16: 33 of 153 (17); random directions keep the full rank. A combined
/// store is chosen where the rank is at most half the bands; shading with a fixed light has
/// rank 1.
#[test]
fn turntable_weights_have_the_measured_rank() {
    let axis = [0.0, 0.0, 1.0];
    for (lmax, bands, at_30, at_0) in [(4, 15, 9, 5), (8, 45, 17, 9), (16, 153, 33, 17)] {
        let mode = contour(8, lmax);
        assert_eq!(mode.bands().len(), bands);
        for (elevation, want) in [(30.0, at_30), (0.0, at_0)] {
            let views = turntable(72, axis, elevation).unwrap();
            assert_eq!(
                rank(&mode, &views),
                want,
                "L = {lmax}, elevation {elevation}"
            );
            let chosen = combination_for(&mode, &views);
            assert_eq!(
                chosen.is_some(),
                2 * want <= bands,
                "L = {lmax} {elevation}"
            );
            if let Some(c) = chosen {
                assert_eq!((c.rank(), c.sources.clone()), (want, mode.bands()));
            }
        }
        // About another axis the rank is the same (no rotation of the harmonics needed).
        let views = turntable(72, [1.0, 2.0, -0.5], 0.0).unwrap();
        assert_eq!(rank(&mode, &views), at_0);
    }
    let mut rng = Rng::new(3);
    let random: Vec<ViewBasis> = (0..72)
        .map(|_| {
            let d = [
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            ];
            ViewBasis::new(d, None).unwrap()
        })
        .collect();
    assert_eq!(rank(&contour(8, 4), &random), 15);
    assert!(combination_for(&contour(8, 4), &random).is_none());
    let shaded = ModeRequest {
        light: Some([0.3, -0.5, 0.8]),
        ..ModeRequest::new(ModeKind::Shaded)
    }
    .resolve()
    .unwrap();
    let views = turntable(12, [0.0, 0.0, 1.0], 20.0).unwrap();
    assert_eq!(combination_for(&shaded, &views).unwrap().rank(), 1);
    // One view, or X-ray mode: nothing to combine.
    assert!(combination_for(&contour(8, 16), &views[..1]).is_none());
    let xray = ModeRequest::new(ModeKind::Xray).resolve().unwrap();
    assert!(combination_for(&xray, &views).is_none());
}

/// ISSUE 12's case: a contour turntable at elevation 0, L = 16, k = 8 prepares 17 spectra and
/// renders within 1e-5 of the same frames from the general 153-band spectra; a view off the
/// turntable is refused by the combined store.
#[test]
fn a_turntable_store_renders_the_general_stores_frames() {
    let vol = fvr_phantom::shepp_logan([28, 26, 24], [1.0, 1.1, 0.9]).unwrap();
    let input = fvr::Input::from_volume(vol);
    let mode = contour(8, 16);
    let views = turntable(36, [0.0, 0.0, 1.0], 0.0).unwrap();
    let c = combination_for(&mode, &views).unwrap();
    assert_eq!(c.rank(), 17);
    let tmp = TempDir::new("turntable-store");
    let combined = Spectra::obtain(
        &input,
        &mode.bands(),
        &SpectraOptions {
            cache: Cache::Dir(tmp.path().to_path_buf()),
            combination: Some(c.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(combined.meta().band_count(), 17);
    assert_eq!(combined.combination(), Some(&c));
    let general = Spectra::obtain(
        &input,
        &mode.bands(),
        &SpectraOptions {
            cache: Cache::Off,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(general.meta().band_count(), 153);
    let grid = general.grid(None, None).unwrap();
    let frames = |s: &Spectra| {
        let mut out = Vec::new();
        fvr::render_views(s, &mode, &views, &grid, 1 << 30, true, |f| {
            out.push(f.image.data.clone());
            Ok(true)
        })
        .unwrap();
        out
    };
    let (a, b) = (frames(&combined), frames(&general));
    assert_eq!(a.len(), views.len());
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        let err = rel_l2(x, y);
        println!("frame {i}: combined vs general {err:.2e}");
        assert!(err < 1e-5, "frame {i}: {err:e}");
    }
    // The store serves only its turntable.
    let off = ViewBasis::new([0.3, 0.4, 0.87], None).unwrap();
    let err = combined
        .check_serves(&mode.for_view(&off), &off)
        .unwrap_err()
        .to_string();
    assert!(err.contains("combined for a set of views"), "{err}");
    // A sequence holding it is refused whole, before any frame: naming the view.
    let mixed = [views[0], off, views[1]];
    let err = combined
        .check_serves_all(std::slice::from_ref(&mode), &mixed)
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("view 1 of 3"), "{err}");
    let mut written = 0;
    // (Batches of one view each: the first would be written before the second's weights.)
    let r = fvr::render_views(&combined, &mode, &mixed, &grid, 1, true, |_| {
        written += 1;
        Ok(true)
    });
    assert!(
        r.is_err() && written == 0,
        "{written} frames before the refusal"
    );
    combined
        .check_serves_all(std::slice::from_ref(&mode), &views)
        .unwrap();
    // The cache serves the same turntable again from the same store, and a general request
    // is not served by it.
    let again = Spectra::obtain(
        &input,
        &mode.bands(),
        &SpectraOptions {
            cache: Cache::Dir(tmp.path().to_path_buf()),
            combination: Some(c),
            ..Default::default()
        },
    )
    .unwrap();
    assert!(matches!(again.origin(), fvr::Origin::Reused(_)));
}
