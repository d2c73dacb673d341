//! The degree L of a transfer series: given, or the smallest within a tolerance — and the
//! limits every entry point shares.

use crate::error::{invalid, Result};
use fvr_sh::{lmax_for_tolerance, needed_bands, Transfer, TransferSeries};

/// Default tolerance of the contour series: the smallest L capturing ≥ 90 % of sin^{2k}θ's
/// L2 norm. At the paper's k = 8 that is L = 4 (15 spectra, 97.31 % of the norm, 94.70 % of
/// the energy); L = 2 captures only 88.41 %.
pub const DEFAULT_CONTOUR_TOLERANCE: f64 = 0.1;
/// Default degree of the clamped-cosine series: L = 2 captures 99.2 % of its energy (99.6 %
/// of its norm; the irradiance result of Ramamoorthi & Hanrahan).
pub const DEFAULT_SHADED_LMAX: usize = 2;
/// Highest degree the renderers and `prepare` accept (a contour at L = 64 needs 2145
/// spectra).
pub const MAX_RENDER_LMAX: usize = 64;
/// Largest contour sharpness k: sin^{2k}θ then has its width in the hundredths of a radian,
/// far beyond what a series of L ≤ 64 resolves.
pub const MAX_K: u32 = 1000;
/// Default contour sharpness (the paper's).
pub const DEFAULT_K: u32 = 8;
/// Default zero-padding factor of the 3D FFT.
pub const DEFAULT_PAD: f64 = 2.0;

/// Refuses a contour sharpness beyond [`MAX_K`].
pub fn check_k(k: u32) -> Result<()> {
    if k > MAX_K {
        return Err(invalid(format!("--k must be at most {MAX_K}, got {k}")));
    }
    Ok(())
}

/// Refuses a pad factor that is not a finite number ≥ 1.
pub fn check_pad(pad: f64) -> Result<()> {
    if !pad.is_finite() || pad < 1.0 {
        return Err(invalid(format!(
            "--pad must be a number ≥ 1 (zero padding factor), got {pad}"
        )));
    }
    Ok(())
}

/// How the degree of a series is asked for: `lmax`, or `tolerance`, or neither (the
/// transfer function's default).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DegreeRequest {
    /// Highest spherical-harmonic degree L.
    pub lmax: Option<usize>,
    /// The smallest L whose series captures ≥ 1 − T of the transfer function's L2 norm.
    pub tolerance: Option<f64>,
}

/// How a series' degree was chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DegreeChoice {
    /// Given with `--lmax`.
    Lmax,
    /// The smallest L within `--tolerance T`.
    Tolerance(f64),
    /// The smallest L within the transfer function's default tolerance.
    DefaultTolerance(f64),
    /// The transfer function's default degree.
    DefaultLmax,
}

/// The degree of a transfer function's series, resolved from a [`DegreeRequest`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Degree {
    pub transfer: Transfer,
    pub lmax: usize,
    pub choice: DegreeChoice,
}

/// Number of spectra (SH bands (l, m) with a non-zero coefficient) of a series to degree L.
fn spectra_count(transfer: Transfer, lmax: usize) -> usize {
    (0..=lmax)
        .filter(|&l| !transfer.band_vanishes(l))
        .map(|l| 2 * l + 1)
        .sum()
}

impl DegreeRequest {
    /// Checks the values alone (before the mode is known): `tolerance` a finite number ≥ 0,
    /// `lmax` at most `max_lmax`.
    pub fn validate(&self, max_lmax: usize) -> Result<()> {
        if let Some(t) = self.tolerance {
            if !(t.is_finite() && t >= 0.0) {
                return Err(invalid(format!(
                    "--tolerance must be a finite number ≥ 0, got {t}"
                )));
            }
        }
        if let Some(l) = self.lmax {
            if l > max_lmax {
                return Err(invalid(format!(
                    "--lmax {l} is above the supported {max_lmax}"
                )));
            }
        }
        Ok(())
    }

    /// The degree L of `transfer`'s series: `lmax`, else the smallest L within `tolerance`,
    /// else the transfer function's default ([`DEFAULT_CONTOUR_TOLERANCE`] for contours,
    /// [`DEFAULT_SHADED_LMAX`] for the clamped cosine). Fails when the result exceeds
    /// `max_lmax`.
    pub fn resolve(&self, transfer: Transfer, max_lmax: usize) -> Result<Degree> {
        self.validate(max_lmax)?;
        let default = match transfer {
            Transfer::Contour { .. } => DegreeChoice::DefaultTolerance(DEFAULT_CONTOUR_TOLERANCE),
            Transfer::ClampedCosine => DegreeChoice::DefaultLmax,
        };
        let choice = match (self.lmax, self.tolerance) {
            (Some(_), _) => DegreeChoice::Lmax,
            (None, Some(t)) => DegreeChoice::Tolerance(t),
            (None, None) => default,
        };
        let lmax = match (choice, self.lmax) {
            (DegreeChoice::Lmax, Some(l)) => l,
            (DegreeChoice::Tolerance(t) | DegreeChoice::DefaultTolerance(t), _) => {
                lmax_for_tolerance(transfer, t).map_err(|e| invalid(format!("--tolerance: {e}")))?
            }
            _ => DEFAULT_SHADED_LMAX,
        };
        let degree = Degree {
            transfer,
            lmax,
            choice,
        };
        if lmax > max_lmax {
            return Err(invalid(format!(
                "the {} for {} is {lmax} ({} spectra), above the supported {max_lmax}: \
                 use a larger --tolerance or --lmax",
                degree.reason(),
                transfer_name(transfer),
                spectra_count(transfer, lmax)
            )));
        }
        Ok(degree)
    }
}

/// The transfer function as a formula: `sin^16 θ`, `max(cos θ, 0)`.
pub fn transfer_name(transfer: Transfer) -> String {
    match transfer {
        Transfer::Contour { k } => format!("sin^{} θ", 2 * k as u64),
        Transfer::ClampedCosine => "max(cos θ, 0)".to_string(),
    }
}

impl Degree {
    /// How the degree was chosen, e.g. `smallest L within --tolerance 0.05`.
    pub fn reason(&self) -> String {
        match self.choice {
            DegreeChoice::Lmax => "--lmax".to_string(),
            DegreeChoice::Tolerance(t) => format!("smallest L within --tolerance {t}"),
            DegreeChoice::DefaultTolerance(t) => {
                format!("smallest L within the default --tolerance {t}")
            }
            DegreeChoice::DefaultLmax => "default".to_string(),
        }
    }

    /// One line describing the series: `L = 4: 15 spectra, capturing 97.31 % of the norm
    /// (94.70 % of the energy) of sin^16 θ (smallest L within --tolerance 0.05)`.
    pub fn summary(&self) -> String {
        let series = TransferSeries::new(self.transfer, self.lmax);
        format!(
            "L = {}: {} spectra, capturing {:.2} % of the norm ({:.2} % of the energy) of {} ({})",
            self.lmax,
            needed_bands(&series, self.lmax).len(),
            100.0 * series.captured_norm_fraction(self.lmax),
            100.0 * series.captured_fraction(self.lmax),
            transfer_name(self.transfer),
            self.reason()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fvr_sh::{lmax_for_tolerance, Transfer, TransferSeries};

    fn args(lmax: Option<usize>, tolerance: Option<f64>) -> DegreeRequest {
        DegreeRequest { lmax, tolerance }
    }

    #[test]
    fn degree_defaults_choices_and_limits() {
        let k8 = Transfer::Contour { k: 8 };
        let cc = Transfer::ClampedCosine;
        let pct = |x: f64| format!("{:.2}", 100.0 * x);
        // The default contour tolerance keeps the paper's L = 4 at k = 8; L = 2 falls short.
        let d = args(None, None).resolve(k8, MAX_RENDER_LMAX).unwrap();
        assert_eq!(d.lmax, 4);
        assert_eq!(
            d.choice,
            DegreeChoice::DefaultTolerance(DEFAULT_CONTOUR_TOLERANCE)
        );
        let s = TransferSeries::new(k8, 4);
        assert!(s.captured_norm_fraction(4) >= 1.0 - DEFAULT_CONTOUR_TOLERANCE);
        assert!(s.captured_norm_fraction(2) < 1.0 - DEFAULT_CONTOUR_TOLERANCE);
        assert_eq!(pct(s.captured_norm_fraction(2)), "88.41");
        // Shading defaults to a degree, not a tolerance (the numbers of its doc comment).
        let d = args(None, None).resolve(cc, MAX_RENDER_LMAX).unwrap();
        assert_eq!(
            (d.lmax, d.choice),
            (DEFAULT_SHADED_LMAX, DegreeChoice::DefaultLmax)
        );
        let s = TransferSeries::new(cc, DEFAULT_SHADED_LMAX);
        assert_eq!(pct(s.captured_fraction(2)), "99.22");
        assert_eq!(pct(s.captured_norm_fraction(2)), "99.61");
        // Explicit choices.
        let d = args(Some(6), None).resolve(k8, MAX_RENDER_LMAX).unwrap();
        assert_eq!((d.lmax, d.choice), (6, DegreeChoice::Lmax));
        let d = args(None, Some(0.05)).resolve(k8, MAX_RENDER_LMAX).unwrap();
        assert_eq!((d.lmax, d.choice), (4, DegreeChoice::Tolerance(0.05)));
        assert_eq!(
            d.summary(),
            "L = 4: 15 spectra, capturing 97.31 % of the norm (94.70 % of the energy) of \
             sin^16 θ (smallest L within --tolerance 0.05)"
        );
        let d = args(None, Some(0.01)).resolve(k8, MAX_RENDER_LMAX).unwrap();
        assert_eq!(d.lmax, 6);
        assert!(
            d.summary().starts_with("L = 6: 28 spectra"),
            "{}",
            d.summary()
        );
        // Zero tolerance is the exact contour series.
        assert_eq!(args(None, Some(0.0)).resolve(k8, 64).unwrap().lmax, 16);
        // Rejected values, whatever the transfer function.
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let e = args(None, Some(bad)).validate(64).unwrap_err().to_string();
            assert!(e.contains("--tolerance"), "{e}");
            assert!(args(None, Some(bad)).resolve(cc, 64).is_err());
        }
        let e = args(Some(65), None)
            .resolve(k8, 64)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--lmax 65"), "{e}");
        assert_eq!(args(Some(65), None).resolve(k8, 1024).unwrap().lmax, 65);
        // A tolerance whose L exceeds the limit fails and says what it would need.
        let k1000 = Transfer::Contour { k: 1000 };
        let need = lmax_for_tolerance(k1000, 0.001).unwrap();
        assert!(need > 64);
        let e = args(None, Some(0.001))
            .resolve(k1000, 64)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("is {need} (")) && e.contains("above the supported 64"),
            "{e}"
        );
        assert_eq!(
            args(None, Some(0.001)).resolve(k1000, 1024).unwrap().lmax,
            need
        );
    }
}
