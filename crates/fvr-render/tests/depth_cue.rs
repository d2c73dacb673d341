//! Depth cueing: exact from the moment spectra.

use fvr_core::Volume;
use fvr_geometry::{dot, ImageGrid, ViewBasis};
use fvr_phantom::GaussianMixture;
use fvr_render::{Projector, RenderMode};
use fvr_spectrum::{
    forward_spectrum, forward_volume, HalfSpectrum, SpectrumSource, DEFAULT_KERNEL,
};
use fvr_testkit::rel_l2;

fn render(spec: &HalfSpectrum, mode: &RenderMode, basis: &ViewBasis, grid: &ImageGrid) -> Vec<f32> {
    let w = mode.weights(basis, &spec.meta().bands).unwrap();
    Projector::new().render(spec, &w, basis, grid).unwrap().data
}

const VIEWS: [[f64; 3]; 2] = [[0.2, -0.4, 1.0], [1.0, 1.0, 0.3]];

/// The depth-cue spectrum (density and its three first moments) of a volume.
fn moments(vol: &Volume) -> HalfSpectrum {
    forward_spectrum(
        vol,
        &fvr_sh::GradientOperator::Central,
        &fvr_spectrum::DEPTH_CUE_BANDS,
        2.0,
        DEFAULT_KERNEL,
    )
    .unwrap()
}

#[test]
fn without_slope_depth_cue_is_the_scaled_projection() {
    let dims = [30, 34, 28];
    let sp = [1.0, 0.9, 1.1];
    let vol = GaussianMixture::seeded(dims, sp, 8)
        .sample(dims, sp)
        .unwrap();
    let moments = moments(&vol);
    let plain = forward_volume(&vol, 2.0, DEFAULT_KERNEL).unwrap();
    for dir in VIEWS {
        let basis = ViewBasis::new(dir, None).unwrap();
        let grid = ImageGrid::default_for(vol.extent(), sp, None).unwrap();
        let cued = render(
            &moments,
            &RenderMode::DepthCued { a: 2.0, b: 0.0 },
            &basis,
            &grid,
        );
        let xray = render(&plain, &RenderMode::Xray, &basis, &grid);
        let want: Vec<f64> = xray.iter().map(|&v| 2.0 * v as f64).collect();
        assert!(rel_l2(&cued, &want) < 1e-6, "B = 0");
    }
}

/// ∫ s·ρ dt in closed form for Gaussian blobs: the pixel lies on the plane x·f = 0, so along
/// its ray s = t and ∫ t·ρ_blob dt = (c·f)·∫ ρ_blob dt for a blob of centre c.
#[test]
fn slope_term_matches_the_closed_form() {
    let dims = [44, 48, 40];
    let sp = [1.0, 0.9, 1.1];
    let mix = GaussianMixture::seeded(dims, sp, 8);
    let vol = mix.sample(dims, sp).unwrap();
    let moments = moments(&vol);
    for dir in VIEWS {
        let basis = ViewBasis::new(dir, None).unwrap();
        let grid = ImageGrid::default_for(vol.extent(), sp, None).unwrap();
        let cued = render(
            &moments,
            &RenderMode::DepthCued { a: 0.0, b: 1.0 },
            &basis,
            &grid,
        );
        let exact: Vec<f64> = (0..grid.height)
            .flat_map(|row| (0..grid.width).map(move |col| (col, row)))
            .map(|(col, row)| {
                let x = grid.world_of_pixel(&basis, col, row);
                mix.blobs
                    .iter()
                    .map(|b| dot(b.centre, basis.forward) * b.line_integral(x, basis.forward))
                    .sum()
            })
            .collect();
        let err = rel_l2(&cued, &exact);
        println!("dir {dir:?}: ∫ s·ρ vs closed form {err:.2e}");
        assert!(err < 1e-4, "{dir:?}: {err}");
    }
}

/// Against the spatial-domain reference: ray marching through the field s·ρ.
#[test]
fn slope_term_matches_the_spatial_reference() {
    let dims = [64, 64, 64];
    let sp = [1.0; 3];
    // Broader blobs (σ 3–6 voxels), centred so they stay 5σ inside the box: smooth enough for
    // the trilinear reference to be within 1 % itself, and not cut by the box.
    let mut mix = GaussianMixture::seeded(dims, sp, 8);
    for b in &mut mix.blobs {
        b.sigma *= 1.5;
        b.centre = b.centre.map(|c| c * 0.2);
    }
    let vol = mix.sample(dims, sp).unwrap();
    let moments = moments(&vol);
    for dir in VIEWS {
        let basis = ViewBasis::new(dir, None).unwrap();
        let grid = ImageGrid::default_for(vol.extent(), sp, None).unwrap();
        let cued = render(
            &moments,
            &RenderMode::DepthCued { a: 0.0, b: 1.0 },
            &basis,
            &grid,
        );
        let field = Volume::from_fn(dims, sp, |i, j, k| {
            (dot(vol.voxel_centre(i, j, k), basis.forward) * vol.get(i, j, k) as f64) as f32
        })
        .unwrap();
        let reference = fvr_reference::project(&field, &basis, &grid, 0.25);
        let err = rel_l2(&cued, &reference);
        println!("dir {dir:?}: ∫ s·ρ vs spatial reference {err:.2e}");
        assert!(err < 1e-2, "{dir:?}: {err}");
    }
}
