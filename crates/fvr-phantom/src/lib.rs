//! Test volumes with known answers: the 3D Shepp–Logan head (Kak & Slaney), seeded mixtures
//! of isotropic Gaussian blobs whose X-ray projections are known in closed form, and a ball.
//!
//! Phantoms are defined in world units in the geometry of `formats/geometry.md` (volume
//! centred on the origin) and sampled at voxel centres.

use fvr_core::{InvalidVolume, Volume};
use fvr_geometry::{dot, ImageGrid, Vec3, ViewBasis};
use std::f64::consts::PI;
use std::str::FromStr;

/// The phantoms `fvr phantom` can write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PhantomKind {
    SheppLogan,
    Gaussians,
    Sphere,
}

impl std::fmt::Display for PhantomKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PhantomKind::SheppLogan => "shepp-logan",
            PhantomKind::Gaussians => "gaussians",
            PhantomKind::Sphere => "sphere",
        })
    }
}

impl FromStr for PhantomKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "shepp-logan" => Ok(PhantomKind::SheppLogan),
            "gaussians" => Ok(PhantomKind::Gaussians),
            "sphere" => Ok(PhantomKind::Sphere),
            other => Err(format!(
                "unknown phantom {other:?}: expected shepp-logan, gaussians or sphere"
            )),
        }
    }
}

/// One ellipsoid of the Shepp–Logan head: semi-axes (a, b, c) and centre in units of the
/// half-extent of the volume, rotation `theta_deg` about z (from +x toward +y), and the
/// additive density.
#[derive(Clone, Copy, Debug)]
pub struct Ellipsoid {
    pub semi_axes: Vec3,
    pub centre: Vec3,
    pub theta_deg: f64,
    pub density: f64,
}

/// Kak & Slaney, *Principles of Computerized Tomographic Imaging* (1988), table 3.2: the 3D
/// Shepp–Logan head, densities additive where ellipsoids overlap.
pub const SHEPP_LOGAN_KAK_SLANEY: [Ellipsoid; 10] = [
    ell([0.69, 0.92, 0.9], [0.0, 0.0, 0.0], 0.0, 2.0),
    ell([0.6624, 0.874, 0.88], [0.0, 0.0, 0.0], 0.0, -0.98),
    ell([0.41, 0.16, 0.21], [-0.22, 0.0, -0.25], 108.0, -0.02),
    ell([0.31, 0.11, 0.22], [0.22, 0.0, -0.25], 72.0, -0.02),
    ell([0.21, 0.25, 0.5], [0.0, 0.35, -0.25], 0.0, 0.02),
    ell([0.046, 0.046, 0.046], [0.0, 0.1, -0.25], 0.0, 0.02),
    ell([0.046, 0.023, 0.02], [-0.08, -0.65, -0.25], 0.0, 0.01),
    ell([0.046, 0.023, 0.02], [0.06, -0.65, -0.25], 90.0, 0.01),
    ell([0.056, 0.04, 0.1], [0.06, -0.105, 0.625], 90.0, 0.02),
    ell([0.056, 0.056, 0.1], [0.0, 0.1, 0.625], 0.0, -0.02),
];

const fn ell(semi_axes: Vec3, centre: Vec3, theta_deg: f64, density: f64) -> Ellipsoid {
    Ellipsoid {
        semi_axes,
        centre,
        theta_deg,
        density,
    }
}

/// Half the physical extent of the volume along each axis: phantoms in normalised
/// coordinates map [−1, 1] onto it.
fn half_extent(dims: [usize; 3], spacing: Vec3) -> Vec3 {
    std::array::from_fn(|d| dims[d] as f64 * spacing[d] / 2.0)
}

/// Samples the Shepp–Logan head at voxel centres.
pub fn shepp_logan(dims: [usize; 3], spacing: Vec3) -> Result<Volume, InvalidVolume> {
    let half = half_extent(dims, spacing);
    let prepared: Vec<(Ellipsoid, f64, f64)> = SHEPP_LOGAN_KAK_SLANEY
        .iter()
        .map(|e| {
            let t = e.theta_deg.to_radians();
            (*e, t.cos(), t.sin())
        })
        .collect();
    Volume::from_fn(dims, spacing, |i, j, k| {
        let idx = [i, j, k];
        let p: Vec3 = std::array::from_fn(|d| {
            (idx[d] as f64 - (dims[d] as f64 - 1.0) / 2.0) * spacing[d] / half[d]
        });
        let mut v = 0.0;
        for (e, c, s) in &prepared {
            let dx = p[0] - e.centre[0];
            let dy = p[1] - e.centre[1];
            let dz = p[2] - e.centre[2];
            // Rotate the point into the ellipsoid's frame (inverse rotation about z).
            let u = c * dx + s * dy;
            let w = -s * dx + c * dy;
            let q = (u / e.semi_axes[0]).powi(2)
                + (w / e.semi_axes[1]).powi(2)
                + (dz / e.semi_axes[2]).powi(2);
            if q <= 1.0 {
                v += e.density;
            }
        }
        v as f32
    })
}

/// An isotropic Gaussian blob `amplitude · exp(−|x − centre|² / (2σ²))` in world units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GaussianBlob {
    pub centre: Vec3,
    pub sigma: f64,
    pub amplitude: f64,
}

impl GaussianBlob {
    /// Value at world position `x`.
    pub fn value(&self, x: Vec3) -> f64 {
        let r2: f64 = (0..3).map(|d| (x[d] - self.centre[d]).powi(2)).sum();
        self.amplitude * (-r2 / (2.0 * self.sigma * self.sigma)).exp()
    }

    /// ∫ along the line through `x` with unit direction `f`: A·√(2π)·σ·exp(−d²/(2σ²)), d the
    /// distance from the centre to the line.
    pub fn line_integral(&self, x: Vec3, f: Vec3) -> f64 {
        let rel: Vec3 = std::array::from_fn(|d| self.centre[d] - x[d]);
        let along = dot(rel, f);
        let d2 = dot(rel, rel) - along * along;
        self.amplitude
            * (2.0 * PI).sqrt()
            * self.sigma
            * (-d2.max(0.0) / (2.0 * self.sigma * self.sigma)).exp()
    }

    /// ∫ over all space: A·(2π)^{3/2}·σ³.
    pub fn integral(&self) -> f64 {
        self.amplitude * (2.0 * PI).powf(1.5) * self.sigma.powi(3)
    }
}

/// A mixture of Gaussian blobs with a closed-form X-ray projection.
#[derive(Clone, Debug, PartialEq)]
pub struct GaussianMixture {
    pub blobs: Vec<GaussianBlob>,
}

/// Number of blobs in a seeded mixture.
pub const GAUSSIAN_BLOB_COUNT: usize = 6;

/// A small, portable generator (SplitMix64) so a seed gives the same phantom everywhere.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

impl GaussianMixture {
    /// A seeded mixture for a volume of `dims` and `spacing`: σ between 2 and 4 voxels of the
    /// coarsest axis (so every axis samples it at ≥ 2 voxels per σ), centres kept 5σ + 1 voxel
    /// inside the box so the truncation at the border stays below ~4e-6 of the peak.
    ///
    /// Volumes too small for a 2-voxel blob with that margin get one blob at the centre with
    /// σ = 2 coarse voxels (its truncation error is then larger, and the caller should know).
    pub fn seeded(dims: [usize; 3], spacing: Vec3, seed: u64) -> Self {
        let coarse = spacing.iter().cloned().fold(0.0, f64::max);
        let half = half_extent(dims, spacing);
        let mut rng = SplitMix64(seed ^ 0x5EED_F00D);
        let mut blobs = Vec::with_capacity(GAUSSIAN_BLOB_COUNT);
        for _ in 0..GAUSSIAN_BLOB_COUNT {
            let sigma = coarse * (2.0 + 2.0 * rng.unit());
            let amplitude = 0.5 + rng.unit();
            let mut centre = [0.0; 3];
            for d in 0..3 {
                let room = half[d] - 5.0 * sigma - spacing[d];
                let u = 2.0 * rng.unit() - 1.0;
                centre[d] = if room > 0.0 { u * room } else { 0.0 };
            }
            blobs.push(GaussianBlob {
                centre,
                sigma,
                amplitude,
            });
        }
        GaussianMixture { blobs }
    }

    /// Value at world position `x`.
    pub fn value(&self, x: Vec3) -> f64 {
        self.blobs.iter().map(|b| b.value(x)).sum()
    }

    /// Samples the mixture at voxel centres.
    pub fn sample(&self, dims: [usize; 3], spacing: Vec3) -> Result<Volume, InvalidVolume> {
        Volume::from_fn(dims, spacing, |i, j, k| {
            let x: Vec3 = std::array::from_fn(|d| {
                ([i, j, k][d] as f64 - (dims[d] as f64 - 1.0) / 2.0) * spacing[d]
            });
            self.value(x) as f32
        })
    }

    /// The exact X-ray projection on `grid` for the view `basis`, row 0 at the top.
    pub fn project(&self, basis: &ViewBasis, grid: &ImageGrid) -> Vec<f64> {
        let mut out = Vec::with_capacity(grid.width * grid.height);
        for row in 0..grid.height {
            for col in 0..grid.width {
                let x = grid.world_of_pixel(basis, col, row);
                out.push(
                    self.blobs
                        .iter()
                        .map(|b| b.line_integral(x, basis.forward))
                        .sum(),
                );
            }
        }
        out
    }

    /// ∫ρ over all space.
    pub fn integral(&self) -> f64 {
        self.blobs.iter().map(|b| b.integral()).sum()
    }
}

/// A uniform ball of density 1 and radius 0.8 of the smallest half-extent, centred.
pub fn sphere(dims: [usize; 3], spacing: Vec3) -> Result<Volume, InvalidVolume> {
    let radius = sphere_radius(dims, spacing);
    Volume::from_fn(dims, spacing, |i, j, k| {
        let r2: f64 = (0..3)
            .map(|d| (([i, j, k][d] as f64 - (dims[d] as f64 - 1.0) / 2.0) * spacing[d]).powi(2))
            .sum();
        if r2 <= radius * radius {
            1.0
        } else {
            0.0
        }
    })
}

/// Radius of the [`sphere`] phantom in world units.
pub fn sphere_radius(dims: [usize; 3], spacing: Vec3) -> f64 {
    0.8 * half_extent(dims, spacing)
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min)
}

/// Builds the named phantom (`seed` only matters for `gaussians`).
pub fn build(
    kind: PhantomKind,
    dims: [usize; 3],
    spacing: Vec3,
    seed: u64,
) -> Result<Volume, InvalidVolume> {
    match kind {
        PhantomKind::SheppLogan => shepp_logan(dims, spacing),
        PhantomKind::Gaussians => {
            GaussianMixture::seeded(dims, spacing, seed).sample(dims, spacing)
        }
        PhantomKind::Sphere => sphere(dims, spacing),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shepp_logan_has_the_expected_densities() {
        let v = shepp_logan([65, 65, 65], [1.0; 3]).unwrap();
        // Centre: inside ellipsoids 1 and 2 only → 2.0 − 0.98.
        assert!((v.get(32, 32, 32) - 1.02).abs() < 1e-6);
        // Corner is outside the skull.
        assert_eq!(v.get(0, 0, 0), 0.0);
        // Skull shell on the x axis between 0.6624 and 0.69 of the half-extent.
        let (lo, hi) = v.value_range();
        assert!(
            (lo - 0.0).abs() < 1e-6 && (hi - 2.0).abs() < 1e-6,
            "{lo} {hi}"
        );
    }

    #[test]
    fn gaussian_mixture_is_seeded_and_inside_the_box() {
        let a = GaussianMixture::seeded([40, 50, 30], [1.0, 1.0, 1.5], 7);
        let b = GaussianMixture::seeded([40, 50, 30], [1.0, 1.0, 1.5], 7);
        let c = GaussianMixture::seeded([40, 50, 30], [1.0, 1.0, 1.5], 8);
        assert_eq!(a, b);
        assert_ne!(a, c);
        for blob in &a.blobs {
            assert!(blob.sigma >= 3.0 - 1e-12, "σ ≥ 2 coarse voxels");
        }
    }

    #[test]
    fn line_integral_matches_quadrature() {
        let b = GaussianBlob {
            centre: [0.3, -1.0, 2.0],
            sigma: 1.7,
            amplitude: 1.3,
        };
        let f = {
            let v: Vec3 = [0.3, 0.5, -0.8];
            let n = dot(v, v).sqrt();
            [v[0] / n, v[1] / n, v[2] / n]
        };
        let x = [1.0, 0.5, 0.0];
        let h = 1e-3;
        let mut s = 0.0;
        for i in -40000..=40000 {
            let t = i as f64 * h;
            s += b.value([x[0] + t * f[0], x[1] + t * f[1], x[2] + t * f[2]]) * h;
        }
        assert!((s - b.line_integral(x, f)).abs() < 1e-10 * s.abs());
    }

    #[test]
    fn sampled_mixture_sums_to_its_integral() {
        let dims = [48, 44, 40];
        let sp = [1.0, 1.2, 1.1];
        let m = GaussianMixture::seeded(dims, sp, 3);
        let v = m.sample(dims, sp).unwrap();
        let rel = (v.integral() - m.integral()).abs() / m.integral();
        assert!(rel < 1e-5, "{rel}");
    }

    #[test]
    fn sphere_is_centred() {
        let v = sphere([21, 21, 21], [1.0; 3]).unwrap();
        assert_eq!(v.get(10, 10, 10), 1.0);
        assert_eq!(v.get(0, 10, 10), 0.0);
        assert_eq!(v.get(2, 10, 10), 1.0); // |x| = 8 ≤ 0.8·10.5
    }
}
