//! Contour and shaded modes: the Fourier path against the spatial reference of the same
//! truncated series, symmetries, and the degenerate inputs.

use fvr_core::Volume;
use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_phantom::{GaussianBlob, GaussianMixture};
use fvr_render::{Projector, RenderMode};
use fvr_sh::GradientOperator;
use fvr_spectrum::{forward_spectrum, HalfSpectrum, SpectrumSource, DEFAULT_KERNEL};
use fvr_testkit::rel_l2;

/// A few broad blobs: smooth enough that trilinear (reference) and band-limited (Fourier)
/// interpolation of the contour field agree.
fn smooth_phantom(n: usize, sigma: f64) -> Volume {
    let h = n as f64 / 2.0;
    let mix = GaussianMixture {
        blobs: vec![
            GaussianBlob {
                centre: [0.15 * h, -0.1 * h, 0.05 * h],
                sigma,
                amplitude: 1.0,
            },
            GaussianBlob {
                centre: [-0.2 * h, 0.2 * h, -0.1 * h],
                sigma: 0.8 * sigma,
                amplitude: 0.7,
            },
            GaussianBlob {
                centre: [0.0, 0.05 * h, 0.25 * h],
                sigma: 0.7 * sigma,
                amplitude: 0.5,
            },
        ],
    };
    mix.sample([n; 3], [1.0; 3]).unwrap()
}

fn spectrum(vol: &Volume, mode: &RenderMode) -> HalfSpectrum {
    forward_spectrum(
        vol,
        &GradientOperator::Central,
        &mode.bands(),
        2.0,
        DEFAULT_KERNEL,
    )
    .unwrap()
}

fn fourier(
    spec: &HalfSpectrum,
    mode: &RenderMode,
    basis: &ViewBasis,
    grid: &ImageGrid,
) -> Vec<f32> {
    let w = mode.weights(basis, &spec.meta().bands).unwrap();
    Projector::new().render(spec, &w, basis, grid).unwrap().data
}

fn reference(vol: &Volume, mode: &RenderMode, basis: &ViewBasis, grid: &ImageGrid) -> Vec<f64> {
    let series = mode.series().unwrap();
    let field = match mode {
        RenderMode::Shaded { light, .. } => fvr_reference::transfer_field(
            vol,
            &GradientOperator::Central,
            &series,
            *light,
            true,
            false,
        )
        .unwrap(),
        _ => fvr_reference::transfer_field(
            vol,
            &GradientOperator::Central,
            &series,
            basis.forward,
            false,
            false,
        )
        .unwrap(),
    };
    fvr_reference::project(&field, basis, grid, 0.25)
}

#[test]
fn contour_matches_the_spatial_reference() {
    let vol = smooth_phantom(48, 6.0);
    let mode = RenderMode::Contour {
        k: 8,
        lmax: 4,
        window: fvr_render::ShWindow::None,
    };
    let spec = spectrum(&vol, &mode);
    for (dir, up, bar) in [
        ([0.0, 0.0, 1.0], None, 1e-4),
        ([1.0, 0.0, 0.0], None, 1e-4),
        ([0.0, -1.0, 0.0], None, 1e-4),
        ([1.0, 2.0, 3.0], None, 2e-2),
        ([-0.6, 0.3, 0.5], Some([0.0, 0.0, 1.0]), 2e-2),
    ] {
        let basis = ViewBasis::new(dir, up).unwrap();
        // Even sizes like the volume's: pixel centres on voxel centres for axis views.
        let grid = ImageGrid::new(64, 60, 1.0).unwrap();
        let f = fourier(&spec, &mode, &basis, &grid);
        let r = reference(&vol, &mode, &basis, &grid);
        let err = rel_l2(&f, &r);
        println!("contour dir {dir:?}: rel L2 {err:.2e}");
        assert!(err < bar, "{dir:?}: {err}");
    }
}

#[test]
fn shaded_matches_the_spatial_reference() {
    let vol = smooth_phantom(48, 6.0);
    let mode = RenderMode::Shaded {
        light: [0.48, 0.6, 0.64],
        lmax: 2,
        window: fvr_render::ShWindow::None,
    };
    let spec = spectrum(&vol, &mode);
    for dir in [[0.0, 0.0, -1.0], [1.0, -1.0, 0.5]] {
        let basis = ViewBasis::new(dir, None).unwrap();
        let grid = ImageGrid::new(64, 64, 1.0).unwrap();
        let err = rel_l2(
            &fourier(&spec, &mode, &basis, &grid),
            &reference(&vol, &mode, &basis, &grid),
        );
        println!("shaded dir {dir:?}: rel L2 {err:.2e}");
        assert!(err < 2e-2, "{dir:?}: {err}");
    }
}

#[test]
fn opposite_views_mirror_left_right() {
    let vol = smooth_phantom(40, 5.0);
    let mode = RenderMode::Contour {
        k: 8,
        lmax: 4,
        window: fvr_render::ShWindow::None,
    };
    let spec = spectrum(&vol, &mode);
    let grid = ImageGrid::new(57, 50, 1.0).unwrap();
    let d = [0.3, -0.5, 0.8];
    let a = ViewBasis::new(d, None).unwrap();
    let b = ViewBasis::new([-d[0], -d[1], -d[2]], None).unwrap();
    let ia = fourier(&spec, &mode, &a, &grid);
    let ib = fourier(&spec, &mode, &b, &grid);
    let peak = ia.iter().cloned().fold(0.0, f32::max);
    let mut worst = 0.0f32;
    for row in 0..grid.height {
        for col in 0..grid.width {
            let x = ia[col + grid.width * row];
            let y = ib[(grid.width - 1 - col) + grid.width * row];
            worst = worst.max((x - y).abs());
        }
    }
    assert!(worst < 1e-5 * peak, "{worst} vs peak {peak}");
}

#[test]
fn constant_volume_gives_an_all_zero_contour() {
    let vol = Volume::from_fn([12, 10, 9], [1.0, 1.5, 0.7], |_, _, _| 3.5).unwrap();
    let mode = RenderMode::Contour {
        k: 8,
        lmax: 6,
        window: fvr_render::ShWindow::None,
    };
    let spec = spectrum(&vol, &mode);
    let basis = ViewBasis::new([1.0, 1.0, 1.0], None).unwrap();
    let grid = ImageGrid::default_for(vol.extent(), vol.spacing(), None).unwrap();
    let img = fourier(&spec, &mode, &basis, &grid);
    assert!(
        img.iter().all(|&v| v == 0.0),
        "max {}",
        img.iter().cloned().fold(0.0, f32::max)
    );
}

#[test]
fn impulses_and_thin_volumes_give_finite_images() {
    let cases: Vec<Volume> = vec![
        Volume::from_fn([9, 9, 9], [1.0; 3], |i, j, k| {
            if (i, j, k) == (4, 4, 4) {
                1.0
            } else {
                0.0
            }
        })
        .unwrap(),
        Volume::from_fn([16, 12, 1], [1.0; 3], |i, j, _| ((i * j) % 5) as f32).unwrap(),
        Volume::from_fn([2, 11, 7], [1.0, 0.5, 2.0], |i, j, k| (i + j + k) as f32).unwrap(),
        Volume::from_fn([1, 1, 1], [1.0; 3], |_, _, _| 1.0).unwrap(),
    ];
    for vol in cases {
        for mode in [
            RenderMode::Contour {
                k: 8,
                lmax: 4,
                window: fvr_render::ShWindow::None,
            },
            RenderMode::Shaded {
                light: [0.0, 0.0, 1.0],
                lmax: 2,
                window: fvr_render::ShWindow::None,
            },
        ] {
            let spec = spectrum(&vol, &mode);
            for dir in [[0.0, 0.0, 1.0], [0.3, 0.4, -0.2]] {
                let basis = ViewBasis::new(dir, None).unwrap();
                let grid = ImageGrid::default_for(vol.extent(), vol.spacing(), None).unwrap();
                let img = fourier(&spec, &mode, &basis, &grid);
                assert!(
                    img.iter().all(|v| v.is_finite()),
                    "{:?} {mode:?}",
                    vol.dims()
                );
            }
        }
    }
}
