//! X-ray projections from the Fourier path against exact answers: voxel sums for
//! axis-aligned views and the closed-form projection of Gaussian mixtures for oblique ones.

use fvr_core::Volume;
use fvr_geometry::{ImageGrid, ViewBasis};
use fvr_phantom::GaussianMixture;
use fvr_render::Projector;
use fvr_spectrum::{
    forward_bands, forward_volume, Band, Deapodization, HalfSpectrum, KernelChoice, SpectrumError,
};
use fvr_testkit::rel_l2;

/// The exact line integral along axis `axis` (±1) of the voxel samples, as an image in the
/// orientation of the contract for the view along that axis.
fn axis_sums(vol: &Volume, basis: &ViewBasis, grid: &ImageGrid) -> Vec<f64> {
    let dims = vol.dims();
    let sp = vol.spacing();
    let f = basis.forward;
    let ax = (0..3).find(|&d| f[d].abs() > 0.5).unwrap();
    let mut out = vec![0.0; grid.width * grid.height];
    for row in 0..grid.height {
        for col in 0..grid.width {
            let x = grid.world_of_pixel(basis, col, row);
            // Voxel indices of the two other axes at this pixel.
            let mut idx = [0usize; 3];
            let mut ok = true;
            for d in 0..3 {
                if d == ax {
                    continue;
                }
                let fi = x[d] / sp[d] + (dims[d] as f64 - 1.0) / 2.0;
                let r = fi.round();
                if (fi - r).abs() > 1e-6 || r < 0.0 || r >= dims[d] as f64 {
                    ok = false;
                }
                idx[d] = r.max(0.0) as usize;
            }
            if !ok {
                continue;
            }
            let mut s = 0.0;
            for t in 0..dims[ax] {
                idx[ax] = t;
                s += vol.get(idx[0], idx[1], idx[2]) as f64;
            }
            out[col + grid.width * row] = s * sp[ax];
        }
    }
    out
}

/// The axis-aligned view `dir` of `vol` from `spec` against the exact voxel sums: (relative
/// L2 error, maximum error over the peak). Pixel centres sit on voxel centres (image sizes
/// with the parity of the axes they run along), with `margin` pixels more across and 2 more
/// up than across.
fn axis_view_error(spec: &HalfSpectrum, vol: &Volume, dir: [f64; 3], margin: usize) -> (f64, f64) {
    let dims = vol.dims();
    let basis = ViewBasis::new(dir, None).unwrap();
    let along = |v: [f64; 3]| (0..3).find(|&d| v[d].abs() > 0.5).unwrap();
    let grid = ImageGrid::new(
        dims[along(basis.right)] + margin,
        dims[along(basis.up)] + margin + 2,
        1.0,
    )
    .unwrap();
    let img = Projector::new()
        .render(spec, &[1.0], &basis, &grid)
        .unwrap();
    let want = axis_sums(vol, &basis, &grid);
    let max_abs = img
        .data
        .iter()
        .zip(&want)
        .map(|(a, b)| (*a as f64 - b).abs())
        .fold(0.0, f64::max);
    let peak = want.iter().cloned().fold(0.0, f64::max);
    (rel_l2(&img.data, &want), max_abs / peak)
}

#[test]
fn axis_aligned_views_equal_voxel_sums() {
    let dims = [31, 40, 27];
    let sp = [1.0, 1.0, 1.0];
    let vol = GaussianMixture::seeded(dims, sp, 11)
        .sample(dims, sp)
        .unwrap();
    // A speckle on top of the blobs, so the test also sees high frequencies.
    let mut vol = vol;
    for (n, v) in vol.data_mut().iter_mut().enumerate() {
        *v += ((n * 7919) % 13) as f32 * 0.01;
    }
    for (interp, pad) in [
        (fvr_spectrum::DEFAULT_KERNEL, 2.0),
        (KernelChoice::ExpSemicircle { width: 8 }, 2.0),
    ] {
        let spec = forward_volume(&vol, pad, interp).unwrap();
        for dir in [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ] {
            let (err, max) = axis_view_error(&spec, &vol, dir, 6);
            println!("{interp} pad {pad} dir {dir:?}: rel L2 {err:.2e}, max {max:.2e}");
            assert!(err < 1e-5 && max < 1e-5, "{interp} {dir:?}: {err} {max}");
        }
    }
}

#[test]
fn oblique_gaussians_match_the_closed_form() {
    let dims = [44, 52, 38];
    let sp = [1.0, 0.9, 1.2];
    let mix = GaussianMixture::seeded(dims, sp, 5);
    let vol = mix.sample(dims, sp).unwrap();
    let projector = Projector::new();
    for (interp, pad, bar) in [
        (KernelChoice::ExpSemicircle { width: 6 }, 2.0, 2e-5),
        (KernelChoice::ExpSemicircle { width: 8 }, 2.0, 2e-6),
        (KernelChoice::ExpSemicircle { width: 6 }, 1.25, 2e-4),
        (KernelChoice::Linear, 2.0, 5e-2),
        // The bars of the slicer issue: Kaiser–Bessel (default width) ≤ 1e-5 at pad 2 and
        // ≤ 1e-4 at pad 1.25; linear with its sinc² correction ≤ 1 % at pad 3.
        ("kaiser-bessel".parse().unwrap(), 2.0, 1e-5),
        ("kaiser-bessel".parse().unwrap(), 1.25, 1e-4),
        (KernelChoice::Linear, 3.0, 1e-2),
        (KernelChoice::Cubic, 2.0, 2e-4),
        (KernelChoice::ExpSemicircle { width: 7 }, 1.5, 1e-4),
        (KernelChoice::ExpSemicircle { width: 7 }, 1.0, 1e-4),
    ] {
        let spec = forward_volume(&vol, pad, interp).unwrap();
        for dir in [[1.0, 2.0, 3.0], [-0.4, 0.3, -0.8], [0.7, -0.7, 0.1]] {
            let basis = ViewBasis::new(dir, None).unwrap();
            let grid = ImageGrid::default_for(vol.extent(), sp, None).unwrap();
            let img = projector.render(&spec, &[1.0], &basis, &grid).unwrap();
            let want = mix.project(&basis, &grid);
            let err = rel_l2(&img.data, &want);
            println!("{interp} pad {pad} dir {dir:?}: rel L2 {err:.2e}");
            assert!(err < bar, "{interp} pad {pad} {dir:?}: {err}");
        }
    }
}

/// The spectrum of `vol` deapodized by `rule`.
fn spectrum_with(
    vol: &Volume,
    pad: f64,
    interp: KernelChoice,
    rule: Deapodization,
) -> HalfSpectrum {
    let [nx, ny, _] = vol.dims();
    forward_bands(
        vol.dims(),
        vol.spacing(),
        pad,
        interp.kernel(pad),
        rule,
        &[Band::Density],
        |k, out| {
            out.copy_from_slice(&vol.data()[k * nx * ny..(k + 1) * nx * ny]);
            Ok::<(), SpectrumError>(())
        },
    )
    .unwrap()
}

#[test]
fn image_sum_equals_the_volume_integral() {
    let dims = [33, 28, 30];
    let sp = [1.0, 1.1, 0.8];
    let vol = GaussianMixture::seeded(dims, sp, 2)
        .sample(dims, sp)
        .unwrap();
    let projector = Projector::new();
    let sum_error = |spec: &HalfSpectrum, dir: [f64; 3]| {
        let basis = ViewBasis::new(dir, None).unwrap();
        let grid = ImageGrid::default_for(vol.extent(), sp, None).unwrap();
        let img = projector.render(spec, &[1.0], &basis, &grid).unwrap();
        let sum: f64 = img.data.iter().map(|&v| v as f64).sum::<f64>() * grid.pixel * grid.pixel;
        (sum - vol.integral()).abs() / vol.integral()
    };
    // The spectrum's sample at the origin, the image's integral over its whole period, is on
    // a grid point: with the discrete deapodization it is exact for every kernel. What the
    // image misses is what narrow kernels alias beyond its crop. Divided by ψ̂ instead, the
    // integral carries the kernel's aliasing in full (13 % for linear on a CT head).
    for (interp, pad, bar) in [
        (fvr_spectrum::DEFAULT_KERNEL, 2.0, 1e-5),
        (KernelChoice::ExpSemicircle { width: 4 }, 1.5, 1e-3),
        (KernelChoice::ExpSemicircle { width: 3 }, 1.5, 2e-3),
        (KernelChoice::Cubic, 1.5, 2e-3),
        (KernelChoice::Linear, 1.5, 1e-2),
    ] {
        let discrete = spectrum_with(&vol, pad, interp, Deapodization::Discrete);
        let continuous = spectrum_with(&vol, pad, interp, Deapodization::Continuous);
        for dir in [[0.3, 0.2, 1.0], [0.0, 0.0, 1.0], [-1.0, 1.0, 1.0]] {
            let (d, c) = (sum_error(&discrete, dir), sum_error(&continuous, dir));
            println!("{interp} pad {pad} dir {dir:?}: sum rel err {d:.2e} (continuous {c:.2e})");
            assert!(d < bar, "{interp} pad {pad} {dir:?}: {d}");
            // (The most oblique view's crop misses more of what the kernel spreads.)
            if bar > 1e-5 && dir[0] >= 0.0 {
                assert!(
                    d < c / 4.0,
                    "{interp} pad {pad} {dir:?}: {d} vs continuous {c}"
                );
            }
        }
    }
}

/// An image much wider than the volume's shadow is rendered with an image period that holds
/// just the shadow: the pixels beyond it are exactly zero, and the whole image still matches
/// the closed form.
#[test]
fn a_crop_wider_than_the_shadow_is_zero_outside_it() {
    // The phantom of `oblique_gaussians_match_the_closed_form`, whose blobs fit its volume.
    let dims = [44, 52, 38];
    let sp = [1.0, 0.9, 1.2];
    let mix = GaussianMixture::seeded(dims, sp, 5);
    let vol = mix.sample(dims, sp).unwrap();
    let spec = forward_volume(&vol, 2.0, fvr_spectrum::DEFAULT_KERNEL).unwrap();
    let projector = Projector::new();
    let grid = ImageGrid::new(201, 190, 1.0).unwrap();
    for dir in [[1.0, 2.0, 3.0], [0.0, 0.0, -1.0]] {
        let basis = ViewBasis::new(dir, None).unwrap();
        let (mx, my) = fvr_render::image_fft_sizes(&spec, &basis, &grid);
        assert!(mx < grid.width && my < grid.height, "{mx}x{my}");
        let img = projector.render(&spec, &[1.0], &basis, &grid).unwrap();
        let want = mix.project(&basis, &grid);
        let err = rel_l2(&img.data, &want);
        println!("dir {dir:?}: period {mx}x{my}, rel L2 {err:.2e}");
        assert!(err < 1e-5, "{dir:?}: {err}");
        // Half-widths of the shadow along right and up, in pixels.
        let half = |axis: [f64; 3]| -> f64 {
            (0..3)
                .map(|d| axis[d].abs() * (dims[d] + 1) as f64 * sp[d])
                .sum::<f64>()
                / 2.0
        };
        let (hr, hu) = (half(basis.right), half(basis.up));
        let (cx, cy) = ((grid.width - 1) / 2, (grid.height - 1) / 2);
        // Pixel offsets from the centre pixel along right and up (rows count from the top).
        let in_period =
            |o: isize, m: usize| (-(m as isize / 2)..m as isize - m as isize / 2).contains(&o);
        let mut outside = 0;
        for row in 0..grid.height {
            for col in 0..grid.width {
                let dr = col as isize - cx as isize;
                let du = (grid.height - 1 - row) as isize - cy as isize;
                if !in_period(dr, mx) || !in_period(du, my) {
                    outside += 1;
                    assert_eq!(img.data[col + grid.width * row], 0.0, "{col},{row}");
                }
                // The shadow (and a pixel more) lies inside one period.
                if (dr.abs() as f64) <= hr + 1.0 && (du.abs() as f64) <= hu + 1.0 {
                    assert!(in_period(dr, mx) && in_period(du, my), "{dr},{du}");
                }
            }
        }
        assert!(outside > 0);
    }
}

/// The whole X-ray path (forward FFT, slicer, inverse FFT) at the extremes: axes of 1, 2, odd
/// and prime length, a single-voxel impulse at a corner and inside, a constant volume, pad 2
/// and a non-integer pad. Axis-aligned views against exact voxel sums, with the default
/// kernel; and scaling the volume by 1e-30 or 1e30 scales the image by exactly that much to
/// f32 rounding (no underflow, overflow or absolute threshold anywhere).
#[test]
fn extremes_match_voxel_sums() {
    // The bars of the kernel table's es:7 at these pads (an impulse has a white spectrum and a
    // corner impulse sits where the deapodization is largest: the worst case).
    let bar = |pad: f64| if pad >= 2.0 { 1e-5 } else { 1e-4 };
    let mut worst = [0.0f64; 2];
    for dims in [[1, 1, 1], [2, 2, 2], [1, 5, 3], [13, 7, 2], [17, 1, 11]] {
        let last = dims.map(|n| n - 1);
        let centre = dims.map(|n| n / 2);
        let impulse = |at: [usize; 3]| {
            Volume::from_fn(
                dims,
                [1.0; 3],
                move |i, j, k| {
                    if [i, j, k] == at {
                        1.0
                    } else {
                        0.0
                    }
                },
            )
            .unwrap()
        };
        let cases = [
            (
                "constant",
                Volume::from_fn(dims, [1.0; 3], |_, _, _| 1.0).unwrap(),
            ),
            ("impulse at the origin corner", impulse([0, 0, 0])),
            ("impulse at the far corner", impulse(last)),
            ("impulse inside", impulse(centre)),
        ];
        for (what, vol) in &cases {
            for pad in [2.0, 1.5] {
                let spec = forward_volume(vol, pad, fvr_spectrum::DEFAULT_KERNEL).unwrap();
                for dir in [
                    [1.0, 0.0, 0.0],
                    [0.0, -1.0, 0.0],
                    [0.0, 0.0, 1.0],
                    [0.0, 0.0, -1.0],
                ] {
                    let (_, max_err) = axis_view_error(&spec, vol, dir, 4);
                    let w = &mut worst[(pad < 2.0) as usize];
                    *w = w.max(max_err);
                    assert!(
                        max_err < bar(pad),
                        "{dims:?} {what} pad {pad} dir {dir:?}: max error {max_err:.2e} of the peak"
                    );
                }
            }
        }
    }
    println!(
        "worst max error / peak over the extremes: {:.2e} at pad 2, {:.2e} at pad 1.5",
        worst[0], worst[1]
    );

    // Scale: the same volume at 1e-30 and 1e30 gives the same image times the scale.
    let projector = Projector::new();
    let dims = [13, 7, 2];
    let base = Volume::from_fn(dims, [1.0; 3], |i, j, k| ((i + 2 * j + 3 * k) % 5) as f32).unwrap();
    let basis = ViewBasis::new([0.3, -0.5, 0.8], None).unwrap();
    let grid = ImageGrid::default_for(base.extent(), base.spacing(), None).unwrap();
    let render = |scale: f32| {
        let mut v = base.clone();
        v.data_mut().iter_mut().for_each(|x| *x *= scale);
        let spec = forward_volume(&v, 2.0, fvr_spectrum::DEFAULT_KERNEL).unwrap();
        projector.render(&spec, &[1.0], &basis, &grid).unwrap().data
    };
    let one = render(1.0);
    let peak = one.iter().cloned().fold(0.0f32, f32::max) as f64;
    for scale in [1e-30f32, 1e30] {
        let img = render(scale);
        assert!(img.iter().all(|v| v.is_finite()), "scale {scale}");
        let max_dev = img
            .iter()
            .zip(&one)
            .map(|(a, b)| (*a as f64 / scale as f64 - *b as f64).abs())
            .fold(0.0, f64::max);
        assert!(
            max_dev < 1e-5 * peak,
            "scale {scale}: image / scale differs from the unscaled image by {max_dev:.2e} (peak {peak})"
        );
    }
}
