//! The voxel models through the library: the linear model's image is the projection of the
//! trilinear interpolant, checked against the spatial ray march (`fvr_reference`, which
//! shares no interpolation code with the Fourier path) at the extremes of shape and spacing,
//! in every mode; both models keep the image's integral.

use fvr::{
    Cache, ImageGrid, Input, ModeKind, ModeRequest, Spectra, SpectraOptions, ViewBasis, Volume,
    VoxelModel,
};
use fvr_testkit::{rel_l2, Rng};

/// A smooth random volume (a few blobs plus noise at `noise` of the peak): sharp enough to
/// show ringing, bounded enough to march.
fn volume(dims: [usize; 3], spacing: [f64; 3], seed: u64, noise: f64) -> Volume {
    let mut rng = Rng::new(seed);
    let blobs: Vec<([f64; 3], f64)> = (0..4)
        .map(|_| {
            let c = std::array::from_fn(|d| rng.range(-0.3, 0.3) * dims[d] as f64 * spacing[d]);
            (c, rng.range(0.5, 1.0))
        })
        .collect();
    let extent: f64 = (0..3)
        .map(|d| dims[d] as f64 * spacing[d])
        .fold(0.0, f64::max);
    let mut v = Volume::from_fn(dims, spacing, |_, _, _| 0.0).unwrap();
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let x = v.voxel_centre(i, j, k);
                let mut s = 0.0;
                for (c, a) in &blobs {
                    let r2: f64 = (0..3).map(|d| (x[d] - c[d]).powi(2)).sum();
                    s += a * (-r2 / (0.04 * extent * extent)).exp();
                }
                s += noise * rng.range(0.0, 1.0);
                let idx = v.index(i, j, k);
                v.data_mut()[idx] = s as f32;
            }
        }
    }
    v
}

fn render(vol: &Volume, mode: &ModeRequest, basis: &ViewBasis, grid: &ImageGrid) -> Vec<f32> {
    let mode = mode.resolve().unwrap();
    let input = Input::from_volume(vol.clone());
    let opts = SpectraOptions {
        cache: Cache::Off,
        combination: None,
        gradient: Some(mode.request.gradient),
        ..Default::default()
    };
    let spectra = Spectra::obtain(&input, &mode.bands(), &opts).unwrap();
    let mut out = None;
    fvr::render_views(&spectra, &mode, &[*basis], grid, 0, false, |f| {
        assert_eq!(
            f.attributes
                .to_exr()
                .iter()
                .find(|(n, _)| n == "fvrVoxelModel")
                .map(|(_, v)| v.clone()),
            Some(fvr_exr::AttrValue::Text(
                mode.request.voxel_model.name().into()
            ))
        );
        out = Some(f.image.data);
        Ok(true)
    })
    .unwrap();
    out.unwrap()
}

fn reference(vol: &Volume, mode: &ModeRequest, basis: &ViewBasis, grid: &ImageGrid) -> Vec<f64> {
    let mode = mode.resolve().unwrap();
    let f = fvr::reference_view(vol, &mode, basis, grid, 0.05, false).unwrap();
    f.image.data.iter().map(|&v| v as f64).collect()
}

fn request(kind: ModeKind, model: VoxelModel) -> ModeRequest {
    ModeRequest {
        kind,
        voxel_model: model,
        light: Some([0.3, -0.5, 0.8]),
        degree: fvr::DegreeRequest {
            lmax: Some(4),
            tolerance: None,
        },
        ..ModeRequest::new(kind)
    }
}

/// Pixels finer than the voxels (the image's own aliasing is then negligible) on an oblique
/// view: the linear model's image is the ray march's, and the band-limited model's is not.
#[test]
fn linear_model_matches_the_trilinear_march_on_anisotropic_volumes() {
    for (dims, spacing) in [
        ([20, 18, 8], [1.0, 1.0, 3.0]),  // thick slices
        ([24, 6, 16], [0.5, 10.0, 0.5]), // spacing ratio 1:20
        ([7, 13, 11], [1.0, 1.3, 0.9]),  // primes
    ] {
        let vol = volume(dims, spacing, 3, 0.2);
        let basis = ViewBasis::new([0.45, 0.8, 0.4], Some([0.0, 0.0, 1.0])).unwrap();
        let extent: [f64; 3] = std::array::from_fn(|d| dims[d] as f64 * spacing[d]);
        let pixel = spacing.iter().cloned().fold(f64::INFINITY, f64::min) * 0.5;
        let grid = ImageGrid::default_for(extent, spacing, Some(pixel)).unwrap();
        let want = reference(
            &vol,
            &request(ModeKind::Xray, VoxelModel::Linear),
            &basis,
            &grid,
        );
        let lin = render(
            &vol,
            &request(ModeKind::Xray, VoxelModel::Linear),
            &basis,
            &grid,
        );
        let bl = render(
            &vol,
            &request(ModeKind::Xray, VoxelModel::BandLimited),
            &basis,
            &grid,
        );
        let (el, eb) = (rel_l2(&lin, &want), rel_l2(&bl, &want));
        eprintln!("{dims:?} {spacing:?}: linear {el:.2e}, band-limited {eb:.2e}");
        assert!(el < 1e-3, "{dims:?}: linear model {el:.2e} from the march");
        assert!(
            el < eb / 2.0,
            "{dims:?}: linear {el:.2e} not closer than band-limited {eb:.2e}"
        );
        // The integral: both models' DC is the voxel sum times the voxel volume.
        let sum: f64 = want.iter().sum();
        for (name, img) in [("linear", &lin), ("band-limited", &bl)] {
            let s: f64 = img.iter().map(|&v| v as f64).sum();
            assert!(
                ((s - sum) / sum).abs() < 2e-3,
                "{name}: integral {s} vs {sum}"
            );
        }
    }
}

/// Axes of length 1 and 2 and prime lengths, in every mode and both models: finite images;
/// the linear model agrees with the march of the same mode's field.
#[test]
fn tiny_and_prime_axes_render_in_every_mode_and_model() {
    for dims in [[1, 9, 7], [2, 11, 5], [13, 1, 2], [3, 3, 3]] {
        let spacing = [1.0, 1.5, 0.75];
        let vol = volume(dims, spacing, 11, 0.0);
        let basis = ViewBasis::new([0.3, 0.9, -0.3], Some([0.0, 0.0, 1.0])).unwrap();
        let extent: [f64; 3] = std::array::from_fn(|d| dims[d] as f64 * spacing[d]);
        let grid = ImageGrid::default_for(extent, spacing, Some(0.375)).unwrap();
        for kind in [ModeKind::Xray, ModeKind::Contour, ModeKind::Shaded] {
            for model in VoxelModel::ALL {
                let img = render(&vol, &request(kind, model), &basis, &grid);
                assert!(
                    img.iter().all(|v| v.is_finite()),
                    "{dims:?} {kind:?} {model}"
                );
                if model == VoxelModel::Linear {
                    let want = reference(&vol, &request(kind, model), &basis, &grid);
                    let peak = want.iter().cloned().fold(0.0, f64::max);
                    if peak > 0.0 {
                        let e = rel_l2(&img, &want);
                        eprintln!("{dims:?} {kind:?}: linear {e:.2e}");
                        assert!(
                            e < 1e-2,
                            "{dims:?} {kind:?}: linear model {e:.2e} from the march"
                        );
                    }
                }
            }
        }
    }
}

/// The CT chest of `../shared/data` (10 mm slices): the linear model's AP view is within 2e-2
/// of the trilinear march and has no stripes of negative mass (ISSUE 12's bar).
#[test]
fn ct_chest_ap_with_the_linear_model_has_no_stripes() {
    let Some(data) = fvr_testkit::shared_data() else {
        eprintln!("SKIPPED: ../shared/data absent");
        return;
    };
    // The values as stored (HU), converted below as this test always has.
    let keep = fvr::OpenOptions {
        values: fvr::ValueOptions {
            hu: fvr::HuMode::Off,
            ..Default::default()
        },
        ..Default::default()
    };
    let Input::Volume { volume: raw, .. } =
        fvr::open_with(&data.join("ctchest/CTChest4.nrrd"), &keep).unwrap()
    else {
        panic!("a volume")
    };
    // HU → attenuation relative to water, air 0.
    let vol = Volume::from_fn(raw.dims(), raw.spacing(), |i, j, k| {
        ((raw.get(i, j, k) as f64).clamp(-1000.0, 3000.0) * 1e-3 + 1.0) as f32
    })
    .unwrap();
    let basis = ViewBasis::new([0.0, 1.0, 0.0], Some([0.0, 0.0, 1.0])).unwrap();
    let extent: [f64; 3] = std::array::from_fn(|d| vol.dims()[d] as f64 * vol.spacing()[d]);
    let grid = ImageGrid::default_for(extent, vol.spacing(), None).unwrap();
    let want = reference(
        &vol,
        &request(ModeKind::Xray, VoxelModel::Linear),
        &basis,
        &grid,
    );
    let peak = want.iter().cloned().fold(0.0, f64::max);
    for (model, bar, floor) in [
        (VoxelModel::Linear, 2e-2, -1e-2),
        (VoxelModel::BandLimited, 1.0, -1.0),
    ] {
        let img = render(&vol, &request(ModeKind::Xray, model), &basis, &grid);
        let e = rel_l2(&img, &want);
        let min = img.iter().cloned().fold(f32::INFINITY, f32::min) as f64;
        eprintln!(
            "CT chest AP {model}: {e:.2e} from the march, minimum {:.2} % of the peak",
            100.0 * min / peak
        );
        assert!(e < bar, "{model}: {e:.2e}");
        assert!(min > floor * peak, "{model}: minimum {min} (peak {peak})");
    }
}

/// The extremes of the contour series through `render`, not only the coefficient code: k = 0
/// (the constant: the image is the projection of |∇ρ|²), 1 and 1000, and L = 64 (2145
/// spectra), each against the march of the same truncated series.
#[test]
fn contour_series_extremes_through_render_match_the_march() {
    let dims = [12, 11, 10];
    let spacing = [1.0, 1.2, 0.9];
    let vol = volume(dims, spacing, 21, 0.0);
    let basis = ViewBasis::new([0.5, -0.7, 0.5], Some([0.0, 0.0, 1.0])).unwrap();
    let extent: [f64; 3] = std::array::from_fn(|d| dims[d] as f64 * spacing[d]);
    let grid = ImageGrid::default_for(extent, spacing, Some(0.45)).unwrap();
    let fejer = fvr::ShWindow::Fejer;
    for (k, lmax, sh_window) in [
        (0, 2, fvr::ShWindow::None),
        (1, 4, fvr::ShWindow::None),
        (1000, 8, fvr::ShWindow::None),
        (8, 64, fvr::ShWindow::None),
        (1000, 64, fvr::ShWindow::None),
        (8, 4, fejer),
    ] {
        let mode = ModeRequest {
            k,
            sh_window,
            degree: fvr::DegreeRequest {
                lmax: Some(lmax),
                tolerance: None,
            },
            ..request(ModeKind::Contour, VoxelModel::Linear)
        };
        let img = render(&vol, &mode, &basis, &grid);
        let want = reference(&vol, &mode, &basis, &grid);
        let peak = want.iter().cloned().fold(0.0, f64::max);
        assert!(
            img.iter().all(|v| v.is_finite()) && peak > 0.0,
            "k {k} L {lmax}"
        );
        let e = rel_l2(&img, &want);
        eprintln!("contour k {k} L {lmax} {sh_window}: {e:.2e} from the march");
        assert!(e < 1e-2, "k {k} L {lmax} {sh_window}: {e:.2e}");
        if sh_window == fejer {
            // The windowed series is ≥ 0, so is the field the march integrates.
            assert!(
                want.iter().all(|&v| v >= -1e-9 * peak),
                "k {k}: negative march"
            );
        }
    }
}
