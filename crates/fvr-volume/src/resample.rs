//! Oblique scans onto an LPS-aligned grid (trilinear), for [`Scan::to_lps_resampled`].

use crate::progress::{NoProgress, Progress};
use crate::scan::{LpsMapping, Samples, Scan};
use crate::{Volume, VolumeError, MAX_VOXELS};

/// How [`Scan::lps_volume`] placed a scan in LPS.
#[derive(Clone, Debug, PartialEq)]
pub enum LpsPlacement {
    /// Axis-aligned: samples moved, not interpolated ([`Scan::to_lps`]).
    Exact(LpsMapping),
    /// Oblique: resampled onto an LPS grid.
    Resampled(Resampling),
}

/// What [`Scan::to_lps_resampled`] did to an oblique scan.
#[derive(Clone, Debug, PartialEq)]
pub struct Resampling {
    /// Largest angle, in degrees, between a file index axis and its nearest patient axis.
    pub obliquity_degrees: f64,
    /// Isotropic spacing of the LPS grid: the smallest spacing of the source.
    pub spacing: f64,
    /// Dimensions of the LPS grid.
    pub dims: [usize; 3],
    /// Value given to grid points outside the source (the source's smallest sample).
    pub background: f32,
    /// LPS position (scanner frame) of the centre of the grid, equal to [`Scan::centre_lps`].
    pub centre_lps: [f64; 3],
}

/// Largest sine of the angle between a column of `m` and its nearest axis (NaN-free: a zero
/// column gives 0, which the mapping then refuses as degenerate).
fn max_sine(m: &[[f64; 3]; 3]) -> f64 {
    (0..3)
        .map(|c| {
            let col: [f64; 3] = std::array::from_fn(|r| m[r][c]);
            let n = (col[0] * col[0] + col[1] * col[1] + col[2] * col[2]).sqrt();
            if !n.is_finite() || n == 0.0 {
                return 0.0;
            }
            let u = col.iter().map(|v| (v / n).abs()).fold(0.0, f64::max);
            (1.0 - u * u).max(0.0).sqrt()
        })
        .fold(0.0, f64::max)
}

fn inverse(m: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if !det.is_finite() || det.abs() < 1e-300 {
        return None;
    }
    let c =
        |r0: usize, c0: usize, r1: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let adj = [
        [c(1, 1, 2, 2), -c(0, 1, 2, 2), c(0, 1, 1, 2)],
        [-c(1, 0, 2, 2), c(0, 0, 2, 2), -c(0, 0, 1, 2)],
        [c(1, 0, 2, 1), -c(0, 0, 2, 1), c(0, 0, 1, 1)],
    ];
    Some(adj.map(|row| row.map(|v| v / det)))
}

impl<S: Samples> Scan<S> {
    /// Whether [`Scan::to_lps`] refuses this scan as oblique (a degenerate direction matrix is
    /// not "oblique": it stays an error everywhere).
    pub fn is_oblique(&self) -> bool {
        max_sine(&self.index_to_lps()) > crate::OBLIQUE_TOLERANCE && self.lps_inverse().is_some()
    }

    /// Largest angle, in degrees, between an index axis and its nearest patient axis (in LPS).
    pub fn obliquity_degrees(&self) -> f64 {
        max_sine(&self.index_to_lps()).min(1.0).asin().to_degrees()
    }

    fn lps_inverse(&self) -> Option<[[f64; 3]; 3]> {
        inverse(&self.index_to_lps())
    }
}

impl Scan {
    /// The volume in LPS like [`Scan::to_lps`], but an oblique scan (beyond
    /// [`OBLIQUE_TOLERANCE`](crate::OBLIQUE_TOLERANCE)) is resampled instead of refused: see
    /// the crate docs ("Oblique scans").
    pub fn to_lps_resampled(&self) -> Result<Volume, VolumeError> {
        self.lps_volume(&NoProgress).map(|(v, _)| v)
    }

    /// Like [`Scan::to_lps_resampled`], consuming the scan (no copy when it is already in LPS
    /// index order).
    pub fn into_lps_resampled(self) -> Result<Volume, VolumeError> {
        if self.is_oblique() {
            self.to_lps_resampled()
        } else {
            self.into_lps()
        }
    }

    /// The volume in LPS and how it was obtained; resampling reports to `progress` (one unit
    /// per output slice).
    pub fn lps_volume(
        &self,
        progress: &dyn Progress,
    ) -> Result<(Volume, LpsPlacement), VolumeError> {
        if !self.is_oblique() {
            let map = self.lps_mapping()?;
            return Ok((self.to_lps()?, LpsPlacement::Exact(map)));
        }
        let m = self.index_to_lps();
        let minv = self.lps_inverse().ok_or_else(|| {
            VolumeError::format(self.path(), "singular direction matrix: cannot resample")
        })?;
        let src = &self.volume;
        let d = src.dims();
        let sp = src.spacing();
        let h = sp.iter().cloned().fold(f64::INFINITY, f64::min);
        // Bounding box (in LPS, relative to voxel (0,0,0)) of the source voxel centres.
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for corner in 0..8 {
            let ijk: [f64; 3] = std::array::from_fn(|a| {
                if corner >> a & 1 == 1 {
                    (d[a] - 1) as f64
                } else {
                    0.0
                }
            });
            for r in 0..3 {
                let v = m[r][0] * ijk[0] + m[r][1] * ijk[1] + m[r][2] * ijk[2];
                lo[r] = lo[r].min(v);
                hi[r] = hi[r].max(v);
            }
        }
        let mut dims = [0usize; 3];
        let mut start = [0.0; 3];
        let mut total: u64 = 1;
        for r in 0..3 {
            let n = ((hi[r] - lo[r]) / h - 1e-9).ceil().max(0.0) + 1.0;
            if !n.is_finite() || n > MAX_VOXELS as f64 {
                return Err(VolumeError::format(
                    self.path(),
                    "resampled grid is too large",
                ));
            }
            dims[r] = n as usize;
            total = total.saturating_mul(dims[r] as u64);
            // Centre the grid on the box centre (the source's centre).
            start[r] = 0.5 * (lo[r] + hi[r]) - (n - 1.0) / 2.0 * h;
        }
        if total > MAX_VOXELS {
            return Err(VolumeError::format(
                self.path(),
                format!("resampled grid {dims:?} has more than {MAX_VOXELS} voxels"),
            ));
        }
        let background = match src.value_range() {
            (lo, _) if lo.is_finite() => lo,
            _ => 0.0,
        };
        // Continuous source index of grid point (a, b, c): q = Minv · (start + h·(a,b,c)).
        let q0: [f64; 3] = std::array::from_fn(|r| (0..3).map(|k| minv[r][k] * start[k]).sum());
        let dq: [[f64; 3]; 3] =
            std::array::from_fn(|axis| std::array::from_fn(|r| minv[r][axis] * h));
        let plane = dims[0] * dims[1];
        let mut out = vec![background; total as usize];
        progress.begin("resampling oblique scan to LPS", dims[2] as u64);
        let threads = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
            .clamp(1, 16);
        let per = dims[2].div_ceil(threads).max(1);
        let data = src.data();
        let done = std::sync::atomic::AtomicU64::new(0);
        std::thread::scope(|s| {
            let mut handles = Vec::new();
            for (t, chunk) in out.chunks_mut(per * plane).enumerate() {
                let done = &done;
                handles.push(s.spawn(move || {
                    let c0 = t * per;
                    for (cz, slab) in chunk.chunks_mut(plane).enumerate() {
                        let c = (c0 + cz) as f64;
                        for b in 0..dims[1] {
                            let row = &mut slab[b * dims[0]..(b + 1) * dims[0]];
                            let base: [f64; 3] =
                                std::array::from_fn(|r| q0[r] + dq[1][r] * b as f64 + dq[2][r] * c);
                            for (a, o) in row.iter_mut().enumerate() {
                                let q: [f64; 3] =
                                    std::array::from_fn(|r| base[r] + dq[0][r] * a as f64);
                                if let Some(v) = trilinear(data, d, q) {
                                    *o = v;
                                }
                            }
                        }
                        done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    }
                }));
            }
            // Report from this thread while the workers run.
            let mut reported = 0;
            loop {
                let now = done.load(std::sync::atomic::Ordering::Relaxed);
                if now > reported {
                    progress.advance(now - reported);
                    reported = now;
                }
                if handles.iter().all(|h| h.is_finished()) {
                    let now = done.load(std::sync::atomic::Ordering::Relaxed);
                    progress.advance(now - reported);
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
        });
        progress.end();
        let vol = Volume::new(dims, [h; 3], out)
            .map_err(|e| VolumeError::format(self.path(), e.to_string()))?;
        let obliquity = max_sine(&m).min(1.0).asin().to_degrees();
        Ok((
            vol,
            LpsPlacement::Resampled(Resampling {
                obliquity_degrees: obliquity,
                spacing: h,
                dims,
                background,
                centre_lps: self.centre_lps(),
            }),
        ))
    }
}

/// Trilinear interpolation at continuous index `q`; points up to half a voxel outside the
/// voxel-centre box take the border value, points further out give `None`.
#[inline]
fn trilinear(data: &[f32], d: [usize; 3], q: [f64; 3]) -> Option<f32> {
    let mut i0 = [0usize; 3];
    let mut f = [0.0f64; 3];
    for a in 0..3 {
        let n = d[a] as f64;
        if !(q[a] >= -0.5 && q[a] <= n - 0.5) {
            return None;
        }
        let x = q[a].clamp(0.0, n - 1.0);
        let i = (x.floor() as usize).min(d[a].saturating_sub(2));
        i0[a] = i;
        f[a] = if d[a] == 1 { 0.0 } else { x - i as f64 };
    }
    let nx = d[0];
    let nxy = d[0] * d[1];
    let step = |a: usize| if d[a] > 1 { 1 } else { 0 };
    let (sx, sy, sz) = (step(0), step(1) * nx, step(2) * nxy);
    let base = i0[0] + nx * i0[1] + nxy * i0[2];
    let v = |o: usize| data[base + o] as f64;
    let c00 = v(0) * (1.0 - f[0]) + v(sx) * f[0];
    let c10 = v(sy) * (1.0 - f[0]) + v(sy + sx) * f[0];
    let c01 = v(sz) * (1.0 - f[0]) + v(sz + sx) * f[0];
    let c11 = v(sz + sy) * (1.0 - f[0]) + v(sz + sy + sx) * f[0];
    let c0 = c00 * (1.0 - f[1]) + c10 * f[1];
    let c1 = c01 * (1.0 - f[1]) + c11 * f[1];
    Some((c0 * (1.0 - f[2]) + c1 * f[2]) as f32)
}
