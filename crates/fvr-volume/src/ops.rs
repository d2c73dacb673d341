//! Volume operations of `fvr ingest`: windowing, cropping, downsampling and resizing.
//!
//! All work on a [`Volume`] in LPS order and keep the geometry contract (the result is again
//! centred on the origin). Cropping and the filters change the extent or spacing, never the
//! orientation.

use crate::progress::Progress;
use crate::{Volume, VolumeError};

/// Clamps every sample to `[lo, hi]` (NaN samples become `lo`).
pub fn window(vol: &mut Volume, lo: f32, hi: f32) -> Result<(), VolumeError> {
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(VolumeError::Invalid(format!(
            "window {lo},{hi}: need finite MIN < MAX"
        )));
    }
    for v in vol.data_mut() {
        *v = if v.is_nan() { lo } else { v.clamp(lo, hi) };
    }
    Ok(())
}

/// A box of voxels: for each axis the half-open index range `start..end`.
pub type CropBox = [[usize; 2]; 3];

/// The default background threshold of [`auto_crop_box`]: the minimum plus 1 % of the value
/// range.
pub fn default_background(vol: &Volume) -> f32 {
    let (lo, hi) = vol.value_range();
    if !lo.is_finite() || !hi.is_finite() {
        return 0.0;
    }
    lo + 0.01 * (hi - lo)
}

/// The bounding box of the voxels above `threshold` (the background is every voxel at or
/// below it, NaN included); `None` when there are none.
pub fn auto_crop_box(vol: &Volume, threshold: f32) -> Option<CropBox> {
    let d = vol.dims();
    let mut lo = [usize::MAX; 3];
    let mut hi = [0usize; 3];
    let data = vol.data();
    for k in 0..d[2] {
        for j in 0..d[1] {
            let row = &data[d[0] * (j + d[1] * k)..d[0] * (j + 1 + d[1] * k)];
            let first = row.iter().position(|&v| v > threshold);
            if let Some(i0) = first {
                let i1 = row.iter().rposition(|&v| v > threshold).unwrap_or(i0);
                lo[0] = lo[0].min(i0);
                hi[0] = hi[0].max(i1);
                lo[1] = lo[1].min(j);
                hi[1] = hi[1].max(j);
                lo[2] = lo[2].min(k);
                hi[2] = hi[2].max(k);
            }
        }
    }
    if lo[0] == usize::MAX {
        return None;
    }
    Some(std::array::from_fn(|a| [lo[a], hi[a] + 1]))
}

/// The samples inside `b` (half-open ranges, each within the volume and non-empty).
pub fn crop(vol: &Volume, b: &CropBox) -> Result<Volume, VolumeError> {
    let d = vol.dims();
    for a in 0..3 {
        if b[a][0] >= b[a][1] || b[a][1] > d[a] {
            return Err(VolumeError::Invalid(format!(
                "crop range {}:{} on axis {} is empty or outside 0:{}",
                b[a][0],
                b[a][1],
                ["x", "y", "z"][a],
                d[a]
            )));
        }
    }
    let nd: [usize; 3] = std::array::from_fn(|a| b[a][1] - b[a][0]);
    let mut out = Vec::with_capacity(nd.iter().product());
    for k in b[2][0]..b[2][1] {
        for j in b[1][0]..b[1][1] {
            let s = vol.index(b[0][0], j, k);
            out.extend_from_slice(&vol.data()[s..s + nd[0]]);
        }
    }
    Ok(Volume::new(nd, vol.spacing(), out)?)
}

/// Box-filter downsampling by an integer factor `f`: each output voxel is the mean of an
/// `f×f×f` block (blocks cut by the far faces average the voxels they have); output dims
/// `⌈N/f⌉`, spacing `f·s`. Reports one unit per output slice.
pub fn downsample(vol: &Volume, f: usize, progress: &dyn Progress) -> Result<Volume, VolumeError> {
    if f == 0 {
        return Err(VolumeError::Invalid(
            "downsampling factor must be >= 1".into(),
        ));
    }
    if f == 1 {
        return Ok(vol.clone());
    }
    let d = vol.dims();
    let nd: [usize; 3] = std::array::from_fn(|a| d[a].div_ceil(f));
    let sp = vol.spacing();
    let mut out = Vec::with_capacity(nd.iter().product());
    progress.begin("downsampling", nd[2] as u64);
    let mut acc = vec![0.0f64; nd[0]];
    let mut cnt = vec![0u32; nd[0]];
    for ok in 0..nd[2] {
        for oj in 0..nd[1] {
            acc.iter_mut().for_each(|v| *v = 0.0);
            cnt.iter_mut().for_each(|v| *v = 0);
            for k in ok * f..((ok + 1) * f).min(d[2]) {
                for j in oj * f..((oj + 1) * f).min(d[1]) {
                    let s = vol.index(0, j, k);
                    for (i, &v) in vol.data()[s..s + d[0]].iter().enumerate() {
                        acc[i / f] += v as f64;
                        cnt[i / f] += 1;
                    }
                }
            }
            out.extend(acc.iter().zip(&cnt).map(|(&a, &c)| (a / c as f64) as f32));
        }
        progress.advance(1);
    }
    progress.end();
    Ok(Volume::new(
        nd,
        std::array::from_fn(|a| sp[a] * f as f64),
        out,
    )?)
}

/// Resizes so that the longest side has `n` voxels (the others scaled by the same factor and
/// rounded, at least 1), with the same physical extent (`N·s` per axis). Each axis is
/// resampled separately with a triangle (tent) filter whose width is stretched by the
/// reduction factor when shrinking — an antialiasing low-pass that, unlike windowed-sinc
/// filters, never overshoots, so the output stays inside the input's value range. Reports one
/// unit per axis pass slice.
pub fn resize(vol: &Volume, n: usize, progress: &dyn Progress) -> Result<Volume, VolumeError> {
    if n == 0 {
        return Err(VolumeError::Invalid("--resize must be >= 1".into()));
    }
    let d = vol.dims();
    let longest = *d.iter().max().unwrap_or(&1);
    if longest == n {
        return Ok(vol.clone());
    }
    let scale = n as f64 / longest as f64;
    let nd: [usize; 3] = std::array::from_fn(|a| ((d[a] as f64 * scale).round() as usize).max(1));
    let total: u64 = nd.iter().map(|&v| v as u64).product();
    if total > crate::MAX_VOXELS {
        return Err(VolumeError::Invalid(format!(
            "resize to {nd:?} exceeds {} voxels",
            crate::MAX_VOXELS
        )));
    }
    let sp = vol.spacing();
    let spacing: [f64; 3] = std::array::from_fn(|a| sp[a] * d[a] as f64 / nd[a] as f64);
    progress.begin("resizing", (nd[0] + nd[1] + nd[2]) as u64);
    let mut cur_dims = d;
    let mut cur = vol.data().to_vec();
    for axis in 0..3 {
        if nd[axis] != cur_dims[axis] {
            let (next, next_dims) = resample_axis(&cur, cur_dims, axis, nd[axis]);
            cur = next;
            cur_dims = next_dims;
        }
        progress.advance(nd[axis] as u64);
    }
    progress.end();
    Ok(Volume::new(nd, spacing, cur)?)
}

/// Filter taps of output sample `o` along an axis of `n_in` samples resized to `n_out`.
fn taps(n_in: usize, n_out: usize) -> Vec<(usize, Vec<f32>)> {
    let ratio = n_in as f64 / n_out as f64; // input samples per output sample
    let width = ratio.max(1.0); // tent half-width in input samples
    (0..n_out)
        .map(|o| {
            let centre = (o as f64 + 0.5) * ratio - 0.5;
            let lo = ((centre - width).floor() as i64 + 1).max(0) as usize;
            let hi = ((centre + width).ceil() as i64 - 1)
                .min(n_in as i64 - 1)
                .max(0) as usize;
            let mut w: Vec<f64> = (lo..=hi)
                .map(|i| (1.0 - (i as f64 - centre).abs() / width).max(0.0))
                .collect();
            let sum: f64 = w.iter().sum();
            if sum <= 0.0 {
                // Centre outside the samples: nearest sample.
                let near = centre.round().clamp(0.0, (n_in - 1) as f64) as usize;
                return (near, vec![1.0]);
            }
            w.iter_mut().for_each(|v| *v /= sum);
            (lo, w.into_iter().map(|v| v as f32).collect())
        })
        .collect()
}

fn resample_axis(data: &[f32], d: [usize; 3], axis: usize, n_out: usize) -> (Vec<f32>, [usize; 3]) {
    let t = taps(d[axis], n_out);
    let mut nd = d;
    nd[axis] = n_out;
    let stride = [1, d[0], d[0] * d[1]][axis];
    let nstride = [1, nd[0], nd[0] * nd[1]][axis];
    let mut out = vec![0.0f32; nd.iter().product()];
    // Iterate over all lines along `axis`.
    let (oa, ob) = match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    for b in 0..d[ob] {
        for a in 0..d[oa] {
            let mut idx_in = [0usize; 3];
            idx_in[oa] = a;
            idx_in[ob] = b;
            let base_in = idx_in[0] + d[0] * (idx_in[1] + d[1] * idx_in[2]);
            let base_out = idx_in[0] + nd[0] * (idx_in[1] + nd[1] * idx_in[2]);
            for (o, (lo, w)) in t.iter().enumerate() {
                let mut s = 0.0f64;
                for (k, &wk) in w.iter().enumerate() {
                    s += wk as f64 * data[base_in + (lo + k) * stride] as f64;
                }
                out[base_out + o * nstride] = s as f32;
            }
        }
    }
    (out, nd)
}
