//! Gauss–Legendre quadrature, computed in f64 by Newton's method on the Legendre
//! recurrence (no tables), and zonal projection built on it.

use crate::sh::{legendre_p_all, Y00};
use std::f64::consts::PI;

/// P_n(x) and P_{n−1}(x) by the Bonnet recurrence.
#[inline]
fn legendre_pair(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    for k in 1..n {
        let kf = k as f64;
        let p2 = ((2.0 * kf + 1.0) * x * p1 - kf * p0) / (kf + 1.0);
        p0 = p1;
        p1 = p2;
    }
    (p1, p0)
}

/// Nodes (ascending) and weights of the n-point Gauss–Legendre rule on [−1, 1], exact for
/// polynomials of degree ≤ 2n − 1.
///
/// Each root of P_n is found by Newton's method from Tricomi's asymptotic guess, with
/// P_n' = n (x P_n − P_{n−1}) / (x² − 1); the weights are 2 / ((1 − x²) P_n'(x)²). Only the
/// non-negative roots are iterated and mirrored, so the rule is exactly symmetric. Nodes
/// are accurate to a few ulp and weights to ~1e-15 relative for n up to several thousand.
pub fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    if n == 0 {
        return (x, w);
    }
    let nf = n as f64;
    // Roots i = 0..n/2 (descending from near 1), written to both ends.
    for i in 0..n.div_ceil(2) {
        let theta = PI * (4.0 * i as f64 + 3.0) / (4.0 * nf + 2.0);
        let mut r = (1.0 - (nf - 1.0) / (8.0 * nf * nf * nf)) * theta.cos();
        if n % 2 == 1 && i == n / 2 {
            r = 0.0; // the middle root of an odd rule is exactly 0
        }
        let mut dp = 0.0;
        for iter in 0..100 {
            let (p, pm1) = legendre_pair(n, r);
            dp = nf * (r * p - pm1) / ((r - 1.0) * (r + 1.0));
            let dx = p / dp;
            r -= dx;
            // Converged: one more step has been taken after |dx| became tiny, which
            // leaves r at the rounding floor; recompute the derivative there.
            if dx.abs() <= 1e-14 || iter == 99 {
                let (p, pm1) = legendre_pair(n, r);
                dp = nf * (r * p - pm1) / ((r - 1.0) * (r + 1.0));
                break;
            }
        }
        let wi = 2.0 / ((1.0 - r) * (1.0 + r) * dp * dp);
        x[n - 1 - i] = r;
        x[i] = -r;
        w[n - 1 - i] = wi;
        w[i] = wi;
    }
    (x, w)
}

/// Zonal SH coefficients f_l0 = ∫ f(θ) Y_l0(θ) dΩ = 2π ∫_{−1}^{1} f(x) Y_l0(x) dx for
/// l = 0..=lmax, by `n_nodes`-point Gauss–Legendre quadrature in x = cos θ.
///
/// Exact (to rounding) when f is a polynomial in cos θ of degree d and
/// `n_nodes ≥ (d + lmax + 1) / 2`. For non-polynomial f (e.g. with a kink) the error is
/// that of the quadrature rule; choose `n_nodes` accordingly.
pub fn project_zonal(f: impl Fn(f64) -> f64, lmax: usize, n_nodes: usize) -> Vec<f64> {
    let (xs, ws) = gauss_legendre(n_nodes);
    let mut acc = vec![0.0; lmax + 1];
    let mut p = vec![0.0; lmax + 1];
    for (&x, &w) in xs.iter().zip(&ws) {
        let fx = w * f(x);
        if fx == 0.0 {
            continue;
        }
        legendre_p_all(lmax, x, &mut p);
        for (a, &pl) in acc.iter_mut().zip(&p) {
            *a += fx * pl;
        }
    }
    acc.iter()
        .enumerate()
        .map(|(l, &a)| 2.0 * PI * Y00 * ((2 * l + 1) as f64).sqrt() * a)
        .collect()
}
