//! Stores shaped by the views: when the per-band weights of every view a store must serve span
//! a space of low dimension r, the store needs only r combined volumes instead of all bands.
//!
//! A view v renders Σ_b w_b(v)·P_v[V_b] (P_v the projection along v, linear). If every weight
//! vector w(v) lies in the span of r orthonormal rows c_j, w(v) = Σ_j u_j(v)·c_j with
//! u_j(v) = c_j·w(v), and the image is Σ_j u_j(v)·P_v[G_j] with G_j = Σ_b c_jb·V_b: r spectra
//! instead of all. On a turntable the contour weights c_lm(v) = √(4π/(2l+1))·f_l0·Y_lm(v) are
//! trigonometric polynomials of the azimuth of degree ≤ L, so r ≤ 2L + 1 whatever the number
//! of frames (L + 1 at zero elevation, where P_l^|m|(0) vanishes for odd l + |m|); shading
//! with a fixed light has one weight vector for every view, r = 1.
//!
//! The rows are found from the weights themselves (the eigenvectors of the Gram matrix
//! Σ_v w(v)·w(v)ᵀ, in f64), so no rotation of spherical harmonics is needed and any set of
//! views is served: a turntable about any axis, or `--views` whose weights happen to be of low
//! rank.

use crate::Band;
use serde::{Deserialize, Serialize};

/// A set of combined bands: combined band j is Σ_s `rows[j][s]`·`sources[s]`, the rows
/// orthonormal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Combination {
    /// The bands combined, in storage order of the general store.
    pub sources: Vec<Band>,
    /// One row of coefficients per combined band, each of `sources.len()`.
    pub rows: Vec<Vec<f64>>,
}

/// Singular values below this fraction of the largest are dropped: the weights of the views are
/// then reproduced to ~1e-7 of their norm, the rounding of f32 weights. (The Gram matrix holds
/// the squared singular values, and its f64 rounding ~1e-16 of the largest: a finer tolerance
/// would keep rounding noise as rank.)
pub const RANK_TOLERANCE: f64 = 1e-7;

impl Combination {
    /// The combination spanning the weight vectors `weights` (one per view, each aligned with
    /// `sources`): the right singular vectors of the view × band weight matrix whose singular
    /// values exceed `tol` times the largest. None when there are no views or every weight is 0.
    pub fn spanning(sources: &[Band], weights: &[Vec<f64>], tol: f64) -> Option<Combination> {
        let n = sources.len();
        if n == 0 || weights.is_empty() || weights.iter().any(|w| w.len() != n) {
            return None;
        }
        let top_rows = if weights.len() < n {
            rows_from_view_gram(weights, tol)
        } else {
            rows_from_band_gram(weights, n, tol)
        }?;
        Some(Combination {
            sources: sources.to_vec(),
            rows: top_rows,
        })
    }

    /// Number of combined bands.
    pub fn rank(&self) -> usize {
        self.rows.len()
    }

    /// The bands of a store of this combination: `Combined { index }` for index 0..rank.
    pub fn bands(&self) -> Vec<Band> {
        (0..self.rank())
            .map(|i| Band::Combined { index: i as u16 })
            .collect()
    }

    /// Why the combination cannot describe a store, if it cannot: no rows, a row of the wrong
    /// length or with a non-finite coefficient, or a source that is not a valid SH band (or
    /// is repeated, or out of canonical order).
    pub fn problem(&self) -> Option<String> {
        if self.rows.is_empty() || self.rows.len() > u16::MAX as usize {
            return Some(format!("{} combined bands", self.rows.len()));
        }
        let ok_sources = self
            .sources
            .iter()
            .all(|b| matches!(b, Band::Sh { .. }) && b.is_valid())
            && self.sources.windows(2).all(|w| w[0] < w[1]);
        if !ok_sources {
            return Some(
                "the combined sources must be distinct SH bands in canonical order".into(),
            );
        }
        if let Some(r) = self
            .rows
            .iter()
            .find(|r| r.len() != self.sources.len() || !r.iter().all(|c| c.is_finite()))
        {
            return Some(format!(
                "a row of {} coefficients for {} sources (or a non-finite one)",
                r.len(),
                self.sources.len()
            ));
        }
        None
    }

    /// The combined bands' weights for a view whose weights over the sources are `w`, and the
    /// part of `w` the combination cannot represent, relative to |w| (0 for a view it serves).
    pub fn project(&self, w: &[f64]) -> (Vec<f64>, f64) {
        let u: Vec<f64> = self
            .rows
            .iter()
            .map(|r| r.iter().zip(w).map(|(a, b)| a * b).sum())
            .collect();
        let mut resid2 = 0.0;
        let mut norm2 = 0.0;
        for (s, &ws) in w.iter().enumerate() {
            let back: f64 = self.rows.iter().zip(&u).map(|(r, uj)| r[s] * uj).sum();
            resid2 += (ws - back).powi(2);
            norm2 += ws * ws;
        }
        let rel = if norm2 > 0.0 {
            (resid2 / norm2).sqrt()
        } else {
            0.0
        };
        (u, rel)
    }
}

/// The right singular vectors above `tol` from the bands' Gram matrix WᵀW (n × n), for at
/// least as many views as bands. Its eigenvalues are the squared singular values.
fn rows_from_band_gram(weights: &[Vec<f64>], n: usize, tol: f64) -> Option<Vec<Vec<f64>>> {
    let mut gram = vec![0.0f64; n * n];
    for w in weights {
        for i in 0..n {
            if w[i] == 0.0 {
                continue;
            }
            for j in 0..n {
                gram[i * n + j] += w[i] * w[j];
            }
        }
    }
    let (values, vectors) = symmetric_eigen(gram, n);
    let top = values.first().copied().unwrap_or(0.0);
    if top <= 0.0 || !top.is_finite() {
        return None;
    }
    Some(
        values
            .iter()
            .zip(vectors)
            .take_while(|(v, _)| **v > tol * tol * top)
            .map(|(_, vec)| vec)
            .collect(),
    )
}

/// The same from the views' Gram matrix WWᵀ (fewer views than bands: a single view of a
/// degree-64 series has 2145 bands): v_i = Wᵀu_i/σ_i for its eigenvectors u_i, then
/// re-orthonormalised (Gram–Schmidt, twice) against the rounding of the division.
fn rows_from_view_gram(weights: &[Vec<f64>], tol: f64) -> Option<Vec<Vec<f64>>> {
    let m = weights.len();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut gram = vec![0.0f64; m * m];
    for i in 0..m {
        for j in 0..=i {
            let d = dot(&weights[i], &weights[j]);
            gram[i * m + j] = d;
            gram[j * m + i] = d;
        }
    }
    let (values, vectors) = symmetric_eigen(gram, m);
    let top = values.first().copied().unwrap_or(0.0);
    if top <= 0.0 || !top.is_finite() {
        return None;
    }
    let n = weights[0].len();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for (value, u) in values.iter().zip(vectors) {
        if *value <= tol * tol * top {
            break;
        }
        let mut v = vec![0.0f64; n];
        for (uk, w) in u.iter().zip(weights) {
            for (vs, ws) in v.iter_mut().zip(w) {
                *vs += uk * ws;
            }
        }
        for _ in 0..2 {
            for r in &rows {
                let c = dot(r, &v);
                v.iter_mut().zip(r).for_each(|(x, y)| *x -= c * y);
            }
        }
        let norm = dot(&v, &v).sqrt();
        if norm == 0.0 || !norm.is_finite() {
            return None;
        }
        v.iter_mut().for_each(|x| *x /= norm);
        rows.push(v);
    }
    Some(rows)
}

/// Eigenvalues (descending) and eigenvectors of the symmetric n × n matrix `a` (row-major), by
/// cyclic Jacobi rotations in f64 (accurate to a few ulps of the largest eigenvalue).
fn symmetric_eigen(mut a: Vec<f64>, n: usize) -> (Vec<f64>, Vec<Vec<f64>>) {
    let mut v = vec![0.0f64; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * n + j].powi(2))
            .sum();
        let diag: f64 = (0..n).map(|i| a[i * n + i].powi(2)).sum();
        if off <= 1e-30 * diag || off == 0.0 {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p * n + q];
                if apq == 0.0 {
                    continue;
                }
                let (app, aqq) = (a[p * n + p], a[q * n + q]);
                let theta = (aqq - app) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k * n + p], a[k * n + q]);
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p * n + k], a[q * n + k]);
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| a[j * n + j].total_cmp(&a[i * n + i]));
    let values = order.iter().map(|&i| a[i * n + i]).collect();
    let vectors = order
        .iter()
        .map(|&i| (0..n).map(|k| v[k * n + i]).collect())
        .collect();
    (values, vectors)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bands(n: usize) -> Vec<Band> {
        (0..n).map(|l| Band::Sh { l: l as u16, m: 0 }).collect()
    }

    /// Views whose weights are combinations of two fixed vectors need two bands, and every
    /// view is reproduced exactly; a vector outside the span is reported.
    #[test]
    fn finds_the_rank_and_reproduces_the_views() {
        let a = [1.0, 2.0, 0.0, -1.0, 0.5];
        let b = [0.0, 1.0, 3.0, 1.0, -2.0];
        let weights: Vec<Vec<f64>> = (0..20)
            .map(|i| {
                let t = i as f64 * 0.3;
                (0..5).map(|s| t.cos() * a[s] + t.sin() * b[s]).collect()
            })
            .collect();
        let c = Combination::spanning(&bands(5), &weights, RANK_TOLERANCE).unwrap();
        assert_eq!(c.rank(), 2);
        for r in &c.rows {
            let norm: f64 = r.iter().map(|x| x * x).sum();
            assert!((norm - 1.0).abs() < 1e-12);
        }
        for w in &weights {
            let (_, resid) = c.project(w);
            assert!(resid < 1e-12, "{resid}");
        }
        let (_, resid) = c.project(&[0.0, 0.0, 0.0, 0.0, 1.0]);
        assert!(resid > 0.1, "{resid}");
        assert!(Combination::spanning(&bands(5), &[], RANK_TOLERANCE).is_none());
        assert!(Combination::spanning(&bands(5), &[vec![0.0; 5]], RANK_TOLERANCE).is_none());
    }

    /// Fewer views than bands takes the views' Gram matrix; it finds the same span.
    #[test]
    fn both_gram_matrices_find_the_same_span() {
        let n = 12;
        let basis: Vec<Vec<f64>> = (0..3)
            .map(|j| {
                (0..n)
                    .map(|s| ((s * (j + 2)) as f64 * 0.37).sin())
                    .collect()
            })
            .collect();
        let view = |t: f64| -> Vec<f64> {
            (0..n)
                .map(|s| {
                    t.cos() * basis[0][s] + t.sin() * basis[1][s] + (2.0 * t).cos() * basis[2][s]
                })
                .collect()
        };
        let few: Vec<Vec<f64>> = (0..5).map(|i| view(i as f64)).collect();
        let many: Vec<Vec<f64>> = (0..40).map(|i| view(i as f64 * 0.2)).collect();
        let a = Combination::spanning(&bands(n), &few, RANK_TOLERANCE).unwrap();
        let b = Combination::spanning(&bands(n), &many, RANK_TOLERANCE).unwrap();
        assert_eq!((a.rank(), b.rank()), (3, 3));
        for w in few.iter().chain(&many) {
            assert!(a.project(w).1 < 1e-10 && b.project(w).1 < 1e-10);
        }
        for r in &a.rows {
            for q in &a.rows {
                let d: f64 = r.iter().zip(q).map(|(x, y)| x * y).sum();
                let want = if std::ptr::eq(r, q) { 1.0 } else { 0.0 };
                assert!((d - want).abs() < 1e-12, "{d}");
            }
        }
    }

    /// Jacobi against a matrix with known eigenvalues: Q·diag·Qᵀ for a rotation Q.
    #[test]
    fn eigenvalues_of_a_known_matrix() {
        let n = 6;
        let want = [9.0, 5.0, 3.0, 1e-3, 1e-9, 0.0];
        // Q from Householder reflections of a fixed vector: orthogonal.
        let h: Vec<f64> = (0..n).map(|i| (i as f64 + 1.0).sqrt()).collect();
        let hh: f64 = h.iter().map(|x| x * x).sum();
        let q = |i: usize, j: usize| (if i == j { 1.0 } else { 0.0 }) - 2.0 * h[i] * h[j] / hh;
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| q(i, k) * want[k] * q(j, k)).sum();
            }
        }
        let (values, vectors) = symmetric_eigen(a.clone(), n);
        for (g, w) in values.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "{values:?}");
        }
        // A·v = λ·v.
        for (lam, vec) in values.iter().zip(&vectors) {
            for i in 0..n {
                let av: f64 = (0..n).map(|k| a[i * n + k] * vec[k]).sum();
                assert!((av - lam * vec[i]).abs() < 1e-12);
            }
        }
    }
}
