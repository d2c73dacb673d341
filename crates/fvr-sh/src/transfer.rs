//! Zonal transfer functions, their SH coefficients, band selection and per-view weights.
//!
//! A transfer function f(θ) depends only on the angle θ between the view direction v and
//! the (normalised) gradient n, so its SH expansion has only m = 0 terms,
//! f(θ) = Σ_l f_l0 Y_l0(θ), f_l0 = ∫ f Y_l0 dΩ. By the addition theorem
//! Σ_m Y_lm(v) Y_lm(n) = (2l+1)/(4π) P_l(v·n), the per-voxel shading of equation (9),
//! |∇|² Σ_lm sqrt(4π/(2l+1)) f_l0 Y_lm(v) Y_lm(n), equals |∇|² Σ_l f_l0 Y_l0(θ): the truncated
//! series evaluated at cos θ = v·n. [`view_weights`] gives the factors c_lm(v) that multiply
//! the spectra of the SH volumes, [`series_value`] / [`truncated_contour_value`] give the
//! spatial-domain values they must reproduce.

use crate::error::ShError;
use crate::sh::{legendre_p_all, real_sh_all, sh_count, sh_index, Y00};
use std::f64::consts::PI;

/// Largest band limit [`lmax_for_tolerance`] tries for transfer functions with infinitely
/// many non-zero bands (the clamped cosine, whose residual energy decays like L⁻³).
pub const MAX_TOLERANCE_LMAX: usize = 1 << 16;

/// A zonal transfer function f(θ), θ the angle between view direction and gradient.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Transfer {
    /// The contour function of equation (8): f(θ) = sin^{2k} θ. Bright where the gradient
    /// is perpendicular to the view; larger k gives thinner contours and needs more bands
    /// (band l is non-zero only for even l ≤ 2k).
    Contour {
        /// Half the exponent of sin θ.
        k: u32,
    },
    /// Diffuse shading with the light along the view: f(θ) = max(cos θ, 0). Non-zero for
    /// l = 0, l = 1 and every even l.
    ClampedCosine,
}

/// I(k, 0) = ∫_{−1}^{1} (1 − x²)^k dx = 2 ∏_{j=1}^{k} 2j/(2j+1) (a product of positive
/// factors: relative error ≤ k ulp in the worst case, ~sqrt(k) ulp typically).
fn contour_moment0(k: u64) -> f64 {
    let mut v = 2.0;
    for j in 1..=k {
        let t = 2.0 * j as f64;
        v *= t / (t + 1.0);
    }
    v
}

/// Streams f_l0 for l = 0, 1, 2, … in O(1) per band (after O(k) setup for contours).
///
/// Contour: with I(k, l) = ∫ (1 − x²)^k P_l dx and f_l0 = sqrt(π(2l+1)) I(k, l),
/// I(k, l+2) = I(k, l) · (l − 2k)(l + 1) / ((l + 2k + 3)(l + 2)) for even l. Every step is
/// one exactly-computed rational factor, so the relative error grows only by ~1 ulp per
/// step (no cancellation at all, unlike the binomial sum of the paper's appendix), and the
/// factor vanishes exactly at l = 2k, giving exact zeros beyond.
///
/// Clamped cosine: a_l = ∫_0^1 x P_l dx is 1/2, 1/3 for l = 0, 1, zero for odd l ≥ 3, and
/// a_2 = 1/8, a_{l+2} = −a_l (l − 1)/(l + 4) for even l ≥ 2.
struct CoeffStream {
    kind: Transfer,
    l: usize,
    /// The integral for the next even l (contour: I(k, l); cosine: a_l).
    even: f64,
}

impl CoeffStream {
    fn new(kind: Transfer) -> Self {
        let even = match kind {
            Transfer::Contour { k } => contour_moment0(k as u64),
            Transfer::ClampedCosine => 0.5,
        };
        CoeffStream { kind, l: 0, even }
    }

    fn next_coeff(&mut self) -> f64 {
        let l = self.l;
        self.l += 1;
        let norm = (PI * (2 * l + 1) as f64).sqrt();
        match self.kind {
            Transfer::Contour { k } => {
                if l % 2 == 1 {
                    return 0.0;
                }
                let cur = self.even;
                let (lf, kf) = (l as f64, k as f64);
                // (l − 2k)(l + 1) and (l + 2k + 3)(l + 2) are exact integers in f64 for
                // any l, k this crate can be asked about (< 2^53).
                let num = (lf - 2.0 * kf) * (lf + 1.0);
                let den = (lf + 2.0 * kf + 3.0) * (lf + 2.0);
                self.even = cur * (num / den);
                if cur == 0.0 {
                    0.0
                } else {
                    norm * cur
                }
            }
            Transfer::ClampedCosine => match l {
                0 => norm * 0.5,
                1 => {
                    self.even = 0.125; // a_2
                    norm / 3.0
                }
                _ if l % 2 == 1 => 0.0,
                _ => {
                    let cur = self.even;
                    let lf = l as f64;
                    self.even = -cur * ((lf - 1.0) / (lf + 4.0));
                    norm * cur
                }
            },
        }
    }
}

impl Transfer {
    /// f(θ) as a function of cos θ (clamped to [−1, 1]).
    pub fn eval(&self, cos_theta: f64) -> f64 {
        let c = cos_theta.clamp(-1.0, 1.0);
        match *self {
            // (1 − c)(1 + c) rather than 1 − c² keeps relative accuracy near c = ±1.
            Transfer::Contour { k } => pow_u32((1.0 - c) * (1.0 + c), k),
            Transfer::ClampedCosine => c.max(0.0),
        }
    }

    /// The coefficients f_l0 = ∫ f(θ) Y_l0(θ) dΩ for l = 0..=lmax (see the crate docs for
    /// the normalisation). Bands that vanish analytically are exactly 0.0.
    pub fn coeffs(&self, lmax: usize) -> Vec<f64> {
        let mut s = CoeffStream::new(*self);
        (0..=lmax).map(|_| s.next_coeff()).collect()
    }

    /// The single coefficient f_l0 (cost O(l + k); prefer [`Transfer::coeffs`] for many).
    pub fn coeff(&self, l: usize) -> f64 {
        let mut s = CoeffStream::new(*self);
        for _ in 0..l {
            s.next_coeff();
        }
        s.next_coeff()
    }

    /// Highest degree with a non-zero coefficient: `Some(2k)` for a contour, `None` for the
    /// clamped cosine (infinitely many bands).
    pub fn max_degree(&self) -> Option<usize> {
        match *self {
            Transfer::Contour { k } => Some(2 * k as usize),
            Transfer::ClampedCosine => None,
        }
    }

    /// Whether band l has an analytically zero coefficient.
    pub fn band_vanishes(&self, l: usize) -> bool {
        match *self {
            Transfer::Contour { k } => l % 2 == 1 || l > 2 * k as usize,
            Transfer::ClampedCosine => l >= 3 && l % 2 == 1,
        }
    }

    /// Total energy F = ∫ f² dΩ = Σ_l f_l0² (Parseval), in closed form:
    /// contour 2π ∫_{−1}^{1} (1 − x²)^{2k} dx = 2π · 2 ∏_{j=1}^{2k} 2j/(2j+1) (a product of
    /// positive factors, so stable); clamped cosine 2π ∫_0^1 x² dx = 2π/3.
    pub fn energy(&self) -> f64 {
        match *self {
            Transfer::Contour { k } => 2.0 * PI * contour_moment0(2 * k as u64),
            Transfer::ClampedCosine => 2.0 * PI / 3.0,
        }
    }
}

/// x^k by binary powering (k may exceed i32::MAX, where `powi` is unusable).
fn pow_u32(x: f64, k: u32) -> f64 {
    if k <= i32::MAX as u32 {
        x.powi(k as i32)
    } else {
        x.powf(k as f64)
    }
}

/// A transfer function together with its coefficients f_l0 for l = 0..=lmax.
///
/// Queries beyond the stored `lmax` are answered by computing the missing coefficients
/// (cheap), so the stored range is a cache, not a limit.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferSeries {
    kind: Transfer,
    coeffs: Vec<f64>,
    window: ShWindow,
}

/// A window on the degrees of a truncated series: f_l0 is multiplied by σ_l. The plain
/// truncation (the paper's) has negative lobes where the transfer function is ≥ 0 (sin^16 θ
/// at L = 4 dips to −12 % of its peak), so contour images go negative; the Fejér (Cesàro-1)
/// window σ_l = 1 − l/(L + 1) kept the series ≥ 0 for every k and L measured (BENCHMARKS.md,
/// "Transfer-series windows"), at the price of a broader, lower lobe.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ShWindow {
    /// σ_l = 1: the plain truncation.
    #[default]
    None,
    /// Lanczos σ-factors, σ_l = sinc(l/(L + 1)): halves the negative lobes.
    Lanczos,
    /// Fejér (Cesàro-1) means, σ_l = 1 − l/(L + 1): non-negative in every case measured.
    Fejer,
}

impl ShWindow {
    pub const ALL: [ShWindow; 3] = [ShWindow::None, ShWindow::Lanczos, ShWindow::Fejer];

    /// The name the CLI and the EXR header (`fvrShWindow`) use.
    pub fn name(self) -> &'static str {
        match self {
            ShWindow::None => "none",
            ShWindow::Lanczos => "lanczos",
            ShWindow::Fejer => "fejer",
        }
    }

    /// σ_l for a series of degree `lmax`.
    pub fn factor(self, l: usize, lmax: usize) -> f64 {
        let t = l as f64 / (lmax + 1) as f64;
        match self {
            ShWindow::None => 1.0,
            ShWindow::Lanczos => fvr_core::sinc(t),
            ShWindow::Fejer => 1.0 - t,
        }
    }
}

impl std::fmt::Display for ShWindow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ShWindow {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        ShWindow::ALL
            .into_iter()
            .find(|w| w.name() == s)
            .ok_or_else(|| format!("unknown series window '{s}': one of none, lanczos, fejer"))
    }
}

impl TransferSeries {
    /// Computes f_l0 for l = 0..=lmax.
    pub fn new(kind: Transfer, lmax: usize) -> Self {
        TransferSeries::windowed(kind, lmax, ShWindow::None)
    }

    /// f_l0·σ_l for l = 0..=lmax (σ of `window` at degree `lmax`). The energy and captured
    /// fractions are of the windowed coefficients; [`energy`](Self::energy) stays the
    /// transfer function's own.
    pub fn windowed(kind: Transfer, lmax: usize, window: ShWindow) -> Self {
        let coeffs = kind
            .coeffs(lmax)
            .into_iter()
            .enumerate()
            .map(|(l, c)| c * window.factor(l, lmax))
            .collect();
        TransferSeries {
            kind,
            coeffs,
            window,
        }
    }

    /// The window on its degrees.
    pub fn window(&self) -> ShWindow {
        self.window
    }

    /// The minimum of the truncated (windowed) series over the sphere relative to the
    /// transfer function's maximum, sampled at 4001 values of cos θ (negative: the series
    /// has negative lobes, and so do the images it renders).
    pub fn relative_minimum(&self) -> f64 {
        let lmax = self.lmax();
        let n = 4000;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..=n {
            let c = -1.0 + 2.0 * i as f64 / n as f64;
            lo = lo.min(series_value(self, lmax, c));
            hi = hi.max(self.kind.eval(c));
        }
        lo / hi
    }

    /// The transfer function.
    pub fn kind(&self) -> Transfer {
        self.kind
    }

    /// Highest stored degree.
    pub fn lmax(&self) -> usize {
        self.coeffs.len() - 1
    }

    /// The stored coefficients, index l.
    pub fn coeffs(&self) -> &[f64] {
        &self.coeffs
    }

    /// f_l0·σ_l (beyond the stored range: the unwindowed f_l0 of a plain series, 0 for a
    /// windowed one, whose degree ends at its lmax).
    pub fn coeff(&self, l: usize) -> f64 {
        match (self.coeffs.get(l), self.window) {
            (Some(&c), _) => c,
            (None, ShWindow::None) => self.kind.coeff(l),
            (None, _) => 0.0,
        }
    }

    /// Coefficients for l = 0..=lmax, borrowed when stored, computed otherwise.
    fn coeffs_upto(&self, lmax: usize) -> std::borrow::Cow<'_, [f64]> {
        if lmax < self.coeffs.len() {
            std::borrow::Cow::Borrowed(&self.coeffs[..=lmax])
        } else {
            std::borrow::Cow::Owned((0..=lmax).map(|l| self.coeff(l)).collect())
        }
    }

    /// Total energy F = ∫ f² dΩ (closed form, see [`Transfer::energy`]).
    pub fn energy(&self) -> f64 {
        self.kind.energy()
    }

    /// Energy captured by the bands l ≤ lmax: Σ_{l ≤ lmax} f_l0² (the "R" of the paper's
    /// A.2, see ERRATA item 2).
    pub fn captured(&self, lmax: usize) -> f64 {
        self.coeffs_upto(lmax).iter().map(|c| c * c).sum()
    }

    /// [`captured`](Self::captured) divided by [`energy`](Self::energy): the captured
    /// fraction of the energy (k = 8, L = 4: 94.70 %).
    pub fn captured_fraction(&self, lmax: usize) -> f64 {
        self.captured(lmax) / self.energy()
    }

    /// The captured fraction of the L2 norm, ‖f_L‖ / ‖f‖ = sqrt([`captured_fraction`]), f_L
    /// the series truncated at `lmax` (k = 8, L = 4: 97.31 %). This is what
    /// [`lmax_for_tolerance`] compares with 1 − tol.
    ///
    /// [`captured_fraction`]: Self::captured_fraction
    pub fn captured_norm_fraction(&self, lmax: usize) -> f64 {
        self.captured_fraction(lmax).sqrt()
    }
}

/// Smallest band limit L whose series captures at least 1 − tol of the transfer function's
/// L2 norm: ‖f_L‖ / ‖f‖ = sqrt(Σ_{l≤L} f_l0² / F) ≥ 1 − tol (see
/// [`TransferSeries::captured_norm_fraction`]), i.e. a captured energy fraction of at least
/// (1 − tol)². At k = 8 that is L = 4 (97.31 % of the norm, 94.70 % of the energy) for
/// tol = 0.05 or 0.1, and L = 6 (99.60 %) for tol = 0.01 or 0.02.
///
/// For contours the answer is even (odd bands vanish, so an odd L never improves on L − 1)
/// and never exceeds 2k, where the expansion is exact (returned even if rounding keeps the
/// computed fraction a hair below 1). `tol ≥ 1` gives 0.
///
/// # Errors
/// [`ShError::InvalidTolerance`] for a negative or non-finite `tol`;
/// [`ShError::ToleranceUnreachable`] if the clamped cosine would need L > [`MAX_TOLERANCE_LMAX`].
pub fn lmax_for_tolerance(transfer: Transfer, tol: f64) -> Result<usize, ShError> {
    if !tol.is_finite() || tol < 0.0 {
        return Err(ShError::InvalidTolerance(tol));
    }
    if tol >= 1.0 {
        return Ok(0);
    }
    let energy = transfer.energy();
    let target = 1.0 - tol;
    let cap = transfer.max_degree().unwrap_or(MAX_TOLERANCE_LMAX);
    let mut s = CoeffStream::new(transfer);
    let mut acc = 0.0;
    for l in 0..=cap {
        let c = s.next_coeff();
        acc += c * c;
        // The same sum, in the same order, as TransferSeries::captured_norm_fraction.
        if (acc / energy).sqrt() >= target {
            return Ok(l);
        }
    }
    match transfer.max_degree() {
        Some(l) => Ok(l),
        None => Err(ShError::ToleranceUnreachable { tol, max_lmax: cap }),
    }
}

/// The SH bands (l, m) an SH-volume renderer must carry for `series` truncated at `lmax`:
/// every m of each degree l ≤ lmax whose coefficient f_l0 is non-zero, ordered by l, then m
/// ascending (the order of [`sh_index`]).
///
/// Contours keep even l only: 15 bands for L = 4, 28 for L = 6, 45 for L = 8.
pub fn needed_bands(series: &TransferSeries, lmax: usize) -> Vec<(usize, isize)> {
    let coeffs = series.coeffs_upto(lmax);
    let mut bands = Vec::new();
    for (l, &c) in coeffs.iter().enumerate() {
        if c != 0.0 {
            let li = l as isize;
            bands.extend((-li..=li).map(|m| (l, m)));
        }
    }
    bands
}

/// Normalises a direction, panicking on a zero or non-finite vector.
fn unit(v: [f64; 3], what: &str) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    assert!(
        n.is_finite() && n > 0.0,
        "{what} must be non-zero and finite, got {v:?}"
    );
    [v[0] / n, v[1] / n, v[2] / n]
}

/// Per-view weights of equations (7)/(10): c_lm(v) = sqrt(4π/(2l+1)) · f_l0 · Y_lm(v) for
/// each band in `bands`, in the same order. `dir` is the view direction (normalised here).
///
/// Summing c_lm(v) · V_lm over the bands, with V_lm = |∇|² Y_lm(∇/|∇|) the SH volumes of
/// [`crate::sh_volume_slab`], gives |∇|² Σ_l f_l0 Y_l0(θ) per voxel (addition theorem).
///
/// # Panics
/// When `dir` is zero or not finite, or a band has |m| > l or l > [`crate::MAX_LMAX`].
pub fn view_weights(series: &TransferSeries, bands: &[(usize, isize)], dir: [f64; 3]) -> Vec<f64> {
    let v = unit(dir, "view direction");
    let lmax = bands.iter().map(|b| b.0).max().unwrap_or(0);
    for &(l, m) in bands {
        assert!(
            m.unsigned_abs() <= l,
            "view_weights: invalid band ({l}, {m})"
        );
    }
    let mut y = vec![0.0; sh_count(lmax)];
    real_sh_all(lmax, v, &mut y);
    let coeffs = series.coeffs_upto(lmax);
    bands
        .iter()
        .map(|&(l, m)| (4.0 * PI / (2 * l + 1) as f64).sqrt() * coeffs[l] * y[sh_index(l, m)])
        .collect()
}

/// The truncated series Σ_{l ≤ lmax} f_l0 Y_l0(θ) at cos θ = `cos_theta` (clamped to
/// [−1, 1], so a dot product of unit vectors that rounds to 1 + ε is harmless).
pub fn series_value(series: &TransferSeries, lmax: usize, cos_theta: f64) -> f64 {
    let c = cos_theta.clamp(-1.0, 1.0);
    let coeffs = series.coeffs_upto(lmax);
    let mut p = vec![0.0; lmax + 1];
    legendre_p_all(lmax, c, &mut p);
    coeffs
        .iter()
        .zip(&p)
        .enumerate()
        .map(|(l, (&f, &pl))| f * Y00 * ((2 * l + 1) as f64).sqrt() * pl)
        .sum()
}

/// |g|² and the cosine of the angle between `grad` and the unit `view` (0 when g = 0).
fn grad_cos(grad: [f64; 3], view: [f64; 3]) -> (f64, f64) {
    let g2 = grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2];
    if g2 == 0.0 {
        return (0.0, 0.0);
    }
    let dot = grad[0] * view[0] + grad[1] * view[1] + grad[2] * view[2];
    (g2, dot / g2.sqrt())
}

/// Spatial-domain value of equation (9) with the series truncated at `lmax`:
/// |g|² · Σ_{l ≤ lmax} f_l0 Y_l0(θ), θ the angle between `grad` and `view` — exactly what
/// the Fourier-domain renderer computes per voxel (by the addition theorem). Zero where
/// g = 0. `view` is normalised here; `grad` is in world units.
///
/// # Panics
/// When `view` is zero or not finite.
pub fn truncated_contour_value(
    series: &TransferSeries,
    lmax: usize,
    grad: [f64; 3],
    view: [f64; 3],
) -> f64 {
    let v = unit(view, "view direction");
    let (g2, c) = grad_cos(grad, v);
    if g2 == 0.0 {
        return 0.0;
    }
    g2 * series_value(series, lmax, c)
}

/// The untruncated value |g|² · f(θ) (θ between `grad` and `view`): the limit of
/// [`truncated_contour_value`] as lmax → ∞ (reached at lmax = 2k for contours).
///
/// For contours sin²θ is computed as |g × v|² / |g|² (not 1 − cos²θ) to keep relative
/// accuracy at grazing angles.
///
/// # Panics
/// When `view` is zero or not finite.
pub fn exact_transfer_value(transfer: Transfer, grad: [f64; 3], view: [f64; 3]) -> f64 {
    let v = unit(view, "view direction");
    let (g2, c) = grad_cos(grad, v);
    if g2 == 0.0 {
        return 0.0;
    }
    match transfer {
        Transfer::Contour { k } => {
            let cx = grad[1] * v[2] - grad[2] * v[1];
            let cy = grad[2] * v[0] - grad[0] * v[2];
            let cz = grad[0] * v[1] - grad[1] * v[0];
            let sin2 = ((cx * cx + cy * cy + cz * cz) / g2).min(1.0);
            g2 * pow_u32(sin2, k)
        }
        Transfer::ClampedCosine => g2 * c.clamp(-1.0, 1.0).max(0.0),
    }
}

/// |g|² · sin^{2k} θ, θ between `grad` and `view`: [`exact_transfer_value`] for
/// [`Transfer::Contour`].
///
/// # Panics
/// When `view` is zero or not finite.
pub fn exact_contour_value(k: u32, grad: [f64; 3], view: [f64; 3]) -> f64 {
    exact_transfer_value(Transfer::Contour { k }, grad, view)
}

#[cfg(test)]
mod window_tests {
    use super::*;

    /// The Fejér window keeps the series ≥ 0 where the plain truncation dips (sin^16 θ at
    /// L = 4: −12.4 % of the peak, Lanczos −4.5 %), for sharp and soft contours and for
    /// shading; every σ is in (0, 1] and σ_0 = 1 (the integral over the sphere is kept).
    #[test]
    fn fejer_series_are_non_negative_and_none_is_the_plain_truncation() {
        for transfer in [
            Transfer::Contour { k: 1 },
            Transfer::Contour { k: 2 },
            Transfer::Contour { k: 8 },
            Transfer::Contour { k: 32 },
            Transfer::Contour { k: 200 },
            Transfer::ClampedCosine,
        ] {
            for lmax in [2, 4, 8, 16] {
                let none = TransferSeries::windowed(transfer, lmax, ShWindow::None);
                let fejer = TransferSeries::windowed(transfer, lmax, ShWindow::Fejer);
                assert_eq!(none.coeffs(), TransferSeries::new(transfer, lmax).coeffs());
                assert!(fejer.relative_minimum() >= -1e-12, "{transfer:?} L {lmax}");
                for w in ShWindow::ALL {
                    assert_eq!(w.factor(0, lmax), 1.0);
                    for l in 1..=lmax {
                        let s = w.factor(l, lmax);
                        assert!(s > 0.0 && s <= 1.0, "{w} l {l} L {lmax}: {s}");
                    }
                }
            }
        }
        let k8 = TransferSeries::windowed(Transfer::Contour { k: 8 }, 4, ShWindow::None);
        assert!(
            (k8.relative_minimum() + 0.1239).abs() < 1e-3,
            "{}",
            k8.relative_minimum()
        );
        for w in ShWindow::ALL {
            assert_eq!(w.name().parse::<ShWindow>(), Ok(w));
        }
        assert!("hann".parse::<ShWindow>().is_err());
    }
}
