//! ISSUE 14 item 1: finite voxel values whose transform would overflow f32 are transformed as
//! ρ·2^−e and the scale undone on the image ([`fvr_core::ValueScale`]), in memory, through an
//! in-core and an out-of-core store, in X-ray and contour modes; an image that itself
//! exceeds f32 is refused, never written as ±Inf.

use fvr::{Cache, ModeKind, ModeRequest, Spectra, SpectraOptions};
use fvr_core::{ValueScale, Volume};
use fvr_store::{PrepareOptions, Transform};
use fvr_testkit::{rel_l2, TempDir};

/// A 20×18×16 Shepp–Logan phantom with its values times 2^`k` (exact in binary).
fn phantom_times_pow2(k: i32) -> Volume {
    let vol = fvr_phantom::shepp_logan([20, 18, 16], [1.0, 0.9, 1.2]).unwrap();
    let f = 2f64.powi(k);
    let data = vol.data().iter().map(|&v| (v as f64 * f) as f32).collect();
    Volume::new(vol.dims(), vol.spacing(), data).unwrap()
}

fn mode(kind: ModeKind) -> fvr::ResolvedMode {
    ModeRequest {
        degree: fvr::DegreeRequest {
            lmax: Some(4),
            tolerance: None,
        },
        ..ModeRequest::new(kind)
    }
    .resolve()
    .unwrap()
}

/// Two oblique views of `mode` from `s`, or the render's error.
fn render(s: &Spectra, mode: &fvr::ResolvedMode) -> fvr::Result<Vec<Vec<f32>>> {
    let views = [
        fvr::ViewBasis::new([0.3, -0.5, 0.8], None).unwrap(),
        fvr::ViewBasis::new([-1.0, 0.2, 0.1], None).unwrap(),
    ];
    let grid = s.grid(None, None)?;
    let mut out = Vec::new();
    fvr::render_views(s, mode, &views, &grid, 1 << 30, false, |f| {
        out.push(f.image.data);
        Ok(true)
    })?;
    Ok(out)
}

fn in_memory(vol: &Volume, mode: &fvr::ResolvedMode) -> Spectra {
    let input = fvr::Input::from_volume(vol.clone());
    let opts = SpectraOptions {
        cache: Cache::Off,
        ..Default::default()
    };
    Spectra::obtain(&input, &mode.bands(), &opts).unwrap()
}

/// The images of ρ·2^`k` against those of ρ times 2^d·k (d = 1 for X-ray, 2 for contours),
/// from every way of obtaining spectra.
fn check_scaled(kind: ModeKind, k: i32, degree: i32) {
    let mode = mode(kind);
    let unit = phantom_times_pow2(0);
    let big = phantom_times_pow2(k);
    let want: Vec<Vec<f32>> = render(&in_memory(&unit, &mode), &mode)
        .unwrap()
        .into_iter()
        .map(|img| {
            img.iter()
                .map(|&v| (v as f64 * 2f64.powi(degree * k)) as f32)
                .collect()
        })
        .collect();
    assert!(want.iter().flatten().all(|v| v.is_finite()));
    assert!(want.iter().flatten().any(|v| *v != 0.0));
    assert_eq!(in_memory(&unit, &mode).meta().value_scale, ValueScale::ONE);

    let tmp = TempDir::new("value-scale");
    let mut from = vec![("in memory", in_memory(&big, &mode))];
    for transform in [Transform::InCore, Transform::OutOfCore] {
        let path = tmp.join(format!("{transform:?}.fvrs"));
        let opts = PrepareOptions {
            bands: mode.bands(),
            transform,
            memory: 1 << 30,
            ..Default::default()
        };
        let report = fvr_store::prepare(&big, &opts, &path).unwrap();
        assert!(report.manifest.value_exponent > 0, "{transform:?}");
        assert_eq!(
            report.manifest.format_version, 3,
            "scaled stores are version 3"
        );
        let opened = fvr::open(&path).unwrap();
        let s = Spectra::obtain(&opened, &mode.bands(), &SpectraOptions::default()).unwrap();
        from.push((
            if transform == Transform::InCore {
                "in-core store"
            } else {
                "out-of-core store"
            },
            s,
        ));
    }
    for (how, s) in &from {
        let e = s.meta().value_scale.exponent();
        assert!(e > 0, "{how}: the values were scaled");
        let got = render(s, &mode).unwrap();
        for (g, w) in got.iter().zip(&want) {
            assert!(g.iter().all(|v| v.is_finite()), "{how}: a non-finite pixel");
            let err = rel_l2(g, w);
            assert!(err < 1e-6, "{kind:?} ×2^{k} {how} (exponent {e}): {err:e}");
        }
    }
}

/// X-ray of values near 1e36 over ~46 k padded grid points: unscaled, the spectrum's origin
/// (their sum) is beyond f32.
#[test]
fn xray_of_values_whose_transform_overflows_f32_is_the_scaled_image() {
    check_scaled(ModeKind::Xray, 120, 1);
}

/// Contours of values near 5e18: |∇ρ|² reaches ~1e37 at the phantom's edges, and the bands'
/// transforms overflow.
#[test]
fn contours_of_values_whose_squared_gradient_overflows_f32_are_the_scaled_image() {
    check_scaled(ModeKind::Contour, 62, 2);
}

/// Without the scale the same transforms are not finite: the scale is what the tests above
/// exercise, not a margin they happen to stay within.
#[test]
fn unscaled_the_transform_would_overflow() {
    for (kind, k) in [(ModeKind::Xray, 120), (ModeKind::Contour, 62)] {
        let mode = mode(kind);
        let big = phantom_times_pow2(k);
        let bands = fvr_spectrum::canonical_bands(&mode.bands());
        let op = fvr::GradientOperator::Central;
        let spec = fvr_spectrum::forward_bands(
            big.dims(),
            big.spacing(),
            2.0,
            fvr_spectrum::DEFAULT_KERNEL.kernel(2.0),
            fvr_spectrum::Deapodization::default(),
            &bands,
            |z, out| -> Result<(), fvr_spectrum::SpectrumError> {
                Ok(fvr_sh::bands::fill_bands(
                    &big,
                    &op,
                    ValueScale::ONE,
                    &bands,
                    z..z + 1,
                    out,
                )?)
            },
        )
        .unwrap();
        use fvr_spectrum::SpectrumSource;
        let data = spec.contiguous().unwrap();
        assert!(
            data.iter().any(|c| !c.re.is_finite() || !c.im.is_finite()),
            "{kind:?}: unscaled, the transform stays finite"
        );
    }
}

/// An image whose own values exceed f32 (ray sums of values near f32's limit) is an error
/// that says so; nothing is returned to write.
#[test]
fn an_image_beyond_f32_is_refused() {
    let mode = mode(ModeKind::Xray);
    let s = in_memory(&phantom_times_pow2(126), &mode);
    assert!(s.meta().value_scale.exponent() > 0);
    let err = render(&s, &mode).unwrap_err().to_string();
    assert!(err.contains("f32"), "{err}");
    assert!(err.contains("nothing written"), "{err}");
}
