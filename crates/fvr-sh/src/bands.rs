//! How each [`Band`] is filled from a volume — the one rule, used by the in-core transform
//! (`fvr_spectrum`) and the out-of-core prepare (`fvr_store`) alike. Which bands a rendering
//! mode needs is [`crate::RenderMode::bands`], beside this module.
//!
//! - [`Band::Density`]: the samples themselves;
//! - [`Band::Sh`]: V_lm = |∇ρ|²·Y_lm(∇ρ/|∇ρ|) by [`crate::sh_volume_slab`] (the gradient
//!   reads up to [`crate::GradientOperator::radius`] planes beyond the slab);
//! - [`Band::Moment`]: x_d·ρ with x_d the world coordinate of the voxel centre
//!   ((i − (N_d − 1)/2)·s_d, as [`Volume::voxel_centre`]), computed in f64 and rounded once.

use crate::{sh_volume_slab, GradientOperator, ShError};
use fvr_core::{Band, Volume};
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
    bands: &[Band],
    z: Range<usize>,
    out: &mut [f32],
) -> Result<(), ShError> {
    fill_bands_at(vol, 0, vol.dims()[2], op, bands, z, out)
}

/// [`fill_bands`] of planes `z` of `vol`, which holds planes `z0..` of a volume of `nz`
/// planes (a slab read from a file: the moment bands need the planes' place in the whole
/// volume; the slab holds the gradient's halo planes, and at the volume's own faces its
/// faces are the volume's).
pub fn fill_bands_at(
    vol: &Volume,
    z0: usize,
    nz: usize,
    op: &GradientOperator,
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
                block[..s].copy_from_slice(data);
                i += 1;
            }
            Band::Sh { .. } => {
                let n = sh.len();
                if !bands[i..i + n].iter().all(Band::needs_gradient) {
                    return Err(ShError::BandOrder);
                }
                sh_volume_slab(vol, op, &sh, z.clone(), &mut block[..n * s])?;
                i += n;
            }
            Band::Combined { .. } => return Err(ShError::CombinedBand),
            Band::Moment { axis } => {
                let d = axis as usize % 3;
                let n = [nx, ny, nz][d];
                let sp = vol.spacing()[d];
                // As `Volume::voxel_centre`, in f64.
                let coord = |i: usize| (i as f64 - (n as f64 - 1.0) / 2.0) * sp;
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
