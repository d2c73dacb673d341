//! Interpolation kernels for sampling a spectrum off its grid, and their Fourier transforms.
//!
//! Sampling the DTFT of a volume on a rotated plane is a type-2 non-uniform FFT: the padded
//! spectrum is convolved with a compact kernel ψ at each sample. In the image (spatial) domain
//! that convolution multiplies voxel j by ψ̂(j/n), n the padded size of its axis, and adds
//! aliased copies weighted by ψ̂ beyond |ξ| > 1/2. Dividing every voxel by ψ̂(j/n) *before* the
//! forward FFT ("deapodization" or "gridding correction") undoes the multiplication exactly for
//! every view; dividing the image afterwards would be exact only for axis-aligned views,
//! because ψ̂ is separable along the volume's axes, not the image's.
//!
//! Kernel offsets `z` are in grid units of the padded spectrum.

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

/// The interpolation kernel family.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kernel {
    /// Trilinear interpolation (width 2), ψ(z) = max(1 − |z|, 0), ψ̂(ξ) = sinc²(ξ).
    Linear,
    /// The "exponential of semicircle" kernel of FINUFFT (Barnett et al. 2019),
    /// ψ(z) = exp(β·(√(1 − (2z/W)²) − 1)) for |z| < W/2. Its transform has no closed form and is
    /// computed by quadrature.
    ExpSemicircle { width: usize, beta: f64 },
}

/// Smallest and largest accepted width of the exponential-of-semicircle kernel.
pub const ES_WIDTH_RANGE: (usize, usize) = (2, 16);

impl Kernel {
    /// The exponential-of-semicircle kernel of width `width` for oversampling `sigma` (the pad
    /// factor), with FINUFFT's shape parameter β = γ·π·W·(1 − 1/(2σ)), γ = 0.97.
    ///
    /// β sets where ψ̂ falls off: the kernel's passband must cover |ξ| ≤ 1/(2σ) (the voxels)
    /// while its aliases beyond 1 − 1/(2σ) are suppressed.
    pub fn exp_semicircle(width: usize, sigma: f64) -> Kernel {
        let sigma = sigma.max(1.0);
        let beta = 0.97 * PI * width as f64 * (1.0 - 1.0 / (2.0 * sigma));
        Kernel::ExpSemicircle { width, beta }
    }

    /// Number of grid points the kernel touches per axis.
    pub fn width(&self) -> usize {
        match self {
            Kernel::Linear => 2,
            Kernel::ExpSemicircle { width, .. } => *width,
        }
    }

    /// Half the support, rounded up: how many extra grid columns a sample near an edge of the
    /// stored half spectrum may touch.
    pub fn halo(&self) -> usize {
        self.width().div_ceil(2)
    }

    /// ψ(z).
    #[inline]
    pub fn value(&self, z: f64) -> f64 {
        match *self {
            Kernel::Linear => (1.0 - z.abs()).max(0.0),
            Kernel::ExpSemicircle { width, beta } => {
                let t = 2.0 * z / width as f64;
                let s = 1.0 - t * t;
                if s <= 0.0 {
                    0.0
                } else {
                    (beta * (s.sqrt() - 1.0)).exp()
                }
            }
        }
    }

    /// ψ̂(ξ) = ∫ ψ(z)·e^{−2πiξz} dz (ψ is even, so the transform is real).
    pub fn fourier(&self, xi: f64) -> f64 {
        match *self {
            Kernel::Linear => {
                if xi == 0.0 {
                    1.0
                } else {
                    let a = PI * xi;
                    (a.sin() / a).powi(2)
                }
            }
            Kernel::ExpSemicircle { width, beta } => {
                // Substituting z = (W/2)·sin t removes the square-root edge of ψ:
                // ψ̂(ξ) = W ∫_0^{π/2} e^{β(cos t − 1)} cos(πξW sin t) cos t dt. The integrand is
                // smooth, so composite Simpson converges fast; 2048 panels give ~1e-15.
                let w = width as f64;
                let f = |t: f64| {
                    (beta * (t.cos() - 1.0)).exp() * (PI * xi * w * t.sin()).cos() * t.cos()
                };
                let n = 2048;
                let h = (PI / 2.0) / n as f64;
                let mut s = f(0.0) + f(PI / 2.0);
                for i in 1..n {
                    let c = if i % 2 == 1 { 4.0 } else { 2.0 };
                    s += c * f(i as f64 * h);
                }
                w * s * h / 3.0
            }
        }
    }

    /// Writes the first grid index and the `width()` weights for a sample at grid coordinate
    /// `g`: the sample is Σ_t weights[t]·F[first + t].
    #[inline]
    pub fn weights(&self, g: f64, weights: &mut [f32]) -> i64 {
        match *self {
            Kernel::Linear => {
                let f = g.floor();
                let t = g - f;
                weights[0] = (1.0 - t) as f32;
                weights[1] = t as f32;
                f as i64
            }
            Kernel::ExpSemicircle { width, .. } => {
                let first = (g - width as f64 / 2.0).ceil();
                for (t, w) in weights.iter_mut().enumerate().take(width) {
                    *w = self.value(g - (first + t as f64)) as f32;
                }
                first as i64
            }
        }
    }

    /// The deapodization factors 1/ψ̂(j/n) for the voxels of one axis of `len` voxels placed
    /// centred in a padded grid of `padded` points (voxel i at signed index i − ⌊len/2⌋).
    pub fn deapodization(&self, len: usize, padded: usize) -> Vec<f64> {
        let c = (len / 2) as f64;
        (0..len)
            .map(|i| 1.0 / self.fourier((i as f64 - c) / padded as f64))
            .collect()
    }
}

impl fmt::Display for Kernel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Kernel::Linear => write!(f, "linear"),
            Kernel::ExpSemicircle { width, beta } => write!(f, "es:{width} (beta {beta:.4})"),
        }
    }
}

/// The kernel as the user names it (`--interp`); the shape parameter follows from the pad.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KernelChoice {
    Linear,
    ExpSemicircle { width: usize },
}

/// The default kernel: exponential of semicircle, width 7. Measured at pad 2 (BENCHMARKS.md):
/// width 6 leaves 1.2e-5 of the peak on axis-aligned views of white noise, width 7 1.1e-6,
/// width 8 4e-7; 7 is the narrowest width that keeps every view within 1e-5.
pub const DEFAULT_KERNEL: KernelChoice = KernelChoice::ExpSemicircle {
    width: DEFAULT_ES_WIDTH,
};

/// Width of `es` when none is given.
pub const DEFAULT_ES_WIDTH: usize = 7;

impl KernelChoice {
    /// The concrete kernel for a pad factor.
    pub fn kernel(&self, pad: f64) -> Kernel {
        match *self {
            KernelChoice::Linear => Kernel::Linear,
            KernelChoice::ExpSemicircle { width } => Kernel::exp_semicircle(width, pad),
        }
    }
}

impl fmt::Display for KernelChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            KernelChoice::Linear => write!(f, "linear"),
            KernelChoice::ExpSemicircle { width } => write!(f, "es:{width}"),
        }
    }
}

impl FromStr for KernelChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.trim();
        if s == "linear" || s == "trilinear" {
            return Ok(KernelChoice::Linear);
        }
        let (name, width) = match s.split_once(':') {
            Some((n, w)) => (n, Some(w)),
            None => (s, None),
        };
        if matches!(name, "es" | "exp-semicircle" | "kaiser-bessel") {
            let width = match width {
                None => DEFAULT_ES_WIDTH,
                Some(w) => w
                    .parse::<usize>()
                    .map_err(|_| format!("kernel width {w:?} is not a whole number"))?,
            };
            let (lo, hi) = ES_WIDTH_RANGE;
            if !(lo..=hi).contains(&width) {
                return Err(format!("kernel width {width} is outside {lo}..={hi}"));
            }
            return Ok(KernelChoice::ExpSemicircle { width });
        }
        Err(format!(
            "unknown interpolation {s:?}: expected linear or es[:W] (W in 2..=16)"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_transform_is_sinc_squared() {
        let k = Kernel::Linear;
        assert_eq!(k.fourier(0.0), 1.0);
        assert!((k.fourier(0.25) - (0.9003163161571061f64).powi(2)).abs() < 1e-12);
    }

    #[test]
    fn es_transform_matches_brute_force_quadrature() {
        let k = Kernel::exp_semicircle(6, 2.0);
        for xi in [0.0, 0.1, 0.25, 0.4] {
            let n = 200_000;
            let h = 6.0 / n as f64;
            let mut s = 0.0;
            for i in 0..n {
                let z = -3.0 + (i as f64 + 0.5) * h;
                s += k.value(z) * (2.0 * PI * xi * z).cos() * h;
            }
            let q = k.fourier(xi);
            assert!((s - q).abs() < 1e-8 * q.abs(), "xi {xi}: {s} vs {q}");
        }
    }

    #[test]
    fn weights_cover_the_support() {
        let k = Kernel::exp_semicircle(6, 2.0);
        let mut w = [0.0f32; 6];
        let first = k.weights(10.3, &mut w);
        assert_eq!(first, 8);
        // The tap nearest the sample carries the most weight.
        let max = w.iter().cloned().fold(0.0, f32::max);
        assert_eq!(w[2], max);
        // On a grid point the first tap sits exactly at the kernel's edge, where ψ = 0.
        let first = k.weights(10.0, &mut w);
        assert_eq!(first, 7);
        assert_eq!(w[0], 0.0);
    }

    #[test]
    fn parses_kernel_names() {
        assert_eq!(
            "linear".parse::<KernelChoice>().unwrap(),
            KernelChoice::Linear
        );
        assert_eq!(
            "es:8".parse::<KernelChoice>().unwrap(),
            KernelChoice::ExpSemicircle { width: 8 }
        );
        assert!("es:1".parse::<KernelChoice>().is_err());
        assert!("cubicx".parse::<KernelChoice>().is_err());
    }
}
