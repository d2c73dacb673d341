//! The spatial-domain reference: the same mode integrated by ray marching
//! ([`fvr_reference::project`]), with the same header conventions as Fourier frames.

use crate::attributes::{FrameAttributes, Method};
use crate::error::{invalid, Result};
use crate::mode::ResolvedMode;
use crate::render::Frame;
use fvr_core::Volume;
use fvr_exr::Image;
use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_render::RenderMode;

/// The per-voxel field whose line integral `mode` renders for one view (`exact`: the
/// untruncated transfer function instead of the series).
pub fn mode_field(
    vol: &Volume,
    mode: &ResolvedMode,
    basis: &ViewBasis,
    exact: bool,
) -> Result<Volume> {
    let m = mode.for_view(basis);
    if let RenderMode::DepthCued { a, b } = m {
        return Ok(Volume::from_fn(vol.dims(), vol.spacing(), |i, j, k| {
            let s = fvr_core::dot(vol.voxel_centre(i, j, k), basis.forward);
            ((a + b * s) * vol.get(i, j, k) as f64) as f32
        })?);
    }
    let Some(series) = m.series() else {
        return Ok(vol.clone());
    };
    let op = &mode.request.gradient;
    Ok(match m {
        RenderMode::Shaded { light, .. } => {
            fvr_reference::transfer_field(vol, op, &series, light, true, exact)?
        }
        _ => fvr_reference::transfer_field(vol, op, &series, basis.forward, false, exact)?,
    })
}

/// The reference image of one view, marching `step` voxels of the smallest spacing.
pub fn reference_view(
    vol: &Volume,
    mode: &ResolvedMode,
    basis: &ViewBasis,
    grid: &ImageGrid,
    step: f64,
    exact: bool,
) -> Result<Frame> {
    if !(step > 0.0 && step <= fvr_reference::MAX_STEP_VOXELS) {
        return Err(invalid(format!(
            "--step must be in (0, {}] voxels, got {step}",
            fvr_reference::MAX_STEP_VOXELS
        )));
    }
    if mode.request.voxel_model != fvr_core::VoxelModel::Linear {
        return Err(invalid(format!(
            "the spatial reference marches the trilinear interpolant of the voxels: it renders \
             --voxel-model linear only, not {}",
            mode.request.voxel_model
        )));
    }
    let field = mode_field(vol, mode, basis, exact)?;
    let img = fvr_reference::project(&field, basis, grid, step);
    let image = Image {
        width: grid.width,
        height: grid.height,
        data: img.iter().map(|&v| v as f32).collect(),
    };
    crate::render::check_finite("the reference view", &image)?;
    Ok(Frame {
        index: 0,
        image,
        attributes: FrameAttributes {
            basis: *basis,
            pixel: grid.pixel,
            mode: mode.for_view(basis),
            gradient: mode.request.gradient,
            method: Method::Reference { exact, step },
            frame: None,
            extent: std::array::from_fn(|d| vol.dims()[d] as f64 * vol.spacing()[d]),
        },
        slice_seconds: 0.0,
        ifft_seconds: 0.0,
        slab_seconds: [0.0; 2],
        slab_points: 0,
    })
}
