//! ISSUE 13 item 3: a store of several modes keeps each mode's bands in its own brick set
//! (format version 5, `formats/spectrum.md` "Band groups"), so an X-ray view of an
//! X-ray + contour store reads only the density: the spectra obtained for it hold one band,
//! read from the density's bricks, and render the X-ray-only store's image; contour and
//! layered renders of the same store are unchanged.

use fvr::{Cache, ModeKind, ModeRequest, Spectra, SpectraOptions};
use fvr_core::Band;
use fvr_store::PrepareOptions;
use fvr_testkit::TempDir;

fn mode(kind: ModeKind) -> fvr::ResolvedMode {
    ModeRequest {
        degree: fvr::DegreeRequest {
            lmax: Some(2),
            tolerance: None,
        },
        ..ModeRequest::new(kind)
    }
    .resolve()
    .unwrap()
}

/// The frames of `modes` (layered) for one oblique view.
fn render(s: &Spectra, modes: &[fvr::ResolvedMode]) -> Vec<Vec<f32>> {
    let view = fvr::ViewBasis::new([0.3, -0.5, 0.8], None).unwrap();
    let grid = s.grid(None, None).unwrap();
    let mut out = Vec::new();
    fvr::render_layered(s, modes, &[view], &grid, 0, false, |frames| {
        out.extend(frames.into_iter().map(|f| f.image.data));
        Ok(true)
    })
    .unwrap();
    out
}

fn bit_equal(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

#[test]
fn an_xray_view_of_a_combined_store_reads_only_the_density() {
    let dir = TempDir::new("band-groups");
    let vol = fvr_phantom::shepp_logan([20, 18, 16], [1.0, 1.1, 0.9]).unwrap();
    let (xray, contour) = (mode(ModeKind::Xray), mode(ModeKind::Contour));
    let both = fvr::bands_of(&[xray.clone(), contour.clone()]);
    let prepare = |name: &str, bands: Vec<Band>| {
        let path = dir.join(name);
        let opts = PrepareOptions {
            bands,
            ..Default::default()
        };
        fvr_store::prepare(&vol, &opts, &path).unwrap();
        fvr::open(&path).unwrap()
    };
    let combined = prepare("combined.fvrs", both.clone());
    let alone = prepare("xray.fvrs", vec![Band::Density]);
    let sh_alone = prepare("contour.fvrs", contour.bands());
    let m = fvr_store::read_manifest(&dir.join("combined.fvrs")).unwrap();
    assert_eq!((m.format_version, m.groups.len()), (5, 2));

    // Loaded whole (the default) and read lazily through the brick cache (one view), each
    // against the one-mode stores read the same way (the two paths sum the taps in another
    // order: ~1e-7 apart).
    let mut x_whole = Vec::new();
    for views in [None, Some(1)] {
        let opts = SpectraOptions {
            views,
            ..Default::default()
        };
        let x_alone = render(
            &Spectra::obtain(&alone, &xray.bands(), &opts).unwrap(),
            std::slice::from_ref(&xray),
        );
        let c_alone = render(
            &Spectra::obtain(&sh_alone, &contour.bands(), &opts).unwrap(),
            std::slice::from_ref(&contour),
        );
        if views.is_none() {
            x_whole = x_alone.clone();
        }
        let s = Spectra::obtain(&combined, &xray.bands(), &opts).unwrap();
        assert_eq!(s.meta().bands, vec![Band::Density], "{views:?}");
        assert_eq!(s.store().unwrap().manifest().bands, both);
        let x = render(&s, std::slice::from_ref(&xray));
        assert!(x[0].iter().any(|v| *v != 0.0));
        assert!(bit_equal(&x[0], &x_alone[0]), "{views:?}: X-ray differs");
        if let Some(store) = s.store().unwrap().store() {
            assert_eq!(store.selected_groups(), &[0]);
            let c = store.cache_stats();
            let density = (s.meta().row_len() * 8) as u64;
            assert!(c.decoded_bytes > 0 && c.decoded_bytes % density == 0);
            let [_, n1, n2] = s.meta().padded;
            assert!(
                c.decoded_bytes <= density * (n1 * n2) as u64,
                "decoded {} bytes: more than the density band holds",
                c.decoded_bytes
            );
        }
        let s = Spectra::obtain(&combined, &contour.bands(), &opts).unwrap();
        assert_eq!(s.meta().bands, contour.bands());
        let c = render(&s, std::slice::from_ref(&contour));
        assert!(bit_equal(&c[0], &c_alone[0]), "{views:?}: contour differs");
        // Both modes at once read both groups, interleaved as one store of every band.
        let s = Spectra::obtain(&combined, &both, &opts).unwrap();
        assert_eq!(s.meta().bands, both);
        // (Sixteen bands per tap are summed by another kernel than one: to rounding.)
        let layered = render(&s, &[xray.clone(), contour.clone()]);
        for (got, want, what) in [
            (&layered[0], &x_alone[0], "X-ray"),
            (&layered[1], &c_alone[0], "contour"),
        ] {
            let err = fvr_testkit::rel_l2(got, want);
            assert!(err < 1e-6, "{views:?}: layered {what} differs by {err:e}");
        }
    }

    // Through the cache: the store prepared for both modes serves an X-ray request, which
    // reads only its density group.
    let cache = TempDir::new("band-groups-cache");
    let input = fvr::Input::from_volume(vol.clone());
    let opts = SpectraOptions {
        cache: Cache::Dir(cache.path().to_path_buf()),
        ..Default::default()
    };
    let first = Spectra::obtain(&input, &both, &opts).unwrap();
    let fvr::Origin::Prepared(report) = first.origin() else {
        panic!("prepared into the cache");
    };
    let path = report.path.clone();
    let s = Spectra::obtain(&input, &xray.bands(), &opts).unwrap();
    match s.origin() {
        fvr::Origin::Reused(p) => assert_eq!(p, &path),
        other => panic!("the combined store serves X-ray: {other:?}"),
    }
    assert_eq!(s.meta().bands, vec![Band::Density]);
    assert!(bit_equal(
        &render(&s, std::slice::from_ref(&xray))[0],
        &x_whole[0]
    ));
}
