//! Real spherical harmonics: accuracy against the mpmath vectors, addition theorem,
//! orthonormality by exact quadrature, poles, equator and convention checks.

mod common;

use common::{records, Rng};
use fvr_sh::*;
use std::f64::consts::PI;

struct Vectors {
    dirs: Vec<[f64; 3]>,
    /// (l, m, direction index, value)
    values: Vec<(usize, isize, usize, f64)>,
}

fn load_vectors() -> Vectors {
    let mut dirs = Vec::new();
    let mut values = Vec::new();
    for r in records("real_sh_vectors.txt") {
        match r[0].as_str() {
            "D" => {
                let i: usize = r[1].parse().unwrap();
                assert_eq!(i, dirs.len());
                dirs.push([
                    r[2].parse().unwrap(),
                    r[3].parse().unwrap(),
                    r[4].parse().unwrap(),
                ]);
            }
            "Y" => values.push((
                r[1].parse().unwrap(),
                r[2].parse().unwrap(),
                r[3].parse().unwrap(),
                r[4].parse().unwrap(),
            )),
            other => panic!("unknown record {other}"),
        }
    }
    Vectors { dirs, values }
}

#[test]
fn matches_mpmath_vectors() {
    let v = load_vectors();
    assert!(v.values.len() > 8000);
    let lmax = v.values.iter().map(|t| t.0).max().unwrap();
    assert_eq!(lmax, 256);
    let tables: Vec<Vec<f64>> = v
        .dirs
        .iter()
        .map(|&n| {
            let mut out = vec![0.0; sh_count(lmax)];
            real_sh_all(lmax, n, &mut out);
            out
        })
        .collect();
    let (mut err64, mut err256) = (0.0f64, 0.0f64);
    let mut count64 = 0;
    for &(l, m, d, want) in &v.values {
        let got = tables[d][sh_index(l, m)];
        assert!(got.is_finite());
        let e = (got - want).abs();
        if l <= 64 {
            err64 = err64.max(e);
            count64 += 1;
        }
        err256 = err256.max(e);
        assert!(
            e <= if l <= 64 { 1e-12 } else { 1e-11 },
            "Y({l},{m}) at dir {d}: got {got}, want {want}, err {e:e}"
        );
    }
    eprintln!("real SH vs mpmath: max abs error l<=64: {err64:.3e} ({count64} values), l<=256: {err256:.3e}");
}

#[test]
fn basis_and_single_value_agree_with_real_sh_all() {
    let mut rng = Rng::new(1);
    let basis = RealShBasis::new(40);
    assert_eq!(basis.len(), sh_count(40));
    for _ in 0..20 {
        let n = rng.unit();
        let mut a = vec![0.0; sh_count(40)];
        let mut b = vec![0.0; sh_count(40)];
        real_sh_all(40, n, &mut a);
        basis.eval(n, &mut b);
        assert_eq!(a, b, "RealShBasis must be bit-identical to real_sh_all");
        for (l, m) in [(0, 0), (7, -3), (40, 40), (40, -40), (21, 0)] {
            assert_eq!(real_sh(l, m, n), a[sh_index(l, m)]);
        }
    }
}

#[test]
fn index_and_count() {
    assert_eq!(sh_index(0, 0), 0);
    assert_eq!(sh_index(1, -1), 1);
    assert_eq!(sh_index(1, 1), 3);
    assert_eq!(sh_index(2, -2), 4);
    assert_eq!(sh_index(3, 3), 15);
    assert_eq!(sh_count(0), 1);
    assert_eq!(sh_count(8), 81);
    let mut seen = vec![false; sh_count(20)];
    for l in 0..=20usize {
        for m in -(l as isize)..=(l as isize) {
            assert!(!seen[sh_index(l, m)]);
            seen[sh_index(l, m)] = true;
        }
    }
    assert!(seen.iter().all(|&s| s));
}

#[test]
fn cartesian_low_degree_convention() {
    let mut rng = Rng::new(2);
    for _ in 0..50 {
        let n = rng.unit();
        let [x, y, z] = n;
        let mut out = vec![0.0; sh_count(3)];
        real_sh_all(3, n, &mut out);
        let expect = [
            (0, 0, 1.0 / (4.0 * PI).sqrt()),
            (1, -1, (3.0 / (4.0 * PI)).sqrt() * y),
            (1, 0, (3.0 / (4.0 * PI)).sqrt() * z),
            (1, 1, (3.0 / (4.0 * PI)).sqrt() * x),
            (2, -2, (15.0 / (4.0 * PI)).sqrt() * x * y),
            (2, -1, (15.0 / (4.0 * PI)).sqrt() * y * z),
            (2, 0, (5.0 / (16.0 * PI)).sqrt() * (3.0 * z * z - 1.0)),
            (2, 1, (15.0 / (4.0 * PI)).sqrt() * x * z),
            (2, 2, (15.0 / (16.0 * PI)).sqrt() * (x * x - y * y)),
            (
                3,
                -3,
                (35.0 / (32.0 * PI)).sqrt() * y * (3.0 * x * x - y * y),
            ),
            (
                3,
                3,
                (35.0 / (32.0 * PI)).sqrt() * x * (x * x - 3.0 * y * y),
            ),
            (3, 0, (7.0 / (16.0 * PI)).sqrt() * z * (5.0 * z * z - 3.0)),
        ];
        for (l, m, e) in expect {
            let got = out[sh_index(l, m)];
            assert!((got - e).abs() < 1e-15, "Y({l},{m}) = {got}, expected {e}");
        }
    }
}

#[test]
fn addition_theorem_up_to_l64() {
    let mut rng = Rng::new(3);
    let lmax = 64;
    let mut worst = 0.0f64;
    for _ in 0..200 {
        let a = rng.unit();
        let b = rng.unit();
        let mut ya = vec![0.0; sh_count(lmax)];
        let mut yb = vec![0.0; sh_count(lmax)];
        real_sh_all(lmax, a, &mut ya);
        real_sh_all(lmax, b, &mut yb);
        let c = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        for l in 0..=lmax {
            let s: f64 = (l * l..(l + 1) * (l + 1)).map(|i| ya[i] * yb[i]).sum();
            let want = (2 * l + 1) as f64 / (4.0 * PI) * legendre_p(l, c);
            let e = (s - want).abs();
            worst = worst.max(e);
            assert!(e <= 1e-12, "l = {l}: {s} vs {want}");
        }
    }
    eprintln!("addition theorem l<=64: max abs error {worst:.3e}");
}

/// Gram matrix ∫ Y_i Y_j dΩ over the sphere by a product rule exact for the degree:
/// n_theta-point Gauss–Legendre in cos θ and n_phi equispaced azimuths.
fn gram(lmax: usize, n_theta: usize, n_phi: usize, pick: &[usize]) -> Vec<Vec<f64>> {
    let (xs, ws) = gauss_legendre(n_theta);
    let basis = RealShBasis::new(lmax);
    let mut y = vec![0.0; basis.len()];
    let mut g = vec![vec![0.0; pick.len()]; pick.len()];
    let dphi = 2.0 * PI / n_phi as f64;
    for (&x, &w) in xs.iter().zip(&ws) {
        let s = (1.0 - x * x).sqrt();
        for p in 0..n_phi {
            let phi = p as f64 * dphi;
            basis.eval([s * phi.cos(), s * phi.sin(), x], &mut y);
            let wt = w * dphi;
            for (a, &ia) in pick.iter().enumerate() {
                let ya = wt * y[ia];
                for (b, &ib) in pick.iter().enumerate().skip(a) {
                    g[a][b] += ya * y[ib];
                }
            }
        }
    }
    for a in 0..pick.len() {
        let (upper, lower) = g.split_at_mut(a);
        for (b, row) in upper.iter().enumerate() {
            lower[0][b] = row[a];
        }
    }
    g
}

#[test]
fn orthonormal_by_exact_quadrature_l16() {
    let lmax = 16;
    let all: Vec<usize> = (0..sh_count(lmax)).collect();
    // Products have degree <= 32 in cos θ (17 GL nodes are exact to 33) and azimuthal
    // frequency <= 32 (34 equispaced points are exact below 34).
    let g = gram(lmax, 17, 34, &all);
    let mut worst = 0.0f64;
    for (a, row) in g.iter().enumerate() {
        for (b, &v) in row.iter().enumerate() {
            let e = (v - if a == b { 1.0 } else { 0.0 }).abs();
            worst = worst.max(e);
        }
    }
    eprintln!("orthonormality L<=16: max |G - I| = {worst:.3e}");
    assert!(worst <= 1e-10);
}

#[test]
fn orthonormal_spot_checks_high_degree() {
    let lmax = 100;
    let mut pick = Vec::new();
    for l in [99usize, 100] {
        let li = l as isize;
        for m in [-li, -li + 1, -37, -1, 0, 1, 2, 50, li - 1, li] {
            pick.push(sh_index(l, m));
        }
    }
    pick.push(sh_index(3, 1));
    let g = gram(lmax, 101, 202, &pick);
    let mut worst = 0.0f64;
    for (a, row) in g.iter().enumerate() {
        for (b, &v) in row.iter().enumerate() {
            worst = worst.max((v - if a == b { 1.0 } else { 0.0 }).abs());
        }
    }
    eprintln!("orthonormality spot checks l in 99..=100: max |G - I| = {worst:.3e}");
    assert!(worst <= 1e-10);
}

#[test]
fn poles_and_equator() {
    let lmax = 256;
    let mut north = vec![0.0; sh_count(lmax)];
    let mut south = vec![0.0; sh_count(lmax)];
    let mut eq_x = vec![0.0; sh_count(lmax)];
    let mut eq_y = vec![0.0; sh_count(lmax)];
    real_sh_all(lmax, [0.0, 0.0, 1.0], &mut north);
    real_sh_all(lmax, [0.0, 0.0, -1.0], &mut south);
    real_sh_all(lmax, [1.0, 0.0, 0.0], &mut eq_x);
    real_sh_all(lmax, [0.0, 1.0, 0.0], &mut eq_y);
    for l in 0..=lmax {
        let norm = ((2 * l + 1) as f64 / (4.0 * PI)).sqrt();
        let li = l as isize;
        for m in -li..=li {
            let i = sh_index(l, m);
            if m != 0 {
                assert_eq!(north[i], 0.0, "north pole, ({l},{m})");
                assert_eq!(south[i], 0.0, "south pole, ({l},{m})");
            }
            if m < 0 {
                // sin(mφ) = 0 at φ = 0.
                assert_eq!(eq_x[i], 0.0, "equator +x, ({l},{m})");
            }
            assert!(eq_x[i].is_finite() && eq_y[i].is_finite());
        }
        let i0 = sh_index(l, 0);
        assert!((north[i0] - norm).abs() <= 1e-13 * norm, "l = {l}");
        let sgn = if l % 2 == 0 { 1.0 } else { -1.0 };
        assert!((south[i0] - sgn * norm).abs() <= 1e-13 * norm, "l = {l}");
        // On the equator Y_l0 = norm · P_l(0): zero for odd l.
        let p0 = legendre_p(l, 0.0);
        assert!((eq_x[i0] - norm * p0).abs() <= 1e-13, "l = {l}");
        assert_eq!(eq_x[i0], eq_y[i0]);
        if l % 2 == 1 {
            assert_eq!(eq_x[i0], 0.0);
        }
    }
}

#[test]
fn finite_and_bounded_up_to_max_lmax() {
    let lmax = MAX_LMAX;
    let mut rng = Rng::new(4);
    let mut dirs = vec![
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
        [1e-9, -2e-9, 1.0],
        [1.0, 0.0, 0.0],
    ];
    let t: f64 = 1e-3;
    dirs.push([t.sin(), 0.0, t.cos()]);
    for _ in 0..4 {
        dirs.push(rng.unit());
    }
    let basis = RealShBasis::new(lmax);
    let mut y = vec![0.0; basis.len()];
    for n in dirs {
        basis.eval(n, &mut y);
        for l in 0..=lmax {
            // Unsöld: |N_lm P_l^m| <= sqrt((2l+1)/4π), so |Y_lm| <= sqrt(2 (2l+1)/4π).
            let bound = (2.0 * (2 * l + 1) as f64 / (4.0 * PI)).sqrt() * (1.0 + 1e-9);
            for v in &y[l * l..(l + 1) * (l + 1)] {
                assert!(v.is_finite() && v.abs() <= bound, "l = {l}, n = {n:?}: {v}");
            }
        }
    }
}

#[test]
fn legendre_values() {
    for &x in &[-1.0, -0.7, -0.1, 0.0, 0.3, 0.99, 1.0] {
        assert_eq!(legendre_p(0, x), 1.0);
        assert_eq!(legendre_p(1, x), x);
        assert!((legendre_p(2, x) - 0.5 * (3.0 * x * x - 1.0)).abs() < 1e-16);
        assert!((legendre_p(3, x) - 0.5 * (5.0 * x * x * x - 3.0 * x)).abs() < 1e-15);
        assert!((legendre_p(4, x) - (35.0 * x.powi(4) - 30.0 * x * x + 3.0) / 8.0).abs() < 1e-15);
    }
    for l in 0..300 {
        assert!((legendre_p(l, 1.0) - 1.0).abs() < 1e-13);
        let s = if l % 2 == 0 { 1.0 } else { -1.0 };
        assert!((legendre_p(l, -1.0) - s).abs() < 1e-13);
    }
    let mut all = vec![0.0; 51];
    legendre_p_all(50, 0.37, &mut all);
    for (l, &p) in all.iter().enumerate() {
        assert_eq!(p, legendre_p(l, 0.37));
    }
}

#[test]
fn gauss_legendre_rules() {
    for n in [1usize, 2, 3, 5, 17, 64, 101, 500, 1129] {
        let (x, w) = gauss_legendre(n);
        assert_eq!(x.len(), n);
        let sw: f64 = w.iter().sum();
        assert!((sw - 2.0).abs() < 1e-13, "n = {n}: weights sum {sw}");
        assert!(x.windows(2).all(|p| p[0] < p[1]), "nodes ascending");
        // Exact for x^{2j}, 2j <= 2n - 1.
        for j in [0usize, 1, n / 2, n - 1].into_iter().filter(|&j| j < n) {
            let got: f64 = x
                .iter()
                .zip(&w)
                .map(|(&xi, &wi)| wi * xi.powi(2 * j as i32))
                .sum();
            let want = 2.0 / (2 * j + 1) as f64;
            assert!(
                (got - want).abs() <= 1e-13 * want.max(1e-3),
                "n = {n}, j = {j}: {got} vs {want}"
            );
        }
        // Exact for P_l, l = 1 .. 2n - 1 (integral 0).
        for l in [1usize, n, 2 * n - 1] {
            let got: f64 = x
                .iter()
                .zip(&w)
                .map(|(&xi, &wi)| wi * legendre_p(l, xi))
                .sum();
            assert!(got.abs() < 1e-13, "n = {n}, l = {l}: {got}");
        }
    }
}
