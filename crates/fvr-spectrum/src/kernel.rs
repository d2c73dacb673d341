//! Interpolation kernels for sampling a spectrum off its grid, and their Fourier transforms.
//!
//! Sampling the DTFT of a volume on a rotated plane is a type-2 non-uniform FFT: the padded
//! spectrum is convolved with a compact kernel ψ at each sample. In the image (spatial) domain
//! that convolution multiplies voxel j by ψ̂(j/n), n the padded size of its axis, and adds
//! aliased copies weighted by ψ̂ beyond |ξ| > 1/2. Dividing every voxel by ψ̂(j/n) *before* the
//! forward FFT ("deapodization" or "gridding correction") undoes the multiplication for every
//! view, up to the aliasing; dividing the image afterwards would be exact only for axis-aligned
//! views, because ψ̂ is separable along the volume's axes, not the image's. Dividing by the
//! transform of the integer taps instead ([`Deapodization::Discrete`]) makes every sample that
//! falls on a grid point exact, the image's integral among them.
//!
//! Kernel offsets `z` are in grid units of the padded spectrum.

use fvr_core::sinc;
use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

/// The interpolation kernel family.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kernel {
    /// Nearest grid point (width 1), ψ = box, ψ̂(ξ) = sinc(ξ). Fast and poor.
    Nearest,
    /// Trilinear interpolation (width 2), ψ(z) = max(1 − |z|, 0), ψ̂(ξ) = sinc²(ξ).
    Linear,
    /// The cubic B-spline (width 4), ψ̂(ξ) = sinc⁴(ξ). Not interpolating, which does not matter
    /// here: the deapodization divides by ψ̂ whatever the kernel is.
    Cubic,
    /// Kaiser–Bessel, ψ(z) = I₀(β·√(1 − (2z/W)²)) for |z| ≤ W/2, with the closed-form transform
    /// ψ̂(ξ) = W·sinh(√(β² − (πWξ)²))/√(β² − (πWξ)²) (Jackson et al. 1991).
    KaiserBessel { width: usize, beta: f64 },
    /// The "exponential of semicircle" kernel of FINUFFT (Barnett et al. 2019),
    /// ψ(z) = exp(β·(√(1 − (2z/W)²) − 1)) for |z| < W/2. Its transform has no closed form and is
    /// computed by quadrature.
    ExpSemicircle { width: usize, beta: f64 },
}

/// What the voxels are divided by before the forward FFT.
///
/// Both cancel the kernel's multiplication of the image by ψ̂ to within its aliasing; they
/// differ in where the cancellation is exact.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Deapodization {
    /// 1/ψ̂(ξ), the kernel's continuous transform: right *on average* over a sample's offset
    /// from the grid, but a sample on a grid point — the origin above all, whose value is the
    /// image's integral — carries the aliasing Σ_{p≠0} ψ̂(ξ + p) in full. Measured on the CT
    /// head: the integral of `linear` 13–14 % high, of `es:4` at pad 1.5 2e-3. Version-1
    /// stores were written this way.
    Continuous,
    /// 1/D(ξ), the transform of the kernel's integer taps ([`Kernel::tap_transform`]): every
    /// sample on a grid point is the exact DFT of the voxels, so the image's integral is
    /// exact for every kernel and pad, and axis-aligned views are exact up to the padding.
    /// What fvr writes.
    #[default]
    Discrete,
}

impl Deapodization {
    pub const ALL: [Deapodization; 2] = [Deapodization::Continuous, Deapodization::Discrete];

    /// The rule a manifest or header names, if any.
    pub fn from_name(name: &str) -> Option<Deapodization> {
        Self::ALL.into_iter().find(|d| d.name() == name)
    }

    /// The name in manifests and headers.
    pub fn name(self) -> &'static str {
        match self {
            Deapodization::Continuous => "continuous",
            Deapodization::Discrete => "discrete",
        }
    }
}

impl fmt::Display for Deapodization {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Smallest and largest accepted width of the Kaiser–Bessel and exponential-of-semicircle
/// kernels.
pub const ES_WIDTH_RANGE: (usize, usize) = (2, 16);

/// The exponential of semicircle is taken as 0 within this many grid units of its support's
/// edge, where it jumps from e^−β to 0 (0.01 for es:2 at pad 2). A tap within rounding of the
/// edge — the neighbour of a sample within 1e-12 of a grid point — would otherwise get ~e^−β
/// in one evaluation (f64 here, the table) and 0 in another (the renderer's f32 lanes): with
/// the guard every evaluation decides alike, since f32 offsets (|x| ≤ 8) are good to ~5e-7.
/// The part of ψ it drops changes ψ̂ by ~2·10⁻⁴·e^−β of ψ̂(0)·W/2 at most (3e-6 for es:2);
/// the taps' transform (the default deapodization) never reaches it.
pub const ES_EDGE_GUARD: f64 = 1e-4;

/// I₀(x), the modified Bessel function of the first kind, by its power series (all terms
/// positive, so no cancellation; converges for the x ≤ ~60 kernels use).
fn bessel_i0(x: f64) -> f64 {
    let q = x * x / 4.0;
    let mut term = 1.0;
    let mut sum = 1.0;
    let mut k = 1.0;
    while term > 1e-17 * sum {
        term *= q / (k * k);
        sum += term;
        k += 1.0;
    }
    sum
}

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

    /// The Kaiser–Bessel kernel of width `width` for oversampling `sigma`, with the shape
    /// parameter of Beatty, Nishimura & Pauly (2005): β = π·√(W²/σ²·(σ − ½)² − 0.8).
    pub fn kaiser_bessel(width: usize, sigma: f64) -> Kernel {
        let sigma = sigma.max(1.0);
        let w = width as f64;
        let b2 = (w * w / (sigma * sigma)) * (sigma - 0.5).powi(2) - 0.8;
        Kernel::KaiserBessel {
            width,
            beta: PI * b2.max(0.25).sqrt(),
        }
    }

    /// Number of grid points the kernel touches per axis.
    pub fn width(&self) -> usize {
        match self {
            Kernel::Nearest => 1,
            Kernel::Linear => 2,
            Kernel::Cubic => 4,
            Kernel::KaiserBessel { width, .. } | Kernel::ExpSemicircle { width, .. } => *width,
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
        let a = z.abs();
        match *self {
            Kernel::Nearest => {
                if a < 0.5 {
                    1.0
                } else if a == 0.5 {
                    0.5
                } else {
                    0.0
                }
            }
            Kernel::Linear => (1.0 - a).max(0.0),
            Kernel::Cubic => {
                if a < 1.0 {
                    (4.0 - 6.0 * a * a + 3.0 * a * a * a) / 6.0
                } else if a < 2.0 {
                    (2.0 - a).powi(3) / 6.0
                } else {
                    0.0
                }
            }
            Kernel::KaiserBessel { width, beta } => {
                let t = 2.0 * a / width as f64;
                let s = 1.0 - t * t;
                if s < 0.0 {
                    0.0
                } else {
                    bessel_i0(beta * s.sqrt())
                }
            }
            Kernel::ExpSemicircle { width, beta } => {
                let t = 2.0 * a / width as f64;
                let s = 1.0 - t * t;
                if s <= 0.0 || a > width as f64 / 2.0 - ES_EDGE_GUARD {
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
            Kernel::Nearest => sinc(xi),
            Kernel::Linear => sinc(xi).powi(2),
            Kernel::Cubic => sinc(xi).powi(4),
            Kernel::KaiserBessel { width, beta } => {
                let w = width as f64;
                let d = beta * beta - (PI * w * xi).powi(2);
                if d > 0.0 {
                    let r = d.sqrt();
                    w * r.sinh() / r
                } else if d < 0.0 {
                    let r = (-d).sqrt();
                    w * r.sin() / r
                } else {
                    w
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

    /// The first grid index touched by a sample at grid coordinate `g`: the sample is
    /// Σ_t ψ(g − (first + t))·F[first + t] for t < width().
    #[inline]
    pub fn first_tap(&self, g: f64) -> i64 {
        match self {
            Kernel::Nearest => (g + 0.5).floor() as i64,
            _ => (g - self.width() as f64 / 2.0).ceil() as i64,
        }
    }

    /// Writes the `width()` weights for a sample at grid coordinate `g` and returns the first
    /// grid index (see [`Kernel::first_tap`]). Evaluates ψ directly; the slicer uses a table.
    pub fn weights(&self, g: f64, weights: &mut [f32]) -> i64 {
        let first = self.first_tap(g);
        for (t, w) in weights.iter_mut().enumerate().take(self.width()) {
            *w = self.value(g - (first + t as i64) as f64) as f32;
        }
        first
    }

    /// The transform of the kernel's integer taps, D(ξ) = Σ_t ψ(t)·e^{−2πitξ} over the integers
    /// |t| ≤ W/2, summed in f64 as ψ(0) + Σ_{t=1}^{⌊W/2⌋} 2·ψ(t)·cos(2πtξ) in that order.
    ///
    /// By Poisson summation D(ξ) = Σ_p ψ̂(ξ + p): the periodised transform. It is what the
    /// kernel does to a spectrum sampled *on* its grid points (where the taps are the integers),
    /// above all at the origin, whose sample is the image's integral.
    pub fn tap_transform(&self, xi: f64) -> f64 {
        let half = self.width() / 2;
        let mut d = self.value(0.0);
        for t in 1..=half {
            let t = t as f64;
            d += 2.0 * self.value(t) * (2.0 * PI * t * xi).cos();
        }
        d
    }

    /// The deapodization factors 1/ψ̂(j/n) (or 1/D(j/n), by `rule`) for the voxels of one axis of
    /// `len` voxels placed centred in a padded grid of `padded` points (voxel i at signed index
    /// i − ⌊len/2⌋).
    pub fn deapodization(&self, len: usize, padded: usize, rule: Deapodization) -> Vec<f64> {
        let c = (len / 2) as f64;
        (0..len)
            .map(|i| {
                let xi = (i as f64 - c) / padded as f64;
                1.0 / match rule {
                    Deapodization::Continuous => self.fourier(xi),
                    Deapodization::Discrete => self.tap_transform(xi),
                }
            })
            .collect()
    }

    /// The kernel family as stored in manifests: a store built for one family serves only
    /// requests for the same family and width (the deapodization is baked into it).
    pub fn family(&self) -> KernelChoice {
        match *self {
            Kernel::Nearest => KernelChoice::Nearest,
            Kernel::Linear => KernelChoice::Linear,
            Kernel::Cubic => KernelChoice::Cubic,
            Kernel::KaiserBessel { width, .. } => KernelChoice::KaiserBessel { width },
            Kernel::ExpSemicircle { width, .. } => KernelChoice::ExpSemicircle { width },
        }
    }
}

impl fmt::Display for Kernel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Kernel::KaiserBessel { beta, .. } | Kernel::ExpSemicircle { beta, .. } => {
                write!(f, "{} (beta {beta:.4})", self.family())
            }
            _ => write!(f, "{}", self.family()),
        }
    }
}

/// The kernel as the user names it (`--interp`); the shape parameter follows from the pad.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum KernelChoice {
    Nearest,
    Linear,
    Cubic,
    KaiserBessel { width: usize },
    ExpSemicircle { width: usize },
}

/// The default kernel: exponential of semicircle, width 7. Measured at pad 2 (BENCHMARKS.md):
/// width 6 leaves 1.2e-5 of the peak on axis-aligned views of white noise, width 7 1.1e-6,
/// width 8 4e-7; 7 is the narrowest width that keeps every view within 1e-5.
pub const DEFAULT_KERNEL: KernelChoice = KernelChoice::ExpSemicircle {
    width: DEFAULT_ES_WIDTH,
};

/// Width of `es` and `kaiser-bessel` when none is given.
pub const DEFAULT_ES_WIDTH: usize = 7;

impl KernelChoice {
    /// The concrete kernel for a pad factor.
    pub fn kernel(&self, pad: f64) -> Kernel {
        match *self {
            KernelChoice::Nearest => Kernel::Nearest,
            KernelChoice::Linear => Kernel::Linear,
            KernelChoice::Cubic => Kernel::Cubic,
            KernelChoice::KaiserBessel { width } => Kernel::kaiser_bessel(width, pad),
            KernelChoice::ExpSemicircle { width } => Kernel::exp_semicircle(width, pad),
        }
    }
}

impl fmt::Display for KernelChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            KernelChoice::Nearest => write!(f, "nearest"),
            KernelChoice::Linear => write!(f, "linear"),
            KernelChoice::Cubic => write!(f, "cubic"),
            KernelChoice::KaiserBessel { width } => write!(f, "kaiser-bessel:{width}"),
            KernelChoice::ExpSemicircle { width } => write!(f, "es:{width}"),
        }
    }
}

impl FromStr for KernelChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let s = s.trim();
        match s {
            "nearest" => return Ok(KernelChoice::Nearest),
            "linear" | "trilinear" => return Ok(KernelChoice::Linear),
            "cubic" => return Ok(KernelChoice::Cubic),
            _ => {}
        }
        let (name, width) = match s.split_once(':') {
            Some((n, w)) => (n, Some(w)),
            None => (s, None),
        };
        let width = match width {
            None => DEFAULT_ES_WIDTH,
            Some(w) => w
                .parse::<usize>()
                .map_err(|_| format!("kernel width {w:?} is not a whole number"))?,
        };
        let (lo, hi) = ES_WIDTH_RANGE;
        let check = |width: usize| {
            if (lo..=hi).contains(&width) {
                Ok(width)
            } else {
                Err(format!("kernel width {width} is outside {lo}..={hi}"))
            }
        };
        match name {
            "es" | "exp-semicircle" => Ok(KernelChoice::ExpSemicircle { width: check(width)? }),
            "kb" | "kaiser-bessel" => Ok(KernelChoice::KaiserBessel { width: check(width)? }),
            _ => Err(format!(
                "unknown interpolation {s:?}: expected nearest, linear, cubic, kaiser-bessel[:W] or es[:W] (W in {lo}..={hi})"
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// D is the periodised ψ̂ (Poisson summation): checked where ψ̂ decays fast enough for the
    /// sum to converge (cubic, sinc⁴), and in closed form for the tap-only kernels. For `es` the
    /// difference D − ψ̂ is the kernel's aliasing, small where the kernel is good.
    #[test]
    fn tap_transform_is_the_periodised_transform() {
        for xi in [0.0, 0.1, 0.25, 1.0 / 3.0, 0.5] {
            let periodised: f64 = (-400..=400)
                .map(|p| Kernel::Cubic.fourier(xi + p as f64))
                .sum();
            let d = Kernel::Cubic.tap_transform(xi);
            assert!(
                (d - periodised).abs() < 1e-9,
                "cubic at {xi}: {d} vs {periodised}"
            );
            let closed = 2.0 / 3.0 + (2.0 * PI * xi).cos() / 3.0;
            assert!((d - closed).abs() < 1e-15, "cubic at {xi}: {d} vs {closed}");
            assert_eq!(Kernel::Linear.tap_transform(xi), 1.0);
            assert_eq!(Kernel::Nearest.tap_transform(xi), 1.0);
        }
        // Up to the voxels' edge, |ξ| ≤ 1/(2σ).
        for (k, alias, edge) in [
            (Kernel::exp_semicircle(3, 1.5), 1e-1, 1.0 / 3.0),
            (Kernel::exp_semicircle(7, 2.0), 1e-6, 0.25),
        ] {
            for xi in [0.0, 0.5 * edge, edge] {
                let (d, f) = (k.tap_transform(xi), k.fourier(xi));
                assert!(
                    d > 0.0 && ((d - f) / f).abs() < alias,
                    "{k} at {xi}: taps {d}, transform {f}"
                );
            }
        }
    }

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
    fn closed_form_transforms_match_brute_force_quadrature() {
        for k in [
            Kernel::Nearest,
            Kernel::Linear,
            Kernel::Cubic,
            Kernel::kaiser_bessel(6, 2.0),
            Kernel::kaiser_bessel(4, 1.25),
        ] {
            let half = k.width() as f64 / 2.0;
            for xi in [0.0, 0.1, 0.3, 0.45] {
                let n = 400_000;
                let h = 2.0 * half / n as f64;
                let mut s = 0.0;
                for i in 0..n {
                    let z = -half + (i as f64 + 0.5) * h;
                    s += k.value(z) * (2.0 * PI * xi * z).cos() * h;
                }
                let q = k.fourier(xi);
                assert!(
                    (s - q).abs() < 1e-6 * q.abs().max(1e-3),
                    "{k} xi {xi}: {s} vs {q}"
                );
            }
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
        assert_eq!(
            "kaiser-bessel:6".parse::<KernelChoice>().unwrap(),
            KernelChoice::KaiserBessel { width: 6 }
        );
        for k in ["nearest", "linear", "cubic", "kaiser-bessel:5", "es:9"] {
            assert_eq!(k.parse::<KernelChoice>().unwrap().to_string(), k);
        }
    }
}
