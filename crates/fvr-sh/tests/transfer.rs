//! Transfer coefficients against the exact-rational vectors, the paper's / ERRATA's
//! numbers, band selection and the per-view weights.

mod common;

use common::{records, Rng};
use fvr_sh::*;
use std::collections::BTreeMap;
use std::f64::consts::PI;

struct Exact {
    /// k -> (l -> f_l0)
    contour: BTreeMap<u32, BTreeMap<usize, f64>>,
    energy: BTreeMap<u32, f64>,
    cosine: BTreeMap<usize, f64>,
}

fn exact() -> Exact {
    let mut e = Exact {
        contour: BTreeMap::new(),
        energy: BTreeMap::new(),
        cosine: BTreeMap::new(),
    };
    for r in records("transfer_vectors.txt") {
        match r[0].as_str() {
            "C" => {
                e.contour
                    .entry(r[1].parse().unwrap())
                    .or_default()
                    .insert(r[2].parse().unwrap(), r[3].parse().unwrap());
            }
            "F" => {
                e.energy
                    .insert(r[1].parse().unwrap(), r[2].parse().unwrap());
            }
            "H" => {
                e.cosine
                    .insert(r[1].parse().unwrap(), r[2].parse().unwrap());
            }
            other => panic!("unknown record {other}"),
        }
    }
    e
}

fn rel(got: f64, want: f64) -> f64 {
    if want == 0.0 {
        got.abs()
    } else {
        ((got - want) / want).abs()
    }
}

#[test]
fn contour_coeffs_match_exact_vectors() {
    let ex = exact();
    for k in [0u32, 1, 8, 32, 64, 128, 500, 1000] {
        assert!(ex.contour.contains_key(&k), "vectors must include k = {k}");
    }
    let mut worst = 0.0f64;
    let mut n = 0;
    for (&k, ls) in &ex.contour {
        let c = Transfer::Contour { k }.coeffs(256);
        let mut worst_k = 0.0f64;
        for (&l, &want) in ls {
            if want == 0.0 {
                assert_eq!(c[l], 0.0, "k = {k}, l = {l} must be exactly zero");
                assert!(l % 2 == 1 || l > 2 * k as usize);
                continue;
            }
            let e = rel(c[l], want);
            worst_k = worst_k.max(e);
            n += 1;
            assert!(
                e <= 1e-12,
                "k = {k}, l = {l}: {} vs {want} (rel {e:e})",
                c[l]
            );
        }
        // Every odd band and every band above 2k vanishes exactly.
        for (l, &v) in c.iter().enumerate() {
            if l % 2 == 1 || l > 2 * k as usize {
                assert_eq!(v, 0.0, "k = {k}, l = {l}");
            } else {
                assert_ne!(v, 0.0, "k = {k}, l = {l}");
            }
        }
        eprintln!("contour k = {k:4}: max rel error {worst_k:.2e}");
        worst = worst.max(worst_k);
    }
    eprintln!("contour coefficients: {n} non-zero values, max rel error {worst:.3e}");
}

#[test]
fn single_coeff_and_series_agree() {
    for k in [3u32, 64, 1000] {
        let t = Transfer::Contour { k };
        let all = t.coeffs(100);
        let s = TransferSeries::new(t, 40);
        for l in [0usize, 2, 17, 40, 64, 100] {
            assert_eq!(t.coeff(l), all[l]);
            assert_eq!(
                s.coeff(l),
                all[l],
                "stored and computed-on-demand must agree"
            );
        }
        assert_eq!(s.coeffs(), &all[..=40]);
        assert_eq!(s.lmax(), 40);
    }
}

#[test]
fn contour_energy_closed_form_and_parseval() {
    let ex = exact();
    for (&k, &want) in &ex.energy {
        let t = Transfer::Contour { k };
        let f = t.energy();
        assert!(rel(f, want) <= 1e-13, "k = {k}: energy {f} vs {want}");
        // Parseval: the finite expansion (l <= 2k) carries all the energy.
        let s = TransferSeries::new(t, 2 * k as usize);
        assert!(
            rel(s.captured(2 * k as usize), want) <= 1e-12,
            "k = {k}: Parseval"
        );
        assert!((s.captured_fraction(2 * k as usize) - 1.0).abs() <= 1e-12);
    }
}

/// Gauss–Legendre projection (exact for the polynomial degree 2k + l) as an independent
/// cross-check of the recurrence; also measures where quadrature alone would lose digits.
#[test]
fn quadrature_cross_check() {
    let ex = exact();
    for k in [0u32, 1, 8, 32, 64, 128, 500, 1000] {
        let lmax = 256usize;
        let nodes = (2 * k as usize + lmax + 1).div_ceil(2) + 1;
        let q = project_zonal(|x| Transfer::Contour { k }.eval(x), lmax, nodes);
        let (mut worst, mut worst_abs) = (0.0f64, 0.0f64);
        for (&l, &want) in &ex.contour[&k] {
            if want != 0.0 {
                worst = worst.max(rel(q[l], want));
            }
            worst_abs = worst_abs.max((q[l] - want).abs());
        }
        eprintln!("GL quadrature ({nodes} nodes), k = {k:4}: max rel error {worst:.2e}, max abs error {worst_abs:.2e}");
        assert!(worst_abs <= 1e-13, "k = {k}");
    }
}

/// The appendix's binomial sum, evaluated in f64 (what the paper prescribes). Only here to
/// prove that the vectors discriminate: it must fail where the library must not.
fn binomial_sum_f64(k: u32, l: usize) -> f64 {
    if l % 2 == 1 || l > 2 * k as usize {
        return 0.0;
    }
    let mut sum = 0.0;
    let mut binom = 1.0f64; // C(k, n)
    for n in 0..=k as usize {
        if n > 0 {
            binom *= (k as usize - n + 1) as f64 / n as f64;
        }
        let m = 2 * n;
        if m >= l {
            // Corrected formula (12): 2 (m−l+2)(m−l+4)···m / ((m+1)(m+3)···(m+l+1)).
            let mut v = 2.0 / (m + 1) as f64;
            for j in 0..l / 2 {
                v *= (m - l + 2 + 2 * j) as f64 / (m + 3 + 2 * j) as f64;
            }
            let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
            sum += sign * binom * v;
        }
    }
    (PI * (2 * l + 1) as f64).sqrt() * sum
}

#[test]
fn binomial_sum_fails_where_the_vectors_discriminate() {
    let ex = exact();
    let worst_rel = |k: u32| -> f64 {
        ex.contour[&k]
            .iter()
            .filter(|(_, &v)| v != 0.0)
            .map(|(&l, &v)| rel(binomial_sum_f64(k, l), v))
            .fold(0.0, f64::max)
    };
    let (e8, e32, e64, e128) = (worst_rel(8), worst_rel(32), worst_rel(64), worst_rel(128));
    eprintln!("binomial sum in f64: max rel error k=8 {e8:.1e}, k=32 {e32:.1e}, k=64 {e64:.1e}, k=128 {e128:.1e}");
    assert!(
        e8 < 1e-12,
        "the helper itself must be right where cancellation is mild"
    );
    assert!(e64 > 1e-3, "k = 64 must already be visibly wrong");
    assert!(e128 > 1.0, "k = 128: every digit wrong");
    // ...while the library is right at both.
    for k in [64u32, 128] {
        let c = Transfer::Contour { k }.coeffs(256);
        for (&l, &v) in &ex.contour[&k] {
            assert!(rel(c[l], v) <= 1e-12, "k = {k}, l = {l}");
        }
    }
}

#[test]
fn paper_numbers_k8() {
    let s = TransferSeries::new(Transfer::Contour { k: 8 }, 16);
    let f = s.energy();
    assert!((f - 2.720966694).abs() < 1e-9, "F = {f}");
    let want = [
        (0, 1.0618358752497),
        (2, -0.9997209254764),
        (4, 0.6706331843682),
        (6, -0.3504351207634),
        (8, 0.1402582622200),
    ];
    for (l, v) in want {
        assert!(
            (s.coeff(l) - v).abs() < 6e-14,
            "f_{l}0 = {} vs {v}",
            s.coeff(l)
        );
    }
    let r = s.captured(4);
    assert!((r - 2.576686223).abs() < 1e-9, "captured {r}");
    assert!((f - r - 0.1443).abs() < 1e-4, "residual {}", f - r);
    assert!((100.0 * s.captured_fraction(4) - 94.70).abs() < 0.005);
    assert!((s.captured_norm_fraction(4) - (r / f).sqrt()).abs() < 1e-15);
}

#[test]
fn errata_captured_energy_table() {
    let ls = [2usize, 4, 6, 8, 12, 16, 24];
    let table: [(u32, [f64; 7]); 5] = [
        (4, [91.57, 99.43, 99.99, 100.0, 100.0, 100.0, 100.0]),
        (8, [78.17, 94.70, 99.21, 99.93, 100.0, 100.0, 100.0]),
        (16, [61.91, 82.97, 93.86, 98.24, 99.93, 100.0, 100.0]),
        (32, [46.61, 66.91, 81.45, 90.65, 98.30, 99.81, 100.0]),
        (64, [34.06, 50.91, 65.16, 76.48, 90.83, 97.12, 99.86]),
    ];
    for (k, row) in table {
        let s = TransferSeries::new(Transfer::Contour { k }, 24);
        for (&l, &pct) in ls.iter().zip(&row) {
            let got = 100.0 * s.captured_fraction(l);
            // The table prints 2 decimals (and "100" for values that round to 100.00).
            assert!(
                (got - pct).abs() <= 0.005 + 1e-12,
                "k = {k}, L = {l}: {got:.4} vs {pct}"
            );
        }
    }
}

/// ‖f_L‖ / ‖f‖ = sqrt(Σ_{l≤L} f_l0² / F) for L = 0..=2k, from the exact-rational vectors.
fn exact_norm_fractions(ex: &Exact, k: u32) -> Vec<f64> {
    let f = ex.energy[&k];
    let mut acc = 0.0;
    (0..=2 * k as usize)
        .map(|l| {
            let c = ex.contour[&k][&l];
            acc += c * c;
            (acc / f).sqrt()
        })
        .collect()
}

#[test]
fn captured_norm_fraction_is_the_norm_ratio() {
    let ex = exact();
    // The vectors hold every band for k <= 16.
    for k in [1u32, 2, 4, 8, 16] {
        let want = exact_norm_fractions(&ex, k);
        let s = TransferSeries::new(Transfer::Contour { k }, 2 * k as usize);
        for (l, &w) in want.iter().enumerate() {
            let got = s.captured_norm_fraction(l);
            assert!(rel(got, w) <= 1e-13, "k = {k}, L = {l}: {got} vs {w}");
            // Where the series is not yet exact, the norm fraction exceeds the energy one.
            let e = s.captured_fraction(l);
            if 1.0 - e > 1e-12 {
                assert!(got > e, "k = {k}, L = {l}: {got} vs {e}");
            }
        }
    }
    // The numbers the CLI prints at the paper's k = 8: L = 4 97.31 % of the norm (94.70 % of
    // the energy), L = 6 99.60 % (99.21 %).
    let s = TransferSeries::new(Transfer::Contour { k: 8 }, 16);
    let pct = |x: f64| format!("{:.2}", 100.0 * x);
    assert_eq!(pct(s.captured_norm_fraction(4)), "97.31");
    assert_eq!(pct(s.captured_fraction(4)), "94.70");
    assert_eq!(pct(s.captured_norm_fraction(6)), "99.60");
    assert_eq!(pct(s.captured_fraction(6)), "99.21");
}

#[test]
fn tolerance_band_limits() {
    let ex = exact();
    let k8 = Transfer::Contour { k: 8 };
    let lt = |tol: f64| lmax_for_tolerance(k8, tol).unwrap();
    // Shortfalls 1 − ‖f_L‖/‖f‖ at k = 8: L = 0 0.356, L = 2 0.116, L = 4 0.0269,
    // L = 6 0.0040, L = 8 0.00033 (energy fractions 41.4, 78.2, 94.7, 99.2, 99.9 %).
    let gap: Vec<f64> = exact_norm_fractions(&ex, 8)
        .iter()
        .map(|n| 1.0 - n)
        .collect();
    // The examples of issue 3.
    assert_eq!(lt(0.05), 4);
    assert_eq!(lt(0.01), 6);
    // An energy rule would need L = 6 for 0.05 (94.70 % < 95 %): the rule is on the norm.
    assert!(TransferSeries::new(k8, 4).captured_fraction(4) < 1.0 - 0.05);
    // L = 4 captures 97.31 % of the norm, short of 98 %.
    assert_eq!(lt(0.02), 6);
    // The CLI's default contour tolerance keeps the paper's L = 4.
    assert_eq!(lt(0.1), 4);
    assert_eq!(lt(0.06), 4);
    // Both sides of every shortfall that is well above rounding.
    for l in (0..16).step_by(2).filter(|&l| gap[l] > 1e-6) {
        let g = gap[l];
        assert_eq!(
            lt(g * (1.0 + 1e-9)),
            l,
            "just above the shortfall of L = {l}"
        );
        assert_eq!(
            lt(g * (1.0 - 1e-9)),
            l + 2,
            "just below the shortfall of L = {l}"
        );
    }
    assert!(gap[4] > 0.0268 && gap[4] < 0.027);
    assert_eq!(lt(0.027), 4);
    assert_eq!(lt(0.0268), 6);
    assert_eq!(lt(0.12), 2);
    assert_eq!(lt(0.11), 4);
    assert_eq!(lt(0.001), 8);
    // Zero tolerance: the exact expansion, 2k.
    assert_eq!(lt(0.0), 16);
    // tol ≥ 1 asks for nothing; just below 1, L = 0 (64 % of the norm) suffices.
    for tol in [1.0, 1.5, 5.0, f64::MAX] {
        assert_eq!(lt(tol), 0, "tol = {tol}");
        assert_eq!(lmax_for_tolerance(Transfer::ClampedCosine, tol).unwrap(), 0);
    }
    assert_eq!(lt(0.999), 0);
    // k = 0 is the constant 1: L = 0 is exact.
    for tol in [0.0, 1e-12, 0.5] {
        assert_eq!(
            lmax_for_tolerance(Transfer::Contour { k: 0 }, tol).unwrap(),
            0
        );
    }
    assert!(matches!(
        lmax_for_tolerance(k8, -0.1),
        Err(ShError::InvalidTolerance(_))
    ));
    assert!(matches!(
        lmax_for_tolerance(k8, f64::NAN),
        Err(ShError::InvalidTolerance(_))
    ));
    for bad in [f64::INFINITY, f64::NEG_INFINITY, -1e-300] {
        assert!(matches!(
            lmax_for_tolerance(Transfer::ClampedCosine, bad),
            Err(ShError::InvalidTolerance(_))
        ));
    }
    let msg = lmax_for_tolerance(k8, -1.0).unwrap_err().to_string();
    assert!(
        msg.contains("tolerance") && !msg.contains("energy"),
        "{msg}"
    );
}

/// The rule, for many k and tolerances: the returned L captures ≥ 1 − tol of the norm and
/// the next smaller candidate (L − 2 for contours, L − 1 for the clamped cosine) does not.
#[test]
fn tolerance_rule_holds_and_is_minimal() {
    let mut rng = Rng::new(31);
    let mut tols = vec![0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 1e-3, 1e-4, 1e-6, 1e-8];
    tols.extend((0..20).map(|_| 10f64.powf(rng.range(-7.0, -0.1))));
    for k in [1u32, 2, 4, 8, 16, 32, 64, 128, 500] {
        let t = Transfer::Contour { k };
        let s = TransferSeries::new(t, 2 * k as usize);
        for &tol in &tols {
            let l = lmax_for_tolerance(t, tol).unwrap();
            assert_eq!(l % 2, 0, "contour band limits are even");
            assert!(l <= 2 * k as usize);
            assert!(
                s.captured_norm_fraction(l) >= 1.0 - tol || l == 2 * k as usize,
                "k = {k}, tol = {tol}: L = {l} misses the target"
            );
            if l >= 2 {
                assert!(
                    s.captured_norm_fraction(l - 2) < 1.0 - tol,
                    "k = {k}, tol = {tol}: L = {l} not minimal"
                );
            }
        }
    }
    let cc = Transfer::ClampedCosine;
    let s = TransferSeries::new(cc, 4096);
    for tol in [0.3, 0.1, 0.01, 1e-3, 1e-4, 1e-5] {
        let l = lmax_for_tolerance(cc, tol).unwrap();
        assert!(l <= 4096, "tol = {tol}: L = {l}");
        assert!(s.captured_norm_fraction(l) >= 1.0 - tol);
        if l >= 1 {
            assert!(s.captured_norm_fraction(l - 1) < 1.0 - tol);
        }
    }
    // Diffuse shading at L = 2 (the CLI's default) captures ~99.6 % of the norm.
    assert_eq!(lmax_for_tolerance(cc, 0.005).unwrap(), 2);
}

#[test]
fn needed_band_counts() {
    let s = TransferSeries::new(Transfer::Contour { k: 8 }, 8);
    assert_eq!(needed_bands(&s, 4).len(), 15);
    assert_eq!(needed_bands(&s, 6).len(), 28);
    assert_eq!(needed_bands(&s, 8).len(), 45);
    assert_eq!(
        needed_bands(&s, 5),
        needed_bands(&s, 4),
        "odd bands add nothing"
    );
    let b = needed_bands(&s, 4);
    assert_eq!(b[0], (0, 0));
    assert_eq!(b[1], (2, -2));
    assert_eq!(b[14], (4, 4));
    assert!(b.iter().all(|&(l, _)| l % 2 == 0));
    // A broad contour has nothing above 2k.
    let s2 = TransferSeries::new(Transfer::Contour { k: 2 }, 8);
    assert_eq!(needed_bands(&s2, 8).len(), 15);
    // Clamped cosine: l = 0, 1 and even l.
    let c = TransferSeries::new(Transfer::ClampedCosine, 8);
    let cb = needed_bands(&c, 6);
    let ls: Vec<usize> = cb
        .iter()
        .map(|b| b.0)
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    assert_eq!(ls, vec![0, 1, 2, 4, 6]);
    assert_eq!(cb.len(), 1 + 3 + 5 + 9 + 13);
}

#[test]
fn clamped_cosine_coefficients() {
    let ex = exact();
    let t = Transfer::ClampedCosine;
    let c = t.coeffs(256);
    assert!((c[0] - PI.sqrt() / 2.0).abs() < 1e-15);
    assert!((c[1] - (PI / 3.0).sqrt()).abs() < 1e-15);
    for l in (3..=256).step_by(2) {
        assert_eq!(c[l], 0.0, "odd l = {l}");
    }
    let mut worst = 0.0f64;
    for (&l, &want) in &ex.cosine {
        if want == 0.0 {
            assert_eq!(c[l], 0.0);
        } else {
            worst = worst.max(rel(c[l], want));
        }
    }
    eprintln!("clamped cosine l <= 256: max rel error {worst:.2e}");
    assert!(worst <= 1e-13);
    assert!((t.energy() - 2.0 * PI / 3.0).abs() < 1e-15);
    // Parseval converges slowly (residual ~ L^-3).
    let s = TransferSeries::new(t, 256);
    let resid = 1.0 - s.captured_fraction(256);
    assert!(resid > 0.0 && resid < 1e-6, "residual {resid}");
    // The truncated series approaches max(cos, 0) away from the kink.
    for &x in &[-0.8, -0.3, 0.4, 0.9] {
        assert!(
            (series_value(&s, 256, x) - f64::max(x, 0.0)).abs() < 1e-4,
            "x = {x}"
        );
    }
}

#[test]
fn view_weights_reproduce_the_series() {
    let mut rng = Rng::new(11);
    for (t, lmax) in [
        (Transfer::Contour { k: 8 }, 8usize),
        (Transfer::Contour { k: 8 }, 4),
        (Transfer::Contour { k: 64 }, 40),
        (Transfer::ClampedCosine, 12),
    ] {
        let s = TransferSeries::new(t, lmax);
        let bands = needed_bands(&s, lmax);
        for _ in 0..50 {
            let v = rng.unit();
            let n = rng.unit();
            // Non-unit view direction: view_weights normalises it.
            let w = view_weights(&s, &bands, [3.0 * v[0], 3.0 * v[1], 3.0 * v[2]]);
            assert_eq!(w.len(), bands.len());
            let sum: f64 = bands
                .iter()
                .zip(&w)
                .map(|(&(l, m), &c)| c * real_sh(l, m, n))
                .sum();
            let cos = v[0] * n[0] + v[1] * n[1] + v[2] * n[2];
            let want = series_value(&s, lmax, cos);
            assert!(
                (sum - want).abs() < 1e-12,
                "{t:?} L = {lmax}: {sum} vs {want}"
            );
            let g = [2.0 * n[0], 2.0 * n[1], 2.0 * n[2]];
            let tv = truncated_contour_value(&s, lmax, g, v);
            assert!((tv - 4.0 * want).abs() < 4e-12);
        }
    }
}

#[test]
fn series_converges_to_the_transfer_function() {
    // k = 4: exact from L = 8 on, so certainly at L = 24.
    let s4 = TransferSeries::new(Transfer::Contour { k: 4 }, 24);
    let s8 = TransferSeries::new(Transfer::Contour { k: 8 }, 16);
    let s32 = TransferSeries::new(Transfer::Contour { k: 32 }, 64);
    let mut prev = f64::INFINITY;
    for lmax in [2usize, 4, 6, 8, 12, 16] {
        let mut worst = 0.0f64;
        for i in 0..=200 {
            let c = -1.0 + i as f64 / 100.0;
            let th = c.acos();
            worst = worst.max((series_value(&s8, lmax, c) - th.sin().powi(16)).abs());
            if lmax == 16 {
                assert!((series_value(&s4, 24, c) - th.sin().powi(8)).abs() < 1e-10);
                assert!((series_value(&s32, 64, c) - (1.0 - c * c).powi(32)).abs() < 1e-10);
            }
        }
        assert!(worst < prev, "k = 8: error must shrink with L");
        prev = worst;
    }
    assert!(prev < 1e-12, "k = 8 at L = 16 is exact: {prev:e}");
}

#[test]
fn spatial_reference_values() {
    let mut rng = Rng::new(12);
    for k in [1u32, 4, 8] {
        let s = TransferSeries::new(Transfer::Contour { k }, 2 * k as usize);
        for _ in 0..100 {
            let n = rng.unit();
            let v = rng.unit();
            let g = [0.5 * n[0], 0.5 * n[1], 0.5 * n[2]];
            let exact = exact_contour_value(k, g, v);
            let cos = n[0] * v[0] + n[1] * v[1] + n[2] * v[2];
            assert!((exact - 0.25 * (1.0 - cos * cos).powi(k as i32)).abs() < 1e-14);
            let tv = truncated_contour_value(&s, 2 * k as usize, g, v);
            assert!((tv - exact).abs() < 1e-13, "k = {k}: {tv} vs {exact}");
        }
    }
    let s = TransferSeries::new(Transfer::Contour { k: 8 }, 8);
    assert_eq!(
        truncated_contour_value(&s, 8, [0.0; 3], [0.0, 0.0, 1.0]),
        0.0
    );
    assert_eq!(exact_contour_value(8, [0.0; 3], [0.0, 0.0, 1.0]), 0.0);
    // Gradient perpendicular to the view: full contour brightness |g|².
    assert!((exact_contour_value(8, [3.0, 0.0, 0.0], [0.0, 0.0, 1.0]) - 9.0).abs() < 1e-15);
    // Parallel: exactly zero.
    assert_eq!(
        exact_contour_value(8, [0.0, 0.0, 3.0], [0.0, 0.0, -2.0]),
        0.0
    );
    let cc = Transfer::ClampedCosine;
    assert!((exact_transfer_value(cc, [0.0, 0.0, 2.0], [0.0, 0.0, 1.0]) - 4.0).abs() < 1e-15);
    assert_eq!(
        exact_transfer_value(cc, [0.0, 0.0, 2.0], [0.0, 0.0, -1.0]),
        0.0
    );
}

#[test]
fn eval_and_metadata() {
    let t = Transfer::Contour { k: 8 };
    assert_eq!(t.max_degree(), Some(16));
    assert_eq!(Transfer::ClampedCosine.max_degree(), None);
    assert!(t.band_vanishes(3) && t.band_vanishes(18) && !t.band_vanishes(16));
    assert!(Transfer::ClampedCosine.band_vanishes(3) && !Transfer::ClampedCosine.band_vanishes(1));
    assert_eq!(t.eval(1.0), 0.0);
    assert_eq!(t.eval(0.0), 1.0);
    assert_eq!(Transfer::Contour { k: 0 }.eval(0.3), 1.0);
    assert_eq!(Transfer::ClampedCosine.eval(-0.5), 0.0);
    for l in 0..=40 {
        assert_eq!(t.band_vanishes(l), t.coeff(l) == 0.0, "l = {l}");
        assert_eq!(
            Transfer::ClampedCosine.band_vanishes(l),
            Transfer::ClampedCosine.coeff(l) == 0.0
        );
    }
}
