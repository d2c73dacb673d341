//! This machine's measured limits, so a benchmark can print how far from them it runs:
//! single-precision fused multiply-add throughput and memory-copy bandwidth, both on every
//! rayon thread, each the best of a few short runs (~0.3 s in all).
//!
//! The FMA loop keeps eight independent accumulators of 16 lanes in registers (enough to
//! cover the FMA latency on two ports) and runs the widest instruction set the CPU reports at
//! run time: AVX-512F (when built by Rust ≥ 1.89, whose intrinsics it needs), AVX2 + FMA,
//! NEON on aarch64, or the portable build (whatever the baseline target
//! vectorises, which on x86-64 without `-C target-cpu` is SSE2 without FMA). The copy moves a
//! buffer far larger than the caches; its bandwidth counts the bytes read plus the bytes
//! written.

use rayon::prelude::*;
use std::hint::black_box;
use std::time::Instant;

/// The measured limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MachinePeak {
    /// Single-precision GFLOP/s (an FMA counts 2) over all threads.
    pub gflops: f64,
    /// Memory copy, GB/s of bytes read plus bytes written, over all threads.
    pub copy_gbs: f64,
    /// The instruction set the FMA loop ran: `avx512f`, `avx2+fma`, `neon` or `portable`.
    pub isa: &'static str,
    /// Threads used (rayon's pool).
    pub threads: usize,
}

const ACCUMULATORS: usize = 8;
/// Loop iterations per thread and run (~50 ms at AVX-512 rates on one core).
const ITERS: usize = 3_000_000;
/// Bytes copied per run (source and destination each): far beyond the caches.
const COPY_BYTES: usize = 256 << 20;

/// x ← a·x + b on `ACCUMULATORS` independent vectors of `lanes` floats: the value after `iters`
/// steps from `seed`, summed, and the flops done (2 per lane and step).
type FmaLoop = fn(usize, f32) -> (f32, f64);

const A: f32 = 0.999_999;
const B: f32 = 1e-7;

/// The portable loop (separate multiply and add unless the build target has FMA).
fn fma_portable(iters: usize, seed: f32) -> (f32, f64) {
    const LANES: usize = 8;
    let mut acc = [[seed; LANES]; ACCUMULATORS];
    let (a, b) = (black_box(A), black_box(B));
    for _ in 0..iters {
        for v in acc.iter_mut() {
            for x in v.iter_mut() {
                *x = *x * a + b;
            }
        }
    }
    let flops = (2 * ACCUMULATORS * LANES * iters) as f64;
    (acc.iter().flatten().sum(), flops)
}

// Built only by a compiler with the AVX-512 intrinsics (build.rs: Rust ≥ 1.89).
#[cfg(all(target_arch = "x86_64", fvr_avx512))]
#[clippy::msrv = "1.89"]
#[target_feature(enable = "avx512f")]
unsafe fn fma_avx512(iters: usize, seed: f32) -> (f32, f64) {
    use std::arch::x86_64::*;
    let a = _mm512_set1_ps(black_box(A));
    let b = _mm512_set1_ps(black_box(B));
    let mut acc = [_mm512_set1_ps(seed); ACCUMULATORS];
    for _ in 0..iters {
        for v in acc.iter_mut() {
            *v = _mm512_fmadd_ps(*v, a, b);
        }
    }
    let mut out = [0f32; 16];
    let mut sum = 0.0;
    for v in acc {
        _mm512_storeu_ps(out.as_mut_ptr(), v);
        sum += out.iter().sum::<f32>();
    }
    (sum, (2 * ACCUMULATORS * 16 * iters) as f64)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fma_avx2(iters: usize, seed: f32) -> (f32, f64) {
    use std::arch::x86_64::*;
    let a = _mm256_set1_ps(black_box(A));
    let b = _mm256_set1_ps(black_box(B));
    let mut acc = [_mm256_set1_ps(seed); ACCUMULATORS];
    for _ in 0..iters {
        for v in acc.iter_mut() {
            *v = _mm256_fmadd_ps(*v, a, b);
        }
    }
    let mut out = [0f32; 8];
    let mut sum = 0.0;
    for v in acc {
        _mm256_storeu_ps(out.as_mut_ptr(), v);
        sum += out.iter().sum::<f32>();
    }
    (sum, (2 * ACCUMULATORS * 8 * iters) as f64)
}

/// NEON's loop (aarch64's baseline): sixteen accumulators of four lanes, for the FMA
/// latency over up to four pipes.
#[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
fn fma_neon(iters: usize, seed: f32) -> (f32, f64) {
    use std::arch::aarch64::*;
    const N: usize = 2 * ACCUMULATORS;
    // SAFETY: NEON is this target's baseline (the cfg above).
    unsafe {
        let a = vdupq_n_f32(black_box(A));
        let b = vdupq_n_f32(black_box(B));
        let mut acc = [vdupq_n_f32(seed); N];
        for _ in 0..iters {
            for v in acc.iter_mut() {
                *v = vfmaq_f32(b, *v, a);
            }
        }
        let sum = acc.iter().map(|&v| vaddvq_f32(v)).sum();
        (sum, (2 * N * 4 * iters) as f64)
    }
}

/// The AVX-512 loop, when this build has it and the CPU runs it.
#[cfg(all(target_arch = "x86_64", fvr_avx512))]
#[clippy::msrv = "1.89"]
fn avx512_loop() -> Option<FmaLoop> {
    // SAFETY (of the call in the closure): the CPU reports AVX-512F, the feature the function
    // is compiled for.
    std::is_x86_feature_detected!("avx512f").then_some(|n, s| unsafe { fma_avx512(n, s) })
}

#[cfg(all(target_arch = "x86_64", not(fvr_avx512)))]
fn avx512_loop() -> Option<FmaLoop> {
    None
}

/// The widest FMA loop this CPU runs, and its name.
fn fma_loop() -> (FmaLoop, &'static str) {
    #[cfg(target_arch = "x86_64")]
    {
        if let Some(f) = avx512_loop() {
            return (f, "avx512f");
        }
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU reports AVX2 and FMA, the features the function is compiled for.
            return (|n, s| unsafe { fma_avx2(n, s) }, "avx2+fma");
        }
    }
    #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
    return (fma_neon, "neon");
    #[allow(unreachable_code)]
    (fma_portable, "portable")
}

/// Measures this machine's limits (see the module docs); `runs` ≥ 1 repetitions of each, the
/// best kept.
pub fn measure_peak(runs: usize) -> MachinePeak {
    measure_with(runs, ITERS, COPY_BYTES)
}

fn measure_with(runs: usize, iters: usize, bytes: usize) -> MachinePeak {
    let threads = rayon::current_num_threads();
    let (fma, isa) = fma_loop();
    let mut gflops: f64 = 0.0;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        let (sum, flops) = (0..threads)
            .into_par_iter()
            .map(|i| fma(iters, 1.0 + i as f32))
            .reduce(|| (0.0, 0.0), |x, y| (x.0 + y.0, x.1 + y.1));
        black_box(sum);
        gflops = gflops.max(flops / t.elapsed().as_secs_f64() / 1e9);
    }
    let src = vec![1u8; bytes];
    let mut dst = vec![0u8; bytes];
    let chunk = bytes.div_ceil(threads * 4).max(1);
    let mut copy_gbs: f64 = 0.0;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        dst.par_chunks_mut(chunk)
            .zip(src.par_chunks(chunk))
            .for_each(|(d, s)| d.copy_from_slice(s));
        black_box(&dst);
        copy_gbs = copy_gbs.max(2.0 * bytes as f64 / t.elapsed().as_secs_f64() / 1e9);
    }
    MachinePeak {
        gflops,
        copy_gbs,
        isa,
        threads,
    }
}

/// Nominal floating-point work of one view, for the rates a benchmark prints beside
/// [`MachinePeak`]: the slicer's direct sum (every sample: W³ taps of `bands` complex values,
/// a real weight each, 4 flops per tap and band, plus the band dot product) and the image's
/// inverse real FFT (2.5·N·log2 N for N = mx·my).
pub fn view_flops(samples: usize, width: usize, bands: usize, mx: usize, my: usize) -> (f64, f64) {
    let taps = (width * width * width) as f64;
    let slice = samples as f64 * (taps * 4.0 * bands as f64 + 4.0 * bands as f64);
    let n = (mx * my) as f64;
    let ifft = 2.5 * n * n.log2().max(1.0);
    (slice, ifft)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fma_loops_compute_the_recurrence() {
        // Every instruction-set path computes x ← a·x + b on all its lanes and counts 2 flops
        // per lane and step.
        let x = (0..1000).fold(1.0f64, |x, _| x * A as f64 + B as f64);
        let (fma, _) = fma_loop();
        for (sum, flops) in [fma_portable(1000, 1.0), fma(1000, 1.0)] {
            let lanes = flops / 2000.0;
            assert_eq!(lanes, (lanes as usize) as f64);
            assert!(lanes >= (ACCUMULATORS * 8) as f64, "{lanes}");
            let want = lanes * x;
            assert!(((sum as f64) - want).abs() < 1e-4 * want, "{sum} {want}");
        }
    }

    #[test]
    fn the_peak_is_finite_and_positive() {
        let p = measure_with(2, 10_000, 1 << 20);
        assert!(p.gflops.is_finite() && p.gflops > 0.0, "{p:?}");
        assert!(p.copy_gbs.is_finite() && p.copy_gbs > 0.0, "{p:?}");
        assert!(p.threads >= 1);
    }

    #[test]
    fn view_flops_counts_the_direct_sum() {
        let (s, f) = view_flops(10, 2, 3, 4, 4);
        assert_eq!(s, 10.0 * (8.0 * 4.0 * 3.0 + 12.0));
        assert_eq!(f, 2.5 * 16.0 * 4.0);
    }
}
