//! The plane pass of the in-core transform (deapodize, x FFT, y FFT of every voxel z-plane)
//! for an even number of bands, two ways in alternating rounds: one real FFT along x per band
//! (`PlaneTransform::transform`) against two bands through one complex FFT
//! (`PlaneTransform::transform_pair`, ISSUE 13 item 4). Everything else of a prepare (the z
//! pass, the bricks, the writes) is the same both ways and not timed.
//!
//!     cargo run --release -p fvr-spectrum --example paired_planes -- NX NY NZ PAD BANDS [ROUNDS]
//!
//! Planes run on every rayon thread, as in a prepare; the outputs are allocated and touched
//! before timing. Prints each round's seconds both ways, the medians, and the largest
//! difference between the two ways' planes relative to the largest value.

use rayon::prelude::*;
use rustfft::num_complex::Complex32;
use std::time::Instant;

use fvr_spectrum::{Deapodization, Kernel, PaddedLayout, PlaneTransform};

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("numbers: NX NY NZ PAD BANDS [ROUNDS]"))
        .collect();
    let (dims, pad, bands) = match args.as_slice() {
        [nx, ny, nz, pad, bands, ..] if *bands as usize % 2 == 0 => (
            [*nx as usize, *ny as usize, *nz as usize],
            *pad,
            *bands as usize,
        ),
        _ => panic!("usage: paired_planes NX NY NZ PAD BANDS [ROUNDS] (BANDS even)"),
    };
    let rounds = args.get(5).map_or(5, |r| *r as usize);
    let layout = PaddedLayout::new(dims, pad).expect("a layout");
    let plan = PlaneTransform::new(
        layout,
        Kernel::exp_semicircle(7, pad),
        Deapodization::Discrete,
    );
    let nxy = dims[0] * dims[1];
    let voxels: Vec<Vec<f32>> = (0..bands)
        .map(|b| {
            (0..nxy * dims[2])
                .map(|i| ((i * 37 + b * 11) % 101) as f32 / 101.0 - 0.5)
                .collect()
        })
        .collect();
    let mut outs = [0, 1].map(|_| {
        (0..bands)
            .map(|_| vec![Complex32::new(1.0, 0.0); plan.plane_len() * dims[2]])
            .collect::<Vec<_>>()
    });
    let run = |out: &mut Vec<Vec<Complex32>>, paired: bool| -> f64 {
        let mut per_plane: Vec<Vec<&mut [Complex32]>> = (0..dims[2]).map(|_| Vec::new()).collect();
        for band in out.iter_mut() {
            for (k, p) in band.chunks_mut(plan.plane_len()).enumerate() {
                per_plane[k].push(p);
            }
        }
        let t = Instant::now();
        per_plane
            .into_par_iter()
            .enumerate()
            .for_each(|(k, mut planes)| {
                let mut s = plan.scratch();
                let plane = |b: usize| &voxels[b][k * nxy..(k + 1) * nxy];
                for (j, pair) in planes.chunks_mut(2).enumerate() {
                    let (a, b) = (plane(2 * j), plane(2 * j + 1));
                    let [pa, pb] = pair else {
                        unreachable!("bands are even")
                    };
                    if paired {
                        plan.transform_pair(k, [a, b], [pa, pb], &mut s);
                    } else {
                        plan.transform(k, a, pa, &mut s);
                        plan.transform(k, b, pb, &mut s);
                    }
                }
            });
        t.elapsed().as_secs_f64()
    };
    let (mut single, mut paired) = (Vec::new(), Vec::new());
    for r in 0..rounds {
        let [o0, o1] = &mut outs;
        let (s, p) = if r % 2 == 0 {
            let s = run(o0, false);
            (s, run(o1, true))
        } else {
            let p = run(o1, true);
            (run(o0, false), p)
        };
        println!("round {r}: single {s:.4} s, paired {p:.4} s");
        single.push(s);
        paired.push(p);
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let peak = outs[0]
        .iter()
        .flatten()
        .map(|v| v.norm())
        .fold(0.0f32, f32::max);
    let diff = outs[0]
        .iter()
        .flatten()
        .zip(outs[1].iter().flatten())
        .map(|(a, b)| (a - b).norm())
        .fold(0.0f32, f32::max);
    println!(
        "{bands} bands of {dims:?} at pad {pad} (planes {}x{}): single {:.4} s, paired {:.4} s (medians of {rounds}); largest difference {:.2e} of the peak",
        plan.half_x(),
        layout.padded[1],
        median(&mut single),
        median(&mut paired),
        diff / peak
    );
}
