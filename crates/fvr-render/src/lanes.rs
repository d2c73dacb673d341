//! The slicer's two innermost sums, written once per instruction set ([`crate::isa`]):
//!
//! - [`Lanes::sample`]: one sample of a one-band spectrum (X-ray, or a view's combined slab),
//!   Σ_(t,u) wz_t·wy_u·Σ_x wx_x·G(t, u, x) over W×W tap rows of W complex values each. A row
//!   is 2W contiguous floats: one or two AVX-512 registers (four AVX2 ones at most), loaded
//!   with the tail masked, multiplied by the broadcast row weight wy·wz and accumulated with
//!   fused multiply-adds; the column weights wx and the (re, im) split come once per sample.
//! - [`Lanes::combine`]: Σ_b w_b·G_b of one grid point of B interleaved bands (2B floats),
//!   the slab's combination; [`Lanes::combine_run`] the same for a row's run of consecutive
//!   points (AVX2: the weights kept in registers, four points' (re, im) sums reduced
//!   together).
//!
//! [`Portable`] is the reference: the wider sets add in another order and fuse the
//! multiply-adds, within 1e-6 relative of it on whole images (tests).

use crate::sampler::{as_floats, OneBandSum};
use rustfft::num_complex::Complex32;

/// The sums of one instruction set.
///
/// # Safety
/// The methods of an implementation other than [`Portable`] may only be called where its
/// instruction set is [`crate::Isa::available`] (they are compiled for it).
pub(crate) trait Lanes: Copy + Send + Sync + 'static {
    /// Σ_(t,u) wz_t·wy_u·Σ_x wx_x·data[rows[t][u] + x] (x in 0..W).
    ///
    /// # Safety
    /// See the trait.
    unsafe fn sample<const W: usize>(
        data: &[Complex32],
        rows: &[[usize; W]; W],
        wx: &[f32; W],
        wy: &[f32; W],
        wz: &[f32; W],
    ) -> Complex32;

    /// Σ_b w_b·G_b: `f` the bands' (re, im) floats, `wd` the weights duplicated per float
    /// (as long as `f`).
    ///
    /// # Safety
    /// See the trait.
    unsafe fn combine(f: &[f32], wd: &[f32]) -> Complex32;

    /// [`combine`](Self::combine) of `out.len()` consecutive grid points: point p's bands
    /// are the `wd.len()` floats at `f[p·wd.len()..]`. `f` holds at least the points' floats
    /// and may run on past them (the sum may read there, weighted by zero).
    ///
    /// # Safety
    /// See the trait.
    #[inline(always)]
    unsafe fn combine_run(f: &[f32], wd: &[f32], out: &mut [Complex32]) {
        let n = wd.len();
        for (p, c) in out.iter_mut().enumerate() {
            // SAFETY: the caller's (the trait's).
            *c = unsafe { Self::combine(&f[p * n..(p + 1) * n], wd) };
        }
    }
}

/// The build target's baseline (what its compiler vectorises by itself).
#[derive(Clone, Copy)]
pub(crate) struct Portable;

impl Lanes for Portable {
    #[inline(always)]
    unsafe fn sample<const W: usize>(
        data: &[Complex32],
        rows: &[[usize; W]; W],
        wx: &[f32; W],
        wy: &[f32; W],
        wz: &[f32; W],
    ) -> Complex32 {
        let mut sum = OneBandSum::<W>::new();
        for (rows, &wz) in rows.iter().zip(wz) {
            for (&row, &wy) in rows.iter().zip(wy) {
                sum.add_row(&data[row..row + W], wx, wy * wz);
            }
        }
        sum.total(wx)
    }

    #[inline(always)]
    unsafe fn combine(f: &[f32], wd: &[f32]) -> Complex32 {
        combine_portable(f, wd)
    }
}

/// [`Lanes::combine`] in portable code: eight independent lanes (re and im of four bands)
/// instead of one dependent sum each for re and im, so the multiply-adds vectorise and
/// pipeline.
#[inline(always)]
fn combine_portable(f: &[f32], wd: &[f32]) -> Complex32 {
    let mut acc = [0.0f32; 8];
    let mut fc = f.chunks_exact(8);
    let mut wc = wd.chunks_exact(8);
    for (x, w) in (&mut fc).zip(&mut wc) {
        for ((a, x), w) in acc.iter_mut().zip(x).zip(w) {
            *a += x * w;
        }
    }
    for ((a, x), w) in acc.iter_mut().zip(fc.remainder()).zip(wc.remainder()) {
        *a += x * w;
    }
    Complex32::new(
        (acc[0] + acc[2]) + (acc[4] + acc[6]),
        (acc[1] + acc[3]) + (acc[5] + acc[7]),
    )
}

/// The column weights duplicated per (re, im) float, padded with zeros to 32 floats (W ≤ 16).
#[inline(always)]
fn duplicated<const W: usize>(wx: &[f32; W]) -> [f32; 32] {
    let mut wd = [0.0f32; 32];
    for (x, &w) in wx.iter().enumerate() {
        wd[2 * x] = w;
        wd[2 * x + 1] = w;
    }
    wd
}

/// AVX2 with FMA: 8-float registers.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) struct Avx2;

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    /// The load mask of the first `n` of 8 lanes (n ≤ 8).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn tail_mask(n: usize) -> __m256i {
        let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        _mm256_cmpgt_epi32(_mm256_set1_epi32(n as i32), lane)
    }

    /// The (Σ even lanes, Σ odd lanes) pairs of four vectors, as four complex values in order:
    /// [`split_sum`] of each, with the shuffles shared.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn reduce4(a: __m256, b: __m256, c: __m256, d: __m256) -> __m256 {
        // Per 128-bit half: [a_lo + a_hi | b_lo + b_hi], each (re, im, re, im).
        let ab = _mm256_add_ps(
            _mm256_permute2f128_ps::<0x20>(a, b),
            _mm256_permute2f128_ps::<0x31>(a, b),
        );
        let cd = _mm256_add_ps(
            _mm256_permute2f128_ps::<0x20>(c, d),
            _mm256_permute2f128_ps::<0x31>(c, d),
        );
        // [a.re, a.im, c.re, c.im | b.re, b.im, d.re, d.im] ...
        let r = _mm256_add_ps(
            _mm256_shuffle_ps::<0x44>(ab, cd),
            _mm256_shuffle_ps::<0xEE>(ab, cd),
        );
        // ... as 64-bit (complex) elements [a, c, b, d] → [a, b, c, d].
        _mm256_castpd_ps(_mm256_permute4x64_pd::<0xD8>(_mm256_castps_pd(r)))
    }

    /// Σ_j base[8j..8j + 8]·w[j], lane by lane.
    ///
    /// # Safety
    /// 8·NV floats from `base` are readable.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn dot_weights<const NV: usize>(base: *const f32, w: &[__m256; NV]) -> __m256 {
        let mut acc = [_mm256_setzero_ps(); 2];
        for (j, w) in w.iter().enumerate() {
            // SAFETY: 8·j + 8 ≤ 8·NV floats (the caller's).
            let v = unsafe { _mm256_loadu_ps(base.add(8 * j)) };
            acc[j % 2] = _mm256_fmadd_ps(v, *w, acc[j % 2]);
        }
        _mm256_add_ps(acc[0], acc[1])
    }

    /// [`super::Lanes::combine_run`] for points of at most 8·NV floats.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn combine_run<const NV: usize>(
        f: &[f32],
        wd: &[f32],
        out: &mut [super::Complex32],
    ) {
        let n = wd.len();
        let points = out.len();
        assert!(n <= 8 * NV && f.len() >= points * n);
        let mut padded = [0.0f32; 64];
        padded[..n].copy_from_slice(wd);
        // SAFETY: 8·NV ≤ 64 floats of `padded`.
        let w: [__m256; NV] =
            std::array::from_fn(|j| unsafe { _mm256_loadu_ps(padded.as_ptr().add(8 * j)) });
        // Points whose 8·NV floats from their first lie within `f`: read with plain loads
        // (the floats past a point's n are the next point's, or the run's tail, times 0).
        let plain = if f.len() >= 8 * NV {
            ((f.len() - 8 * NV) / n.max(1) + 1).min(points)
        } else {
            0
        };
        let fp = f.as_ptr();
        // SAFETY: p < plain: floats p·n .. p·n + 8·NV lie within `f`.
        let dot = |p: usize| unsafe { dot_weights(fp.add(p * n), &w) };
        let quads = plain / 4;
        let op = out.as_mut_ptr().cast::<f32>();
        for q in 0..quads {
            let p = 4 * q;
            let r = reduce4(dot(p), dot(p + 1), dot(p + 2), dot(p + 3));
            // SAFETY: points p..p + 4 < points are 8 floats of `out`.
            unsafe { _mm256_storeu_ps(op.add(2 * p), r) };
        }
        for (p, c) in out.iter_mut().enumerate().take(plain).skip(4 * quads) {
            let (re, im) = split_sum(dot(p));
            *c = super::Complex32::new(re, im);
        }
        for (p, c) in out.iter_mut().enumerate().skip(plain) {
            // SAFETY: the caller's.
            *c = unsafe { <super::Avx2 as super::Lanes>::combine(&f[p * n..(p + 1) * n], wd) };
        }
    }

    /// (Σ even lanes, Σ odd lanes): the re and im of interleaved complex sums.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn split_sum(v: __m256) -> (f32, f32) {
        // (a0+a4, a1+a5, a2+a6, a3+a7), then (a0+a4+a2+a6, a1+a5+a3+a7, …).
        let h = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let h = _mm_add_ps(h, _mm_movehl_ps(h, h));
        (
            _mm_cvtss_f32(h),
            _mm_cvtss_f32(_mm_shuffle_ps::<0b01>(h, h)),
        )
    }
}

#[cfg(target_arch = "x86_64")]
impl Lanes for Avx2 {
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn sample<const W: usize>(
        data: &[Complex32],
        rows: &[[usize; W]; W],
        wx: &[f32; W],
        wy: &[f32; W],
        wz: &[f32; W],
    ) -> Complex32 {
        use std::arch::x86_64::*;
        let n = 2 * W;
        let full = n / 8;
        let tail = n % 8;
        let mask = avx2::tail_mask(tail);
        let mut acc = [_mm256_setzero_ps(); 4];
        for (rows, &wz) in rows.iter().zip(wz) {
            for (&row, &wy) in rows.iter().zip(wy) {
                let f = as_floats(&data[row..row + W]).as_ptr();
                let w = _mm256_set1_ps(wy * wz);
                for (c, a) in acc.iter_mut().enumerate().take(full) {
                    // SAFETY: chunk c < full lies within the row's 2W floats.
                    let v = unsafe { _mm256_loadu_ps(f.add(8 * c)) };
                    *a = _mm256_fmadd_ps(v, w, *a);
                }
                if tail > 0 {
                    // SAFETY: the masked lanes are the row's last `tail` floats; the others
                    // are not read (masked loads do not touch masked-off memory).
                    let v = unsafe { _mm256_maskload_ps(f.add(8 * full), mask) };
                    acc[full] = _mm256_fmadd_ps(v, w, acc[full]);
                }
            }
        }
        let wd = duplicated(wx);
        let mut total = _mm256_setzero_ps();
        for (c, a) in acc.iter().enumerate().take(full + (tail > 0) as usize) {
            // SAFETY: 8·c + 8 ≤ 32 floats of `wd` (2W ≤ 32).
            let w = unsafe { _mm256_loadu_ps(wd.as_ptr().add(8 * c)) };
            total = _mm256_fmadd_ps(*a, w, total);
        }
        let (re, im) = avx2::split_sum(total);
        Complex32::new(re, im)
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn combine(f: &[f32], wd: &[f32]) -> Complex32 {
        use std::arch::x86_64::*;
        let n = f.len().min(wd.len());
        let (fp, wp) = (f.as_ptr(), wd.as_ptr());
        let mut acc = [_mm256_setzero_ps(); 2];
        let mut i = 0;
        while i + 16 <= n {
            // SAFETY: i + 16 ≤ n floats of both.
            unsafe {
                acc[0] = _mm256_fmadd_ps(
                    _mm256_loadu_ps(fp.add(i)),
                    _mm256_loadu_ps(wp.add(i)),
                    acc[0],
                );
                acc[1] = _mm256_fmadd_ps(
                    _mm256_loadu_ps(fp.add(i + 8)),
                    _mm256_loadu_ps(wp.add(i + 8)),
                    acc[1],
                );
            }
            i += 16;
        }
        while i < n {
            let m = avx2::tail_mask(n - i);
            // SAFETY: the masked lanes are within the first n floats of both.
            unsafe {
                acc[0] = _mm256_fmadd_ps(
                    _mm256_maskload_ps(fp.add(i), m),
                    _mm256_maskload_ps(wp.add(i), m),
                    acc[0],
                );
            }
            i += 8;
        }
        let (re, im) = avx2::split_sum(_mm256_add_ps(acc[0], acc[1]));
        Complex32::new(re, im)
    }

    /// The weights in registers for the whole run, and four points reduced together
    /// ([`avx2::reduce4`]) instead of one horizontal sum each.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn combine_run(f: &[f32], wd: &[f32], out: &mut [Complex32]) {
        // SAFETY (all arms): the caller's.
        unsafe {
            match wd.len().div_ceil(8) {
                1 => avx2::combine_run::<1>(f, wd, out),
                2 => avx2::combine_run::<2>(f, wd, out),
                3 => avx2::combine_run::<3>(f, wd, out),
                4 => avx2::combine_run::<4>(f, wd, out),
                5 => avx2::combine_run::<5>(f, wd, out),
                6 => avx2::combine_run::<6>(f, wd, out),
                7 => avx2::combine_run::<7>(f, wd, out),
                8 => avx2::combine_run::<8>(f, wd, out),
                _ => {
                    let n = wd.len();
                    for (p, c) in out.iter_mut().enumerate() {
                        *c = Self::combine(&f[p * n..(p + 1) * n], wd);
                    }
                }
            }
        }
    }
}

/// AVX-512F: 16-float registers with masked loads.
#[cfg(all(target_arch = "x86_64", fvr_avx512))]
#[derive(Clone, Copy)]
pub(crate) struct Avx512;

#[cfg(all(target_arch = "x86_64", fvr_avx512))]
#[clippy::msrv = "1.89"]
mod avx512 {
    use std::arch::x86_64::*;

    /// The first `n` of 16 lanes (n ≤ 16).
    #[inline(always)]
    pub(super) fn tail_mask(n: usize) -> __mmask16 {
        ((1u32 << n) - 1) as __mmask16
    }

    /// Even lanes: the re of interleaved complex values.
    pub(super) const RE: __mmask16 = 0x5555;
    pub(super) const IM: __mmask16 = 0xAAAA;

    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(super) unsafe fn split_sum(v: __m512) -> (f32, f32) {
        (
            _mm512_mask_reduce_add_ps(RE, v),
            _mm512_mask_reduce_add_ps(IM, v),
        )
    }
}

#[cfg(all(target_arch = "x86_64", fvr_avx512))]
#[clippy::msrv = "1.89"]
impl Lanes for Avx512 {
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn sample<const W: usize>(
        data: &[Complex32],
        rows: &[[usize; W]; W],
        wx: &[f32; W],
        wy: &[f32; W],
        wz: &[f32; W],
    ) -> Complex32 {
        use std::arch::x86_64::*;
        let n = 2 * W;
        let m0 = avx512::tail_mask(n.min(16));
        let m1 = avx512::tail_mask(n.saturating_sub(16));
        let (mut a0, mut a1) = (_mm512_setzero_ps(), _mm512_setzero_ps());
        for (rows, &wz) in rows.iter().zip(wz) {
            for (&row, &wy) in rows.iter().zip(wy) {
                let f = as_floats(&data[row..row + W]).as_ptr();
                let w = _mm512_set1_ps(wy * wz);
                // SAFETY: the unmasked lanes are the row's 2W floats; masked-off lanes are
                // not read.
                a0 = _mm512_fmadd_ps(unsafe { _mm512_maskz_loadu_ps(m0, f) }, w, a0);
                if n > 16 {
                    // SAFETY: as above, floats 16..2W.
                    a1 = _mm512_fmadd_ps(unsafe { _mm512_maskz_loadu_ps(m1, f.add(16)) }, w, a1);
                }
            }
        }
        let wd = duplicated(wx);
        // SAFETY: `wd` holds 32 floats.
        let mut total = _mm512_mul_ps(a0, unsafe { _mm512_loadu_ps(wd.as_ptr()) });
        if n > 16 {
            // SAFETY: as above.
            total = _mm512_fmadd_ps(a1, unsafe { _mm512_loadu_ps(wd.as_ptr().add(16)) }, total);
        }
        let (re, im) = avx512::split_sum(total);
        Complex32::new(re, im)
    }

    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn combine(f: &[f32], wd: &[f32]) -> Complex32 {
        use std::arch::x86_64::*;
        let n = f.len().min(wd.len());
        let (fp, wp) = (f.as_ptr(), wd.as_ptr());
        let mut acc = _mm512_setzero_ps();
        let mut i = 0;
        while i < n {
            let m = avx512::tail_mask((n - i).min(16));
            // SAFETY: the unmasked lanes are within the first n floats of both.
            acc = unsafe {
                _mm512_fmadd_ps(
                    _mm512_maskz_loadu_ps(m, fp.add(i)),
                    _mm512_maskz_loadu_ps(m, wp.add(i)),
                    acc,
                )
            };
            i += 16;
        }
        let (re, im) = avx512::split_sum(acc);
        Complex32::new(re, im)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Isa;
    use fvr_testkit::Rng;

    fn random(n: usize, rng: &mut Rng) -> Vec<f32> {
        (0..n).map(|_| rng.range_f32(-1.0, 1.0)).collect()
    }

    /// Every instruction set this CPU runs computes the portable sums to f32 rounding, for
    /// every kernel width and several band counts.
    #[test]
    fn every_instruction_set_agrees_with_the_portable_sums() {
        let mut rng = Rng::new(11);
        let data: Vec<Complex32> = random(2 * 4096, &mut rng)
            .chunks_exact(2)
            .map(|p| Complex32::new(p[0], p[1]))
            .collect();
        let mut checked = 0;
        macro_rules! widths {
            ($($w:literal)*) => {$({
                const W: usize = $w;
                let rows: [[usize; W]; W] =
                    std::array::from_fn(|t| std::array::from_fn(|u| (t * 131 + u * 17) % 4000));
                let w: Vec<f32> = random(3 * W, &mut rng);
                let (wx, wy, wz): ([f32; W], [f32; W], [f32; W]) = (
                    std::array::from_fn(|i| w[i]),
                    std::array::from_fn(|i| w[W + i]),
                    std::array::from_fn(|i| w[2 * W + i]),
                );
                // SAFETY: Portable runs everywhere.
                let want = unsafe { Portable::sample::<W>(&data, &rows, &wx, &wy, &wz) };
                let scale: f32 = w.iter().map(|x| x.abs()).sum::<f32>().powi(3);
                for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
                    let got = match isa {
                        #[cfg(target_arch = "x86_64")]
                        // SAFETY: available.
                        Isa::Avx2Fma => unsafe { Avx2::sample::<W>(&data, &rows, &wx, &wy, &wz) },
                        #[cfg(all(target_arch = "x86_64", fvr_avx512))]
                        // SAFETY: available.
                        Isa::Avx512 => unsafe { Avx512::sample::<W>(&data, &rows, &wx, &wy, &wz) },
                        _ => want,
                    };
                    assert!((got - want).norm() <= 1e-6 * scale, "W {W} {isa}: {got} {want}");
                    checked += 1;
                }
            })*};
        }
        widths!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16);
        for bands in [1, 3, 4, 6, 8, 9, 15, 28, 45] {
            let f = random(2 * bands, &mut rng);
            let wd: Vec<f32> = random(bands, &mut rng)
                .iter()
                .flat_map(|&w| [w, w])
                .collect();
            let want = combine_portable(&f, &wd);
            for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
                let got = match isa {
                    #[cfg(target_arch = "x86_64")]
                    // SAFETY: available.
                    Isa::Avx2Fma => unsafe { Avx2::combine(&f, &wd) },
                    #[cfg(all(target_arch = "x86_64", fvr_avx512))]
                    // SAFETY: available.
                    Isa::Avx512 => unsafe { Avx512::combine(&f, &wd) },
                    _ => want,
                };
                assert!(
                    (got - want).norm() <= 1e-6 * 2.0 * bands as f32,
                    "{bands} {isa}"
                );
                checked += 1;
            }
        }
        assert!(checked >= 16 + 9, "{checked}");
    }

    /// The run combine of every instruction set agrees with the portable combine of each
    /// point, for band counts on both sides of every register boundary (and past the widest
    /// unrolled run, 32 bands), runs of 0 to 9 points (quads and their remainders), and
    /// data ending right after the run (the last points read with masked loads) or going on.
    #[test]
    fn run_combines_agree_with_the_portable_point_combine() {
        let mut rng = Rng::new(23);
        let mut checked = 0;
        for bands in [1, 2, 3, 4, 5, 7, 8, 9, 15, 16, 17, 28, 31, 32, 33, 45] {
            let wd: Vec<f32> = random(bands, &mut rng)
                .iter()
                .flat_map(|&w| [w, w])
                .collect();
            for points in 0..10 {
                for extra in [0, 1, 2 * bands + 13] {
                    let f = random(2 * bands * points + extra, &mut rng);
                    let want: Vec<Complex32> = f
                        .chunks_exact(2 * bands)
                        .take(points)
                        .map(|p| combine_portable(p, &wd))
                        .collect();
                    for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
                        let mut got = vec![Complex32::new(f32::NAN, 0.0); points];
                        match isa {
                            #[cfg(target_arch = "x86_64")]
                            // SAFETY: available.
                            Isa::Avx2Fma => unsafe { Avx2::combine_run(&f, &wd, &mut got) },
                            #[cfg(all(target_arch = "x86_64", fvr_avx512))]
                            // SAFETY: available.
                            Isa::Avx512 => unsafe { Avx512::combine_run(&f, &wd, &mut got) },
                            // SAFETY: Portable runs everywhere.
                            _ => unsafe { Portable::combine_run(&f, &wd, &mut got) },
                        }
                        for (p, (g, w)) in got.iter().zip(&want).enumerate() {
                            assert!(
                                (g - w).norm() <= 1e-6 * 2.0 * bands as f32,
                                "{isa} {bands} bands, point {p} of {points} (+{extra}): {g} {w}"
                            );
                        }
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked >= 16 * 10 * 3, "{checked}");
    }
}
