//! Power-of-two scaling of voxel values whose transform would overflow f32.
//!
//! The band volumes are transformed in f32. A band's largest spectral magnitude is at most
//! its largest absolute value times the number of grid points summed, so values near f32's
//! limit (a float volume of 1e36 at 128³, or 1e18 once squared into the |∇ρ|² of the SH
//! bands) overflow to ±Inf in the transform though every voxel is finite. Such a volume is
//! transformed as ρ' = ρ·2^−e instead: each band is filled from ρ' (a band of degree d in ρ,
//! [`Band::degree`], is multiplied by 2^−d·e), and an image of bands of degree d is multiplied
//! by 2^d·e after its inverse transform, in f64. Multiplying by a power of two is exact in
//! binary floating point (short of the subnormal range), so the undone image is the image
//! of ρ to the same relative precision. `e` is 0 — nothing changes, bit for bit — for every
//! volume whose transform fits ([`ValueScale::needed`]); a store records `e` (formats/spectrum.md,
//! version 3).

use crate::Band;

/// What a band's transform may reach: f32's largest finite value (≈ 2^128) with 2^28 of
/// headroom for the deapodization's division (at most a few hundred at the grid's edge) and
/// rounding.
pub const TRANSFORM_LIMIT: f64 = 1.2676506002282294e30; // 2^100

/// The largest exponent a store may record: beyond any f32 volume's need (2^128 squared
/// and summed over 2^40 points, with any gradient gain a finite spacing gives in f64).
pub const MAX_EXPONENT: u32 = 1024;

/// ρ' = ρ·2^−`exponent`: the scale the band volumes were filled with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct ValueScale {
    exponent: u32,
}

impl ValueScale {
    /// No scaling.
    pub const ONE: ValueScale = ValueScale { exponent: 0 };

    /// The scale 2^−`exponent`, if at most [`MAX_EXPONENT`].
    pub fn from_exponent(exponent: u32) -> Option<Self> {
        (exponent <= MAX_EXPONENT).then_some(ValueScale { exponent })
    }

    /// `e` of ρ' = ρ·2^−e.
    pub fn exponent(self) -> u32 {
        self.exponent
    }

    /// Whether values are scaled at all.
    pub fn is_one(self) -> bool {
        self.exponent == 0
    }

    /// 2^−d·e for a band of degree d: what the band's values are multiplied by when filled.
    pub fn band_factor(self, band: &Band) -> f64 {
        pow2(-(band.degree() as i64) * self.exponent as i64)
    }

    /// 2^d·e: what an image of bands of degree d is multiplied by to undo the scale.
    pub fn image_factor(self, degree: u32) -> f64 {
        pow2(degree as i64 * self.exponent as i64)
    }

    /// The smallest scale under which every band's transform stays within
    /// [`TRANSFORM_LIMIT`]: `bounds` gives, per band, its degree in ρ and the bound of its
    /// absolute value at |ρ| ≤ 1 (the band's gain: 1 for the density, the largest |x_d| for
    /// a moment, the squared gradient gain times the largest |Y_lm| for an SH band); `max_abs`
    /// is the volume's largest |ρ| and `points` the number of grid points a transform sums.
    /// [`ValueScale::ONE`] whenever that fits unscaled; None if no exponent up to
    /// [`MAX_EXPONENT`] does (a non-finite bound).
    pub fn needed(
        bounds: impl IntoIterator<Item = (u32, f64)>,
        max_abs: f64,
        points: f64,
    ) -> Option<Self> {
        let max_abs = max_abs.abs();
        if max_abs == 0.0 {
            return Some(Self::ONE);
        }
        let mut e = 0u32;
        for (degree, gain) in bounds {
            if degree == 0 || gain == 0.0 {
                continue;
            }
            // gain·(max_abs·2^−e)^d·points ≤ LIMIT, in logs (nothing here may overflow).
            let log_need = gain.log2() + degree as f64 * max_abs.log2() + points.log2()
                - TRANSFORM_LIMIT.log2();
            if !log_need.is_finite() {
                return None;
            }
            if log_need > 0.0 {
                let d = (log_need / degree as f64).ceil();
                if d > MAX_EXPONENT as f64 {
                    return None;
                }
                e = e.max(d as u32);
            }
        }
        Some(ValueScale { exponent: e })
    }
}

/// 2^k in f64 (|k| beyond f64's range saturates to 0 or +Inf).
fn pow2(k: i64) -> f64 {
    2f64.powi(k.clamp(-2000, 2000) as i32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ordinary_volumes_are_not_scaled() {
        // A CT in HU at 1024³ padded twice, density and SH bands of gain 4 (spacing 0.5).
        let points = (2048f64).powi(3);
        let bounds = [(1, 1.0), (2, 16.0 * 0.3)];
        assert_eq!(
            ValueScale::needed(bounds, 3071.0, points),
            Some(ValueScale::ONE)
        );
        assert_eq!(
            ValueScale::needed(bounds, 0.0, points),
            Some(ValueScale::ONE)
        );
    }

    #[test]
    fn the_exponent_brings_every_band_within_the_limit_and_no_further() {
        for (degree, gain, max_abs, points) in [
            (1, 1.0, 1e36, 4096.0),
            (1, 1.0, 3.4e38, 2f64.powi(33)),
            (2, 0.28, 1e18, 64f64.powi(3)),
            (2, 1e12, 3.4e38, 8.0),
            (1, 100.0, 1e30, 1e6),
        ] {
            let s = ValueScale::needed([(degree, gain)], max_abs, points).unwrap();
            let reach = |e: u32| gain * (max_abs * pow2(-(e as i64))).powi(degree as i32) * points;
            assert!(s.exponent() > 0, "{degree} {gain} {max_abs}");
            assert!(reach(s.exponent()) <= TRANSFORM_LIMIT, "{degree} {max_abs}");
            assert!(
                reach(s.exponent() - 1) > TRANSFORM_LIMIT,
                "the smallest: {degree} {max_abs}"
            );
            // Band and image factors undo each other exactly.
            let band = if degree == 1 {
                Band::Density
            } else {
                Band::Sh { l: 2, m: 0 }
            };
            assert_eq!(s.band_factor(&band) * s.image_factor(degree), 1.0);
        }
    }

    #[test]
    fn the_largest_of_the_bands_decides() {
        let a = ValueScale::needed([(1, 1.0)], 1e20, 1e12).unwrap();
        let b = ValueScale::needed([(2, 1.0)], 1e20, 1e12).unwrap();
        let both = ValueScale::needed([(1, 1.0), (2, 1.0)], 1e20, 1e12).unwrap();
        assert_eq!(both.exponent(), a.exponent().max(b.exponent()));
    }

    #[test]
    fn unreachable_bounds_are_none() {
        assert_eq!(ValueScale::needed([(1, f64::INFINITY)], 1.0, 8.0), None);
        assert_eq!(ValueScale::from_exponent(MAX_EXPONENT + 1), None);
        assert_eq!(ValueScale::from_exponent(3).unwrap().exponent(), 3);
    }
}
