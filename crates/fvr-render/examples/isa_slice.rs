//! Times the slicer's hot loops in every instruction set this CPU runs, side by side in one
//! process, and checks that they agree with the portable build:
//!
//!     cargo run --release -p fvr-render --example isa_slice -- [N] [PAD] [BANDS] [WIDTH...]
//!
//! A spectrum of random values (dims N³, default 128; pad 1.5; 15 bands: contour L = 4) is
//! sampled on a 20°-elevation turntable of 16 views at 1-voxel pixels (the image `fvr bench`
//! uses), for each exponential-of-semicircle width given (default 5 8). Prints, per width and
//! instruction set, the median ms per view of the slab's plan and combine passes, the
//! sampling and the whole slice, the largest relative L2 difference from the portable
//! images, and the image FFT's size (the slice samples (Mx/2 + 1)·My of them).
//!
//! With `PIXEL=p` in the environment the pixels are p voxels wide (the image ⌈√3·N/p⌉
//! across) and the voxel model is linear, which samples beyond the Nyquist box, wrapped: then
//! N at pixel p and k·N at pixel k·p take the same samples at the same spacing in grid units,
//! over spectra of different sizes, e.g. `PIXEL=0.25 … 32 2 1 7` (a 64³ grid, 1.3 MB: within
//! the caches) against `PIXEL=2 … 256 2 1 7` (512³, 0.56 GB): what the memory costs the
//! sampler (BENCHMARKS.md, "Kernel tables kept from view to view").
use fvr_core::Band;
use fvr_geometry::{turntable, ImageGrid};
use fvr_render::{Isa, Projector};
use fvr_spectrum::{Deapodization, HalfSpectrum, Kernel, SpectrumMeta};
use fvr_testkit::{rel_l2, Rng};
use rustfft::num_complex::Complex32;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.first().map_or(128, |a| a.parse().expect("N"));
    let pad: f64 = args.get(1).map_or(1.5, |a| a.parse().expect("PAD"));
    let bands: usize = args.get(2).map_or(15, |a| a.parse().expect("BANDS"));
    let widths: Vec<usize> = if args.len() > 3 {
        args[3..]
            .iter()
            .map(|a| a.parse().expect("WIDTH"))
            .collect()
    } else {
        vec![5, 8]
    };
    let padded = fvr_spectrum::fast_size((n as f64 * pad).ceil() as usize);
    let views = turntable(16, [0.0, 0.0, 1.0], 20.0).expect("turntable");
    let pixel: Option<f64> = std::env::var("PIXEL")
        .ok()
        .map(|p| p.parse().expect("PIXEL"));
    // PIXEL: the linear model (see the module docs).
    let model = match pixel {
        Some(_) => fvr_core::VoxelModel::Linear,
        None => fvr_core::VoxelModel::BandLimited,
    };
    let pixel = pixel.unwrap_or(1.0);
    let side = (n as f64 * 3f64.sqrt() / pixel).ceil() as usize;
    let grid = ImageGrid::new(side, side, pixel).expect("grid");
    let mut rng = Rng::new(7);
    let weights: Vec<f32> = (0..bands).map(|_| rng.range_f32(-1.0, 1.0)).collect();
    for &width in &widths {
        let meta = SpectrumMeta {
            dims: [n; 3],
            spacing: [1.0; 3],
            padded: [padded; 3],
            pad,
            kernel: Kernel::exp_semicircle(width, pad),
            deapodization: Deapodization::Discrete,
            bands: (0..bands as u16)
                .map(|index| Band::Combined { index })
                .collect(),
            value_scale: fvr_core::ValueScale::ONE,
        };
        let len = meta.row_len() * bands * padded * padded;
        // On huge pages, as prepared spectra are (fvr_spectrum::alloc::zeroed_spectrum).
        let mut data = fvr_spectrum::alloc::zeroed_spectrum(len, "spectrum").expect("memory");
        for v in data.iter_mut() {
            *v = Complex32::new(rng.range_f32(-1.0, 1.0), rng.range_f32(-1.0, 1.0));
        }
        let spec = HalfSpectrum::from_parts(meta, data);
        let mut reference: Vec<Vec<f32>> = Vec::new();
        for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
            let projector = Projector::with_voxel_model(model)
                .with_isa(isa)
                .expect("available");
            // Warm-up: plans, page faults.
            let _ = projector.render(&spec, &weights, &views[0], &grid);
            let mut times: Vec<[f64; 4]> = Vec::new();
            let mut worst: f64 = 0.0;
            let mut period = [0, 0];
            for (i, basis) in views.iter().enumerate() {
                let img = projector
                    .render(&spec, &weights, basis, &grid)
                    .expect("render");
                let [plan, combine] = img.slab_seconds;
                let slice = img.slice_seconds;
                times.push([plan, combine, slice - plan - combine, slice].map(|s| s * 1e3));
                period = img.period;
                if isa == Isa::Portable {
                    reference.push(img.data);
                } else {
                    worst = worst.max(rel_l2(&img.data, &reference[i]));
                }
            }
            let median = |k: usize| {
                let mut v: Vec<f64> = times.iter().map(|t| t[k]).collect();
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            println!(
                "{n}³ pad {pad} ({padded}³) {bands} bands es:{width} {:>9}: plan {:.2} combine {:.2} sample {:.2} slice {:.2} ms/view; max rel L2 vs portable {worst:.1e}; image FFT {}×{}",
                isa.name(),
                median(0),
                median(1),
                median(2),
                median(3),
                period[0],
                period[1]
            );
        }
    }
}
