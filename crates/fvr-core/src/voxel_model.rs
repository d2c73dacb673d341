//! The continuous function a grid of voxel samples stands for, whose projection an image is.

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

/// How the voxel samples are read as a continuous volume. Every image fvr renders is the
/// projection of one of these models; the interpolation kernel only approximates it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VoxelModel {
    /// The band-limited (sinc) interpolant: the spectrum is the voxels' DTFT inside the voxel
    /// grid's Nyquist box and zero outside. Exact for smooth, finely sampled functions (the
    /// closed-form phantoms); rings at sharp edges and at the volume's cut faces.
    BandLimited,
    /// The trilinear interpolant: each voxel a separable tent reaching one spacing beyond its
    /// centre, zero beyond the outermost tents. Its transform is the voxels' periodic DTFT
    /// times Π_d sinc²(f_d·s_d); it does not ring, and a trilinear ray march
    /// (`fvr reference`) integrates the same function.
    Linear,
}

impl VoxelModel {
    /// Every model, in the order the CLI lists them.
    pub const ALL: [VoxelModel; 2] = [VoxelModel::BandLimited, VoxelModel::Linear];

    /// The name the CLI and the EXR header (`fvrVoxelModel`) use.
    pub fn name(self) -> &'static str {
        match self {
            VoxelModel::BandLimited => "band-limited",
            VoxelModel::Linear => "linear",
        }
    }

    /// The model's transform relative to the voxels' DTFT at κ (cycles per voxel along each
    /// axis, κ_d = f_d·s_d), or None where the model has no content (band-limited, outside the
    /// Nyquist box |κ_d| ≤ ½). The DTFT is periodic in κ with period 1 on every axis, so a
    /// model with content beyond the box reads it there by wrapping.
    #[inline]
    pub fn transform(self, kappa: [f64; 3]) -> Option<f64> {
        match self {
            VoxelModel::BandLimited => kappa.iter().all(|k| k.abs() <= 0.5 + 1e-12).then_some(1.0),
            VoxelModel::Linear => Some(kappa.iter().map(|&k| sinc(k).powi(2)).product()),
        }
    }
}

/// sin(πx)/(πx), 1 at 0 (a Taylor step near 0, where the quotient loses digits).
#[inline]
pub fn sinc(x: f64) -> f64 {
    let t = PI * x;
    if t.abs() < 1e-4 {
        1.0 - t * t / 6.0
    } else {
        t.sin() / t
    }
}

impl fmt::Display for VoxelModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for VoxelModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        VoxelModel::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                let names: Vec<_> = VoxelModel::ALL.iter().map(|m| m.name()).collect();
                format!("unknown voxel model '{s}': one of {}", names.join(", "))
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_is_refused() {
        for m in VoxelModel::ALL {
            assert_eq!(m.name().parse::<VoxelModel>(), Ok(m));
        }
        assert!("sinc"
            .parse::<VoxelModel>()
            .unwrap_err()
            .contains("band-limited, linear"));
    }

    /// The tent's transform: ∫ Λ(x)·e^{−2πiκx} dx = sinc²(κ), checked against a quadrature,
    /// and zero at every non-zero integer (the tents sum to a constant).
    #[test]
    fn linear_transform_is_the_tents_transform() {
        for kappa in [0.0, 1e-6, 0.25, 0.5, 0.75, 1.3, 2.5] {
            let n = 20_000;
            let h = 2.0 / n as f64;
            let quad: f64 = (0..=n)
                .map(|i| {
                    let x = -1.0 + i as f64 * h;
                    let w = if i == 0 || i == n { 0.5 } else { 1.0 };
                    w * (1.0 - x.abs()) * (2.0 * PI * kappa * x).cos() * h
                })
                .sum();
            let got = VoxelModel::Linear.transform([kappa, 0.0, 0.0]).unwrap();
            assert!((got - quad).abs() < 1e-8, "κ {kappa}: {got} vs {quad}");
        }
        for k in [1.0, 2.0, -3.0] {
            assert!(VoxelModel::Linear.transform([k, 0.2, 0.0]).unwrap().abs() < 1e-30);
        }
    }

    #[test]
    fn band_limited_stops_at_the_nyquist_box() {
        assert_eq!(
            VoxelModel::BandLimited.transform([0.5, -0.5, 0.0]),
            Some(1.0)
        );
        assert_eq!(VoxelModel::BandLimited.transform([0.0, 0.51, 0.0]), None);
    }
}
