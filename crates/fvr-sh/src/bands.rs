//! How each [`Band`] is filled from a volume — the one rule, used by the in-core transform
//! (`fvr_spectrum`) and the out-of-core prepare (`fvr_store`) alike. Which bands a rendering
//! mode needs is [`crate::RenderMode::bands`], beside this module.
//!
//! - [`Band::Density`]: the samples themselves;
//! - [`Band::Sh`]: V_lm = |∇ρ|²·Y_lm(∇ρ/|∇ρ|) by [`crate::sh_volume_slab`] (the gradient
//!   reads up to [`crate::GradientOperator::radius`] planes beyond the slab);
//! - [`Band::Moment`]: x_d·ρ with x_d the world coordinate of the voxel centre
//!   ((i − (N_d − 1)/2)·s_d, as [`Volume::voxel_centre`]), computed in f64 and rounded once.
//!
//! Every band is filled from ρ·2^−e, e the volume's [`ValueScale`] ([`value_scale_for`]; 0 for
//! every volume whose transform fits f32).

use crate::{sh_volume_slab_scaled, GradientOperator, ShError};
use fvr_core::{Band, ValueScale, Volume};
use std::ops::Range;

/// The (l, m) pairs of the SH bands among `bands`, in order.
pub fn sh_pairs_of(bands: &[Band]) -> Vec<(usize, isize)> {
    bands
        .iter()
        .filter_map(|b| match *b {
            Band::Sh { l, m } => Some((l as usize, m as isize)),
            _ => None,
        })
        .collect()
}

/// Planes of the volume beyond a slab that filling `bands` reads (the gradient's radius when
/// an SH band is among them, else 0).
pub fn halo_planes(bands: &[Band], op: &GradientOperator) -> usize {
    if bands.iter().any(Band::needs_gradient) {
        op.radius()
    } else {
        0
    }
}

/// Writes planes `z` of `bands` of `vol`, band-major (`out` holds `bands.len()` blocks of
/// `nx·ny·z.len()` samples). `bands` must keep its SH bands contiguous (canonical order does).
pub fn fill_bands(
    vol: &Volume,
    op: &GradientOperator,
    scale: ValueScale,
    bands: &[Band],
    z: Range<usize>,
    out: &mut [f32],
) -> Result<(), ShError> {
    fill_bands_at(vol, 0, vol.dims()[2], op, scale, bands, z, out)
}

/// The bound of |`band`| where |ρ| ≤ 1 (the gain [`ValueScale::needed`] takes): 1 for the
/// density, the largest |x_d| for a moment, |∇ρ|'s bound squared times the largest
/// |Y_lm| = √((2l+1)/4π) (the addition theorem) for an SH band. `dims` and `spacing` are the
/// whole volume's. Combined bands are bounded through their sources (see [`value_scale_for`]).
pub fn band_gain(
    band: &Band,
    op: &GradientOperator,
    dims: [usize; 3],
    spacing: [f64; 3],
) -> Result<f64, ShError> {
    Ok(match *band {
        Band::Density => 1.0,
        Band::Moment { axis } => {
            let d = axis as usize % 3;
            (dims[d].saturating_sub(1)) as f64 / 2.0 * spacing[d].abs()
        }
        Band::Sh { l, .. } => {
            let g = op.gain(spacing)?;
            g * g * ((2 * l as usize + 1) as f64 / (4.0 * std::f64::consts::PI)).sqrt()
        }
        Band::Combined { .. } => return Err(ShError::CombinedBand),
    })
}

/// The scale the bands `bands` of a volume of `dims`, `spacing` and largest |ρ| `max_abs`
/// must be filled with so that no transform over `points` grid points overflows f32
/// ([`ValueScale::needed`]); `amplify` bounds what a combination of the bands adds (the
/// largest absolute row sum of a store's combination, else 1).
///
/// # Errors
/// [`ShError::ValueRange`] when no scale keeps them finite.
pub fn value_scale_for(
    bands: &[Band],
    op: &GradientOperator,
    dims: [usize; 3],
    spacing: [f64; 3],
    max_abs: f64,
    points: f64,
    amplify: f64,
) -> Result<ValueScale, ShError> {
    let mut bounds = Vec::with_capacity(bands.len());
    for b in bands {
        bounds.push((
            b.degree(),
            band_gain(b, op, dims, spacing)? * amplify.max(1.0),
        ));
    }
    ValueScale::needed(bounds, max_abs, points).ok_or(ShError::ValueRange { max_abs })
}

/// [`fill_bands`] of planes `z` of `vol`, which holds planes `z0..` of a volume of `nz`
/// planes (a slab read from a file: the moment bands need the planes' place in the whole
/// volume; the slab holds the gradient's halo planes, and at the volume's own faces its
/// faces are the volume's).
#[allow(clippy::too_many_arguments)] // the slab, its place in the volume, the operator, the scale and the bands
pub fn fill_bands_at(
    vol: &Volume,
    z0: usize,
    nz: usize,
    op: &GradientOperator,
    scale: ValueScale,
    bands: &[Band],
    z: Range<usize>,
    out: &mut [f32],
) -> Result<(), ShError> {
    let [nx, ny, _] = vol.dims();
    let nxy = nx * ny;
    let s = nxy * z.len();
    if out.len() != bands.len() * s {
        return Err(ShError::OutputLength {
            expected: bands.len() * s,
            got: out.len(),
        });
    }
    let data = &vol.data()[z.start * nxy..z.end * nxy];
    let sh = sh_pairs_of(bands);
    let mut i = 0;
    while i < bands.len() {
        let block = &mut out[i * s..];
        match bands[i] {
            Band::Density => {
                let f = scale.band_factor(&Band::Density);
                if f == 1.0 {
                    block[..s].copy_from_slice(data);
                } else {
                    for (o, &r) in block[..s].iter_mut().zip(data) {
                        *o = (r as f64 * f) as f32;
                    }
                }
                i += 1;
            }
            Band::Sh { .. } => {
                let n = sh.len();
                if !bands[i..i + n].iter().all(Band::needs_gradient) {
                    return Err(ShError::BandOrder);
                }
                let f = scale.band_factor(&bands[i]);
                sh_volume_slab_scaled(vol, op, &sh, z.clone(), &mut block[..n * s], f)?;
                i += n;
            }
            Band::Combined { .. } => return Err(ShError::CombinedBand),
            Band::Moment { axis } => {
                let d = axis as usize % 3;
                let n = [nx, ny, nz][d];
                let sp = vol.spacing()[d];
                // As `Volume::voxel_centre`, in f64.
                let f = scale.band_factor(&bands[i]);
                let coord = |i: usize| (i as f64 - (n as f64 - 1.0) / 2.0) * sp * f;
                for (v, (o, &r)) in block[..s].iter_mut().zip(data).enumerate() {
                    let i = match d {
                        0 => v % nx,
                        1 => (v / nx) % ny,
                        _ => z0 + z.start + v / nxy,
                    };
                    *o = (coord(i) * r as f64) as f32;
                }
                i += 1;
            }
        }
    }
    Ok(())
}
