//! The speed/accuracy trade, by name or by bound: `--quality draft|balanced|exact` and
//! `--max-error E` pick the fastest measured kernel and pad whose predicted error is within
//! the bound; an explicit kernel and pad are taken as given.
//!
//! # The error model
//! A setting's predicted error is **twice the largest relative L2 distance measured** between
//! an image rendered with it and the exact image of the voxel model on the same grid, over
//! every mode, volume and view of `tools/accuracy.py`: X-ray; contours (k = 8 and k = 2 at
//! L = 4; central, Sobel and Gaussian gradients); shading (L = 2); the closed-form phantoms,
//! white noise (the worst case for interpolation) and every real scan of `../shared/data`,
//! three oblique views, both voxel models. The exact image is computed without fvr's code:
//! FINUFFT of the sample volume at 1e-12, weighted by the model's transform
//! (`formats/exr.md`, `fvrImagePeriod`); for the contour and shading modes the sample volume
//! is |g|²·f_L(n̂·d), built by the harness from the gradient operator's documented taps and the
//! Legendre truncation of the transfer function (the addition theorem in place of fvr's
//! spherical harmonics). So in contour and shaded modes the bound is on the image **of the
//! series that `--lmax`/`--tolerance` chose**: a named setting never changes L, and the
//! series' own truncation (BENCHMARKS.md, "Contour truncation") is not part of the
//! prediction. The predicted integral error is twice the largest relative error of the
//! image's sum measured the same way on densities (the zero-mean noise's X-ray image, whose
//! sum is ~0, is left out). The stores are deapodized `discrete` (format version 2), so the
//! spectrum's sample at the origin is exact for every kernel; what an image's integral still
//! misses is what a narrow kernel's aliasing spreads beyond the crop (linear: 2–5 %, es:4 at
//! pad 1.5: 3.8e-4). Settings over [`MAX_INTEGRAL_ERROR`] are never chosen by a bound. The
//! predictions are fitted by `tools/fit_error_model.py` from the harness CSV
//! (`docs/accuracy-harness.csv`), which also checks them on volumes left out of the fit. The
//! relative cost is the measured slice + inverse-FFT time per view against linear at pad 2,
//! contour L = 4 at 128³ (`tools/bench_settings.py`). BENCHMARKS.md ("Named settings") lists
//! both measurements and their commands.

use crate::error::{invalid, Result};
use fvr_spectrum::{Deapodization, KernelChoice};
use fvr_store::Precision;
use std::fmt;
use std::str::FromStr;

/// The named points on the trade.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Quality {
    /// Fast previews: relative error ≤ 2e-2.
    Draft,
    /// ≤ 1e-3: indistinguishable on screen.
    Balanced,
    /// ≤ 1e-5 (≤ 1e-4 on real scans, where an independent reference's own floor is ~3e-5).
    Exact,
}

impl Quality {
    pub const ALL: [Quality; 3] = [Quality::Draft, Quality::Balanced, Quality::Exact];

    pub fn name(self) -> &'static str {
        match self {
            Quality::Draft => "draft",
            Quality::Balanced => "balanced",
            Quality::Exact => "exact",
        }
    }

    /// The relative L2 error the setting promises.
    pub fn bound(self) -> f64 {
        match self {
            Quality::Draft => 2e-2,
            Quality::Balanced => 1e-3,
            Quality::Exact => 1e-5,
        }
    }
}

impl fmt::Display for Quality {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Quality {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Quality::ALL
            .into_iter()
            .find(|q| q.name() == s)
            .ok_or_else(|| format!("unknown quality '{s}': one of draft, balanced, exact"))
    }
}

/// How the user states the accuracy they need.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum AccuracyRequest {
    /// This kernel and pad (None: the default, or an input store's own), whatever their error.
    /// The default is [`fvr_spectrum::DEFAULT_KERNEL`] at [`crate::DEFAULT_PAD`].
    Explicit {
        kernel: Option<KernelChoice>,
        pad: Option<f64>,
    },
    /// A named setting.
    Quality(Quality),
    /// The fastest setting predicted within this relative L2 error.
    MaxError(f64),
    /// The defaults: `Explicit` with neither given.
    #[default]
    Default,
}

/// One measured setting of the error model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setting {
    pub kernel: KernelChoice,
    pub pad: f64,
    /// Predicted relative L2 error (see the module docs).
    pub predicted_error: f64,
    /// Predicted relative error of the image's integral.
    pub predicted_integral: f64,
    /// Slice cost per view relative to the linear kernel (measured, contour L = 4).
    pub relative_cost: f64,
}

impl Setting {
    /// Whether a bound `bound` admits this setting: predicted within it, and its image
    /// integral within [`MAX_INTEGRAL_ERROR`].
    pub fn admits(&self, bound: f64) -> bool {
        self.predicted_error <= bound && self.predicted_integral <= MAX_INTEGRAL_ERROR
    }
}

/// What a request resolved to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AccuracyChoice {
    pub kernel: KernelChoice,
    pub pad: f64,
    /// The model's prediction (None for a kernel and pad it has not measured).
    pub predicted_error: Option<f64>,
    /// The model's prediction of the integral's relative error.
    pub predicted_integral: Option<f64>,
    /// The bound asked for (None for an explicit kernel and pad).
    pub bound: Option<f64>,
}

impl AccuracyChoice {
    /// Whether f16 store samples keep the bound: only for a setting whose f16 store is
    /// measured (`F16_SETTINGS`) and admitted there; never for an explicit kernel and pad,
    /// which promise nothing.
    pub fn f16_keeps_bound(&self) -> bool {
        self.bound
            .is_some_and(|b| f16_setting_of(self.kernel, self.pad).is_some_and(|s| s.admits(b)))
    }

    /// The precision of a store prepared for this choice: the one asked for, else f16 where
    /// the bound allows it (half the bytes), else f32. Asking for f16 under a bound it cannot
    /// keep is refused.
    pub fn precision(&self, asked: Option<Precision>) -> Result<Precision> {
        match (asked, self.bound) {
            (Some(Precision::F16), Some(b)) if !self.f16_keeps_bound() => {
                let why = match f16_setting_of(self.kernel, self.pad) {
                    Some(s) => format!(
                        "predicted at {:.1e} (integral {:.1e}) with f16 samples",
                        s.predicted_error, s.predicted_integral
                    ),
                    None => "not measured with f16 samples".to_string(),
                };
                Err(invalid(format!(
                    "--precision f16: kernel {} pad {} is {why}: it cannot then keep the \
                     bound {b:.0e}; use f32",
                    self.kernel, self.pad
                )))
            }
            (Some(p), _) => Ok(p),
            (None, _) if self.f16_keeps_bound() => Ok(Precision::F16),
            (None, _) => Ok(Precision::F32),
        }
    }

    /// A line for logs: what was chosen and why.
    pub fn summary(&self) -> String {
        let pred = match self.predicted_error {
            Some(e) => format!("predicted error {e:.1e}"),
            None => "error not modelled".to_string(),
        };
        match self.bound {
            Some(b) => format!(
                "kernel {} pad {} ({pred}, bound {b:.0e})",
                self.kernel, self.pad
            ),
            None => format!("kernel {} pad {} ({pred})", self.kernel, self.pad),
        }
    }
}

/// The largest relative error of the image's integral a bound accepts: no setting chosen by
/// name or bound biases the image's total.
pub const MAX_INTEGRAL_ERROR: f64 = 1e-3;

/// The smallest error a bound may ask for: f32 spectra and images hold about 1e-7 of the
/// peak, and the error model is measured down to its best setting.
pub fn min_error() -> f64 {
    SETTINGS
        .iter()
        .map(|s| s.predicted_error)
        .fold(f64::INFINITY, f64::min)
}

/// The model's entry for an f16 store of a kernel and pad, if measured.
pub fn f16_setting_of(kernel: KernelChoice, pad: f64) -> Option<&'static Setting> {
    entry(F16_SETTINGS, kernel, pad)
}

/// The model's entry for a kernel and pad, if measured.
pub fn setting_of(kernel: KernelChoice, pad: f64) -> Option<&'static Setting> {
    entry(SETTINGS, kernel, pad)
}

fn entry(table: &'static [Setting], kernel: KernelChoice, pad: f64) -> Option<&'static Setting> {
    table
        .iter()
        .find(|s| s.kernel == kernel && (s.pad - pad).abs() < 1e-9)
}

/// Costs within this factor of the cheapest are a tie: the measured slice times of one cell
/// vary by up to ~1.5× from run to run on a shared host (BENCHMARKS.md), so among them the
/// smaller store wins (`store_size`: it reads and caches in less, and a smaller pad also
/// prepares faster).
pub const COST_TIE: f64 = 1.5;

/// The relative size of the store a setting prepares under `bound`: pad³ times the bytes of a
/// sample, 4 with f16 samples (where their measurement, [`F16_SETTINGS`], admits the bound,
/// as [`AccuracyChoice::precision`] then writes them), else 8.
pub fn store_size(s: &Setting, bound: f64) -> f64 {
    let f16 = f16_setting_of(s.kernel, s.pad).is_some_and(|h| h.admits(bound));
    s.pad.powi(3) * if f16 { 4.0 } else { 8.0 }
}

/// The fastest measured setting predicted within `bound` whose image integral stays within
/// [`MAX_INTEGRAL_ERROR`]: the cheapest, or among settings within [`COST_TIE`] of it the one
/// with the smallest store (`store_size`; then the cheaper).
pub fn fastest_within(bound: f64) -> Result<&'static Setting> {
    if !(bound.is_finite() && bound > 0.0) {
        return Err(invalid(format!(
            "--max-error must be a positive number, got {bound}"
        )));
    }
    let eligible: Vec<&Setting> = SETTINGS.iter().filter(|s| s.admits(bound)).collect();
    let cheapest = eligible
        .iter()
        .map(|s| s.relative_cost)
        .fold(f64::INFINITY, f64::min);
    eligible
        .into_iter()
        .filter(|s| s.relative_cost <= COST_TIE * cheapest)
        .min_by(|a, b| {
            (store_size(a, bound), a.relative_cost)
                .partial_cmp(&(store_size(b, bound), b.relative_cost))
                .expect("finite pads and costs")
        })
        .ok_or_else(|| {
            invalid(format!(
                "--max-error {bound:e} is below what f32 spectra hold: the most accurate \
                 measured setting is predicted at {:.1e}",
                min_error()
            ))
        })
}

impl AccuracyRequest {
    /// The bound asked for, if any.
    pub fn bound(&self) -> Option<f64> {
        match *self {
            AccuracyRequest::Quality(q) => Some(q.bound()),
            AccuracyRequest::MaxError(e) => Some(e),
            _ => None,
        }
    }

    /// The kernel and pad to use, with the prediction.
    pub fn resolve(&self) -> Result<AccuracyChoice> {
        let s = match *self {
            AccuracyRequest::Default => {
                return AccuracyRequest::Explicit {
                    kernel: None,
                    pad: None,
                }
                .resolve()
            }
            AccuracyRequest::Explicit { kernel, pad } => {
                let kernel = kernel.unwrap_or(fvr_spectrum::DEFAULT_KERNEL);
                let pad = pad.unwrap_or(crate::DEFAULT_PAD);
                crate::check_pad(pad)?;
                let s = setting_of(kernel, pad);
                return Ok(AccuracyChoice {
                    kernel,
                    pad,
                    predicted_error: s.map(|s| s.predicted_error),
                    predicted_integral: s.map(|s| s.predicted_integral),
                    bound: None,
                });
            }
            AccuracyRequest::Quality(q) => fastest_within(q.bound())?,
            AccuracyRequest::MaxError(e) => fastest_within(e)?,
        };
        Ok(AccuracyChoice {
            kernel: s.kernel,
            pad: s.pad,
            predicted_error: Some(s.predicted_error),
            predicted_integral: Some(s.predicted_integral),
            bound: self.bound(),
        })
    }

    /// Err when spectra made with `kernel` and `pad` and held at `precision` (a store given as
    /// the input) cannot honour the request: a bound they are not predicted to meet (the
    /// model is measured on discrete deapodization: a version-1 store promises no bound; f16
    /// samples are judged by the f16 measurements, `F16_SETTINGS`), or an explicit kernel or
    /// pad other than theirs.
    pub fn check_store(
        &self,
        kernel: KernelChoice,
        pad: f64,
        deapodization: Deapodization,
        precision: Precision,
    ) -> Result<()> {
        let made = format!("the store was made with kernel {kernel} pad {pad}");
        if let AccuracyRequest::Explicit { kernel: k, pad: p } = *self {
            if let Some(k) = k.filter(|&k| k != kernel) {
                return Err(invalid(format!(
                    "{made}: --interp {k} cannot be honoured (prepare a store with it)"
                )));
            }
            if let Some(p) = p.filter(|&p| (p - pad).abs() > 1e-12) {
                return Err(invalid(format!(
                    "{made}: --pad {p} cannot be honoured (prepare a store with it)"
                )));
            }
            return Ok(());
        }
        let Some(bound) = self.bound() else {
            return Ok(());
        };
        if deapodization != Deapodization::Discrete {
            return Err(invalid(format!(
                "{made} and {deapodization} deapodization (a version-1 store), whose error the \
                 model does not cover: it cannot promise {bound:.0e}; prepare the store again"
            )));
        }
        let (setting, made) = match precision {
            Precision::F32 => (setting_of(kernel, pad), made),
            Precision::F16 => (
                f16_setting_of(kernel, pad),
                format!("{made} and holds f16 samples"),
            ),
        };
        match setting {
            Some(s) if s.admits(bound) => Ok(()),
            Some(s) => Err(invalid(format!(
                "{made}, predicted at {:.1e} (integral {:.1e}): it cannot give {bound:.0e}; \
                 prepare one with this bound instead",
                s.predicted_error, s.predicted_integral
            ))),
            None => Err(invalid(format!(
                "{made}, whose error is not modelled: it cannot promise {bound:.0e}"
            ))),
        }
    }
}

/// Shorthand for the table.
const fn es(width: usize) -> KernelChoice {
    KernelChoice::ExpSemicircle { width }
}

/// The measured settings (see the module docs): predicted errors are twice the largest
/// measured by `tools/accuracy.py` (fitted by `tools/fit_error_model.py`, rounded up); costs
/// are the slice time per view relative to linear at pad 2, contour L = 4 at 128³ (`fvr
/// bench`, `tools/bench_settings.py --reps 3`, 2026-12-24 after the sampler's direct kernel
/// weights: BENCHMARKS.md "Kernel weights and the linear model's transform in registers";
/// before, 2026-12-23: "Re-measured on a quiet machine after the SIMD sums"). Every cell is
/// measured in X-ray and contours (central differences,
/// `docs/accuracy-harness.csv`); the named qualities' cells (es:5, es:6, es:7, es:8 at pad
/// 1.5) also with Sobel and Gaussian gradients and in shaded mode
/// (`docs/accuracy-named-cells.csv`, `docs/accuracy-es6-pad15.csv`), their rows the larger of
/// the two fits; the pad-1.25 cells (es:5, es:6) in every mode only
/// (`docs/accuracy-pad125.csv`).
#[rustfmt::skip]
pub const SETTINGS: &[Setting] = &[
    Setting { kernel: KernelChoice::Linear, pad: 1.5, predicted_error: 6.7e-01, predicted_integral: 1.1e-01, relative_cost: 0.93 },
    Setting { kernel: KernelChoice::Linear, pad: 2.0, predicted_error: 4.3e-01, predicted_integral: 5.4e-02, relative_cost: 1.0 },
    Setting { kernel: KernelChoice::Linear, pad: 3.0, predicted_error: 2.0e-01, predicted_integral: 3.3e-02, relative_cost: 1.34 },
    Setting { kernel: KernelChoice::Cubic, pad: 1.5, predicted_error: 1.1e-01, predicted_integral: 1.6e-02, relative_cost: 1.75 },
    Setting { kernel: KernelChoice::Cubic, pad: 2.0, predicted_error: 2.4e-02, predicted_integral: 2.3e-03, relative_cost: 2.47 },
    Setting { kernel: KernelChoice::Cubic, pad: 3.0, predicted_error: 3.4e-03, predicted_integral: 5.3e-04, relative_cost: 3.36 },
    Setting { kernel: es(3), pad: 1.5, predicted_error: 8.7e-02, predicted_integral: 1.1e-02, relative_cost: 1.27 },
    Setting { kernel: es(3), pad: 2.0, predicted_error: 3.9e-02, predicted_integral: 2.6e-03, relative_cost: 1.92 },
    Setting { kernel: es(3), pad: 3.0, predicted_error: 2.2e-02, predicted_integral: 2.0e-03, relative_cost: 2.57 },
    Setting { kernel: es(4), pad: 1.5, predicted_error: 3.0e-02, predicted_integral: 2.5e-03, relative_cost: 1.35 },
    Setting { kernel: es(4), pad: 2.0, predicted_error: 4.0e-03, predicted_integral: 1.6e-04, relative_cost: 2.08 },
    Setting { kernel: es(4), pad: 3.0, predicted_error: 1.1e-03, predicted_integral: 6.1e-05, relative_cost: 3.3 },
    Setting { kernel: es(5), pad: 1.25, predicted_error: 2.4e-02, predicted_integral: 6.2e-04, relative_cost: 1.4 },
    Setting { kernel: es(5), pad: 1.5, predicted_error: 3.5e-03, predicted_integral: 1.8e-04, relative_cost: 1.67 },
    Setting { kernel: es(5), pad: 2.0, predicted_error: 5.2e-04, predicted_integral: 3.4e-05, relative_cost: 2.48 },
    Setting { kernel: es(5), pad: 3.0, predicted_error: 1.1e-04, predicted_integral: 8.8e-06, relative_cost: 3.76 },
    Setting { kernel: es(6), pad: 1.25, predicted_error: 5.4e-03, predicted_integral: 1.2e-04, relative_cost: 1.63 },
    Setting { kernel: es(6), pad: 1.5, predicted_error: 5.3e-04, predicted_integral: 1.4e-05, relative_cost: 1.86 },
    Setting { kernel: es(6), pad: 2.0, predicted_error: 3.7e-05, predicted_integral: 2.3e-06, relative_cost: 2.68 },
    Setting { kernel: es(6), pad: 3.0, predicted_error: 7.9e-06, predicted_integral: 1.3e-06, relative_cost: 3.97 },
    Setting { kernel: es(7), pad: 1.5, predicted_error: 7.4e-05, predicted_integral: 4.5e-06, relative_cost: 2.17 },
    Setting { kernel: es(7), pad: 2.0, predicted_error: 6.9e-06, predicted_integral: 1.9e-06, relative_cost: 3.34 },
    Setting { kernel: es(7), pad: 3.0, predicted_error: 5.4e-06, predicted_integral: 1.7e-06, relative_cost: 4.44 },
    Setting { kernel: es(8), pad: 1.5, predicted_error: 7.3e-06, predicted_integral: 1.5e-06, relative_cost: 2.8 },
    Setting { kernel: es(8), pad: 2.0, predicted_error: 5.4e-06, predicted_integral: 2.3e-06, relative_cost: 3.33 },
    Setting { kernel: es(8), pad: 3.0, predicted_error: 5.4e-06, predicted_integral: 1.8e-06, relative_cost: 5.42 },
];

/// The settings of the named qualities with f16 store samples, measured by
/// `tools/accuracy.py` (f16 stores prepared and rendered, X-ray and contours, every harness
/// volume and view against the exact image; BENCHMARKS.md "f16 stores"): predicted errors are twice
/// the largest measured (the kernel's error included), costs as for f32. The named qualities'
/// cells at pad 1.5 are measured in every mode and gradient operator
/// (`docs/accuracy-named-cells.csv`, `docs/accuracy-es6-pad15.csv`; the pad-1.25 cells in
/// `docs/accuracy-pad125.csv`): of them only draft's (es:5 pad 1.5) keeps its bound with f16.
#[rustfmt::skip]
pub const F16_SETTINGS: &[Setting] = &[
    Setting { kernel: es(4), pad: 1.5, predicted_error: 3.0e-02, predicted_integral: 3.0e-03, relative_cost: 1.35 },
    Setting { kernel: es(5), pad: 1.25, predicted_error: 2.5e-02, predicted_integral: 4.5e-03, relative_cost: 1.4 },
    Setting { kernel: es(5), pad: 1.5, predicted_error: 3.6e-03, predicted_integral: 7.6e-04, relative_cost: 1.67 },
    Setting { kernel: es(5), pad: 2.0, predicted_error: 6.2e-04, predicted_integral: 4.7e-04, relative_cost: 2.48 },
    Setting { kernel: es(6), pad: 1.25, predicted_error: 2.1e-02, predicted_integral: 3.6e-03, relative_cost: 1.63 },
    Setting { kernel: es(6), pad: 1.5, predicted_error: 2.2e-03, predicted_integral: 1.2e-03, relative_cost: 1.86 },
    Setting { kernel: es(7), pad: 1.5, predicted_error: 3.8e-03, predicted_integral: 1.1e-03, relative_cost: 2.17 },
    Setting { kernel: es(7), pad: 2.0, predicted_error: 4.8e-04, predicted_integral: 5.6e-04, relative_cost: 3.34 },
    Setting { kernel: es(8), pad: 1.5, predicted_error: 7.3e-03, predicted_integral: 1.1e-03, relative_cost: 2.8 },
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_named_setting_is_predicted_within_its_bound_and_unbiased() {
        let mut last_cost = 0.0;
        for q in Quality::ALL {
            let c = AccuracyRequest::Quality(q).resolve().unwrap();
            let s = setting_of(c.kernel, c.pad).expect("a measured setting");
            assert!(s.predicted_error <= q.bound(), "{q}: {s:?}");
            assert!(s.predicted_integral <= MAX_INTEGRAL_ERROR, "{q}: {s:?}");
            assert_eq!(c.bound, Some(q.bound()));
            // Tighter bounds never buy a cheaper setting.
            assert!(s.relative_cost >= last_cost, "{q}: {s:?}");
            last_cost = s.relative_cost;
            assert_eq!(q.name().parse::<Quality>(), Ok(q));
        }
        assert!("fast".parse::<Quality>().is_err());
    }

    /// Each bound picks within [`COST_TIE`] of the cheapest eligible setting, and no eligible
    /// setting in that tie has a smaller store.
    #[test]
    fn a_bound_picks_the_cheapest_setting_within_it() {
        for e in [1e-1, 2e-2, 5e-3, 1e-3, 1e-4, 1e-5, min_error()] {
            let s = fastest_within(e).unwrap();
            assert!(s.predicted_error <= e && s.predicted_integral <= MAX_INTEGRAL_ERROR);
            let eligible: Vec<_> = SETTINGS.iter().filter(|t| t.admits(e)).collect();
            let cheapest = eligible
                .iter()
                .map(|t| t.relative_cost)
                .fold(f64::INFINITY, f64::min);
            assert!(s.relative_cost <= COST_TIE * cheapest, "{e}: {s:?}");
            for t in eligible {
                if t.relative_cost <= COST_TIE * cheapest {
                    assert!(
                        store_size(t, e) >= store_size(s, e),
                        "{e}: {t:?} ties {s:?} with a smaller store"
                    );
                }
            }
        }
    }

    /// f16 samples only where the bound keeps them; an explicit setting takes what it is given.
    #[test]
    fn f16_only_where_the_bound_keeps_it() {
        let requests = Quality::ALL
            .map(AccuracyRequest::Quality)
            .into_iter()
            .chain([2e-2, 1e-3, 6e-4, 1e-4].map(AccuracyRequest::MaxError));
        for r in requests {
            let c = r.resolve().unwrap();
            let bound = c.bound.unwrap();
            let keeps = f16_setting_of(c.kernel, c.pad).is_some_and(|f| {
                f.predicted_error <= bound && f.predicted_integral <= MAX_INTEGRAL_ERROR
            });
            assert_eq!(c.f16_keeps_bound(), keeps, "{r:?}");
            let want = if keeps {
                Precision::F16
            } else {
                Precision::F32
            };
            assert_eq!(c.precision(None).unwrap(), want, "{r:?}");
            assert_eq!(c.precision(Some(Precision::F32)).unwrap(), Precision::F32);
            if !keeps {
                let msg = c.precision(Some(Precision::F16)).unwrap_err().to_string();
                assert!(msg.contains("cannot then keep the bound"), "{msg}");
            }
        }
        // A measured f16 cell within a bound keeps f16 (es:5 at pad 2: 6.2e-4 within 1e-3).
        let f16 = f16_setting_of(KernelChoice::ExpSemicircle { width: 5 }, 2.0).unwrap();
        assert!(f16.predicted_error <= 1e-3 && f16.predicted_integral <= MAX_INTEGRAL_ERROR);
        let explicit = AccuracyRequest::Default.resolve().unwrap();
        assert_eq!(explicit.precision(None).unwrap(), Precision::F32);
        assert_eq!(
            explicit.precision(Some(Precision::F16)).unwrap(),
            Precision::F16
        );
    }

    #[test]
    fn bounds_beyond_the_model_are_refused() {
        for e in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(fastest_within(e).is_err(), "{e}");
        }
        let floor = min_error();
        assert!(fastest_within(floor).is_ok());
        let msg = fastest_within(floor / 2.0).unwrap_err().to_string();
        assert!(msg.contains("below what f32 spectra hold"), "{msg}");
    }

    #[test]
    fn a_store_is_checked_against_the_request() {
        let exact = AccuracyRequest::Quality(Quality::Exact);
        let c = exact.resolve().unwrap();
        let d = Deapodization::Discrete;
        let f32 = Precision::F32;
        assert!(exact.check_store(c.kernel, c.pad, d, f32).is_ok());
        // A version-1 store of the same kernel and pad: the model does not cover it.
        let old = exact.check_store(c.kernel, c.pad, Deapodization::Continuous, f32);
        assert!(old.unwrap_err().to_string().contains("version-1"));
        let linear = KernelChoice::Linear;
        assert!(exact.check_store(linear, 2.0, d, f32).is_err());
        let by_hand = AccuracyRequest::Explicit {
            kernel: None,
            pad: Some(3.0),
        };
        let msg = by_hand
            .check_store(c.kernel, 2.0, d, f32)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("--pad 3 cannot be honoured"), "{msg}");
        assert!(AccuracyRequest::Default
            .check_store(linear, 1.5, Deapodization::Continuous, f32)
            .is_ok());
    }

    /// An f16 store is judged by what f16 samples were measured to keep, not by the f32 table:
    /// es:7 at pad 2 meets `exact` with f32 samples (6.9e-6) but not with f16 (4.8e-4), which
    /// still meets `balanced`; an explicit request asks nothing of the precision.
    #[test]
    fn an_f16_store_is_checked_by_its_f16_measurements() {
        let (es7, d) = (es(7), Deapodization::Discrete);
        let exact = AccuracyRequest::Quality(Quality::Exact);
        assert!(exact.check_store(es7, 2.0, d, Precision::F32).is_ok());
        let msg = exact
            .check_store(es7, 2.0, d, Precision::F16)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("holds f16 samples") && msg.contains("cannot give 1e-5"),
            "{msg}"
        );
        let balanced = AccuracyRequest::Quality(Quality::Balanced);
        assert!(balanced.check_store(es7, 2.0, d, Precision::F16).is_ok());
        // No f16 measurement of es:6 at pad 2: no bound is promised.
        let msg = AccuracyRequest::MaxError(1e-2)
            .check_store(es(6), 2.0, d, Precision::F16)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("not modelled"), "{msg}");
        assert!(AccuracyRequest::Default
            .check_store(es7, 2.0, d, Precision::F16)
            .is_ok());
    }

    /// The table holds what `tools/accuracy.py` measured: linear's integral (what it spreads
    /// beyond the crop) keeps it out of every bound, and wider kernels at a pad are never
    /// predicted worse.
    #[test]
    fn the_table_is_consistent() {
        for s in SETTINGS {
            assert!(s.predicted_error > 0.0 && s.relative_cost > 0.0, "{s:?}");
            if s.kernel == KernelChoice::Linear {
                assert!(s.predicted_integral > MAX_INTEGRAL_ERROR);
            }
            if let KernelChoice::ExpSemicircle { width } = s.kernel {
                if let Some(w) = setting_of(es(width + 1), s.pad) {
                    assert!(w.predicted_error <= s.predicted_error, "{s:?} vs {w:?}");
                }
            }
        }
    }
}
