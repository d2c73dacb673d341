//! Write-time measurement, not run by default:
//! `cargo test -p fvr-exr --release --test write_timing -- --ignored --nocapture`

mod common;

use std::time::{Duration, Instant};

use common::{Rng, TestDir};
use fvr_exr::{read_exr, write_exr, write_png_preview, Compression, Image, PreviewOptions};

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

#[test]
#[ignore = "timing report, run with --ignored --nocapture"]
fn write_times_1024() {
    let dir = TestDir::new("timing");
    for noise in [0.0, 0.01] {
        let mut rng = Rng::new(3);
        // Render-like: smooth structure, optionally plus a little noise.
        let image = Image::from_fn(1024, 1024, |x, y| {
            let (fx, fy) = (x as f32 / 1024.0, y as f32 / 1024.0);
            ((fx * 9.0).sin() * (fy * 7.0).cos()).abs() * 3.0 + rng.range_f32(0.0, noise)
        });
        report(&dir, &image, noise);
    }
}

fn report(dir: &TestDir, image: &Image, noise: f32) {
    println!(
        "1024x1024 float32 Y, smooth + noise {noise}, median of 5 \
         (write incl. fsync + rename; read):"
    );
    for c in Compression::ALL {
        let path = dir.join(format!("t-{c}.exr"));
        let writes: Vec<Duration> = (0..5)
            .map(|_| {
                let t = Instant::now();
                write_exr(&path, image, &[], c).unwrap();
                t.elapsed()
            })
            .collect();
        let reads: Vec<Duration> = (0..5)
            .map(|_| {
                let t = Instant::now();
                read_exr(&path).unwrap();
                t.elapsed()
            })
            .collect();
        let size = std::fs::metadata(&path).unwrap().len();
        println!(
            "  {:<6} write {:>7.1} ms  read {:>7.1} ms  {:>8} bytes ({:.0} %)",
            c.name(),
            median(writes).as_secs_f64() * 1e3,
            median(reads).as_secs_f64() * 1e3,
            size,
            size as f64 / (4.0 * 1024.0 * 1024.0) * 100.0
        );
    }
    let path = dir.join("t.png");
    let t = Instant::now();
    write_png_preview(&path, image, &PreviewOptions::default()).unwrap();
    println!("  png preview {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
}
