//! The yardstick of ISSUE 13's "in-core prepare ≤ 1.5× rustfft's 3D real FFT": a plain 3D
//! real-to-complex FFT of an already padded P×P×P f32 volume with rustfft/realfft on every
//! rayon thread, written without any of fvr's transform code (no skipped zero padding, no
//! deapodization, no bricks).
//!
//!     cargo run --release -p fvr-spectrum --example rustfft_3d -- P [REPS]
//!
//! x: one real FFT per (y, z) row into a P×P×(P/2+1) complex array; y: per z plane, blocks of
//! BLOCK columns gathered into contiguous lines, transformed, scattered back; z: the same per
//! y row. The buffers are allocated and touched before timing, so the figure is the transform
//! alone (the most favourable case for the yardstick). Prints one line per repetition and the
//! median, in seconds.

use rayon::prelude::*;
use realfft::RealFftPlanner;
use rustfft::num_complex::Complex32;
use rustfft::FftPlanner;
use std::time::Instant;

/// Columns gathered per line batch of the y and z passes (16 complex = 128 bytes per row read).
const BLOCK: usize = 16;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let p: usize = args
        .first()
        .and_then(|s| s.parse().ok())
        .expect("usage: rustfft_3d P [REPS]");
    let reps: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(3);
    check_against_direct_dft(12);
    let h = p / 2 + 1;
    // A deterministic input whose centre octant holds data (the padded volume's shape).
    let mut input = vec![0f32; p * p * p];
    input
        .par_chunks_mut(p * p)
        .enumerate()
        .for_each(|(z, plane)| {
            for (i, v) in plane.iter_mut().enumerate() {
                let (x, y) = (i % p, i / p);
                if x < p / 2 && y < p / 2 && z < p / 2 {
                    *v = ((x * 7 + y * 13 + z * 29) % 101) as f32 / 101.0;
                }
            }
        });
    let mut out = vec![Complex32::new(0.0, 0.0); h * p * p];
    let mut times = Vec::new();
    for rep in 0..reps {
        let t = Instant::now();
        transform(&input, &mut out, p);
        let s = t.elapsed().as_secs_f64();
        println!(
            "rep {rep}: {s:.3} s ({p}³ real → {h}×{p}×{p} complex, {} threads)",
            rayon::current_num_threads()
        );
        times.push(s);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "median {:.3} s  DC {:.6e}",
        times[times.len() / 2],
        out[0].re
    );
}

/// The transform of a small volume against a direct DFT in f64: the yardstick is a real FFT.
fn check_against_direct_dft(p: usize) {
    let h = p / 2 + 1;
    let input: Vec<f32> = (0..p * p * p)
        .map(|i| ((i * 37 + 11) % 23) as f32 / 23.0 - 0.4)
        .collect();
    let mut out = vec![Complex32::new(0.0, 0.0); h * p * p];
    transform(&input, &mut out, p);
    let tau = 2.0 * std::f64::consts::PI / p as f64;
    let mut worst = 0f64;
    for kz in 0..p {
        for ky in 0..p {
            for kx in 0..h {
                let (mut re, mut im) = (0f64, 0f64);
                for (i, &v) in input.iter().enumerate() {
                    let (x, y, z) = (i % p, (i / p) % p, i / (p * p));
                    let a = -tau * ((kx * x + ky * y + kz * z) % p) as f64;
                    re += v as f64 * a.cos();
                    im += v as f64 * a.sin();
                }
                let got = out[(kz * p + ky) * h + kx];
                worst = worst.max((got.re as f64 - re).hypot(got.im as f64 - im));
            }
        }
    }
    assert!(
        worst < 1e-3,
        "the yardstick's FFT is off by {worst:e} from the DFT"
    );
    println!("check: {p}³ against a direct DFT, largest difference {worst:.1e}");
}

fn transform(input: &[f32], out: &mut [Complex32], p: usize) {
    let h = p / 2 + 1;
    let r2c = RealFftPlanner::<f32>::new().plan_fft_forward(p);
    let c2c = FftPlanner::<f32>::new().plan_fft_forward(p);
    // x: row (y, z) of the input → row (y, z) of the output.
    out.par_chunks_mut(h * p)
        .zip(input.par_chunks(p * p))
        .for_each_init(
            || (vec![0f32; p], r2c.make_scratch_vec()),
            |(line, scratch), (oplane, iplane)| {
                for (orow, irow) in oplane.chunks_mut(h).zip(iplane.chunks(p)) {
                    line.copy_from_slice(irow);
                    r2c.process_with_scratch(line, orow, scratch).unwrap();
                }
            },
        );
    // y: within each z plane, columns kx strided by h.
    out.par_chunks_mut(h * p).for_each_init(
        || {
            (
                vec![Complex32::new(0.0, 0.0); BLOCK * p],
                vec![Complex32::new(0.0, 0.0); c2c.get_inplace_scratch_len()],
            )
        },
        |(lines, scratch), plane| {
            for x0 in (0..h).step_by(BLOCK) {
                let bw = BLOCK.min(h - x0);
                for y in 0..p {
                    for j in 0..bw {
                        lines[j * p + y] = plane[y * h + x0 + j];
                    }
                }
                c2c.process_with_scratch(&mut lines[..bw * p], scratch);
                for y in 0..p {
                    for j in 0..bw {
                        plane[y * h + x0 + j] = lines[j * p + y];
                    }
                }
            }
        },
    );
    // z: columns strided by h·p; each worker takes whole y rows (disjoint across workers).
    let plane_len = h * p;
    let base = SharedPtr(out.as_mut_ptr());
    (0..p).into_par_iter().for_each_init(
        || {
            (
                vec![Complex32::new(0.0, 0.0); BLOCK * p],
                vec![Complex32::new(0.0, 0.0); c2c.get_inplace_scratch_len()],
            )
        },
        |(lines, scratch), y| {
            let ptr = base.get();
            for x0 in (0..h).step_by(BLOCK) {
                let bw = BLOCK.min(h - x0);
                for z in 0..p {
                    let at = z * plane_len + y * h + x0;
                    // SAFETY: row y of every plane belongs to this task alone, and
                    // at + bw ≤ h·p·p.
                    let row = unsafe { std::slice::from_raw_parts(ptr.add(at), bw) };
                    for (j, v) in row.iter().enumerate() {
                        lines[j * p + z] = *v;
                    }
                }
                c2c.process_with_scratch(&mut lines[..bw * p], scratch);
                for z in 0..p {
                    let at = z * plane_len + y * h + x0;
                    // SAFETY: as above.
                    let row = unsafe { std::slice::from_raw_parts_mut(ptr.add(at), bw) };
                    for (j, v) in row.iter_mut().enumerate() {
                        *v = lines[j * p + z];
                    }
                }
            }
        },
    );
}

/// The output's base pointer, shared by the z pass's tasks (each writes only its own y rows).
#[derive(Clone, Copy)]
struct SharedPtr(*mut Complex32);
unsafe impl Send for SharedPtr {}
unsafe impl Sync for SharedPtr {}
impl SharedPtr {
    fn get(self) -> *mut Complex32 {
        self.0
    }
}
