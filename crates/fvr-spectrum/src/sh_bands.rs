//! Spectra of the spherical-harmonic volumes V_lm = |∇ρ|²·Y_lm(∇ρ/|∇ρ|) of the contour and
//! shaded modes, generated plane by plane straight into the transform.

use crate::{forward_bands, Band, HalfSpectrum, KernelChoice, SpectrumError};
use fvr_sh::{sh_volume_slab, GradientOperator};
use fvr_volume::Volume;

/// The [`Band`] of an (l, m) pair.
pub fn sh_band(l: usize, m: isize) -> Band {
    Band::Sh {
        l: l as u16,
        m: m as i16,
    }
}

/// The half spectrum of the SH volumes for `bands` (pairs (l, m)), interleaved in that order.
///
/// Each z-plane of every band is computed once, from the gradient of `vol` by `op`, right
/// before its 2D transforms; the SH volumes are never held whole in memory.
pub fn forward_sh_bands(
    vol: &Volume,
    op: &GradientOperator,
    bands: &[(usize, isize)],
    pad: f64,
    kernel: KernelChoice,
) -> Result<HalfSpectrum, SpectrumError> {
    let labels: Vec<Band> = bands.iter().map(|&(l, m)| sh_band(l, m)).collect();
    let failure = std::sync::Mutex::new(None);
    let spec = forward_bands(
        vol.dims(),
        vol.spacing(),
        pad,
        kernel.kernel(pad),
        &labels,
        |k, out| {
            if let Err(e) = sh_volume_slab(vol, op, bands, k..k + 1, out) {
                *failure.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
            }
        },
    )?;
    match failure.into_inner().unwrap_or_else(|p| p.into_inner()) {
        Some(e) => Err(SpectrumError::Bands(e.to_string())),
        None => Ok(spec),
    }
}
