//! Real spherical harmonics and Legendre polynomials.
//!
//! See the crate documentation for the basis convention. The evaluation never leaves
//! Cartesian form: for each order m the normalised associated Legendre function is carried
//! *without* its sin^m θ factor,
//!
//! ```text
//! Q_l^m(z) = N_lm · P_l^m(z) / sin^m θ,      N_lm = sqrt((2l+1)/(4π) · (l−m)!/(l+m)!),
//! ```
//!
//! which is a polynomial in z = cos θ, and the factor sin^m θ · (cos mφ, sin mφ) is supplied
//! exactly by (x + iy)^m. This needs no acos/atan2, no division by sin θ (so the poles are
//! ordinary points), and the recurrences used are the standard stable ones:
//!
//! ```text
//! Q_0^0     = 1/sqrt(4π)
//! Q_m^m     = sqrt((2m+1)/(2m)) · Q_{m−1}^{m−1}
//! Q_{m+1}^m = sqrt(2m+3) · z · Q_m^m
//! Q_l^m     = a_lm · (z · Q_{l−1}^m − b_lm · Q_{l−2}^m),
//!             a_lm = sqrt((4l²−1)/(l²−m²)),  b_lm = sqrt(((l−1)²−m²)/(4(l−1)²−1)).
//! ```
//!
//! Within 1e-3 of a pole (in 1 − |z|) the zonal terms m = 0 use a recurrence on
//! 1 − P_l instead (see [`polar_zonal`]); the m ≠ 0 terms carry a factor sin^m θ there,
//! which keeps their absolute error negligible.
//!
//! The only growth is of Q_l^m itself near the poles (about 10^(0.21·l) at l ≈ 2.2 m),
//! which is harmless up to [`MAX_LMAX`]; sin^m θ cancels it in the product.

use std::f64::consts::{FRAC_2_SQRT_PI, SQRT_2};

/// 1/sqrt(4π) = Y_00, exactly as the f64 nearest to (2/sqrtπ)/4 (the division by 4 is exact).
pub(crate) const Y00: f64 = FRAC_2_SQRT_PI / 4.0;

/// Largest degree [`real_sh_all`] accepts.
///
/// The intermediate Q_l^m(±1) reach about 10^213 at l = 1024 and would overflow f64 near
/// l ≈ 1470; 1024 keeps a wide margin. The accuracy target is l ≤ 256.
pub const MAX_LMAX: usize = 1024;

/// Flat index of the real harmonic (l, m): `l² + l + m`, so degree l occupies
/// `l²..(l+1)²` with m ascending from −l to l.
///
/// # Panics
/// In debug builds, when |m| > l.
#[inline]
pub fn sh_index(l: usize, m: isize) -> usize {
    debug_assert!(
        m.unsigned_abs() <= l,
        "sh_index: |m| = {} > l = {}",
        m.unsigned_abs(),
        l
    );
    (l * l + l).wrapping_add_signed(m)
}

/// Number of real harmonics with degree ≤ `lmax`: (lmax + 1)².
#[inline]
pub fn sh_count(lmax: usize) -> usize {
    (lmax + 1) * (lmax + 1)
}

/// Legendre polynomial P_l(x) by the Bonnet three-term recurrence
/// (n+1) P_{n+1} = (2n+1) x P_n − n P_{n−1}, which is forward-stable on [−1, 1].
pub fn legendre_p(l: usize, x: f64) -> f64 {
    let (mut p0, mut p1) = (1.0, x);
    if l == 0 {
        return p0;
    }
    for n in 1..l {
        let nf = n as f64;
        let p2 = ((2.0 * nf + 1.0) * x * p1 - nf * p0) / (nf + 1.0);
        p0 = p1;
        p1 = p2;
    }
    p1
}

/// P_0(x) … P_lmax(x) into `out[0..=lmax]` (same recurrence as [`legendre_p`]).
///
/// # Panics
/// When `out.len() < lmax + 1`.
pub fn legendre_p_all(lmax: usize, x: f64, out: &mut [f64]) {
    assert!(
        out.len() > lmax,
        "legendre_p_all: output needs {} slots",
        lmax + 1
    );
    out[0] = 1.0;
    if lmax == 0 {
        return;
    }
    out[1] = x;
    for n in 1..lmax {
        let nf = n as f64;
        out[n + 1] = ((2.0 * nf + 1.0) * x * out[n] - nf * out[n - 1]) / (nf + 1.0);
    }
}

/// Recurrence coefficients for one (l, m) with l ≥ m + 2.
#[inline]
fn coef_ab(l: usize, m: usize) -> (f64, f64) {
    let (lf, mf) = (l as f64, m as f64);
    let a = ((4.0 * lf * lf - 1.0) / ((lf - mf) * (lf + mf))).sqrt();
    let l1 = lf - 1.0;
    let b = (((l1 - mf) * (l1 + mf)) / (4.0 * l1 * l1 - 1.0)).sqrt();
    (a, b)
}

/// Below this value of w = 1 − |z| the zonal harmonics use [`polar_zonal`].
const POLAR_W: f64 = 1e-3;

/// Y_l0 for l = 1..=lmax near a pole, from w = 1 − |z| (accurate to full relative precision).
///
/// Close to a pole the ordinary recurrence loses the information in 1 − |z|: z·Q rounds
/// with a systematic bias once 1 − |z| is a few ulp, which perturbs Y_l0 by ~l² ulp
/// (1e-11 at l = 256 for θ ≈ 1e-8). Here u_l = P_l(|z|) is carried as e_l = 1 − u_l, which
/// satisfies the Bonnet recurrence with a forcing term (α_l − β_l = 1):
/// e_l = α_l e_{l−1} − β_l e_{l−2} + α_l w u_{l−1}, α_l = (2l−1)/l, β_l = (l−1)/l,
/// e_0 = 0, e_1 = w. At the pole itself (w = 0) this gives Y_l0 = sqrt((2l+1)/4π) exactly
/// up to the rounding of the normalisation; odd l take the sign of z.
#[inline(always)]
fn polar_zonal(
    lmax: usize,
    z: f64,
    w: f64,
    norm0: &impl Fn(usize) -> f64,
    put: &mut impl FnMut(usize, f64),
) {
    let neg = z < 0.0;
    let (mut e0, mut e1) = (0.0f64, w);
    for l in 1..=lmax {
        if l >= 2 {
            let lf = l as f64;
            let alpha = (2.0 * lf - 1.0) / lf;
            let beta = (lf - 1.0) / lf;
            let e = alpha * e1 - beta * e0 + alpha * w * (1.0 - e1);
            e0 = e1;
            e1 = e;
        }
        let v = norm0(l) * (1.0 - e1);
        put(l, if neg && l % 2 == 1 { -v } else { v });
    }
}

/// The shared evaluation loop; `diag(m)`, `sub(m)` and `ab(l, m)` supply the recurrence
/// coefficients (computed on the fly or looked up in a [`RealShBasis`]).
#[inline(always)]
fn eval_impl(
    lmax: usize,
    n: [f64; 3],
    out: &mut [f64],
    diag: impl Fn(usize) -> f64,
    sub: impl Fn(usize) -> f64,
    ab: impl Fn(usize, usize) -> (f64, f64),
    norm0: impl Fn(usize) -> f64,
) {
    assert!(
        lmax <= MAX_LMAX,
        "real_sh_all: lmax {lmax} exceeds MAX_LMAX {MAX_LMAX}"
    );
    let count = sh_count(lmax);
    assert!(
        out.len() >= count,
        "real_sh_all: output has {} slots, needs {}",
        out.len(),
        count
    );
    let [x, y, z] = n;
    // 1 − |z| from the components perpendicular to z, where it is known to full relative
    // precision (1 − |z| itself has at most a few significant bits near the poles).
    let w0 = (x * x + y * y) / (1.0 + z.abs());
    // Q_m^m, and (c, s) = Re, Im of (x + iy)^m = sin^m θ (cos mφ, sin mφ).
    let mut qmm = Y00;
    let (mut c, mut s) = (1.0f64, 0.0f64);
    for m in 0..=lmax {
        if m > 0 {
            qmm *= diag(m);
            let c1 = c * x - s * y;
            s = c * y + s * x;
            c = c1;
        }
        let (wc, ws) = (SQRT_2 * c, SQRT_2 * s);
        let mut put = |l: usize, q: f64| {
            let base = l * l + l;
            if m == 0 {
                out[base] = q;
            } else {
                out[base + m] = q * wc;
                out[base - m] = q * ws;
            }
        };
        put(m, qmm);
        if m == lmax {
            break;
        }
        if m == 0 && w0 < POLAR_W {
            polar_zonal(lmax, z, w0, &norm0, &mut put);
            continue;
        }
        let mut q2 = qmm;
        let mut q1 = sub(m) * z * qmm;
        put(m + 1, q1);
        for l in (m + 2)..=lmax {
            let (a, b) = ab(l, m);
            let q = a * (z * q1 - b * q2);
            put(l, q);
            q2 = q1;
            q1 = q;
        }
    }
}

/// All real spherical harmonics Y_lm(n) with l ≤ `lmax`, written to `out[sh_index(l, m)]`.
///
/// `n` must be a unit vector (it is used as given, not renormalised: the polynomials are
/// evaluated at n, so a non-unit n gives values off the sphere). For repeated evaluation at
/// the same `lmax`, [`RealShBasis`] avoids recomputing the recurrence coefficients.
///
/// # Panics
/// When `out.len() < sh_count(lmax)` or `lmax > MAX_LMAX`.
pub fn real_sh_all(lmax: usize, n: [f64; 3], out: &mut [f64]) {
    eval_impl(
        lmax,
        n,
        out,
        |m| {
            let mf = m as f64;
            ((2.0 * mf + 1.0) / (2.0 * mf)).sqrt()
        },
        |m| (2.0 * m as f64 + 3.0).sqrt(),
        coef_ab,
        |l| Y00 * ((2 * l + 1) as f64).sqrt(),
    );
}

/// One real spherical harmonic Y_lm(n) for a unit vector `n` (see [`real_sh_all`]).
///
/// Costs O(l²) with scratch allocation; use [`real_sh_all`] or [`RealShBasis`] for many
/// values.
///
/// # Panics
/// When |m| > l or l > [`MAX_LMAX`].
pub fn real_sh(l: usize, m: isize, n: [f64; 3]) -> f64 {
    assert!(m.unsigned_abs() <= l, "real_sh: |m| > l");
    let mut out = vec![0.0; sh_count(l)];
    real_sh_all(l, n, &mut out);
    out[sh_index(l, m)]
}

/// Precomputed recurrence coefficients for evaluating all real harmonics up to a fixed
/// degree many times (one evaluation per voxel when building SH volumes).
#[derive(Clone, Debug)]
pub struct RealShBasis {
    lmax: usize,
    diag: Vec<f64>,
    sub: Vec<f64>,
    /// (a_lm, b_lm) at index sh_index(l, m) for m ≥ 0, l ≥ m + 2.
    ab: Vec<(f64, f64)>,
    /// sqrt((2l+1)/4π), for the polar zonal branch.
    norm0: Vec<f64>,
}

impl RealShBasis {
    /// Coefficient tables for degrees up to `lmax`.
    ///
    /// # Panics
    /// When `lmax > MAX_LMAX`.
    pub fn new(lmax: usize) -> Self {
        assert!(
            lmax <= MAX_LMAX,
            "RealShBasis: lmax {lmax} exceeds MAX_LMAX {MAX_LMAX}"
        );
        let diag = (0..=lmax)
            .map(|m| {
                let mf = m as f64;
                if m == 0 {
                    1.0
                } else {
                    ((2.0 * mf + 1.0) / (2.0 * mf)).sqrt()
                }
            })
            .collect();
        let sub = (0..=lmax).map(|m| (2.0 * m as f64 + 3.0).sqrt()).collect();
        let mut ab = vec![(0.0, 0.0); sh_count(lmax)];
        for m in 0..=lmax {
            for l in (m + 2)..=lmax {
                ab[l * l + l + m] = coef_ab(l, m);
            }
        }
        let norm0 = (0..=lmax)
            .map(|l| Y00 * ((2 * l + 1) as f64).sqrt())
            .collect();
        RealShBasis {
            lmax,
            diag,
            sub,
            ab,
            norm0,
        }
    }

    /// Largest degree evaluated.
    pub fn lmax(&self) -> usize {
        self.lmax
    }

    /// Number of values one evaluation writes: (lmax + 1)².
    pub fn len(&self) -> usize {
        sh_count(self.lmax)
    }

    /// Always false (there is at least Y_00); present for API symmetry with `len`.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Same as [`real_sh_all`]`(self.lmax(), n, out)`, bit for bit.
    ///
    /// # Panics
    /// When `out.len() < self.len()`.
    pub fn eval(&self, n: [f64; 3], out: &mut [f64]) {
        eval_impl(
            self.lmax,
            n,
            out,
            |m| self.diag[m],
            |m| self.sub[m],
            |l, m| self.ab[l * l + l + m],
            |l| self.norm0[l],
        );
    }
}
