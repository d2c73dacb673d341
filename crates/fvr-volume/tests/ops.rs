//! The ingest operations: window, crop (explicit and auto), box downsampling, resizing.

use fvr_volume::ops::{auto_crop_box, crop, default_background, downsample, resize, window};
use fvr_volume::{NoProgress, Volume};

fn ramp() -> Volume {
    Volume::from_fn([6, 5, 4], [1.0, 2.0, 3.0], |i, j, k| {
        (i + 10 * j + 100 * k) as f32
    })
    .unwrap()
}

#[test]
fn window_clamps() {
    let mut v = ramp();
    window(&mut v, 5.0, 200.0).unwrap();
    assert_eq!(v.value_range(), (5.0, 200.0));
    assert_eq!(v.get(3, 2, 1), 123.0);
    assert!(window(&mut v, 3.0, 3.0).is_err());
    assert!(window(&mut v, f32::NAN, 3.0).is_err());
}

#[test]
fn crop_explicit_and_auto() {
    let v = ramp();
    let c = crop(&v, &[[1, 4], [0, 2], [2, 4]]).unwrap();
    assert_eq!(c.dims(), [3, 2, 2]);
    assert_eq!(c.spacing(), v.spacing());
    assert_eq!(c.get(0, 1, 0), v.get(1, 1, 2));
    assert!(crop(&v, &[[1, 7], [0, 2], [0, 1]]).is_err());
    assert!(crop(&v, &[[2, 2], [0, 2], [0, 1]]).is_err());
    // A blob in a background of -1000 (with faint noise below the 1 % threshold).
    let b = Volume::from_fn([20, 16, 12], [1.0; 3], |i, j, k| {
        if (5..9).contains(&i) && (3..12).contains(&j) && (7..10).contains(&k) {
            500.0
        } else {
            -1000.0 + ((i * 7 + j * 3 + k) % 5) as f32
        }
    })
    .unwrap();
    let t = default_background(&b);
    assert_eq!(t, -1000.0 + 0.01 * 1500.0);
    assert_eq!(auto_crop_box(&b, t), Some([[5, 9], [3, 12], [7, 10]]));
    assert_eq!(auto_crop_box(&b, 600.0), None);
}

#[test]
fn downsample_is_a_box_mean() {
    let v = ramp();
    let d = downsample(&v, 2, &NoProgress).unwrap();
    assert_eq!(d.dims(), [3, 3, 2]);
    assert_eq!(d.spacing(), [2.0, 4.0, 6.0]);
    // Block (0..2, 0..2, 0..2): mean of i + 10j + 100k = 0.5 + 5 + 50.
    assert_eq!(d.get(0, 0, 0), 55.5);
    // The last y block holds one row (j = 4): mean over what exists.
    assert_eq!(d.get(0, 2, 0), 0.5 + 40.0 + 50.0);
    assert_eq!(downsample(&v, 1, &NoProgress).unwrap(), v);
    assert!(downsample(&v, 0, &NoProgress).is_err());
}

#[test]
fn resize_keeps_extent_and_range_and_low_passes() {
    // A checkerboard at the sampling frequency: a proper antialiasing filter removes it.
    let v = Volume::from_fn([64, 32, 16], [0.5, 1.0, 2.0], |i, j, k| {
        if (i + j + k) % 2 == 0 {
            1.0
        } else {
            -1.0
        }
    })
    .unwrap();
    let r = resize(&v, 16, &NoProgress).unwrap();
    assert_eq!(r.dims(), [16, 8, 4]);
    assert_eq!(r.extent(), v.extent());
    let (lo, hi) = r.value_range();
    assert!(lo >= -1.0 && hi <= 1.0);
    let rms = (r.data().iter().map(|x| x * x).sum::<f32>() / r.data().len() as f32).sqrt();
    assert!(rms < 0.05, "aliasing left {rms}");
    // A smooth ramp survives (interior samples, away from the clamped borders).
    let s = Volume::from_fn([40, 20, 10], [1.0; 3], |i, _, _| i as f32).unwrap();
    let r = resize(&s, 20, &NoProgress).unwrap();
    assert_eq!(r.dims(), [20, 10, 5]);
    for i in 2..18 {
        assert!(
            (r.get(i, 3, 2) - (2 * i) as f32 - 0.5).abs() < 1e-3,
            "{i}: {}",
            r.get(i, 3, 2)
        );
    }
    // Upsizing.
    let u = resize(&s, 80, &NoProgress).unwrap();
    assert_eq!(u.dims(), [80, 40, 20]);
    assert_eq!(resize(&s, 40, &NoProgress).unwrap(), s);
}
