//! ISSUE 14 finding 7: a request a store cannot honour is refused when the store is the input
//! (naming the file, what it holds and what was asked) and honoured by a new store when the
//! cache chooses the store; a default asks nothing of a store; images state what was used.

use fvr::{
    AccuracyRequest, Cache, GradientOperator, KernelChoice, ModeKind, ModeRequest, Quality,
    Spectra, SpectraOptions,
};
use fvr_store::{Precision, PrepareOptions};
use fvr_testkit::TempDir;

/// Contours at L = 2 with the request's gradient operator.
fn contour(gradient: GradientOperator) -> fvr::ResolvedMode {
    ModeRequest {
        gradient,
        degree: fvr::DegreeRequest {
            lmax: Some(2),
            tolerance: None,
        },
        ..ModeRequest::new(ModeKind::Contour)
    }
    .resolve()
    .unwrap()
}

/// A contour store of a 16³ phantom, prepared with `gradient` and `precision`.
fn store(
    dir: &TempDir,
    name: &str,
    gradient: GradientOperator,
    precision: Precision,
) -> fvr::Input {
    let vol = fvr_phantom::shepp_logan([16; 3], [1.0; 3]).unwrap();
    let path = dir.join(name);
    let opts = PrepareOptions {
        bands: contour(gradient).bands(),
        gradient,
        precision,
        ..Default::default()
    };
    fvr_store::prepare(&vol, &opts, &path).unwrap();
    fvr::open(&path).unwrap()
}

/// The `fvrGradient` and the pixels of one view of `mode` from `s`.
fn render(s: &Spectra, mode: &fvr::ResolvedMode) -> (GradientOperator, Vec<f32>) {
    let view = fvr::ViewBasis::new([0.3, -0.5, 0.8], None).unwrap();
    let grid = s.grid(None, None).unwrap();
    let mut out = None;
    fvr::render_views(s, mode, &[view], &grid, 0, false, |f| {
        let written = f.attributes.to_exr();
        let g = written.iter().find(|(k, _)| k == "fvrGradient").unwrap();
        assert_eq!(
            g.1,
            fvr_exr::AttrValue::Text(f.attributes.gradient.to_string())
        );
        out = Some((f.attributes.gradient, f.image.data));
        Ok(true)
    })
    .unwrap();
    out.unwrap()
}

fn options(gradient: Option<GradientOperator>, accuracy: AccuracyRequest) -> SpectraOptions {
    SpectraOptions {
        gradient,
        accuracy,
        cache: Cache::Off,
        combination: None,
        ..Default::default()
    }
}

/// The case: a store of central-difference bands asked for Sobel's is refused; asked
/// nothing, it renders with its own operator and the header says so — also when the mode
/// request (whose operator is only a default here) names another.
#[test]
fn a_store_input_refuses_another_gradient_and_states_its_own() {
    let dir = TempDir::new("store-gradient");
    let central = store(
        &dir,
        "central.fvrs",
        GradientOperator::Central,
        Precision::F32,
    );
    let sobel = store(&dir, "sobel.fvrs", GradientOperator::Sobel, Precision::F32);
    let mode = contour(GradientOperator::Central);
    let asked = Some(GradientOperator::Sobel);
    let msg = match Spectra::obtain(&central, &mode.bands(), &options(asked, Default::default())) {
        Ok(_) => panic!("a central store served --gradient sobel"),
        Err(e) => e.to_string(),
    };
    assert!(
        msg.contains("central.fvrs")
            && msg.contains("made with the central gradient")
            && msg.contains("--gradient sobel cannot be honoured"),
        "{msg}"
    );
    // The same operator asked explicitly is served.
    let same = Some(GradientOperator::Sobel);
    assert!(Spectra::obtain(&sobel, &mode.bands(), &options(same, Default::default())).is_ok());
    // An X-ray view reads no gradient: any operator is asked in vain, not refused.
    let xray = ModeRequest::new(ModeKind::Xray).resolve().unwrap();
    let s = Spectra::obtain(&central, &xray.bands(), &options(asked, Default::default()));
    assert!(s.is_ok(), "{:?}", s.err());
    // Nothing asked: each store renders with, and states, its own operator.
    let s = Spectra::obtain(&sobel, &mode.bands(), &options(None, Default::default())).unwrap();
    assert_eq!(s.gradient(), Some(GradientOperator::Sobel));
    let (g, sobel_pixels) = render(&s, &mode);
    assert_eq!(
        g,
        GradientOperator::Sobel,
        "the mode's default is not what was used"
    );
    let c = Spectra::obtain(&central, &mode.bands(), &options(None, Default::default())).unwrap();
    let (g, central_pixels) = render(&c, &mode);
    assert_eq!(g, GradientOperator::Central);
    assert_ne!(
        sobel_pixels, central_pixels,
        "the operators give other images"
    );
}

/// Kernel, pad and precision: an explicit kernel or pad other than the store's is refused, and
/// so is a bound its f16 samples are not measured to keep (the f32 table would admit it); the
/// defaults ask nothing.
#[test]
fn a_store_input_refuses_another_kernel_pad_or_a_bound_its_precision_breaks() {
    let dir = TempDir::new("store-accuracy");
    let f16 = store(&dir, "half.fvrs", GradientOperator::Central, Precision::F16);
    let mode = contour(GradientOperator::Central);
    let refused = |accuracy: AccuracyRequest| match Spectra::obtain(
        &f16,
        &mode.bands(),
        &options(None, accuracy),
    ) {
        Ok(_) => panic!("{accuracy:?} was served"),
        Err(e) => e.to_string(),
    };
    let msg = refused(AccuracyRequest::Explicit {
        kernel: None,
        pad: Some(3.0),
    });
    assert!(
        msg.contains("half.fvrs") && msg.contains("pad 2") && msg.contains("--pad 3"),
        "{msg}"
    );
    let msg = refused(AccuracyRequest::Explicit {
        kernel: Some(KernelChoice::Linear),
        pad: None,
    });
    assert!(
        msg.contains("half.fvrs") && msg.contains("--interp linear"),
        "{msg}"
    );
    // The default kernel es:7 at pad 2 meets `exact` with f32 samples, not with f16 ones.
    let msg = refused(AccuracyRequest::Quality(Quality::Exact));
    assert!(
        msg.contains("half.fvrs") && msg.contains("f16") && msg.contains("1e-5"),
        "{msg}"
    );
    for ok in [
        AccuracyRequest::Default,
        AccuracyRequest::Explicit {
            kernel: None,
            pad: None,
        },
        AccuracyRequest::Explicit {
            kernel: Some(fvr::DEFAULT_KERNEL),
            pad: Some(2.0),
        },
        AccuracyRequest::Quality(Quality::Balanced),
    ] {
        let s = Spectra::obtain(&f16, &mode.bands(), &options(None, ok));
        assert!(s.is_ok(), "{ok:?}: {:?}", s.err());
    }
}

/// When the cache chooses the store, another gradient operator is honoured by preparing a
/// store of it (never by reusing the central one), and the image states it.
#[test]
fn the_cache_prepares_a_store_for_another_gradient() {
    let dir = TempDir::new("cache-gradient");
    let vol = fvr_phantom::shepp_logan([16; 3], [1.0; 3]).unwrap();
    let input = fvr::Input::from_volume(vol);
    let opts = |gradient| SpectraOptions {
        gradient,
        cache: Cache::Dir(dir.path().to_path_buf()),
        ..Default::default()
    };
    let central = contour(GradientOperator::Central);
    let a = Spectra::obtain(&input, &central.bands(), &opts(None)).unwrap();
    assert!(matches!(a.origin(), fvr::Origin::Prepared(_)));
    assert_eq!(render(&a, &central).0, GradientOperator::Central);
    let sobel = contour(GradientOperator::Sobel);
    let b = Spectra::obtain(&input, &sobel.bands(), &opts(Some(GradientOperator::Sobel))).unwrap();
    assert!(
        matches!(b.origin(), fvr::Origin::Prepared(_)),
        "{:?}",
        b.origin()
    );
    assert_eq!(render(&b, &sobel).0, GradientOperator::Sobel);
    // Each is reused for its own operator.
    let again = Spectra::obtain(&input, &sobel.bands(), &opts(Some(GradientOperator::Sobel)));
    assert!(matches!(again.unwrap().origin(), fvr::Origin::Reused(_)));
}
