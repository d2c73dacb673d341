//! Sampling a half spectrum on the slice plane: kernel weights, tap planning and reading.
//!
//! `Sampler::plan` locates and weights a sample's taps and hints their rows to the cache; the
//! sample is read LOOKAHEAD samples later, while later samples are being planned. Hinting the
//! taps well before reading them lets the memory loads of many samples overlap instead of
//! waiting on one another, which is what limits a slicer whose spectrum is far larger than
//! the caches.
//!
//! The sampler is generic over the kernel width `W` so that every per-tap loop has a
//! compile-time trip count (unrolled, no bounds checks, weights in registers); `render`
//! dispatches once per view on the kernel's width.

use fvr_spectrum::{Kernel, SpectrumSource};
use rustfft::num_complex::Complex32;

/// Views complex values as their interleaved (re, im) floats.
#[inline]
pub(crate) fn as_floats(c: &[Complex32]) -> &[f32] {
    // SAFETY: `Complex<f32>` is `#[repr(C)]` with fields `re` and `im` of type f32, so a slice
    // of n of them is 2n contiguous, aligned f32 values borrowed for the same lifetime.
    unsafe { std::slice::from_raw_parts(c.as_ptr().cast::<f32>(), c.len() * 2) }
}

/// Kernel weights by table lookup: the Kaiser–Bessel and exponential-of-semicircle kernels
/// cost a Bessel series or an exp and a sqrt per tap, which would dominate the slicer. ψ is
/// tabulated at TABLE_STEPS points per grid unit and interpolated linearly: the error is
/// below 1e-7 of the peak (h²/8·max|ψ''| with h = 1/4096), under f32 resolution.
pub struct KernelTable {
    kernel: Kernel,
    values: Vec<f32>,
    peak: f32,
}

const TABLE_STEPS: f64 = 4096.0;

impl KernelTable {
    pub fn new(kernel: Kernel) -> Self {
        let values = match kernel {
            Kernel::KaiserBessel { .. } | Kernel::ExpSemicircle { .. } => {
                let half = kernel.width() as f64 / 2.0;
                let n = (half * TABLE_STEPS).ceil() as usize + 2;
                // Normalised to a peak of 1 (a Kaiser–Bessel peak I₀(β) is ~1e5); `weights`
                // multiplies the peak back.
                let peak = kernel.value(0.0);
                (0..n)
                    .map(|i| (kernel.value(i as f64 / TABLE_STEPS) / peak) as f32)
                    .collect()
            }
            _ => Vec::new(),
        };
        KernelTable {
            kernel,
            values,
            peak: kernel.value(0.0) as f32,
        }
    }

    /// The first grid index of the taps [`weights`](Self::weights) gives for `g`.
    #[inline(always)]
    pub(crate) fn first_tap<const W: usize>(&self, g: f64) -> i64 {
        if W == 2 {
            if let Kernel::Linear = self.kernel {
                return floor_fast(g);
            }
        }
        if self.values.is_empty() {
            return self.kernel.first_tap(g);
        }
        -floor_fast(W as f64 / 2.0 - g) // ⌈g − W/2⌉, as Kernel::first_tap
    }

    /// As [`Kernel::weights`] for a kernel of width `W`, from the table where there is one.
    #[inline(always)]
    pub(crate) fn weights<const W: usize>(&self, g: f64, w: &mut [f32; W]) -> i64 {
        if W == 2 {
            if let Kernel::Linear = self.kernel {
                // The hot case of fast previews: two taps, no table. (`floor_fast` because
                // without SSE4.1 in the baseline target f64::floor is a libm call.)
                let f = floor_fast(g);
                let t = (g - f as f64) as f32;
                w[0] = 1.0 - t;
                w[1] = t;
                return f;
            }
        }
        if self.values.is_empty() {
            return self.kernel.weights(g, w);
        }
        let first = self.first_tap::<W>(g);
        let peak = self.peak;
        for (t, wt) in w.iter_mut().enumerate() {
            let x = (g - (first + t as i64) as f64).abs() * TABLE_STEPS;
            let i = x as usize;
            *wt = match (self.values.get(i), self.values.get(i + 1)) {
                (Some(&a), Some(&b)) => {
                    let f = (x - i as f64) as f32;
                    (a * (1.0 - f) + b * f) * peak
                }
                _ => 0.0,
            };
        }
        first
    }
}

/// ⌊x⌋ for |x| < 2^52 without a libm call.
#[inline(always)]
fn floor_fast(x: f64) -> i64 {
    let t = x as i64; // truncates toward zero
    t - ((t as f64) > x) as i64
}

/// Samples planned ahead of the one being read (see `Sampler::make_room`). Measured on
/// 256³ linear X-ray and 128³ contour L = 4 (BENCHMARKS.md): 8–24 are within noise of each
/// other, 64 and 128 were 10–20 % slower.
const LOOKAHEAD: usize = 16;

/// A sample whose taps are located and weighted, waiting to be read: rows `y` × `z` (already
/// wrapped into the periodic grid), columns `col..col + W` of each.
struct Planned<const W: usize> {
    /// Where the sample goes in the output slice.
    slot: usize,
    /// Phase, scale (and ½ for a Nyquist half) applied to the sample.
    factor: Complex32,
    /// The sample is the conjugate of the stored half's value at the mirrored frequency.
    conj: bool,
    /// First stored column of the x taps (halo included).
    col: usize,
    y: [usize; W],
    z: [usize; W],
    /// For a contiguous source: where tap row (z, y) starts (column `col` included).
    off: [[usize; W]; W],
    wx: [f32; W],
    wy: [f32; W],
    wz: [f32; W],
}

/// Samples a spectrum with its kernel of width `W` through a look-ahead window (see the module
/// docs).
pub(crate) struct Sampler<'a, S: SpectrumSource + ?Sized, const W: usize> {
    src: &'a S,
    /// The source's samples when it holds them in one slice.
    data: Option<&'a [Complex32]>,
    /// Values per stored row and per z plane.
    row_stride: usize,
    plane_stride: usize,
    bands: usize,
    table: &'a KernelTable,
    spacing: [f64; 3],
    padded: [f64; 3],
    halo: i64,
    n1: i64,
    n2: i64,
    /// Per-band weights of the view.
    weights: &'a [f32],
    /// The look-ahead window of planned samples, a ring starting at `head` once full.
    planned: Vec<Planned<W>>,
    head: usize,
    acc: Vec<f32>,
}

impl<'a, S: SpectrumSource + ?Sized, const W: usize> Sampler<'a, S, W> {
    pub(crate) fn new(src: &'a S, table: &'a KernelTable, weights: &'a [f32]) -> Self {
        let m = src.meta();
        debug_assert_eq!(m.kernel.width(), W);
        let row_stride = m.row_len() * m.band_count();
        Sampler {
            src,
            data: src.contiguous(),
            row_stride,
            plane_stride: row_stride * m.padded[1],
            bands: m.band_count(),
            table,
            spacing: m.spacing,
            padded: m.padded.map(|n| n as f64),
            halo: m.halo() as i64,
            n1: m.padded[1] as i64,
            n2: m.padded[2] as i64,
            weights,
            planned: Vec::with_capacity(LOOKAHEAD),
            head: 0,
            acc: vec![0.0; 2 * m.band_count()],
        }
    }

    /// Plans the sample at world frequency `k` (cycles per world unit) for `slot`: the value
    /// there is G(κ), κ_d = k_d·s_d, the DTFT of the voxels relative to the padded grid's
    /// origin, and zero outside the voxel grid's band (|κ_d| > ½), where the volume as a
    /// band-limited function has no content (such samples are not planned at all).
    #[inline(always)]
    pub(crate) fn plan(
        &mut self,
        k: [f64; 3],
        slot: usize,
        factor: Complex32,
        out: &mut [Complex32],
    ) {
        let Some((g, conj)) = grid_coordinates(k, self.spacing, self.padded) else {
            return;
        };
        let mut s = Planned {
            slot,
            factor,
            conj,
            col: 0,
            y: [0; W],
            z: [0; W],
            off: [[0; W]; W],
            wx: [0.0; W],
            wy: [0.0; W],
            wz: [0.0; W],
        };
        let fx = self.table.weights(g[0], &mut s.wx);
        let fy = self.table.weights(g[1], &mut s.wy);
        let fz = self.table.weights(g[2], &mut s.wz);
        s.col = (fx + self.halo) as usize;
        // Periodic wrap of the y and z taps, once per sample rather than once per tap row.
        for t in 0..W {
            s.y[t] = wrap(fy + t as i64, self.n1);
            s.z[t] = wrap(fz + t as i64, self.n2);
        }
        if let Some(data) = self.data {
            let run = W * self.bands;
            let col = s.col * self.bands;
            let ys: [usize; W] = s.y.map(|y| y * self.row_stride + col);
            for (offs, &z) in s.off.iter_mut().zip(&s.z) {
                let zo = z * self.plane_stride;
                for (off, &y) in offs.iter_mut().zip(&ys) {
                    *off = zo + y;
                    if let Some(values) = data.get(*off..*off + run) {
                        fvr_spectrum::prefetch_values(values);
                    }
                }
            }
        }
        self.make_room(out);
        self.push(s);
    }

    /// Reads the oldest planned sample into `out` if the look-ahead window is full, so the
    /// window stays LOOKAHEAD samples long: the taps of a sample are hinted to the cache that
    /// many samples before they are read, and reading one sample overlaps planning the next.
    #[inline(always)]
    fn make_room(&mut self, out: &mut [Complex32]) {
        if self.planned.len() == LOOKAHEAD {
            self.read(self.head, out);
        }
    }

    /// Puts a planned sample in the window (after `make_room`).
    #[inline(always)]
    fn push(&mut self, s: Planned<W>) {
        if self.planned.len() < LOOKAHEAD {
            self.planned.push(s);
        } else {
            self.planned[self.head] = s;
            self.head = (self.head + 1) % LOOKAHEAD;
        }
    }

    /// Reads every sample still in the window into `out`, oldest first.
    pub(crate) fn finish(&mut self, out: &mut [Complex32]) {
        for i in 0..self.planned.len() {
            self.read((self.head + i) % self.planned.len(), out);
        }
        self.planned.clear();
        self.head = 0;
    }

    /// Adds window entry `n`, Σ_b weights[b]·G_b times its factor, into its slot of `out`.
    #[inline(always)]
    fn read(&mut self, n: usize, out: &mut [Complex32]) {
        let s = &self.planned[n];
        let mut v = if self.weights.len() == 1 {
            read_one(self.src, self.data, s) * self.weights[0]
        } else {
            read_bands(self.src, self.data, s, self.weights, &mut self.acc)
        };
        if s.conj {
            v = v.conj();
        }
        out[s.slot] += v * s.factor;
    }
}

/// One band (X-ray): the sums stay in registers.
#[inline(always)]
fn read_one<S: SpectrumSource + ?Sized, const W: usize>(
    src: &S,
    data: Option<&[Complex32]>,
    s: &Planned<W>,
) -> Complex32 {
    let dot = |taps: &[Complex32]| {
        let mut r = Complex32::new(0.0, 0.0);
        for (tap, &wx) in taps.iter().zip(&s.wx) {
            r += tap * wx;
        }
        r
    };
    let mut v = Complex32::new(0.0, 0.0);
    for (t, &wz) in s.wz.iter().enumerate() {
        for (u, &wy) in s.wy.iter().enumerate() {
            let r = match data {
                Some(data) => dot(&data[s.off[t][u]..s.off[t][u] + W]),
                None => dot(&src.row(s.y[u], s.z[t])[s.col..s.col + W]),
            };
            v += r * (wy * wz);
        }
    }
    v
}

/// Several interleaved bands: re and im of every band accumulate as one contiguous f32 run in
/// `acc`, so each tap is a vectorisable multiply-add over 2·bands floats, and the band weights
/// are one dot product per sample.
#[inline(always)]
fn read_bands<S: SpectrumSource + ?Sized, const W: usize>(
    src: &S,
    data: Option<&[Complex32]>,
    s: &Planned<W>,
    weights: &[f32],
    acc: &mut [f32],
) -> Complex32 {
    let bands = weights.len();
    let run = 2 * bands;
    acc.fill(0.0);
    for (t, &wz) in s.wz.iter().enumerate() {
        for (u, &wy) in s.wy.iter().enumerate() {
            let wyz = wy * wz;
            if wyz == 0.0 {
                continue;
            }
            let mut add = |values: &[Complex32]| {
                for (tap, &wx) in as_floats(values).chunks_exact(run).zip(&s.wx) {
                    let wt = wx * wyz;
                    for (a, v) in acc.iter_mut().zip(tap) {
                        *a += wt * v;
                    }
                }
            };
            match data {
                Some(data) => add(&data[s.off[t][u]..s.off[t][u] + W * bands]),
                None => add(&src.row(s.y[u], s.z[t])[s.col * bands..(s.col + W) * bands]),
            }
        }
    }
    let mut v = Complex32::new(0.0, 0.0);
    for (pair, wb) in acc.chunks_exact(2).zip(weights) {
        v.re += pair[0] * wb;
        v.im += pair[1] * wb;
    }
    v
}

/// The stored-half grid coordinates of world frequency `k` (cycles per world unit), and
/// whether the value there is to be conjugated; None outside the voxel grid's band
/// (|κ_d| > ½, κ_d = k_d·s_d), where the volume as a band-limited function has no content.
#[inline(always)]
pub(crate) fn grid_coordinates(
    k: [f64; 3],
    spacing: [f64; 3],
    padded: [f64; 3],
) -> Option<([f64; 3], bool)> {
    let mut g = [0.0f64; 3];
    for d in 0..3 {
        let kappa = k[d] * spacing[d];
        if kappa.abs() > 0.5 + 1e-12 {
            return None;
        }
        g[d] = kappa * padded[d];
    }
    // Only kx ≥ 0 is stored: G(−κ) = conj G(κ) for a real volume.
    let conj = g[0] < 0.0;
    if conj {
        g = [-g[0], -g[1], -g[2]];
    }
    Some((g, conj))
}

/// `i` modulo `n`. Taps leave the grid by at most a kernel width, so one add or subtract
/// nearly always does; tiny grids (an axis of 1 or 2) take the division.
#[inline(always)]
pub(crate) fn wrap(i: i64, n: i64) -> usize {
    let j = if i < 0 {
        i + n
    } else {
        i - n * (i >= n) as i64
    };
    if (0..n).contains(&j) {
        j as usize
    } else {
        i.rem_euclid(n) as usize
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn floor_fast_matches_floor() {
        for x in [
            -2.5,
            -2.0,
            -1e-9,
            0.0,
            1e-9,
            0.5,
            1.0,
            3.999,
            1e6 + 0.5,
            -1e6 - 0.5,
        ] {
            assert_eq!(super::floor_fast(x), x.floor() as i64, "{x}");
        }
    }

    /// The table (and the linear fast path) give the same interpolant as direct evaluation.
    #[test]
    fn table_weights_match_direct_evaluation() {
        for kernel in [
            fvr_spectrum::Kernel::Linear,
            fvr_spectrum::Kernel::Cubic,
            fvr_spectrum::Kernel::exp_semicircle(7, 2.0),
            fvr_spectrum::Kernel::kaiser_bessel(6, 1.5),
        ] {
            let table = super::KernelTable::new(kernel);
            let w = kernel.width();
            for g in [0.0, 0.3, 5.5, 17.999, -3.25] {
                let (mut a, mut b) = (vec![0.0f32; w], vec![0.0f32; w]);
                let fa = match w {
                    2 => table.weights::<2>(g, (&mut a[..]).try_into().unwrap()),
                    4 => table.weights::<4>(g, (&mut a[..]).try_into().unwrap()),
                    6 => table.weights::<6>(g, (&mut a[..]).try_into().unwrap()),
                    7 => table.weights::<7>(g, (&mut a[..]).try_into().unwrap()),
                    _ => unreachable!(),
                };
                let fb = kernel.weights(g, &mut b);
                // Interpolate a test signal: on grid points linear may pick the other pair of
                // taps (with weights 1 and 0), so compare interpolated values, not weights.
                let interp = |first: i64, ws: &[f32]| -> f64 {
                    ws.iter()
                        .enumerate()
                        .map(|(t, &x)| x as f64 * (0.7 * (first + t as i64) as f64).cos())
                        .sum()
                };
                let peak = kernel.value(0.0);
                let (va, vb) = (interp(fa, &a), interp(fb, &b));
                assert!(
                    (va - vb).abs() < 1e-6 * peak,
                    "{kernel} g {g}: {va} vs {vb}"
                );
            }
        }
    }
}
