//! Gradient operators, border handling, slab decomposition and SH volumes.

mod common;

use common::Rng;
use fvr_core::Volume;
use fvr_sh::*;
use std::f64::consts::PI;

fn ops() -> Vec<GradientOperator> {
    vec![
        GradientOperator::Central,
        GradientOperator::Sobel,
        GradientOperator::Gaussian { sigma: 0.1 },
        GradientOperator::Gaussian { sigma: 0.8 },
        GradientOperator::Gaussian { sigma: 2.0 },
    ]
}

fn random_volume(dims: [usize; 3], spacing: [f64; 3], seed: u64) -> Volume {
    let mut rng = Rng::new(seed);
    Volume::from_fn(dims, spacing, |_, _, _| rng.range(-1.0, 1.0) as f32).unwrap()
}

#[test]
fn parse_and_display() {
    assert_eq!(
        "central".parse::<GradientOperator>().unwrap(),
        GradientOperator::Central
    );
    assert_eq!(
        " Sobel ".parse::<GradientOperator>().unwrap(),
        GradientOperator::Sobel
    );
    assert_eq!(
        "gaussian:1.5".parse::<GradientOperator>().unwrap(),
        GradientOperator::Gaussian { sigma: 1.5 }
    );
    assert_eq!(
        "GAUSSIAN: 0.75".parse::<GradientOperator>().unwrap(),
        GradientOperator::Gaussian { sigma: 0.75 }
    );
    for op in ops() {
        assert_eq!(op.to_string().parse::<GradientOperator>().unwrap(), op);
    }
    let cases = [
        ("gaussian", "expected gaussian:<sigma"),
        ("gaussian:", "not a number"),
        ("gaussian:abc", "not a number"),
        ("gaussian:-1", "positive"),
        ("gaussian:0", "positive"),
        ("gaussian:nan", "positive"),
        ("gaussian:inf", "positive"),
        ("gaussian:1000", "at most"),
        ("laplace", "expected central, sobel or gaussian"),
        ("", "expected central, sobel or gaussian"),
        ("central:1", "takes no parameter"),
    ];
    for (s, needle) in cases {
        let e = s.parse::<GradientOperator>().unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains(needle),
            "'{s}': message '{msg}' should mention '{needle}'"
        );
        assert!(
            msg.contains(&format!("'{s}'")),
            "'{s}': message '{msg}' should quote the input"
        );
    }
    assert_eq!(GradientOperator::Central.radius(), 1);
    assert_eq!(GradientOperator::Sobel.radius(), 1);
    assert_eq!(GradientOperator::Gaussian { sigma: 1.5 }.radius(), 5);
    assert_eq!(GradientOperator::Gaussian { sigma: 0.1 }.radius(), 1);
}

#[test]
fn linear_ramps_are_exact_everywhere() {
    // Integer-valued ramp in index space (exact in f32); world gradient = slope / spacing.
    let spacing = [0.7, 1.3, 2.1];
    let (a, b, c) = (3.0, -2.0, 5.0);
    let want = [a / spacing[0], b / spacing[1], c / spacing[2]];
    for dims in [[9, 7, 6], [2, 3, 4], [12, 5, 2]] {
        let vol = Volume::from_fn(dims, spacing, |i, j, k| {
            (a * i as f64 + b * j as f64 + c * k as f64 + 7.0) as f32
        })
        .unwrap();
        for op in ops() {
            let g = gradient_slab_f64(&vol, &op, 0..dims[2]).unwrap();
            let g32 = gradient_slab(&vol, &op, 0..dims[2]).unwrap();
            for (v, (gv, g32v)) in g.iter().zip(&g32).enumerate() {
                for d in 0..3 {
                    // An axis of length < 2 has no slope to measure (covered elsewhere).
                    assert!(
                        (gv[d] - want[d]).abs() <= 1e-12 * want[d].abs(),
                        "{op} {dims:?} voxel {v} axis {d}: {} vs {}",
                        gv[d],
                        want[d]
                    );
                    assert!((g32v[d] as f64 - want[d]).abs() <= 1e-6 * want[d].abs());
                }
            }
            for (i, j, k) in [
                (0, 0, 0),
                (dims[0] - 1, 1, dims[2] - 1),
                (1, dims[1] - 1, 0),
            ] {
                let p = gradient_at(&vol, &op, [i, j, k]).unwrap();
                for d in 0..3 {
                    assert!(
                        (p[d] - want[d]).abs() <= 1e-12 * want[d].abs(),
                        "gradient_at {op}"
                    );
                }
            }
        }
    }
}

#[test]
fn constant_volume_gives_exact_zeros() {
    for dims in [[8, 6, 5], [1, 1, 1], [1, 4, 2], [2, 2, 2], [5, 1, 3]] {
        let vol = Volume::from_fn(dims, [0.5, 1.0, 3.0], |_, _, _| 1234.5678).unwrap();
        let bands: Vec<(usize, isize)> = (0..=4usize)
            .flat_map(|l| (-(l as isize)..=l as isize).map(move |m| (l, m)))
            .collect();
        for op in ops() {
            let g = gradient_slab_f64(&vol, &op, 0..dims[2]).unwrap();
            assert!(
                g.iter().all(|v| *v == [0.0; 3]),
                "{op} {dims:?}: {:?}",
                g.iter().find(|v| **v != [0.0; 3])
            );
            for i in [0, dims[0] - 1] {
                assert_eq!(
                    gradient_at(&vol, &op, [i, 0, dims[2] - 1]).unwrap(),
                    [0.0; 3]
                );
            }
            let n = dims.iter().product::<usize>();
            let mut out = vec![1.0f32; bands.len() * n];
            sh_volume_slab(&vol, &op, &bands, 0..dims[2], &mut out).unwrap();
            assert!(
                out.iter().all(|&v| v == 0.0),
                "{op}: SH volume of a constant must be 0"
            );
        }
    }
}

#[test]
fn slabs_are_independent_of_the_split() {
    let vol = random_volume([11, 9, 13], [1.0, 0.8, 1.7], 5);
    for op in ops() {
        let full = gradient_slab_f64(&vol, &op, 0..13).unwrap();
        let mut parts = Vec::new();
        let mut z = 0;
        for len in [1usize, 3, 2, 5, 2] {
            parts.extend(gradient_slab_f64(&vol, &op, z..z + len).unwrap());
            z += len;
        }
        assert_eq!(z, 13);
        assert_eq!(full, parts, "{op}: bitwise identical across slab splits");
    }
}

#[test]
fn pointwise_and_slab_agree() {
    for (dims, seed) in [
        ([7usize, 6, 5], 1u64),
        ([3, 2, 4], 2),
        ([1, 5, 3], 3),
        ([4, 4, 1], 4),
    ] {
        let vol = random_volume(dims, [0.9, 1.1, 1.6], seed);
        for op in ops() {
            let g = gradient_slab_f64(&vol, &op, 0..dims[2]).unwrap();
            for k in 0..dims[2] {
                for j in 0..dims[1] {
                    for i in 0..dims[0] {
                        let p = gradient_at(&vol, &op, [i, j, k]).unwrap();
                        let s = g[i + dims[0] * (j + dims[1] * k)];
                        for d in 0..3 {
                            assert!(
                                (p[d] - s[d]).abs() <= 1e-12 * (1.0 + s[d].abs()),
                                "{op} {dims:?} ({i},{j},{k}) axis {d}: {} vs {}",
                                p[d],
                                s[d]
                            );
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn impulse_and_tiny_axes_stay_finite() {
    // Interior impulse: central differences give ±1/(2 s) next to it and zero elsewhere.
    let dims = [7, 7, 7];
    let vol = Volume::from_fn(dims, [2.0, 1.0, 0.5], |i, j, k| {
        if (i, j, k) == (3, 3, 3) {
            1.0
        } else {
            0.0
        }
    })
    .unwrap();
    let g = gradient_slab_f64(&vol, &GradientOperator::Central, 0..7).unwrap();
    let at = |i: usize, j: usize, k: usize| g[i + 7 * (j + 7 * k)];
    assert_eq!(at(2, 3, 3), [0.5 / 2.0, 0.0, 0.0]);
    assert_eq!(at(4, 3, 3), [-0.5 / 2.0, 0.0, 0.0]);
    assert_eq!(at(3, 2, 3), [0.0, 0.5, 0.0]);
    assert_eq!(at(3, 3, 4), [0.0, 0.0, -1.0]);
    assert_eq!(at(3, 3, 3), [0.0; 3]);
    for op in ops() {
        for &pos in &[(3usize, 3usize, 3usize), (0, 0, 0), (6, 0, 6)] {
            let vol = Volume::from_fn(
                dims,
                [1.0; 3],
                |i, j, k| if (i, j, k) == pos { 1.0 } else { 0.0 },
            )
            .unwrap();
            let g = gradient_slab_f64(&vol, &op, 0..7).unwrap();
            assert!(g.iter().flatten().all(|v| v.is_finite()));
            if pos == (3, 3, 3) && op.radius() <= 3 {
                // Antisymmetric kernels: the gradient of an interior impulse sums to zero.
                for d in 0..3 {
                    let s: f64 = g.iter().map(|v| v[d]).sum();
                    assert!(s.abs() < 1e-12, "{op}: sum {s}");
                }
            }
        }
    }
    for dims in [
        [1, 1, 1],
        [1, 1, 2],
        [2, 1, 1],
        [2, 2, 2],
        [1, 3, 2],
        [5, 1, 2],
    ] {
        let vol = random_volume(dims, [1.0, 2.0, 3.0], 9);
        let bands = [(0usize, 0isize), (1, -1), (1, 0), (1, 1), (2, 2)];
        for op in ops() {
            let g = gradient_slab_f64(&vol, &op, 0..dims[2]).unwrap();
            for v in &g {
                for d in 0..3 {
                    assert!(v[d].is_finite());
                    if dims[d] == 1 {
                        assert_eq!(
                            v[d], 0.0,
                            "{op} {dims:?}: no derivative along an axis of length 1"
                        );
                    }
                }
            }
            let mut out = vec![0.0f32; bands.len() * g.len()];
            sh_volume_slab(&vol, &op, &bands, 0..dims[2], &mut out).unwrap();
            assert!(out.iter().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn gaussian_kernel_smooths_noise() {
    // Not exactness but sanity: a wider Gaussian gives smaller gradients on white noise.
    let vol = random_volume([24, 24, 24], [1.0; 3], 21);
    let rms = |op: GradientOperator| -> f64 {
        let g = gradient_slab_f64(&vol, &op, 8..16).unwrap();
        (g.iter()
            .map(|v| v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            .sum::<f64>()
            / g.len() as f64)
            .sqrt()
    };
    let (c, s, g1, g2) = (
        rms(GradientOperator::Central),
        rms(GradientOperator::Sobel),
        rms(GradientOperator::Gaussian { sigma: 1.0 }),
        rms(GradientOperator::Gaussian { sigma: 2.0 }),
    );
    assert!(c > s && s > g1 && g1 > g2, "{c} {s} {g1} {g2}");
}

#[test]
fn sh_volume_values_and_layout() {
    let dims = [6, 5, 7];
    let vol = Volume::from_fn(dims, [1.0, 0.5, 2.0], |i, j, k| {
        let (x, y, z) = (i as f64 - 2.5, j as f64 - 2.0, k as f64 - 3.0);
        (x * x + 0.5 * y * y - 0.3 * x * z + if (i, j) == (0, 0) { 0.0 } else { z }) as f32
    })
    .unwrap();
    let op = GradientOperator::Sobel;
    let bands = [(0usize, 0isize), (1, 1), (2, -1), (4, 3)];
    let z = 2..6;
    let nxy = dims[0] * dims[1];
    let s = nxy * z.len();
    let mut out = vec![f32::NAN; bands.len() * s];
    sh_volume_slab(&vol, &op, &bands, z.clone(), &mut out).unwrap();
    let g = gradient_slab_f64(&vol, &op, z.clone()).unwrap();
    for (v, gv) in g.iter().enumerate() {
        let g2 = gv[0] * gv[0] + gv[1] * gv[1] + gv[2] * gv[2];
        let n = g2.sqrt();
        let dir = [gv[0] / n, gv[1] / n, gv[2] / n];
        for (b, &(l, m)) in bands.iter().enumerate() {
            let got = out[b * s + v] as f64;
            let want = if g2 == 0.0 {
                0.0
            } else {
                g2 * real_sh(l, m, dir)
            };
            assert!(
                (got - want).abs() <= 1e-6 * (1.0 + want.abs()),
                "band ({l},{m}) voxel {v}: {got} vs {want}"
            );
        }
        // Band (0, 0) is |∇ρ|²/sqrt(4π); band (1, 1) is sqrt(3/4π)·|∇ρ|·∂x ρ.
        assert!((out[v] as f64 - g2 / (4.0 * PI).sqrt()).abs() <= 1e-6 * (1.0 + g2));
        assert!(
            (out[s + v] as f64 - (3.0 / (4.0 * PI)).sqrt() * n * gv[0]).abs() <= 1e-6 * (1.0 + g2)
        );
    }
    // Band-major slabs concatenate to the full volume band by band.
    let n = nxy * dims[2];
    let mut full = vec![0.0f32; bands.len() * n];
    sh_volume_slab(&vol, &op, &bands, 0..dims[2], &mut full).unwrap();
    for (b, _) in bands.iter().enumerate() {
        assert_eq!(
            &full[b * n + 2 * nxy..b * n + 6 * nxy],
            &out[b * s..(b + 1) * s]
        );
    }
}

#[test]
fn sh_volume_weighted_sum_is_the_contour_value() {
    // Σ_b c_b(v) V_b(x) = |∇ρ|² Σ_l f_l0 Y_l0(θ): the per-voxel identity the renderer relies on.
    let dims = [8, 8, 8];
    let vol = Volume::from_fn(dims, [1.0; 3], |i, j, k| {
        let r2 = (i as f64 - 3.5).powi(2) + (j as f64 - 3.5).powi(2) + (k as f64 - 3.5).powi(2);
        (-r2 / 6.0).exp() as f32
    })
    .unwrap();
    let op = GradientOperator::Gaussian { sigma: 1.0 };
    let series = TransferSeries::new(Transfer::Contour { k: 8 }, 8);
    let bands = needed_bands(&series, 6);
    let view = [0.3, -0.5, 0.8];
    let w = view_weights(&series, &bands, view);
    let n = dims.iter().product::<usize>();
    let mut out = vec![0.0f32; bands.len() * n];
    sh_volume_slab(&vol, &op, &bands, 0..dims[2], &mut out).unwrap();
    let g = gradient_slab_f64(&vol, &op, 0..dims[2]).unwrap();
    for v in 0..n {
        let sum: f64 = (0..bands.len()).map(|b| w[b] * out[b * n + v] as f64).sum();
        let want = truncated_contour_value(&series, 6, g[v], view);
        let g2 = g[v][0].powi(2) + g[v][1].powi(2) + g[v][2].powi(2);
        assert!(
            (sum - want).abs() <= 1e-5 * g2 + 1e-12,
            "voxel {v}: {sum} vs {want}"
        );
    }
}

#[test]
fn errors_are_reported() {
    let vol = random_volume([4, 4, 4], [1.0; 3], 3);
    let op = GradientOperator::Central;
    assert!(matches!(
        gradient_slab(&vol, &op, 2..2),
        Err(ShError::InvalidSlab { .. })
    ));
    assert!(matches!(
        gradient_slab(&vol, &op, 3..5),
        Err(ShError::InvalidSlab { .. })
    ));
    let bad = GradientOperator::Gaussian { sigma: -1.0 };
    assert!(matches!(
        gradient_slab(&vol, &bad, 0..4),
        Err(ShError::InvalidSigma { .. })
    ));
    assert!(matches!(
        gradient_at(&vol, &bad, [0, 0, 0]),
        Err(ShError::InvalidSigma { .. })
    ));
    let mut out = vec![0.0f32; 16];
    assert!(matches!(
        sh_volume_slab(&vol, &op, &[(1, 2)], 0..1, &mut out),
        Err(ShError::InvalidBand { l: 1, m: 2 })
    ));
    assert!(matches!(
        sh_volume_slab(&vol, &op, &[(0, 0), (1, 0)], 0..1, &mut out),
        Err(ShError::OutputLength {
            got: 16,
            expected: 32
        })
    ));
    sh_volume_slab(&vol, &op, &[(1, 0)], 0..1, &mut out).unwrap();
    sh_volume_slab(&vol, &op, &[], 0..1, &mut []).unwrap();
}

/// A gradient field beyond this machine's memory is an error naming the size, returned before
/// any work (the volume's samples are zero pages never touched), not an abort.
#[test]
fn a_gradient_field_beyond_memory_is_an_error_not_an_abort() {
    let Some(phys) = fvr_core::physical_memory() else {
        eprintln!("skipping: physical memory unknown on this system");
        return;
    };
    // 48 bytes of f64 planes per voxel: n voxels need 2·phys; their f32 samples phys/6.
    let side = ((phys / 24) as f64).cbrt().ceil() as usize;
    let vol = fvr_core::Volume::new([side; 3], [1.0; 3], vec![0.0f32; side * side * side]).unwrap();
    let err = gradient_slab_f64(&vol, &GradientOperator::Central, 0..side).unwrap_err();
    match &err {
        fvr_sh::ShError::OutOfMemory(e) => assert!(e.bytes > phys, "{err}"),
        other => panic!("expected OutOfMemory, got {other:?}"),
    }
    assert!(err.to_string().contains("gradient field"), "{err}");
}
