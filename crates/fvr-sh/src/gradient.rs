//! Gradients of a volume and the SH volumes V_lm = |∇ρ|² Y_lm(∇ρ/|∇ρ|) built from them.
//!
//! # Operators
//!
//! All operators are separable: a 1-D derivative kernel along the differentiated axis and
//! a 1-D smoothing kernel along the other two, applied in voxel units and then divided by
//! the voxel spacing of the differentiated axis, so gradients are in (value units) per
//! (world unit) and anisotropic spacing is honoured. Every kernel is normalised so that a
//! linear ramp gives its exact slope (derivative taps: Σ_t t·h(t) = 1; smoothing taps sum
//! to 1), and derivatives are evaluated in the paired form Σ_{t>0} h(t)(ρ[i+t] − ρ[i−t]),
//! which is *exactly* zero on a constant signal.
//!
//! * [`GradientOperator::Central`]: (ρ[i+1] − ρ[i−1]) / (2 s), no smoothing.
//! * [`GradientOperator::Sobel`]: the 3×3×3 Sobel operator, derivative [−1, 0, 1]/2 ⊗
//!   smoothing [1, 2, 1]/4 ⊗ [1, 2, 1]/4 (= the classical [−1,0,1]⊗[1,2,1]⊗[1,2,1] / 32).
//! * [`GradientOperator::Gaussian`]: derivative of a Gaussian of standard deviation σ
//!   voxels (the same σ in voxels along all three axes), taps at |t| ≤ ceil(3σ).
//!
//! # Borders
//!
//! Samples outside the volume are obtained by *linear extrapolation*: point reflection
//! through the border sample, ρ[−j] = 2ρ[0] − ρ[j] and ρ[n−1+j] = 2ρ[n−1] − ρ[n−1−j]
//! (repeated, with the corresponding linear drift, for kernels wider than the axis; an
//! axis of length 1 is extended by its constant value). Why this rule:
//!
//! * a constant volume gives exactly zero gradient everywhere, including the border voxels
//!   (so a constant volume renders to an all-zero contour image; zero extension would put a
//!   spurious step, i.e. a bright contour, around the box);
//! * an affine volume gives its exact gradient everywhere, including the border voxels
//!   (replicated borders would halve the slope there);
//! * for the central operator it is exactly the one-sided difference ρ[1] − ρ[0] (resp.
//!   ρ[n−1] − ρ[n−2]) at the border.
//!
//! The derivative along an axis of length 1 is therefore exactly 0.
//!
//! # Slabs
//!
//! [`gradient_slab`] and [`sh_volume_slab`] compute only the z slices of a range, reading
//! `radius()` slices on either side, so a later out-of-core FFT can consume the SH volumes
//! slab by slab without materialising them. Results do not depend on how z is split into
//! slabs (bit for bit). Working memory is about 24 · nx · ny · (slab depth + 2 · radius)
//! bytes for the filtered slices, plus 24 bytes per slab voxel for the f64 gradients
//! [`sh_volume_slab`] works from, plus the output. Both functions parallelise over z
//! slices with rayon.

use crate::error::ShError;
use crate::sh::{RealShBasis, MAX_LMAX};
use fvr_core::Volume;
use rayon::prelude::*;
use std::fmt;
use std::ops::Range;
use std::str::FromStr;

/// Largest accepted Gaussian σ in voxels (a kernel of radius 3·256 = 768 voxels is already
/// far beyond any sensible use; the limit stops typos from allocating absurd buffers).
pub const MAX_GAUSSIAN_SIGMA: f64 = 256.0;

/// How gradients are estimated from the samples (see the module docs). The default, where a
/// caller gives none (`--gradient`, a mode request, a prepare), is central differences.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum GradientOperator {
    /// Central differences (ρ[i+1] − ρ[i−1]) / (2 s).
    #[default]
    Central,
    /// Separable 3×3×3 Sobel: derivative ⊗ [1, 2, 1]/4 ⊗ [1, 2, 1]/4.
    Sobel,
    /// Derivative of Gaussian, separable, kernel radius ceil(3σ).
    Gaussian {
        /// Standard deviation in voxels (same along all axes).
        sigma: f64,
    },
}

impl fmt::Display for GradientOperator {
    /// The canonical string, which [`FromStr`] parses back: `central`, `sobel`, `gaussian:σ`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GradientOperator::Central => f.write_str("central"),
            GradientOperator::Sobel => f.write_str("sobel"),
            GradientOperator::Gaussian { sigma } => write!(f, "gaussian:{sigma}"),
        }
    }
}

impl FromStr for GradientOperator {
    type Err = ShError;

    /// Parses `central`, `sobel` or `gaussian:σ` (σ in voxels, finite, > 0 and at most
    /// [`MAX_GAUSSIAN_SIGMA`]). Names are case-insensitive; surrounding whitespace is ignored.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |reason: String| ShError::ParseGradientOperator {
            input: s.to_string(),
            reason,
        };
        let t = s.trim();
        let (name, arg) = match t.split_once(':') {
            Some((n, a)) => (n.trim(), Some(a.trim())),
            None => (t, None),
        };
        let name = name.to_ascii_lowercase();
        match (name.as_str(), arg) {
            ("central", None) => Ok(GradientOperator::Central),
            ("sobel", None) => Ok(GradientOperator::Sobel),
            ("central" | "sobel", Some(_)) => Err(err(format!("'{name}' takes no parameter"))),
            ("gaussian", None) => Err(err(
                "expected gaussian:<sigma in voxels>, e.g. gaussian:1.5".into(),
            )),
            ("gaussian", Some(a)) => {
                let sigma: f64 = a.parse().map_err(|_| {
                    err(format!(
                        "sigma '{a}' is not a number (expected gaussian:<sigma in voxels>)"
                    ))
                })?;
                let op = GradientOperator::Gaussian { sigma };
                op.validate().map_err(|e| err(e.to_string()))?;
                Ok(op)
            }
            _ => Err(err(
                "expected central, sobel or gaussian:<sigma in voxels>".into()
            )),
        }
    }
}

/// 1-D taps of an operator: derivative h(1..=rd) (h(−t) = −h(t), h(0) = 0) and smoothing
/// w(0..=rs) (w(−t) = w(t)).
#[derive(Clone, Debug)]
struct Kernels {
    deriv: Vec<f64>,
    smooth: Vec<f64>,
}

impl GradientOperator {
    /// Checks the parameters (σ finite, positive, ≤ [`MAX_GAUSSIAN_SIGMA`]).
    ///
    /// # Errors
    /// [`ShError::InvalidSigma`].
    pub fn validate(&self) -> Result<(), ShError> {
        if let GradientOperator::Gaussian { sigma } = *self {
            if !(sigma.is_finite() && sigma > 0.0 && sigma <= MAX_GAUSSIAN_SIGMA) {
                return Err(ShError::InvalidSigma {
                    sigma,
                    max: MAX_GAUSSIAN_SIGMA,
                });
            }
        }
        Ok(())
    }

    /// Kernel radius in voxels: how many neighbouring samples on each side a gradient
    /// reads along each axis (1 for central and Sobel, ceil(3σ) for Gaussian).
    pub fn radius(&self) -> usize {
        match *self {
            GradientOperator::Central | GradientOperator::Sobel => 1,
            GradientOperator::Gaussian { sigma } => ((3.0 * sigma).ceil() as usize).max(1),
        }
    }

    /// A bound of |∇ρ| where |ρ| ≤ 1 everywhere, for voxel spacing `spacing`: per axis the
    /// derivative taps' absolute sum over the spacing (the smoothing taps sum to 1).
    pub fn gain(&self, spacing: [f64; 3]) -> Result<f64, ShError> {
        let k = self.kernels()?;
        let deriv = 2.0 * k.deriv.iter().map(|h| h.abs()).sum::<f64>();
        let smooth = k.smooth[0].abs() + 2.0 * k.smooth[1..].iter().map(|w| w.abs()).sum::<f64>();
        let per_axis = deriv * smooth * smooth;
        Ok(spacing
            .iter()
            .map(|s| (per_axis / s).powi(2))
            .sum::<f64>()
            .sqrt())
    }

    fn kernels(&self) -> Result<Kernels, ShError> {
        self.validate()?;
        Ok(match *self {
            GradientOperator::Central => Kernels {
                deriv: vec![0.5],
                smooth: vec![1.0],
            },
            GradientOperator::Sobel => Kernels {
                deriv: vec![0.5],
                smooth: vec![0.5, 0.25],
            },
            GradientOperator::Gaussian { sigma } => {
                let r = self.radius();
                let s2 = 2.0 * sigma * sigma;
                // Exponents taken relative to t = 1 (derivative) and t = 0 (smoothing), so a
                // tiny σ cannot underflow every tap to zero: σ → 0 tends to central
                // differences with no smoothing.
                let d: Vec<f64> = (1..=r)
                    .map(|t| {
                        let tf = t as f64;
                        tf * (-(tf * tf - 1.0) / s2).exp()
                    })
                    .collect();
                let dn: f64 = 2.0
                    * d.iter()
                        .enumerate()
                        .map(|(i, h)| (i + 1) as f64 * h)
                        .sum::<f64>();
                let w: Vec<f64> = (0..=r)
                    .map(|t| {
                        let tf = t as f64;
                        (-(tf * tf) / s2).exp()
                    })
                    .collect();
                let wn = w[0] + 2.0 * w[1..].iter().sum::<f64>();
                Kernels {
                    deriv: d.iter().map(|h| h / dn).collect(),
                    smooth: w.iter().map(|v| v / wn).collect(),
                }
            }
        })
    }
}

/// Where an out-of-range index p of an axis of length n takes its value from (see the
/// module docs): `value = base + drift · (v[n−1] − v[0])`, `base = v[q]` or, with a pivot,
/// `2 v[pivot] − v[q]`.
#[derive(Clone, Copy, Debug)]
struct Ext {
    q: usize,
    pivot: Option<usize>,
    drift: f64,
}

fn ext(p: isize, n: usize) -> Ext {
    let plain = |q: usize| Ext {
        q,
        pivot: None,
        drift: 0.0,
    };
    if n == 1 {
        return plain(0);
    }
    let ni = n as isize;
    if (0..ni).contains(&p) {
        return plain(p as usize);
    }
    let period = 2 * (ni - 1);
    if (-(ni - 1)..0).contains(&p) {
        return Ext {
            q: (-p) as usize,
            pivot: Some(0),
            drift: 0.0,
        };
    }
    if (ni..=period).contains(&p) {
        return Ext {
            q: (period - p) as usize,
            pivot: Some(n - 1),
            drift: 0.0,
        };
    }
    let q0 = p.rem_euclid(period);
    let t = (p - q0) / period;
    let mut e = if q0 < ni {
        plain(q0 as usize)
    } else {
        Ext {
            q: (period - q0) as usize,
            pivot: Some(n - 1),
            drift: 0.0,
        }
    };
    e.drift = 2.0 * t as f64;
    e
}

#[inline]
fn ext_value(e: Ext, n: usize, v: impl Fn(usize) -> f64) -> f64 {
    let base = match e.pivot {
        None => v(e.q),
        Some(p) => 2.0 * v(p) - v(e.q),
    };
    if e.drift == 0.0 {
        base
    } else {
        base + e.drift * (v(n - 1) - v(0))
    }
}

/// Paired derivative at buf[c]: Σ_t h(t)(buf[c+t] − buf[c−t]).
#[inline]
fn apply_deriv(h: &[f64], buf: &[f64], c: usize) -> f64 {
    let mut acc = 0.0;
    for (i, &ht) in h.iter().enumerate() {
        let t = i + 1;
        acc += ht * (buf[c + t] - buf[c - t]);
    }
    acc
}

/// Paired smoothing at buf[c]: w(0) buf[c] + Σ_t w(t)(buf[c+t] + buf[c−t]).
#[inline]
fn apply_smooth(w: &[f64], buf: &[f64], c: usize) -> f64 {
    let mut acc = w[0] * buf[c];
    for (t, &wt) in w.iter().enumerate().skip(1) {
        acc += wt * (buf[c + t] + buf[c - t]);
    }
    acc
}

#[derive(Clone, Copy)]
enum Pass {
    Deriv,
    Smooth,
}

/// Filters every line of a plane (`nx` × `ny`, x fastest) along x (`along_y = false`) or y.
fn filter_plane(
    k: &Kernels,
    pass: Pass,
    src: &[f64],
    dst: &mut [f64],
    nx: usize,
    ny: usize,
    along_y: bool,
) {
    let taps: &[f64] = match pass {
        Pass::Deriv => &k.deriv,
        Pass::Smooth => &k.smooth,
    };
    let r = match pass {
        Pass::Deriv => taps.len(),
        Pass::Smooth => taps.len() - 1,
    };
    if r == 0 {
        dst.copy_from_slice(src);
        return;
    }
    let (n, lines, stride, line_step) = if along_y {
        (ny, nx, nx, 1)
    } else {
        (nx, ny, 1, nx)
    };
    let mut buf = vec![0.0; n + 2 * r];
    let exts: Vec<Ext> = (0..n + 2 * r)
        .map(|b| ext(b as isize - r as isize, n))
        .collect();
    for line in 0..lines {
        let off = line * line_step;
        let get = |i: usize| src[off + i * stride];
        for (b, &e) in buf.iter_mut().zip(&exts) {
            *b = ext_value(e, n, get);
        }
        for i in 0..n {
            dst[off + i * stride] = match pass {
                Pass::Deriv => apply_deriv(taps, &buf, i + r),
                Pass::Smooth => apply_smooth(taps, &buf, i + r),
            };
        }
    }
}

/// Validates a z range against a volume.
fn check_range(vol: &Volume, z: &Range<usize>) -> Result<(), ShError> {
    let nz = vol.dims()[2];
    if z.start >= z.end || z.end > nz {
        return Err(ShError::InvalidSlab {
            start: z.start,
            end: z.end,
            nz,
        });
    }
    Ok(())
}

/// Gradients (world units, f64) of the slices z in `z_range`, x fastest, then y, then z.
///
/// # Errors
/// [`ShError::InvalidSlab`] for an empty or out-of-range `z_range`; [`ShError::InvalidSigma`]
/// for an invalid Gaussian σ; [`ShError::OutOfMemory`] for a slab beyond this machine's memory.
pub fn gradient_slab_f64(
    vol: &Volume,
    op: &GradientOperator,
    z_range: Range<usize>,
) -> Result<Vec<[f64; 3]>, ShError> {
    check_range(vol, &z_range)?;
    let k = op.kernels()?;
    let [nx, ny, nz] = vol.dims();
    let [sx, sy, sz] = vol.spacing();
    let nxy = nx * ny;
    let data = vol.data();
    let rd = k.deriv.len();
    let rs = k.smooth.len() - 1;
    let rz = rd.max(rs);

    // Window of (possibly virtual) z positions the slab reads, and the real slices these
    // refer to through the border extension.
    let z0 = z_range.start as isize;
    let window: Vec<isize> = (z0 - rz as isize..z_range.end as isize + rz as isize).collect();
    let exts: Vec<Ext> = window.iter().map(|&p| ext(p, nz)).collect();
    let mut needed = vec![false; nz];
    for e in &exts {
        needed[e.q] = true;
        if let Some(p) = e.pivot {
            needed[p] = true;
        }
        if e.drift != 0.0 {
            needed[0] = true;
            needed[nz - 1] = true;
        }
    }
    let real: Vec<usize> = (0..nz).filter(|&q| needed[q]).collect();
    // Peak: three f64 planes per real slice, and the three f64 components of the output.
    let peak = 24 * nxy as u64 * (real.len() + z_range.len()) as u64;
    fvr_core::ensure_fits(peak, "the gradient field and its filtered planes")?;

    // Per real slice: a = Sy Dx ρ (→ gx), b = Dy Sx ρ (→ gy), c = Sy Sx ρ (→ gz), each
    // still to be filtered along z.
    let filtered: Vec<[Vec<f64>; 3]> = real
        .par_iter()
        .map(|&q| {
            let plane: Vec<f64> = data[q * nxy..(q + 1) * nxy]
                .iter()
                .map(|&v| v as f64)
                .collect();
            let mut dx = vec![0.0; nxy];
            let mut sxp = vec![0.0; nxy];
            filter_plane(&k, Pass::Deriv, &plane, &mut dx, nx, ny, false);
            filter_plane(&k, Pass::Smooth, &plane, &mut sxp, nx, ny, false);
            let mut a = vec![0.0; nxy];
            let mut b = vec![0.0; nxy];
            let mut c = vec![0.0; nxy];
            filter_plane(&k, Pass::Smooth, &dx, &mut a, nx, ny, true);
            filter_plane(&k, Pass::Deriv, &sxp, &mut b, nx, ny, true);
            filter_plane(&k, Pass::Smooth, &sxp, &mut c, nx, ny, true);
            [a, b, c]
        })
        .collect();
    let mut slot = vec![usize::MAX; nz];
    for (i, &q) in real.iter().enumerate() {
        slot[q] = i;
    }

    // Window planes: real ones borrowed, virtual ones built by the extension rule.
    let virt: Vec<Option<[Vec<f64>; 3]>> = window
        .par_iter()
        .zip(&exts)
        .map(|(&p, &e)| {
            if p >= 0 && (p as usize) < nz {
                return None;
            }
            Some(std::array::from_fn(|comp| {
                let get = |q: usize| &filtered[slot[q]][comp];
                (0..nxy).map(|v| ext_value(e, nz, |q| get(q)[v])).collect()
            }))
        })
        .collect();
    let plane_at = |w: usize, comp: usize| -> &[f64] {
        match &virt[w] {
            Some(p) => &p[comp],
            None => &filtered[slot[window[w] as usize]][comp],
        }
    };

    let nzs = z_range.len();
    let mut out = fvr_core::try_filled((nxy * nzs) as u64, [0.0f64; 3], "the gradient field")?;
    out.par_chunks_mut(nxy).enumerate().for_each(|(zi, dst)| {
        let c = zi + rz; // window index of this slice
        let a0 = plane_at(c, 0);
        let b0 = plane_at(c, 1);
        for (v, g) in dst.iter_mut().enumerate() {
            let mut gx = k.smooth[0] * a0[v];
            let mut gy = k.smooth[0] * b0[v];
            for t in 1..=rs {
                gx += k.smooth[t] * (plane_at(c + t, 0)[v] + plane_at(c - t, 0)[v]);
                gy += k.smooth[t] * (plane_at(c + t, 1)[v] + plane_at(c - t, 1)[v]);
            }
            let mut gz = 0.0;
            for t in 1..=rd {
                gz += k.deriv[t - 1] * (plane_at(c + t, 2)[v] - plane_at(c - t, 2)[v]);
            }
            *g = [gx / sx, gy / sy, gz / sz];
        }
    });
    Ok(out)
}

/// Gradients (world units, rounded to f32) of the slices z in `z_range`, x fastest, then y,
/// then z: element `i + nx·(j + ny·(z − z_range.start))` is the gradient at voxel (i, j, z).
///
/// # Errors
/// As [`gradient_slab_f64`].
pub fn gradient_slab(
    vol: &Volume,
    op: &GradientOperator,
    z_range: Range<usize>,
) -> Result<Vec<[f32; 3]>, ShError> {
    Ok(gradient_slab_f64(vol, op, z_range)?
        .into_iter()
        .map(|g| [g[0] as f32, g[1] as f32, g[2] as f32])
        .collect())
}

/// The gradient (world units) at one voxel, computed locally from its
/// (2·radius+1)³ neighbourhood with the same kernels and border rule as
/// [`gradient_slab_f64`] (equal to it up to rounding). Cost O(radius³).
///
/// # Errors
/// [`ShError::InvalidSigma`] for an invalid Gaussian σ.
///
/// # Panics
/// When the voxel is outside the volume.
pub fn gradient_at(
    vol: &Volume,
    op: &GradientOperator,
    voxel: [usize; 3],
) -> Result<[f64; 3], ShError> {
    let k = op.kernels()?;
    let [nx, ny, nz] = vol.dims();
    let [i, j, kz] = voxel;
    assert!(
        i < nx && j < ny && kz < nz,
        "gradient_at: voxel {voxel:?} outside {:?}",
        vol.dims()
    );
    let r = k.deriv.len().max(k.smooth.len() - 1);
    let w = 2 * r + 1;
    let c = r;
    // Neighbourhood values with the separable extension applied axis by axis.
    let ex: Vec<Ext> = (0..w)
        .map(|a| ext(i as isize + a as isize - r as isize, nx))
        .collect();
    let ey: Vec<Ext> = (0..w)
        .map(|a| ext(j as isize + a as isize - r as isize, ny))
        .collect();
    let ez: Vec<Ext> = (0..w)
        .map(|a| ext(kz as isize + a as isize - r as isize, nz))
        .collect();
    let val = |a: usize, b: usize, cc: usize| -> f64 {
        ext_value(ez[cc], nz, |zz| {
            ext_value(ey[b], ny, |yy| {
                ext_value(ex[a], nx, |xx| vol.get(xx, yy, zz) as f64)
            })
        })
    };
    let mut nb = vec![0.0; w * w * w];
    for cc in 0..w {
        for b in 0..w {
            for a in 0..w {
                nb[a + w * (b + w * cc)] = val(a, b, cc);
            }
        }
    }
    // Reduce along x, then y, then z (derivative or smoothing per component).
    let line = |f: &dyn Fn(usize) -> f64, pass: Pass| -> f64 {
        let buf: Vec<f64> = (0..w).map(f).collect();
        match pass {
            Pass::Deriv => apply_deriv(&k.deriv, &buf, c),
            Pass::Smooth => {
                if k.smooth.len() == 1 {
                    k.smooth[0] * buf[c]
                } else {
                    apply_smooth(&k.smooth, &buf, c)
                }
            }
        }
    };
    let comp = |px: Pass, py: Pass, pz: Pass| -> f64 {
        let mut plane_x = vec![0.0; w * w]; // indexed b + w·cc
        for cc in 0..w {
            for b in 0..w {
                plane_x[b + w * cc] = line(&|a| nb[a + w * (b + w * cc)], px);
            }
        }
        let mut col = vec![0.0; w];
        for (cc, v) in col.iter_mut().enumerate() {
            *v = line(&|b| plane_x[b + w * cc], py);
        }
        line(&|cc| col[cc], pz)
    };
    let [sx, sy, sz] = vol.spacing();
    Ok([
        comp(Pass::Deriv, Pass::Smooth, Pass::Smooth) / sx,
        comp(Pass::Smooth, Pass::Deriv, Pass::Smooth) / sy,
        comp(Pass::Smooth, Pass::Smooth, Pass::Deriv) / sz,
    ])
}

/// Fills `out` with the SH volumes V_lm = |∇ρ|² · Y_lm(∇ρ/|∇ρ|) of the slices z in
/// `z_range`, for each band (l, m) in `bands`.
///
/// Layout is band-major: band b's slab is the contiguous block
/// `out[b·S .. (b+1)·S]`, S = nx·ny·z_range.len(), x fastest within it, so each band's
/// slab can be handed to its own (out-of-core) FFT. Where ∇ρ = 0 every value is exactly 0
/// (the direction is undefined but the weight |∇ρ|² vanishes). Gradients are computed in
/// f64 (as [`gradient_slab_f64`]); only the stored values are rounded to f32.
///
/// # Errors
/// [`ShError::InvalidSlab`], [`ShError::InvalidSigma`], [`ShError::InvalidBand`] (|m| > l
/// or l > [`MAX_LMAX`]) and [`ShError::OutputLength`] when `out.len() != bands.len()·S`.
pub fn sh_volume_slab(
    vol: &Volume,
    op: &GradientOperator,
    bands: &[(usize, isize)],
    z_range: Range<usize>,
    out: &mut [f32],
) -> Result<(), ShError> {
    sh_volume_slab_scaled(vol, op, bands, z_range, out, 1.0)
}

/// [`sh_volume_slab`] with every value multiplied by `factor` in f64 before its rounding to
/// f32 (the 2^−2e of [`fvr_core::ValueScale`], which keeps |∇ρ|² of values near f32's limit
/// finite).
pub fn sh_volume_slab_scaled(
    vol: &Volume,
    op: &GradientOperator,
    bands: &[(usize, isize)],
    z_range: Range<usize>,
    out: &mut [f32],
    factor: f64,
) -> Result<(), ShError> {
    check_range(vol, &z_range)?;
    op.validate()?;
    for &(l, m) in bands {
        if m.unsigned_abs() > l || l > MAX_LMAX {
            return Err(ShError::InvalidBand { l, m });
        }
    }
    let [nx, ny, _] = vol.dims();
    let nxy = nx * ny;
    let nzs = z_range.len();
    let slab = nxy * nzs;
    let expected = bands.len() * slab;
    if out.len() != expected {
        return Err(ShError::OutputLength {
            got: out.len(),
            expected,
        });
    }
    if bands.is_empty() {
        return Ok(());
    }
    let grads = gradient_slab_f64(vol, op, z_range)?;
    let lmax = bands.iter().map(|b| b.0).max().unwrap_or(0);
    let basis = RealShBasis::new(lmax);
    let idx: Vec<usize> = bands.iter().map(|&(l, m)| crate::sh_index(l, m)).collect();

    // Regroup the band-major output into, per z slice, one mutable plane per band, so the
    // slices can be filled in parallel without unsafe code.
    let mut per_slice: Vec<Vec<&mut [f32]>> =
        (0..nzs).map(|_| Vec::with_capacity(bands.len())).collect();
    for band in out.chunks_mut(slab) {
        for (zi, plane) in band.chunks_mut(nxy).enumerate() {
            per_slice[zi].push(plane);
        }
    }
    per_slice
        .into_par_iter()
        .enumerate()
        .for_each(|(zi, mut planes)| {
            let mut y = vec![0.0; basis.len()];
            for v in 0..nxy {
                let g = grads[zi * nxy + v];
                let g2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
                if g2 == 0.0 {
                    for p in planes.iter_mut() {
                        p[v] = 0.0;
                    }
                    continue;
                }
                let gn = g2.sqrt();
                basis.eval([g[0] / gn, g[1] / gn, g[2] / gn], &mut y);
                for (p, &ix) in planes.iter_mut().zip(&idx) {
                    p[v] = (g2 * y[ix] * factor) as f32;
                }
            }
        });
    Ok(())
}
