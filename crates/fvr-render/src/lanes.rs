//! The slicer's two innermost sums, written once per instruction set ([`crate::isa`]):
//!
//! - [`Lanes::sample`]: one sample of a one-band spectrum (X-ray, or a view's combined slab),
//!   Σ_(t,u) wz_t·wy_u·Σ_x wx_x·G(t, u, x) over W×W tap rows of W complex values each. A row
//!   is 2W contiguous floats: at most four AVX2 registers, loaded with the tail masked (one
//!   whole 128-bit register for two taps), multiplied by the broadcast row weight wy·wz and
//!   accumulated with fused multiply-adds; the column weights wx and the (re, im) split come
//!   once per sample. (AVX-512 CPUs run AVX2's: [`crate::Isa::sampler`].)
//! - [`Lanes::combine`]: Σ_b w_b·G_b of one grid point of B interleaved bands (2B floats),
//!   the slab's combination; [`Lanes::combine_run`] the same for a row's run of consecutive
//!   points (AVX2: the weights kept in registers, four points' (re, im) sums reduced
//!   together).
//!
//! - [`Lanes::weights`]: a sample's kernel weights along one axis. The table's
//!   ([`KernelTable::weights`]) by default; AVX2 and AVX-512 evaluate the
//!   exponential-of-semicircle kernel directly, all W taps in one or two registers
//!   ([`avx2::es_weights`]), instead of W scalar table lookups.
//!
//! [`Portable`] is the reference: the wider sets add in another order and fuse the
//! multiply-adds, within 1e-6 relative of it on whole images (tests). `Neon` (aarch64) writes
//! the same sums, the weights and the combine in 4-float registers; its voxel-model transform
//! is the portable one.

use crate::sampler::{as_floats, KernelTable, OneBandSum};
use fvr_core::VoxelModel;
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
    /// are the `w.wd().len()` floats at `f[p·w.wd().len()..]`. `f` holds at least the points'
    /// floats and may run on past them (the sum may read there, weighted by zero).
    ///
    /// # Safety
    /// See the trait.
    #[inline(always)]
    unsafe fn combine_run(f: &[f32], w: &RunWeights, out: &mut [Complex32]) {
        let (wd, n) = (w.wd(), w.wd().len());
        for (p, c) in out.iter_mut().enumerate() {
            // SAFETY: the caller's (the trait's).
            *c = unsafe { Self::combine(&f[p * n..(p + 1) * n], wd) };
        }
    }

    /// The `W` weights of `table`'s kernel along each axis d for a sample at grid coordinates
    /// `g`, into `w[d]`, and the first taps' grid indices, as [`KernelTable::weights`] gives
    /// them (to its accuracy).
    ///
    /// # Safety
    /// See the trait.
    #[inline(always)]
    unsafe fn weights<const W: usize>(
        table: &KernelTable,
        g: [f64; 3],
        w: [&mut [f32; W]; 3],
    ) -> [i64; 3] {
        let [wx, wy, wz] = w;
        [
            table.weights::<W>(g[0], wx),
            table.weights::<W>(g[1], wy),
            table.weights::<W>(g[2], wz),
        ]
    }

    /// [`VoxelModel::transform`] at κ (to f32 accuracy at least: the sampler multiplies
    /// by it in f32).
    ///
    /// # Safety
    /// See the trait.
    #[inline(always)]
    unsafe fn model_transform(model: VoxelModel, kappa: [f64; 3]) -> Option<f64> {
        model.transform(kappa)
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

/// The most floats of a point (two per band: 64 bands) a run combine sums with its weights
/// held in registers; points of more bands are combined one by one ([`Lanes::combine`]).
const RUN_SPAN: usize = 128;

/// The band weights of a run combine ([`Lanes::combine_run`]), made once per view: the
/// weights duplicated per (re, im) float, followed by zeros to at least [`RUN_SPAN`] floats, so that a
/// run's points can be summed with whole registers (the floats past a point's own are the
/// next point's, or the run's tail, weighted by those zeros) without padding the weights
/// again for every run.
pub(crate) struct RunWeights {
    floats: Vec<f32>,
    len: usize,
}

impl RunWeights {
    /// From one weight per band.
    pub(crate) fn duplicated(weights: &[f32]) -> RunWeights {
        let mut floats: Vec<f32> = weights.iter().flat_map(|&w| [w, w]).collect();
        let len = floats.len();
        floats.resize(len.max(RUN_SPAN), 0.0);
        RunWeights { floats, len }
    }

    /// The duplicated weights, one per float of a point's bands.
    #[inline(always)]
    pub(crate) fn wd(&self) -> &[f32] {
        &self.floats[..self.len]
    }

    /// The weights and the zeros after them: at least [`RUN_SPAN`] floats.
    #[cfg_attr(
        not(any(target_arch = "x86_64", target_arch = "aarch64")),
        allow(dead_code)
    )]
    #[inline(always)]
    fn padded(&self) -> &[f32] {
        &self.floats
    }
}

/// How many of a run's `points` points of `n` floats, from the first, have all of the `span`
/// floats a register sum reads (whole registers, `span` ≥ `n`, ≤ [`RUN_SPAN`]) within `f`, so that
/// they can be read with plain loads.
#[cfg_attr(
    not(any(target_arch = "x86_64", target_arch = "aarch64")),
    allow(dead_code)
)]
#[inline(always)]
fn run_plain(f: &[f32], n: usize, points: usize, span: usize) -> usize {
    assert!(n <= span && span <= RUN_SPAN && f.len() >= points * n);
    // Usually every point has its span within `f` (the row runs on past the run): decided
    // without the division, which costs as much as a few points' sums.
    if points == 0 || f.len() >= (points - 1) * n + span {
        points
    } else if f.len() >= span {
        ((f.len() - span) / n.max(1) + 1).min(points)
    } else {
        0
    }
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
        weights: &super::RunWeights,
        out: &mut [super::Complex32],
    ) {
        let (wd, padded) = (weights.wd(), weights.padded());
        let n = wd.len();
        let plain = super::run_plain(f, n, out.len(), 8 * NV);
        // SAFETY: 8·NV ≤ RUN_SPAN floats of `padded` (the arms that call it).
        let w: [__m256; NV] =
            std::array::from_fn(|j| unsafe { _mm256_loadu_ps(padded.as_ptr().add(8 * j)) });
        let fp = f.as_ptr();
        // SAFETY: p < plain: floats p·n .. p·n + 8·NV lie within `f`.
        let dot = |p: usize| unsafe { dot_weights(fp.add(p * n), &w) };
        // SAFETY: the caller's.
        let tail = |x: &[f32]| unsafe { <super::Avx2 as super::Lanes>::combine(x, wd) };
        // SAFETY: AVX2 and FMA are this function's; `dot` reads within `f` below `plain`.
        unsafe { run_points(f, n, plain, out, dot, tail) }
    }

    /// The loop of a run combine once each point's sum is one register (`dot(p)`, re and im
    /// lanes alternating, valid for p < `plain`): four points reduced together ([`reduce4`]),
    /// the rest one by one, and the points from `plain` on, whose register loads would leave
    /// `f`, by `tail` of their `n` floats. AVX2's and AVX-512's run combines share it.
    ///
    /// # Safety
    /// AVX2 and FMA are available; `f` holds `out.len()` points of `n` floats.
    #[inline(always)]
    pub(super) unsafe fn run_points(
        f: &[f32],
        n: usize,
        plain: usize,
        out: &mut [super::Complex32],
        dot: impl Fn(usize) -> __m256,
        tail: impl Fn(&[f32]) -> super::Complex32,
    ) {
        let quads = plain / 4;
        let op = out.as_mut_ptr().cast::<f32>();
        for q in 0..quads {
            let p = 4 * q;
            // SAFETY: AVX2 available (the caller's).
            let r = unsafe { reduce4(dot(p), dot(p + 1), dot(p + 2), dot(p + 3)) };
            // SAFETY: points p..p + 4 < points are 8 floats of `out`.
            unsafe { _mm256_storeu_ps(op.add(2 * p), r) };
        }
        for (p, c) in out.iter_mut().enumerate().take(plain).skip(4 * quads) {
            // SAFETY: as above.
            let (re, im) = unsafe { split_sum(dot(p)) };
            *c = super::Complex32::new(re, im);
        }
        for (p, c) in out.iter_mut().enumerate().skip(plain) {
            *c = tail(&f[p * n..(p + 1) * n]);
        }
    }

    /// e^x lane by lane for x ≤ 0: x = n·ln 2 + r with n the nearest integer to x·log₂e
    /// (ln 2 split in two so that n·ln 2 is exact for |n| < 2^15), e^r by its Taylor series to
    /// r⁷ (|r| ≤ ln 2 / 2: the remainder is below 6e-9 of e^r), times 2^n built in the
    /// exponent bits. x is clamped at −87, so 2^n stays a normal float (e^−87 ≈ 1.6e-38).
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn exp_nonpositive(x: __m256) -> __m256 {
        const LN2_HI: f32 = 0.693_359_4; // 0x3F31_8000: 9 significant bits
        const LN2_LO: f32 = -2.121_944_4e-4; // ln 2 − LN2_HI
        let x = _mm256_max_ps(x, _mm256_set1_ps(-87.0));
        let n = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(
            _mm256_mul_ps(x, _mm256_set1_ps(std::f32::consts::LOG2_E)),
        );
        let r = _mm256_fnmadd_ps(n, _mm256_set1_ps(LN2_HI), x);
        let r = _mm256_fnmadd_ps(n, _mm256_set1_ps(LN2_LO), r);
        // Σ r^k/k! for k ≤ 7, by Horner from the highest term.
        let mut p = _mm256_set1_ps(1.0 / 5040.0);
        for c in [
            1.0 / 720.0,
            1.0 / 120.0,
            1.0 / 24.0,
            1.0 / 6.0,
            0.5,
            1.0,
            1.0,
        ] {
            p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(c));
        }
        let bits = _mm256_slli_epi32::<23>(_mm256_add_epi32(
            _mm256_cvtps_epi32(n),
            _mm256_set1_epi32(127),
        ));
        _mm256_mul_ps(p, _mm256_castsi256_ps(bits))
    }

    /// The exponential-of-semicircle weights ψ(x_t) = exp(β·(√(1 − z²) − 1)), z = 2·x_t/W,
    /// of the W taps along each axis of a sample `d` = g − first grid units past its first
    /// taps (x_t = d − t; d in (W/2 − 1, W/2]), zero where |z| ≥ 1
    /// ([`fvr_spectrum::Kernel::value`]).
    ///
    /// In f32, accurate to ~2e-7 of the peak (1) like the table (the tests): the taps are
    /// placed from s = d − (W − 1)/2, |s| ≤ ½, so the offsets x_t = s + ((W − 1)/2 − t) carry
    /// one rounding each; the exponent is computed as −β·z²/(1 + √(1 − z²)), which does not
    /// cancel near the peak where √(1 − z²) − 1 would.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn es_weights<const W: usize>(d: [f64; 3], beta: f32, w: [&mut [f32; W]; 3]) {
        let scale = _mm256_set1_ps(2.0 / W as f32);
        let (one, zero) = (_mm256_set1_ps(1.0), _mm256_setzero_ps());
        let minus_beta = _mm256_set1_ps(-beta);
        let half = (W as f32 - 1.0) / 2.0;
        let edge = _mm256_set1_ps((W as f64 / 2.0 - fvr_spectrum::ES_EDGE_GUARD) as f32);
        // The three axes one after the other, independent: their latencies overlap.
        for (d, w) in d.into_iter().zip(w) {
            let s = _mm256_set1_ps((d - (W as f64 - 1.0) / 2.0) as f32);
            let mut out = [0.0f32; 16];
            for (c, chunk) in out.chunks_exact_mut(8).enumerate().take(W.div_ceil(8)) {
                // (W − 1)/2 − t for the chunk's taps t: exact half-integers.
                let offset = _mm256_sub_ps(
                    _mm256_set1_ps(half - (8 * c) as f32),
                    _mm256_setr_ps(0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0),
                );
                let xt = _mm256_add_ps(s, offset);
                let z = _mm256_mul_ps(xt, scale);
                let z2 = _mm256_mul_ps(z, z);
                let rest = _mm256_sub_ps(one, z2);
                // |x_t| < W/2 − guard ([`fvr_spectrum::ES_EDGE_GUARD`]), as the kernel decides.
                let abs = _mm256_andnot_ps(_mm256_set1_ps(-0.0), xt);
                let inside = _mm256_cmp_ps::<_CMP_LT_OQ>(abs, edge);
                let root = _mm256_sqrt_ps(_mm256_max_ps(rest, zero));
                let x = _mm256_div_ps(_mm256_mul_ps(minus_beta, z2), _mm256_add_ps(one, root));
                let v = _mm256_and_ps(exp_nonpositive(x), inside);
                // SAFETY: `chunk` is 8 floats.
                unsafe { _mm256_storeu_ps(chunk.as_mut_ptr(), v) };
            }
            w.copy_from_slice(&out[..W]);
        }
    }

    /// Coefficients of sin(πr) = Σ_k a_k·r^(2k+1), a_k = (−1)^k·π^(2k+1)/(2k+1)!, k < 9:
    /// for |r| ≤ ½ the first omitted term, (π/2)^19/19!, is below 5e-14.
    const SIN_PI: [f64; 9] = {
        let pi = std::f64::consts::PI;
        let mut a = [0.0; 9];
        a[0] = pi;
        let mut k = 1;
        while k < 9 {
            a[k] = -a[k - 1] * pi * pi / ((2 * k) * (2 * k + 1)) as f64;
            k += 1;
        }
        a
    };

    /// Π_d sinc²(κ_d) (the linear voxel model's transform, [`fvr_core::VoxelModel::transform`])
    /// with the three axes in the lanes of one f64 register: κ = n + r with n the nearest
    /// integer (exact), |sin(πκ)| = |sin(πr)| by its Taylor series to r^17, over πκ
    /// (1 where κ = 0). Relative error below 1e-12 (the tests), against f32 samples.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn sinc3(kappa: [f64; 3]) -> f64 {
        let k = _mm256_setr_pd(kappa[0], kappa[1], kappa[2], 0.0);
        let n = _mm256_round_pd::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(k);
        let r = _mm256_sub_pd(k, n);
        let r2 = _mm256_mul_pd(r, r);
        let mut p = _mm256_set1_pd(SIN_PI[8]);
        for &a in SIN_PI[..8].iter().rev() {
            p = _mm256_fmadd_pd(p, r2, _mm256_set1_pd(a));
        }
        // ±sin(πκ): the sign (−1)^n is squared away below.
        let sin = _mm256_mul_pd(r, p);
        let pik = _mm256_mul_pd(k, _mm256_set1_pd(std::f64::consts::PI));
        let zero = _mm256_cmp_pd::<_CMP_EQ_OQ>(k, _mm256_setzero_pd());
        let q = _mm256_div_pd(sin, _mm256_blendv_pd(pik, _mm256_set1_pd(1.0), zero));
        let q = _mm256_blendv_pd(q, _mm256_set1_pd(1.0), zero);
        let mut lanes = [0.0f64; 4];
        // SAFETY: 4 doubles.
        unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), q) };
        let s = lanes[0] * lanes[1] * lanes[2];
        s * s
    }

    /// [`super::Lanes::sample`] for kernels one or two taps wide (nearest, linear, es:2):
    /// two taps are one 128-bit register per row, loaded whole; one tap the portable sum. The
    /// 256-bit path's masked loads and final reduction cost more than such a row (measured:
    /// BENCHMARKS.md, "Narrow kernels' one-band sums").
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn sample_narrow<const W: usize>(
        data: &[super::Complex32],
        rows: &[[usize; W]; W],
        wx: &[f32; W],
        wy: &[f32; W],
        wz: &[f32; W],
    ) -> super::Complex32 {
        if W != 2 {
            // SAFETY: portable code runs everywhere.
            return unsafe {
                <super::Portable as super::Lanes>::sample::<W>(data, rows, wx, wy, wz)
            };
        }
        let mut acc = _mm_setzero_ps();
        for (rows, &wz) in rows.iter().zip(wz) {
            for (&row, &wy) in rows.iter().zip(wy) {
                let taps = super::as_floats(&data[row..row + W]);
                // SAFETY: `taps` is the row's 2W = 4 floats.
                let v = unsafe { _mm_loadu_ps(taps.as_ptr()) };
                acc = _mm_fmadd_ps(v, _mm_set1_ps(wy * wz), acc);
            }
        }
        let v = _mm_mul_ps(acc, _mm_setr_ps(wx[0], wx[0], wx[W - 1], wx[W - 1]));
        let h = _mm_add_ps(v, _mm_movehl_ps(v, v));
        super::Complex32::new(
            _mm_cvtss_f32(h),
            _mm_cvtss_f32(_mm_shuffle_ps::<0b01>(h, h)),
        )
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
        if W <= 2 {
            return avx2::sample_narrow::<W>(data, rows, wx, wy, wz);
        }
        let n = 2 * W;
        let full = n / 8;
        let tail = n % 8;
        let mask = avx2::tail_mask(tail);
        // Each z plane's rows are summed with their y weights (broadcast once per sample) into
        // a plane sum of its own, which then takes the plane's z weight: dependency chains of
        // W multiply-adds instead of one through all W² rows, and no wy·wz product per row
        // (with the inlining of `weights`, 0-18 % less time per view at the median, within
        // the host's noise for some cases: BENCHMARKS.md "Weights inlined and plane sums").
        let wyv: [__m256; W] = std::array::from_fn(|u| _mm256_set1_ps(wy[u]));
        let mut acc = [_mm256_setzero_ps(); 4];
        for (rows, &wz) in rows.iter().zip(wz) {
            let mut plane = [_mm256_setzero_ps(); 4];
            for (&row, w) in rows.iter().zip(&wyv) {
                let f = as_floats(&data[row..row + W]).as_ptr();
                for (c, a) in plane.iter_mut().enumerate().take(full) {
                    // SAFETY: chunk c < full lies within the row's 2W floats.
                    let v = unsafe { _mm256_loadu_ps(f.add(8 * c)) };
                    *a = _mm256_fmadd_ps(v, *w, *a);
                }
                if tail > 0 {
                    // SAFETY: the masked lanes are the row's last `tail` floats; the others
                    // are not read (masked loads do not touch masked-off memory).
                    let v = unsafe { _mm256_maskload_ps(f.add(8 * full), mask) };
                    plane[full] = _mm256_fmadd_ps(v, *w, plane[full]);
                }
            }
            let w = _mm256_set1_ps(wz);
            for (a, p) in acc.iter_mut().zip(&plane).take(full + (tail > 0) as usize) {
                *a = _mm256_fmadd_ps(*p, w, *a);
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
    unsafe fn combine_run(f: &[f32], w: &RunWeights, out: &mut [Complex32]) {
        // SAFETY (all arms): the caller's.
        unsafe {
            match w.wd().len().div_ceil(8) {
                1 => avx2::combine_run::<1>(f, w, out),
                2 => avx2::combine_run::<2>(f, w, out),
                3 => avx2::combine_run::<3>(f, w, out),
                4 => avx2::combine_run::<4>(f, w, out),
                5 => avx2::combine_run::<5>(f, w, out),
                6 => avx2::combine_run::<6>(f, w, out),
                7 => avx2::combine_run::<7>(f, w, out),
                8 => avx2::combine_run::<8>(f, w, out),
                _ => {
                    let (wd, n) = (w.wd(), w.wd().len());
                    for (p, c) in out.iter_mut().enumerate() {
                        *c = Self::combine(&f[p * n..(p + 1) * n], wd);
                    }
                }
            }
        }
    }

    /// The exponential of semicircle evaluated directly ([`avx2::es_weights`]); other kernels
    /// by the table.
    #[inline(always)]
    unsafe fn weights<const W: usize>(
        table: &KernelTable,
        g: [f64; 3],
        w: [&mut [f32; W]; 3],
    ) -> [i64; 3] {
        // SAFETY: the trait's: AVX2 and FMA are available.
        unsafe { es_or_table::<W>(table, g, w) }
    }

    /// The linear model's Π sinc² with the three axes in one register ([`avx2::sinc3`]).
    #[inline(always)]
    unsafe fn model_transform(model: VoxelModel, kappa: [f64; 3]) -> Option<f64> {
        // SAFETY: the trait's: AVX2 and FMA are available.
        unsafe { sinc3_or_model(model, kappa) }
    }
}

/// [`Lanes::weights`] where AVX2 and FMA are available: the exponential of semicircle by
/// [`avx2::es_weights`], other kernels by the table.
///
/// Always inlined, without a target feature of its own (it may only be called where AVX2 and
/// FMA are available), so that it and the intrinsics within it join the sampler's tile code
/// (compiled for AVX2 + FMA): out of line, this and [`sinc3_or_model`] were one call each
/// per sample (9 % of a 256³ X-ray bench's profile between them; BENCHMARKS.md "Weights
/// inlined and plane sums").
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn es_or_table<const W: usize>(
    table: &KernelTable,
    g: [f64; 3],
    w: [&mut [f32; W]; 3],
) -> [i64; 3] {
    match table.exp_semicircle_beta() {
        Some(beta) => {
            let first = [
                table.first_tap::<W>(g[0]),
                table.first_tap::<W>(g[1]),
                table.first_tap::<W>(g[2]),
            ];
            let d = [
                g[0] - first[0] as f64,
                g[1] - first[1] as f64,
                g[2] - first[2] as f64,
            ];
            // SAFETY: the caller's: AVX2 and FMA are available.
            unsafe { avx2::es_weights::<W>(d, beta as f32, w) };
            first
        }
        // SAFETY: the table's weights are portable code.
        None => unsafe { Portable::weights::<W>(table, g, w) },
    }
}

/// [`Lanes::model_transform`] where AVX2 and FMA are available: the linear model by
/// [`avx2::sinc3`], the band-limited one's box test as the model computes it. Always inlined,
/// as [`es_or_table`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn sinc3_or_model(model: VoxelModel, kappa: [f64; 3]) -> Option<f64> {
    match model {
        // SAFETY: the caller's: AVX2 and FMA are available.
        VoxelModel::Linear => Some(unsafe { avx2::sinc3(kappa) }),
        VoxelModel::BandLimited => model.transform(kappa),
    }
}

/// NEON with fused multiply-add (aarch64's baseline, so no run-time check): 4-float
/// registers. Rows and bands are even float counts (complex values), so a tail is one 2-float
/// half register.
#[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
#[derive(Clone, Copy)]
pub(crate) struct Neon;

#[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
mod neon {
    use std::arch::aarch64::*;

    /// (Σ even lanes, Σ odd lanes): the re and im of interleaved complex sums.
    #[inline(always)]
    pub(super) unsafe fn split_sum(v: float32x4_t) -> (f32, f32) {
        let h = vadd_f32(vget_low_f32(v), vget_high_f32(v));
        (vget_lane_f32::<0>(h), vget_lane_f32::<1>(h))
    }

    /// The complex sums of two points' (re, im, re, im) accumulators, side by side.
    #[inline(always)]
    pub(super) unsafe fn reduce2(a: float32x4_t, b: float32x4_t) -> float32x4_t {
        vaddq_f32(
            vcombine_f32(vget_low_f32(a), vget_low_f32(b)),
            vcombine_f32(vget_high_f32(a), vget_high_f32(b)),
        )
    }

    /// Two floats from `p` in the low half, zeros in the high half.
    ///
    /// # Safety
    /// Two floats from `p` are readable.
    #[inline(always)]
    pub(super) unsafe fn load_half(p: *const f32) -> float32x4_t {
        // SAFETY: the caller's.
        vcombine_f32(unsafe { vld1_f32(p) }, vdup_n_f32(0.0))
    }

    /// Σ_j base[4j..4j + 4]·w[j], lane by lane.
    ///
    /// # Safety
    /// 4·NV floats from `base` are readable.
    #[inline(always)]
    unsafe fn dot_weights<const NV: usize>(base: *const f32, w: &[float32x4_t; NV]) -> float32x4_t {
        let mut acc = [vdupq_n_f32(0.0); 2];
        for (j, w) in w.iter().enumerate() {
            // SAFETY: 4·j + 4 ≤ 4·NV floats (the caller's).
            let v = unsafe { vld1q_f32(base.add(4 * j)) };
            acc[j % 2] = vfmaq_f32(acc[j % 2], v, *w);
        }
        vaddq_f32(acc[0], acc[1])
    }

    /// [`super::Lanes::combine_run`] for points of at most 4·NV floats: the weights in
    /// registers for the whole run, two points reduced together.
    #[inline(always)]
    pub(super) unsafe fn combine_run<const NV: usize>(
        f: &[f32],
        weights: &super::RunWeights,
        out: &mut [super::Complex32],
    ) {
        let (wd, padded) = (weights.wd(), weights.padded());
        let n = wd.len();
        let plain = super::run_plain(f, n, out.len(), 4 * NV);
        // SAFETY: 4·NV ≤ RUN_SPAN floats of `padded` (the arms that call it).
        let w: [float32x4_t; NV] =
            std::array::from_fn(|j| unsafe { vld1q_f32(padded.as_ptr().add(4 * j)) });
        let fp = f.as_ptr();
        // SAFETY: p < plain: floats p·n .. p·n + 4·NV lie within `f`.
        let dot = |p: usize| unsafe { dot_weights(fp.add(p * n), &w) };
        let pairs = plain / 2;
        let op = out.as_mut_ptr().cast::<f32>();
        for q in 0..pairs {
            let p = 2 * q;
            let r = reduce2(dot(p), dot(p + 1));
            // SAFETY: points p, p + 1 < points are 4 floats of `out`.
            unsafe { vst1q_f32(op.add(2 * p), r) };
        }
        for (p, c) in out.iter_mut().enumerate().take(plain).skip(2 * pairs) {
            let (re, im) = split_sum(dot(p));
            *c = super::Complex32::new(re, im);
        }
        for (p, c) in out.iter_mut().enumerate().skip(plain) {
            // SAFETY: the caller's.
            *c = unsafe { <super::Neon as super::Lanes>::combine(&f[p * n..(p + 1) * n], wd) };
        }
    }

    /// e^x lane by lane for x ≤ 0, as the AVX2 `exp_nonpositive` computes it: x = n·ln 2 + r
    /// (n the nearest integer to x·log₂e, ln 2 in two parts), e^r by its Taylor series to r⁷,
    /// times 2^n built in the exponent bits; x clamped at −87.
    #[inline(always)]
    pub(super) unsafe fn exp_nonpositive(x: float32x4_t) -> float32x4_t {
        const LN2_HI: f32 = 0.693_359_4;
        const LN2_LO: f32 = -2.121_944_4e-4;
        let x = vmaxq_f32(x, vdupq_n_f32(-87.0));
        let n = vrndnq_f32(vmulq_n_f32(x, std::f32::consts::LOG2_E));
        // vfmsq_f32(a, b, c) = a − b·c.
        let r = vfmsq_f32(x, n, vdupq_n_f32(LN2_HI));
        let r = vfmsq_f32(r, n, vdupq_n_f32(LN2_LO));
        let mut p = vdupq_n_f32(1.0 / 5040.0);
        for c in [
            1.0 / 720.0,
            1.0 / 120.0,
            1.0 / 24.0,
            1.0 / 6.0,
            0.5,
            1.0,
            1.0,
        ] {
            p = vfmaq_f32(vdupq_n_f32(c), p, r);
        }
        let bits = vshlq_n_s32::<23>(vaddq_s32(vcvtnq_s32_f32(n), vdupq_n_s32(127)));
        vmulq_f32(p, vreinterpretq_f32_s32(bits))
    }

    /// The exponential-of-semicircle weights of the W taps along each axis, as the AVX2
    /// `es_weights` computes them (the same offsets, the same cancellation-free exponent),
    /// four taps per register.
    #[inline(always)]
    pub(super) unsafe fn es_weights<const W: usize>(d: [f64; 3], beta: f32, w: [&mut [f32; W]; 3]) {
        let scale = vdupq_n_f32(2.0 / W as f32);
        let (one, zero) = (vdupq_n_f32(1.0), vdupq_n_f32(0.0));
        let minus_beta = vdupq_n_f32(-beta);
        let half = (W as f32 - 1.0) / 2.0;
        let edge = vdupq_n_f32((W as f64 / 2.0 - fvr_spectrum::ES_EDGE_GUARD) as f32);
        let steps: [f32; 4] = [0.0, 1.0, 2.0, 3.0];
        // SAFETY: four floats.
        let steps = unsafe { vld1q_f32(steps.as_ptr()) };
        for (d, w) in d.into_iter().zip(w) {
            let s = vdupq_n_f32((d - (W as f64 - 1.0) / 2.0) as f32);
            let mut out = [0.0f32; 16];
            for (c, chunk) in out.chunks_exact_mut(4).enumerate().take(W.div_ceil(4)) {
                // (W − 1)/2 − t for the chunk's taps t: exact half-integers.
                let offset = vsubq_f32(vdupq_n_f32(half - (4 * c) as f32), steps);
                let xt = vaddq_f32(s, offset);
                let z = vmulq_f32(xt, scale);
                let z2 = vmulq_f32(z, z);
                let rest = vsubq_f32(one, z2);
                // |x_t| < W/2 − guard ([`fvr_spectrum::ES_EDGE_GUARD`]), as the kernel decides.
                let inside = vcltq_f32(vabsq_f32(xt), edge);
                let root = vsqrtq_f32(vmaxq_f32(rest, zero));
                let x = vdivq_f32(vmulq_f32(minus_beta, z2), vaddq_f32(one, root));
                let v = vreinterpretq_f32_u32(vandq_u32(
                    vreinterpretq_u32_f32(exp_nonpositive(x)),
                    inside,
                ));
                // SAFETY: `chunk` is 4 floats.
                unsafe { vst1q_f32(chunk.as_mut_ptr(), v) };
            }
            w.copy_from_slice(&out[..W]);
        }
    }
}

#[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
impl Lanes for Neon {
    #[inline(always)]
    unsafe fn sample<const W: usize>(
        data: &[Complex32],
        rows: &[[usize; W]; W],
        wx: &[f32; W],
        wy: &[f32; W],
        wz: &[f32; W],
    ) -> Complex32 {
        use std::arch::aarch64::*;
        let full = 2 * W / 4;
        let tail = W % 2 == 1; // one complex value past the full registers
        let mut acc = [vdupq_n_f32(0.0); 8];
        for (rows, &wz) in rows.iter().zip(wz) {
            for (&row, &wy) in rows.iter().zip(wy) {
                let f = as_floats(&data[row..row + W]).as_ptr();
                let w = wy * wz;
                for (c, a) in acc.iter_mut().enumerate().take(full) {
                    // SAFETY: chunk c < full lies within the row's 2W floats.
                    *a = vfmaq_n_f32(*a, unsafe { vld1q_f32(f.add(4 * c)) }, w);
                }
                if tail {
                    // SAFETY: the row's last two floats.
                    acc[full] =
                        vfmaq_n_f32(acc[full], unsafe { neon::load_half(f.add(4 * full)) }, w);
                }
            }
        }
        let wd = duplicated(wx);
        let mut total = vdupq_n_f32(0.0);
        for (c, a) in acc.iter().enumerate().take(full + tail as usize) {
            // SAFETY: 4·c + 4 ≤ 32 floats of `wd` (2W ≤ 32).
            total = vfmaq_f32(total, *a, unsafe { vld1q_f32(wd.as_ptr().add(4 * c)) });
        }
        let (re, im) = neon::split_sum(total);
        Complex32::new(re, im)
    }

    #[inline(always)]
    unsafe fn combine(f: &[f32], wd: &[f32]) -> Complex32 {
        use std::arch::aarch64::*;
        let n = f.len().min(wd.len());
        let (fp, wp) = (f.as_ptr(), wd.as_ptr());
        let mut acc = [vdupq_n_f32(0.0); 2];
        let mut i = 0;
        while i + 8 <= n {
            // SAFETY: i + 8 ≤ n floats of both.
            unsafe {
                acc[0] = vfmaq_f32(acc[0], vld1q_f32(fp.add(i)), vld1q_f32(wp.add(i)));
                acc[1] = vfmaq_f32(acc[1], vld1q_f32(fp.add(i + 4)), vld1q_f32(wp.add(i + 4)));
            }
            i += 8;
        }
        if i + 4 <= n {
            // SAFETY: i + 4 ≤ n floats of both.
            unsafe { acc[0] = vfmaq_f32(acc[0], vld1q_f32(fp.add(i)), vld1q_f32(wp.add(i))) };
            i += 4;
        }
        if i + 2 <= n {
            // SAFETY: i + 2 ≤ n floats of both.
            unsafe {
                acc[1] = vfmaq_f32(
                    acc[1],
                    neon::load_half(fp.add(i)),
                    neon::load_half(wp.add(i)),
                )
            };
        }
        let (re, im) = neon::split_sum(vaddq_f32(acc[0], acc[1]));
        Complex32::new(re, im)
    }

    /// The weights in registers for the whole run, two points reduced together.
    #[inline(always)]
    unsafe fn combine_run(f: &[f32], w: &RunWeights, out: &mut [Complex32]) {
        // SAFETY (all arms): the caller's.
        unsafe {
            match w.wd().len().div_ceil(4) {
                1 => neon::combine_run::<1>(f, w, out),
                2 => neon::combine_run::<2>(f, w, out),
                3 => neon::combine_run::<3>(f, w, out),
                4 => neon::combine_run::<4>(f, w, out),
                5 => neon::combine_run::<5>(f, w, out),
                6 => neon::combine_run::<6>(f, w, out),
                7 => neon::combine_run::<7>(f, w, out),
                8 => neon::combine_run::<8>(f, w, out),
                9 => neon::combine_run::<9>(f, w, out),
                10 => neon::combine_run::<10>(f, w, out),
                11 => neon::combine_run::<11>(f, w, out),
                12 => neon::combine_run::<12>(f, w, out),
                13 => neon::combine_run::<13>(f, w, out),
                14 => neon::combine_run::<14>(f, w, out),
                15 => neon::combine_run::<15>(f, w, out),
                16 => neon::combine_run::<16>(f, w, out),
                _ => {
                    let (wd, n) = (w.wd(), w.wd().len());
                    for (p, c) in out.iter_mut().enumerate() {
                        *c = Self::combine(&f[p * n..(p + 1) * n], wd);
                    }
                }
            }
        }
    }

    /// The exponential of semicircle evaluated directly ([`neon::es_weights`]); other kernels
    /// by the table.
    #[inline(always)]
    unsafe fn weights<const W: usize>(
        table: &KernelTable,
        g: [f64; 3],
        w: [&mut [f32; W]; 3],
    ) -> [i64; 3] {
        match table.exp_semicircle_beta() {
            Some(beta) => {
                let first = g.map(|g| table.first_tap::<W>(g));
                let d = std::array::from_fn(|a| g[a] - first[a] as f64);
                // SAFETY: NEON is this target's baseline.
                unsafe { neon::es_weights::<W>(d, beta as f32, w) };
                first
            }
            // SAFETY: the table's weights are portable code.
            None => unsafe { Portable::weights::<W>(table, g, w) },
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

    /// Σ_j base[16j..16j + 16]·w[j], lane by lane, folded to 8 lanes (the two 256-bit halves
    /// added: lanes k and k + 8 hold the same part, re or im, of a complex value).
    ///
    /// # Safety
    /// 16·NV floats from `base` are readable.
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn dot_weights<const NV: usize>(base: *const f32, w: &[__m512; NV]) -> __m256 {
        let mut acc = [_mm512_setzero_ps(); 2];
        for (j, w) in w.iter().enumerate() {
            // SAFETY: 16·j + 16 ≤ 16·NV floats (the caller's).
            let v = unsafe { _mm512_loadu_ps(base.add(16 * j)) };
            acc[j % 2] = _mm512_fmadd_ps(v, *w, acc[j % 2]);
        }
        let s = _mm512_add_ps(acc[0], acc[1]);
        let high = _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(s)));
        _mm256_add_ps(_mm512_castps512_ps256(s), high)
    }

    /// [`super::Lanes::combine_run`] for points of at most 16·NV floats: the weights in
    /// registers for the whole run, each point's sum folded to 256 bits and four points
    /// reduced together by AVX2's [`super::avx2::reduce4`].
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(super) unsafe fn combine_run<const NV: usize>(
        f: &[f32],
        weights: &super::RunWeights,
        out: &mut [super::Complex32],
    ) {
        let (wd, padded) = (weights.wd(), weights.padded());
        let n = wd.len();
        let plain = super::run_plain(f, n, out.len(), 16 * NV);
        // SAFETY: 16·NV ≤ RUN_SPAN floats of `padded` (the arms that call it).
        let w: [__m512; NV] =
            std::array::from_fn(|j| unsafe { _mm512_loadu_ps(padded.as_ptr().add(16 * j)) });
        let fp = f.as_ptr();
        // SAFETY: p < plain: floats p·n .. p·n + 16·NV lie within `f`.
        let dot = |p: usize| unsafe { dot_weights(fp.add(p * n), &w) };
        // SAFETY: the caller's.
        let tail = |x: &[f32]| unsafe { <super::Avx512 as super::Lanes>::combine(x, wd) };
        // SAFETY: AVX-512F implies AVX2 and FMA (`Isa::available`); `dot` reads within `f`
        // below `plain`.
        unsafe { super::avx2::run_points(f, n, plain, out, dot, tail) }
    }
}

#[cfg(all(target_arch = "x86_64", fvr_avx512))]
#[clippy::msrv = "1.89"]
impl Lanes for Avx512 {
    /// AVX2's: the tiles run AVX2's build on AVX-512 CPUs ([`crate::Isa::sampler`]), so this
    /// is reached only by direct calls (the tests), and gives what they would run.
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn sample<const W: usize>(
        data: &[Complex32],
        rows: &[[usize; W]; W],
        wx: &[f32; W],
        wy: &[f32; W],
        wz: &[f32; W],
    ) -> Complex32 {
        // SAFETY: AVX-512 available implies AVX2 and FMA ([`crate::Isa::available`]).
        unsafe { <Avx2 as Lanes>::sample::<W>(data, rows, wx, wy, wz) }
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

    /// The weights in registers for the whole run and four points reduced together, as
    /// AVX2's, with 16-float loads ([`avx512::combine_run`]); points of at most 8 floats (up
    /// to four bands) by AVX2's, whose registers they fill; up to 64 bands (eight registers
    /// of weights), and points of more bands by AVX2's per-point combine. Measured against the
    /// per-point default (each point's weights reloaded and its two halves reduced apart) on
    /// an Intel Xeon, BENCHMARKS.md "AVX-512 run combine", and past 32 bands on an AMD EPYC,
    /// "Run combines past 32 bands".
    #[inline]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn combine_run(f: &[f32], w: &RunWeights, out: &mut [Complex32]) {
        // SAFETY (all arms): the caller's; AVX-512F implies AVX2 and FMA.
        unsafe {
            match w.wd().len() {
                0..=8 => avx2::combine_run::<1>(f, w, out),
                9..=16 => avx512::combine_run::<1>(f, w, out),
                17..=32 => avx512::combine_run::<2>(f, w, out),
                33..=48 => avx512::combine_run::<3>(f, w, out),
                49..=64 => avx512::combine_run::<4>(f, w, out),
                65..=80 => avx512::combine_run::<5>(f, w, out),
                81..=96 => avx512::combine_run::<6>(f, w, out),
                97..=112 => avx512::combine_run::<7>(f, w, out),
                113..=128 => avx512::combine_run::<8>(f, w, out),
                // Per point, AVX2's: measured faster than AVX-512's per-point combine.
                _ => Avx2::combine_run(f, w, out),
            }
        }
    }

    /// As [`Avx2`]'s (AVX-512 includes AVX2 and FMA).
    #[inline(always)]
    unsafe fn weights<const W: usize>(
        table: &KernelTable,
        g: [f64; 3],
        w: [&mut [f32; W]; 3],
    ) -> [i64; 3] {
        // SAFETY: the trait's: AVX-512, hence AVX2 and FMA, are available.
        unsafe { es_or_table::<W>(table, g, w) }
    }

    /// As [`Avx2`]'s.
    #[inline(always)]
    unsafe fn model_transform(model: VoxelModel, kappa: [f64; 3]) -> Option<f64> {
        // SAFETY: the trait's: AVX-512, hence AVX2 and FMA, are available.
        unsafe { sinc3_or_model(model, kappa) }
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
                        #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
                        // SAFETY: available.
                        Isa::Neon => unsafe { Neon::sample::<W>(&data, &rows, &wx, &wy, &wz) },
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
            let weights = RunWeights::duplicated(&random(bands, &mut rng));
            let wd = weights.wd();
            let want = combine_portable(&f, wd);
            for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
                let got = match isa {
                    #[cfg(target_arch = "x86_64")]
                    // SAFETY: available.
                    Isa::Avx2Fma => unsafe { Avx2::combine(&f, wd) },
                    #[cfg(all(target_arch = "x86_64", fvr_avx512))]
                    // SAFETY: available.
                    Isa::Avx512 => unsafe { Avx512::combine(&f, wd) },
                    #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
                    // SAFETY: available.
                    Isa::Neon => unsafe { Neon::combine(&f, wd) },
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

    /// Every instruction set's voxel-model transform is [`VoxelModel::transform`] to 1e-12
    /// relative (far below the f32 samples it weights), against sin(π·r) of the reduced
    /// argument: over a range of κ wrapping several periods (the linear model reads beyond the
    /// Nyquist box), at 0 and the integers (its zeros), and tiny κ.
    #[test]
    fn every_instruction_set_model_transform_is_the_model() {
        let mut rng = Rng::new(9);
        let mut kappas: Vec<[f64; 3]> = (0..20_000)
            .map(|_| std::array::from_fn(|_| rng.range_f32(-3.0, 3.0) as f64 * 1.000_3))
            .collect();
        kappas.extend([
            [0.0; 3],
            [1.0, 0.0, 0.25],
            [-2.0, 0.5, -0.5],
            [1e-300, -1e-9, 0.499_999_999],
            [0.5, 1.5, -2.5],
            [7.0 + 1e-7, -0.0, 3.0],
        ]);
        let mut checked = 0;
        // sin(πκ) = ±sin(π·(κ − n)): the reduction is exact, where π·κ would round (and
        // sin(π·κ) lose relative digits near the integers ≠ 0).
        let sinc2 = |k: f64| {
            let r = k - k.round();
            let sin = (std::f64::consts::PI * r).sin().abs();
            if k == 0.0 {
                1.0
            } else {
                (sin / (std::f64::consts::PI * k)).powi(2)
            }
        };
        for model in VoxelModel::ALL {
            for &kappa in &kappas {
                let want = match model {
                    VoxelModel::Linear => Some(kappa.iter().map(|&k| sinc2(k)).product()),
                    _ => model.transform(kappa),
                };
                // The model's own transform to the rounding of π·κ.
                if let (Some(a), Some(b)) = (model.transform(kappa), want) {
                    assert!((a - b).abs() <= 1e-9 * b + 1e-30, "{model} {kappa:?}");
                }
                for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
                    let got = match isa {
                        #[cfg(target_arch = "x86_64")]
                        // SAFETY: available.
                        Isa::Avx2Fma => unsafe { Avx2::model_transform(model, kappa) },
                        #[cfg(all(target_arch = "x86_64", fvr_avx512))]
                        // SAFETY: available.
                        Isa::Avx512 => unsafe { Avx512::model_transform(model, kappa) },
                        #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
                        // SAFETY: available.
                        Isa::Neon => unsafe { Neon::model_transform(model, kappa) },
                        // SAFETY: Portable runs everywhere.
                        _ => unsafe { Portable::model_transform(model, kappa) },
                    };
                    // Portable is the model's own transform, to the rounding of π·κ.
                    // NEON has no sinc³ of its own: the model's transform, like Portable.
                    let bound = if matches!(isa, Isa::Portable | Isa::Neon) {
                        1e-9
                    } else {
                        1e-12
                    };
                    match (got, want) {
                        (Some(a), Some(b)) => assert!(
                            (a - b).abs() <= bound * b.abs() + 1e-30,
                            "{model} {kappa:?} {isa}: {a:e} against {b:e}"
                        ),
                        (a, b) => assert_eq!(a, b, "{model} {kappa:?} {isa}"),
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked >= 2 * kappas.len(), "{checked}");
    }

    /// Every instruction set's kernel weights are the kernel's, evaluated in f64
    /// ([`fvr_spectrum::Kernel::value`]), with the table's first tap: the direct evaluation
    /// to 2.5e-7 of the peak, the table to 1e-5 away from its last step (measured: below
    /// 1.5e-7 from es:4 up, 7e-6 for es:2 and es:3 near the edge, where √(1 − z²) makes ψ''
    /// large);
    /// every width the exponential of semicircle takes, at pads 1 (β at its smallest) to 4, at
    /// offsets spread over a grid interval and its end points, near grid index 0 and far from
    /// it; the other kernels (the table's) alike.
    #[test]
    fn every_instruction_set_weights_are_the_kernel() {
        use fvr_spectrum::Kernel;
        let mut rng = Rng::new(5);
        // Largest error of the table and of the direct evaluation.
        let mut worst = [0.0f64; 2];
        let mut checked = 0;
        macro_rules! widths {
            ($($w:literal)*) => {$({
                const W: usize = $w;
                let mut kernels: Vec<Kernel> = [1.0, 1.25, 1.5, 2.0, 3.0, 4.0]
                    .map(|sigma| Kernel::exp_semicircle(W, sigma))
                    .to_vec();
                kernels.push(Kernel::kaiser_bessel(W, 2.0));
                for kernel in kernels {
                    let table = KernelTable::new(kernel);
                    let peak = kernel.value(0.0);
                    let mut gs: Vec<f64> = (0..=64).map(|i| i as f64 / 64.0).collect();
                    gs.extend((0..200).map(|_| rng.range_f32(-300.0, 300.0) as f64));
                    gs.extend([0.5 - 1e-12, 1e5 + 0.375, -1e5 - 0.625]);
                    // Taps within the table's last step of the edge (and of the guard), and
                    // within rounding of a grid point or a half, for even and odd W.
                    let step = 1.0 / 8192.0;
                    gs.extend([step, -step, 0.5 + step, 0.5 - step, 3.0 + 1e-12, 2.5 - 1e-12]);
                    for g in gs {
                        let mut want = [0.0f32; W];
                        let first = table.weights::<W>(g, &mut want);
                        for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
                            // The same coordinate on every axis, and an unrelated one on y.
                            let gs = [g, 0.371, g];
                            let mut w = [[0.0f32; W]; 3];
                            let [wx, wy, wz] = &mut w;
                            let ws = [wx, wy, wz];
                            let firsts = match isa {
                                #[cfg(target_arch = "x86_64")]
                                // SAFETY: available.
                                Isa::Avx2Fma => unsafe { Avx2::weights::<W>(&table, gs, ws) },
                                #[cfg(all(target_arch = "x86_64", fvr_avx512))]
                                // SAFETY: available.
                                Isa::Avx512 => unsafe { Avx512::weights::<W>(&table, gs, ws) },
                                #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
                                // SAFETY: available.
                                Isa::Neon => unsafe { Neon::weights::<W>(&table, gs, ws) },
                                // SAFETY: Portable runs everywhere.
                                _ => unsafe { Portable::weights::<W>(&table, gs, ws) },
                            };
                            assert_eq!(firsts[0], first, "{kernel} g {g} {isa}");
                            assert_eq!(w[2], w[0], "{kernel} g {g} {isa}");
                            let mut want_y = [0.0f32; W];
                            let first_y = table.weights::<W>(0.371, &mut want_y);
                            assert_eq!(firsts[1], first_y, "{kernel} {isa}");
                            for (t, (&a, &b)) in w[1].iter().zip(&want_y).enumerate() {
                                assert!((a - b).abs() <= 2e-7 * peak as f32, "{kernel} y {t} {isa}");
                            }
                            let w = w[0];
                            let table_path = isa == Isa::Portable
                                || !matches!(kernel, Kernel::ExpSemicircle { .. });
                            let (bound, worst) = if table_path {
                                (1e-5, &mut worst[0])
                            } else {
                                (2.5e-7, &mut worst[1])
                            };
                            for (t, &x) in w.iter().enumerate() {
                                let x_t = g - (first + t as i64) as f64;
                                let exact = kernel.value(x_t);
                                // The kernel jumps by e^−β where it ends (the support's
                                // edge, less the exponential of semicircle's guard): an
                                // offset within f32 rounding of that may fall on either side.
                                let end = match kernel {
                                    Kernel::ExpSemicircle { .. } => {
                                        W as f64 / 2.0 - fvr_spectrum::ES_EDGE_GUARD
                                    }
                                    _ => W as f64 / 2.0,
                                };
                                if (end - x_t.abs()).abs() < 1e-6 {
                                    continue;
                                }
                                let err = (x as f64 - exact).abs() / peak;
                                *worst = worst.max(err);
                                assert!(
                                    err <= bound,
                                    "{kernel} g {g} tap {t} {isa}: {x} against {exact}"
                                );
                            }
                            checked += 1;
                        }
                    }
                }
            })*};
        }
        widths!(2 3 4 5 6 7 8 9 10 11 12 13 14 15 16);
        assert!(checked >= 15 * 7 * 268, "{checked}");
        eprintln!(
            "largest weight error, of the peak: table {:.2e}, direct {:.2e}",
            worst[0], worst[1]
        );
    }

    /// The run combine of every instruction set agrees with the portable combine of each
    /// point, for band counts on both sides of every register boundary (and past the widest
    /// unrolled run, 64 bands), runs of 0 to 9 points (quads and their remainders), and
    /// data ending right after the run (the last points read with masked loads) or going on.
    #[test]
    fn run_combines_agree_with_the_portable_point_combine() {
        let mut rng = Rng::new(23);
        let mut checked = 0;
        for bands in [
            1, 2, 3, 4, 5, 7, 8, 9, 15, 16, 17, 28, 31, 32, 33, 45, 48, 49, 63, 64, 65, 91,
        ] {
            let weights = RunWeights::duplicated(&random(bands, &mut rng));
            let wd = weights.wd();
            for points in 0..10 {
                for extra in [0, 1, 2 * bands + 13] {
                    let f = random(2 * bands * points + extra, &mut rng);
                    let want: Vec<Complex32> = f
                        .chunks_exact(2 * bands)
                        .take(points)
                        .map(|p| combine_portable(p, wd))
                        .collect();
                    for isa in Isa::ALL.into_iter().filter(|i| i.available()) {
                        let mut got = vec![Complex32::new(f32::NAN, 0.0); points];
                        match isa {
                            #[cfg(target_arch = "x86_64")]
                            // SAFETY: available.
                            Isa::Avx2Fma => unsafe { Avx2::combine_run(&f, &weights, &mut got) },
                            #[cfg(all(target_arch = "x86_64", fvr_avx512))]
                            // SAFETY: available.
                            Isa::Avx512 => unsafe { Avx512::combine_run(&f, &weights, &mut got) },
                            #[cfg(all(target_arch = "aarch64", target_feature = "neon"))]
                            // SAFETY: available.
                            Isa::Neon => unsafe { Neon::combine_run(&f, &weights, &mut got) },
                            // SAFETY: Portable runs everywhere.
                            _ => unsafe { Portable::combine_run(&f, &weights, &mut got) },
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
        assert!(checked >= 22 * 10 * 3, "{checked}");
    }
}
