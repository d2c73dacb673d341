//! The spatial-domain reference projector: rays marched through the volume with trilinear
//! sampling and f64 accumulation, in the geometry of `formats/geometry.md`.
//!
//! It is the in-house check for the Fourier path, so it shares no interpolation code with it:
//! only the camera basis and the pixel grid come from `fvr-geometry`. The continuous volume it
//! integrates is the trilinear interpolant of the voxel samples, zero beyond one voxel outside
//! the outermost voxel centres; along a ray parallel to an axis through voxel centres its
//! integral is exactly the voxel sum times the spacing.

use fvr_core::Volume;
use fvr_geometry::{ImageGrid, Vec3, ViewBasis};
use fvr_sh::{GradientOperator, TransferSeries};
use rayon::prelude::*;

/// Largest step allowed, in units of the smallest voxel spacing.
pub const MAX_STEP_VOXELS: f64 = 0.25;

/// Trilinear value of `vol` at world position `x`, zero outside.
pub fn trilinear(vol: &Volume, x: Vec3) -> f64 {
    let dims = vol.dims();
    let sp = vol.spacing();
    let mut base = [0i64; 3];
    let mut frac = [0.0f64; 3];
    for d in 0..3 {
        let f = x[d] / sp[d] + (dims[d] as f64 - 1.0) / 2.0;
        if f <= -1.0 || f >= dims[d] as f64 {
            return 0.0;
        }
        let fl = f.floor();
        base[d] = fl as i64;
        frac[d] = f - fl;
    }
    let get = |i: i64, j: i64, k: i64| -> f64 {
        if i < 0
            || j < 0
            || k < 0
            || i >= dims[0] as i64
            || j >= dims[1] as i64
            || k >= dims[2] as i64
        {
            0.0
        } else {
            vol.get(i as usize, j as usize, k as usize) as f64
        }
    };
    let mut v = 0.0;
    for c in 0..8 {
        let o = [c & 1, (c >> 1) & 1, (c >> 2) & 1];
        let w: f64 = (0..3)
            .map(|d| if o[d] == 1 { frac[d] } else { 1.0 - frac[d] })
            .product();
        if w != 0.0 {
            v += w * get(
                base[0] + o[0] as i64,
                base[1] + o[1] as i64,
                base[2] + o[2] as i64,
            );
        }
    }
    v
}

/// The parameter range [t0, t1] where the ray x + t·f meets the support of the trilinear
/// volume (the box of voxel centres grown by one voxel), or None.
fn ray_range(vol: &Volume, x: Vec3, f: Vec3) -> Option<(f64, f64)> {
    let dims = vol.dims();
    let sp = vol.spacing();
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for d in 0..3 {
        let half = ((dims[d] as f64 - 1.0) / 2.0 + 1.0) * sp[d];
        if f[d].abs() < 1e-300 {
            if x[d].abs() >= half {
                return None;
            }
            continue;
        }
        let a = (-half - x[d]) / f[d];
        let b = (half - x[d]) / f[d];
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t1 > t0).then_some((t0, t1))
}

/// ∫ ρ(x + t·f) dt by the composite trapezoid rule with a step of at most `step` world units
/// (the integrand vanishes at both ends of the range, so this is the plain sum times h).
pub fn line_integral(vol: &Volume, x: Vec3, f: Vec3, step: f64) -> f64 {
    let Some((t0, t1)) = ray_range(vol, x, f) else {
        return 0.0;
    };
    let n = ((t1 - t0) / step).ceil().max(1.0) as usize;
    let h = (t1 - t0) / n as f64;
    let mut s = 0.0;
    for i in 1..n {
        let t = t0 + i as f64 * h;
        s += trilinear(vol, [x[0] + t * f[0], x[1] + t * f[1], x[2] + t * f[2]]);
    }
    s * h
}

/// The X-ray projection of `vol` on `grid` for `basis`, row 0 at the top, with a step of
/// `step_voxels` (≤ [`MAX_STEP_VOXELS`]) times the smallest spacing.
pub fn project(vol: &Volume, basis: &ViewBasis, grid: &ImageGrid, step_voxels: f64) -> Vec<f64> {
    let step_voxels = step_voxels.clamp(1e-3, MAX_STEP_VOXELS);
    let step = step_voxels * vol.spacing().iter().cloned().fold(f64::INFINITY, f64::min);
    let mut out = vec![0.0; grid.width * grid.height];
    out.par_chunks_mut(grid.width)
        .enumerate()
        .for_each(|(row, line)| {
            for (col, o) in line.iter_mut().enumerate() {
                let x = grid.world_of_pixel(basis, col, row);
                *o = line_integral(vol, x, basis.forward, step);
            }
        });
    out
}

/// The per-voxel field whose line integral the SH modes render, for one direction `dir`
/// (the view for contours, the light for shading): |g|²·Σ_{l≤L} f_l0·Y_l0(θ) with the
/// series truncated as the Fourier path truncates it, or with `exact` the untruncated
/// |g|²·f(θ), θ the angle between g and `dir`. g is the gradient by `op`, negated when
/// `outward` (shading lights the outward normal −∇ρ of a bright object).
pub fn transfer_field(
    vol: &Volume,
    op: &GradientOperator,
    series: &TransferSeries,
    dir: Vec3,
    outward: bool,
    exact: bool,
) -> Result<Volume, fvr_sh::ShError> {
    let nz = vol.dims()[2];
    let grads = fvr_sh::gradient_slab_f64(vol, op, 0..nz)?;
    let sign = if outward { -1.0 } else { 1.0 };
    let lmax = series.lmax();
    let data = grads
        .iter()
        .map(|g| {
            let g = [sign * g[0], sign * g[1], sign * g[2]];
            let v = if exact {
                fvr_sh::exact_transfer_value(series.kind(), g, dir)
            } else {
                fvr_sh::truncated_contour_value(series, lmax, g, dir)
            };
            v as f32
        })
        .collect();
    Ok(Volume::new(vol.dims(), vol.spacing(), data).expect("same shape as the input"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use fvr_phantom::GaussianMixture;

    #[test]
    fn axis_rays_through_voxel_centres_give_voxel_sums() {
        let vol = Volume::from_fn([5, 4, 3], [1.0, 2.0, 0.5], |i, j, k| {
            (i + 2 * j + 3 * k) as f32
        })
        .unwrap();
        let basis = ViewBasis::new([0.0, 0.0, -1.0], None).unwrap();
        let grid = ImageGrid::new(5, 4, 1.0).unwrap();
        // Pixel (col 2, row 0) is at x = 0, y = 1.5 → j = 0.75 + 1.5: not a centre; use the
        // spacing-aware grid of the volume instead.
        let x = grid.world_of_pixel(&basis, 2, 0);
        assert!((x[0]).abs() < 1e-12);
        let c = vol.voxel_centre(3, 1, 0);
        let got = line_integral(&vol, [c[0], c[1], 0.0], [0.0, 0.0, 1.0], 0.01);
        let want: f64 = (0..3).map(|k| vol.get(3, 1, k) as f64).sum::<f64>() * 0.5;
        assert!((got - want).abs() < 1e-9 * want, "{got} {want}");
    }

    #[test]
    fn oblique_gaussians_match_the_closed_form() {
        let dims = [40, 36, 32];
        let sp = [1.0, 1.1, 0.9];
        let mix = GaussianMixture::seeded(dims, sp, 9);
        let vol = mix.sample(dims, sp).unwrap();
        let basis = ViewBasis::new([0.4, -0.5, 0.7], None).unwrap();
        let grid = ImageGrid::default_for(vol.extent(), sp, None).unwrap();
        let got = project(&vol, &basis, &grid, 0.25);
        let want = mix.project(&basis, &grid);
        let num: f64 = got.iter().zip(&want).map(|(a, b)| (a - b).powi(2)).sum();
        let den: f64 = want.iter().map(|b| b * b).sum();
        let err = (num / den).sqrt();
        assert!(err < 1e-2, "{err}");
    }

    #[test]
    fn rays_missing_the_volume_give_zero() {
        let vol = Volume::from_fn([3, 3, 3], [1.0; 3], |_, _, _| 1.0).unwrap();
        assert_eq!(
            line_integral(&vol, [10.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.1),
            0.0
        );
    }
}
