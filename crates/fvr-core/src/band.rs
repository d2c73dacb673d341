//! What one band of a spectrum is the transform of.
//!
//! The rules that go with a band — which bands a rendering mode needs and how each band's
//! voxels are filled from a volume — live in `fvr_sh::bands`, beside the gradient and
//! spherical-harmonic code they need; this crate holds only the name.

use serde::{Deserialize, Serialize};

/// What one band of a spectrum is the transform of.
///
/// The derived order is the canonical storage order (density, then SH bands by l and m,
/// then moments by axis), and the serde form is the one store manifests record
/// (`formats/spectrum.md`): variant order and fields are part of the file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Band {
    /// The density ρ itself (X-ray mode).
    Density,
    /// The spherical-harmonic volume V_lm = |∇ρ|²·Y_lm(∇ρ/|∇ρ|) (contour and shaded modes).
    Sh { l: u16, m: i16 },
    /// The first moment x_d·ρ along world axis d (depth cueing).
    Moment { axis: u8 },
    /// Combined band `index` of a store shaped by its views: a fixed linear combination of SH
    /// bands, recorded in the store's manifest ([`crate::Combination`]).
    Combined { index: u16 },
}

impl Band {
    /// Whether the band is computed from the volume's gradient (the SH bands).
    pub fn needs_gradient(&self) -> bool {
        matches!(self, Band::Sh { .. } | Band::Combined { .. })
    }

    /// The band's degree in ρ: 1 for the density and the moments (linear in ρ), 2 for the SH
    /// and combined bands (|∇ρ|² times a direction's function).
    pub fn degree(&self) -> u32 {
        match self {
            Band::Density | Band::Moment { .. } => 1,
            Band::Sh { .. } | Band::Combined { .. } => 2,
        }
    }

    /// Whether the band's indices are valid (|m| ≤ l, moment axis 0..=2).
    pub fn is_valid(&self) -> bool {
        match *self {
            Band::Density => true,
            Band::Sh { l, m } => m.unsigned_abs() <= l,
            Band::Moment { axis } => axis <= 2,
            Band::Combined { .. } => true,
        }
    }
}

impl std::fmt::Display for Band {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Band::Density => write!(f, "density"),
            Band::Sh { l, m } => write!(f, "sh({l},{m})"),
            Band::Moment { axis } => write!(f, "moment({})", ["x", "y", "z"][*axis as usize % 3]),
            Band::Combined { index } => write!(f, "combined({index})"),
        }
    }
}

/// The [`Band`] of an (l, m) pair.
pub fn sh_band(l: usize, m: isize) -> Band {
    Band::Sh {
        l: l as u16,
        m: m as i16,
    }
}

/// The bands of a depth-cued X-ray spectrum, in storage order: ρ, x·ρ, y·ρ, z·ρ.
pub const DEPTH_CUE_BANDS: [Band; 4] = [
    Band::Density,
    Band::Moment { axis: 0 },
    Band::Moment { axis: 1 },
    Band::Moment { axis: 2 },
];

/// Bands sorted in canonical order without duplicates.
pub fn canonical_bands(bands: &[Band]) -> Vec<Band> {
    let mut v = bands.to_vec();
    v.sort_unstable();
    v.dedup();
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_order_is_density_sh_moments() {
        let b = canonical_bands(&[
            Band::Moment { axis: 1 },
            sh_band(2, -1),
            Band::Density,
            sh_band(0, 0),
            sh_band(2, -1),
            Band::Moment { axis: 0 },
        ]);
        assert_eq!(
            b,
            vec![
                Band::Density,
                sh_band(0, 0),
                sh_band(2, -1),
                Band::Moment { axis: 0 },
                Band::Moment { axis: 1 }
            ]
        );
        assert!(sh_band(3, -3).is_valid() && !sh_band(2, 3).is_valid());
        assert!(!Band::Moment { axis: 3 }.is_valid());
    }
}
