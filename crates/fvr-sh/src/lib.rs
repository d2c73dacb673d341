//! Spherical-harmonic machinery for contour-extracting Fourier volume rendering
//! (Nagy, Novotni & Klein, with the corrections of `ERRATA.md`).
//!
//! * [`real_sh_all`], [`real_sh`], [`legendre_p`]: real spherical harmonics, evaluated
//!   directly from Cartesian unit vectors.
//! * [`Transfer`], [`TransferSeries`]: zonal transfer functions (the contour function
//!   sin^{2k} θ of equation (8), and the clamped cosine of diffuse shading) and their
//!   coefficients f_l0, computed by an exact-factor recurrence (never by the appendix's
//!   binomial sum, which cancels catastrophically in floating point).
//! * [`lmax_for_tolerance`], [`needed_bands`], [`view_weights`]: choosing the bands a scene
//!   needs (the smallest L whose series captures ≥ 1 − T of the transfer function's L2
//!   norm) and the per-view weights c_lm(v) of equations (7)/(10).
//! * [`GradientOperator`], [`gradient_slab`], [`sh_volume_slab`]: gradients and the SH
//!   volumes V_lm = |∇ρ|² Y_lm(∇ρ/|∇ρ|), slab by slab in z.
//! * [`truncated_contour_value`], [`exact_contour_value`]: spatial-domain values that any
//!   Fourier-domain result can be checked against.
//!
//! All coefficient math is f64.
//!
//! # Real spherical-harmonic convention
//!
//! Orthonormal on the unit sphere (∫ Y_lm Y_l'm' dΩ = δ_ll' δ_mm'), with θ the polar angle
//! from +z and φ the azimuth from +x towards +y, and **without** the Condon–Shortley phase:
//!
//! ```text
//! Y_l0  = sqrt((2l+1)/(4π)) · P_l(cos θ)
//! Y_lm  = sqrt(2) · N_lm · P_l^m(cos θ) · cos(mφ)        m > 0
//! Y_l−m = sqrt(2) · N_lm · P_l^m(cos θ) · sin(mφ)        m > 0
//! N_lm  = sqrt((2l+1)/(4π) · (l−m)!/(l+m)!)
//! P_l^m(x) = (1 − x²)^{m/2} d^m/dx^m P_l(x)              (no (−1)^m factor)
//! ```
//!
//! so, for a unit vector (x, y, z): Y_00 = 1/sqrt(4π), Y_1−1 = sqrt(3/4π) y,
//! Y_10 = sqrt(3/4π) z, Y_11 = sqrt(3/4π) x, Y_2−2 = sqrt(15/4π) xy, Y_21 = sqrt(15/4π) xz,
//! Y_22 = sqrt(15/16π)(x² − y²). Values are stored at [`sh_index`]`(l, m) = l² + l + m`.
//!
//! With this basis the addition theorem reads Σ_m Y_lm(a) Y_lm(b) = (2l+1)/(4π) P_l(a·b),
//! and a zonal function f(θ) has coefficients f_l0 = ∫ f(θ) Y_l0(θ) dΩ.
//!
//! # Accuracy (measured by the tests against high-precision references)
//!
//! * Y_lm against mpmath at 70 digits (16 directions including both poles, points 1.5e-8
//!   and 5e-4 rad from a pole, and the equator): max absolute error 2.0e-15 for l ≤ 64
//!   and 3.5e-14 for l ≤ 256 (the target is 1e-12 for l ≤ 64); finite and within the
//!   Unsöld bound up to [`MAX_LMAX`]. Near a pole the zonal terms use a recurrence on
//!   1 − P_l, without which rounding of z·Q costs ~1e-11 at l = 256.
//! * Contour f_l0 against exact rationals: max relative error 2.3e-15 for k ≤ 1000,
//!   l ≤ 256 (exact zeros where the band vanishes). Clamped cosine: 6.6e-16.
//!
//! Gauss–Legendre projection ([`project_zonal`]) is exact in *absolute* terms (~1e-15) but
//! not a substitute for relative accuracy: coefficients near l = 2k are tiny (f_128,0 ≈
//! 1.3e-38 for k = 64) and quadrature returns them as rounding noise.

pub mod bands;
mod error;
mod gradient;
pub mod mode;
mod quadrature;
mod sh;
mod transfer;

pub use error::ShError;
pub use gradient::{
    gradient_at, gradient_slab, gradient_slab_f64, sh_volume_slab, sh_volume_slab_scaled,
    GradientOperator, MAX_GAUSSIAN_SIGMA,
};
pub use mode::RenderMode;
pub use quadrature::{gauss_legendre, project_zonal};
pub use sh::{
    legendre_p, legendre_p_all, real_sh, real_sh_all, sh_count, sh_index, RealShBasis, MAX_LMAX,
};
pub use transfer::{
    exact_contour_value, exact_transfer_value, lmax_for_tolerance, needed_bands, series_value,
    truncated_contour_value, view_weights, ShWindow, Transfer, TransferSeries, MAX_TOLERANCE_LMAX,
};
