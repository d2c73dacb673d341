//! What the voxel values mean: CT in Hounsfield units is converted to attenuation relative to
//! water by default, so that an X-ray projection integrates attenuation (air 0, water 1), not
//! HU (air −1000, which makes a raw HU chest an inverted, grey-on-white projection).
//!
//! The rule (`formats/geometry.md`, "Voxel values"):
//!
//! - A volume is *plainly CT in HU* when the reader says so — DICOM Modality (0008,0060) `CT`
//!   (PS3.3 C.11.1.1.2: a CT's rescaled values are HU), or a rescale intercept (DICOM
//!   RescaleIntercept (0028,1052), NIfTI `scl_inter` with a non-zero `scl_slope`) within
//!   [`HU_INTERCEPT`] — or, for formats with no modality (NRRD, NIfTI, MetaImage), when its
//!   values start at air: leaving out one padding value below −1100 (the fill outside the
//!   scanner's field of view, such as −3024 or −2048: the minimum, when it is below), the
//!   minimum is at most −900 (air is −1000), at most [`HU_BELOW_AIR_FRACTION`] of the voxels
//!   lie below −1100 (so an air minimum within [`HU_AIR_RANGE`] counts, and so do the few
//!   voxels a downsampled scan blends from padding and air), and the maximum is above
//!   [`HU_MIN_MAXIMUM`]. A `.fvol` streamed unread has only its range to go by: the minimum
//!   within [`HU_AIR_RANGE`].
//! - A volume whose recorded operations already include a window, rescale or HU conversion
//!   (a `.fvol` made by `fvr ingest`) is not CT in HU any more.
//! - Conversion: μ/μ_water = (max(HU, −1000) + 1000)/1000, computed as
//!   0.001·max(HU, −1000) + 1 in f64 and rounded once to f32 — exactly what
//!   `--window -1000,BIG --rescale 0.001,1` computes.
//! - [`HuMode::Auto`] (the default) converts a volume that is plainly CT in HU; `On` converts
//!   whatever the evidence, `Off` never does. An explicit window or rescale is the user's
//!   choice: then nothing is converted automatically.

use crate::error::{invalid, Result};
use crate::ops::VolumeOps;
use fvr_core::Volume;
use std::fmt;

/// HU of air: values below are clamped to it before the conversion.
pub const HU_AIR: f32 = -1000.0;
/// The minimum of a volume in HU (air, noise, the −1024 of a stored 0 with the usual
/// intercept) lies within this range, both ends included.
pub const HU_AIR_RANGE: [f64; 2] = [-1100.0, -900.0];
/// … and its maximum above this (soft tissue is ~40 HU, bone and contrast far more).
pub const HU_MIN_MAXIMUM: f64 = 100.0;
/// At most this fraction of the voxels (other than a padding value) may lie below the air
/// range (CTChest4, downsampled from a scan padded with −3024: 0.83 %).
pub const HU_BELOW_AIR_FRACTION: f64 = 0.02;
/// A rescale intercept within this range (both ends included) marks stored values shifted to
/// HU (−1024 is the usual one, −1000 another).
pub const HU_INTERCEPT: [f64; 2] = [-1100.0, -900.0];

/// `--hu`: whether CT values in Hounsfield units are converted to μ/μ_water.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum HuMode {
    /// Convert a volume that is plainly CT in HU (the default).
    #[default]
    Auto,
    /// Convert: the values are HU.
    On,
    /// Keep the values as stored.
    Off,
}

impl HuMode {
    pub fn name(self) -> &'static str {
        match self {
            HuMode::Auto => "auto",
            HuMode::On => "on",
            HuMode::Off => "off",
        }
    }
}

impl fmt::Display for HuMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for HuMode {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Ok(HuMode::Auto),
            "on" => Ok(HuMode::On),
            "off" => Ok(HuMode::Off),
            _ => Err(format!("--hu {s:?}: expected auto, on or off")),
        }
    }
}

/// What to do with the voxel values when a volume is read: `--window`, `--rescale`, `--hu`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ValueOptions {
    /// Clamp samples to [lo, hi].
    pub window: Option<(f32, f32)>,
    /// x → slope·x + intercept after the window.
    pub rescale: Option<(f64, f64)>,
    pub hu: HuMode,
}

impl ValueOptions {
    /// Whether the values are to change at all unless the volume is CT (anything but the
    /// default): a spectrum store, prepared already, refuses these.
    pub fn explicit(&self) -> bool {
        self.window.is_some() || self.rescale.is_some() || self.hu == HuMode::On
    }

    /// The flags given, for messages (`--window -1000,3000 --rescale 0.001,1`).
    pub fn flags(&self) -> String {
        let mut f = Vec::new();
        if let Some((lo, hi)) = self.window {
            f.push(format!("--window {lo},{hi}"));
        }
        if let Some((a, b)) = self.rescale {
            f.push(format!("--rescale {a},{b}"));
        }
        if self.hu == HuMode::On {
            f.push("--hu on".to_string());
        }
        f.join(" ")
    }

    /// Checks the values before any work is done.
    pub fn validate(&self) -> Result<()> {
        if self.hu == HuMode::On && (self.window.is_some() || self.rescale.is_some()) {
            return Err(invalid(
                "--hu on converts HU to μ/μ_water itself ((max(HU, −1000) + 1000)/1000); give \
                 either it or --window/--rescale, not both",
            ));
        }
        VolumeOps {
            window: self.window,
            rescale: self.rescale,
            ..Default::default()
        }
        .validate()
    }

    /// What to do with a volume of which `facts` are known; `name` (the file) starts the log
    /// line.
    pub fn plan(&self, facts: &ValueFacts, name: &str) -> ValuePlan {
        let evidence = facts.ct_evidence();
        let explicit = self.window.is_some() || self.rescale.is_some();
        let (hu, note) = match (self.hu, explicit, &evidence) {
            (HuMode::On, _, e) => (
                true,
                Some(format!(
                    "{name}: --hu on: values taken as CT in Hounsfield units{}, {CONVERSION}",
                    e.as_ref().map(|e| format!(" ({e})")).unwrap_or_default()
                )),
            ),
            (HuMode::Off, _, Some(e)) => (
                false,
                Some(format!(
                    "{name}: the values look like CT in Hounsfield units ({e}); kept as \
                     stored (--hu off)"
                )),
            ),
            (HuMode::Auto, true, e) => (
                false,
                Some(format!(
                    "{name}: {} given: applied as given, no automatic conversion of Hounsfield \
                     units{}",
                    self.flags(),
                    e.as_ref()
                        .map(|e| format!(" (the values look like CT: {e})"))
                        .unwrap_or_default()
                )),
            ),
            (HuMode::Auto, false, Some(e)) => (
                true,
                Some(format!(
                    "{name}: CT in Hounsfield units ({e}): {CONVERSION}; --hu off keeps the \
                     values as stored"
                )),
            ),
            (HuMode::Off | HuMode::Auto, _, None) => (false, None),
        };
        ValuePlan {
            ops: VolumeOps {
                hu_to_mu: hu,
                window: self.window,
                rescale: self.rescale,
                ..Default::default()
            },
            note,
            evidence,
        }
    }
}

/// What the log says about the conversion.
const CONVERSION: &str = "converted to attenuation relative to water, μ/μ_water = \
(max(HU, −1000) + 1000)/1000 (air 0, water 1)";

/// What [`ValueOptions::plan`] decided.
#[derive(Clone, Debug, PartialEq)]
pub struct ValuePlan {
    /// The value operations to apply (HU conversion, window, rescale; nothing else).
    pub ops: VolumeOps,
    /// The log line: what was done or not done and why, and how to change it.
    pub note: Option<String>,
    /// Why the volume counts as CT in HU, if it does.
    pub evidence: Option<CtEvidence>,
}

/// Why a volume counts as CT in Hounsfield units.
#[derive(Clone, Debug, PartialEq)]
pub enum CtEvidence {
    /// DICOM Modality (0008,0060) is CT.
    Modality,
    /// A rescale intercept within [`HU_INTERCEPT`] (DICOM or NIfTI).
    Intercept(f64),
    /// The values start at air (module documentation).
    Range {
        /// The minimum other than the padding value.
        min: f64,
        max: f64,
        padding: Option<f64>,
        /// The fraction of the voxels (other than padding) below the air range.
        below_air: f64,
    },
}

impl fmt::Display for CtEvidence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CtEvidence::Modality => write!(f, "DICOM Modality CT"),
            CtEvidence::Intercept(b) => write!(f, "rescale intercept {b}"),
            CtEvidence::Range {
                min,
                max,
                padding,
                below_air,
            } => {
                write!(f, "values from {min} to {max}")?;
                if let Some(p) = padding {
                    write!(f, " beside the padding value {p}")?;
                }
                if *below_air > 0.0 {
                    write!(
                        f,
                        ", {:.2} % of them below {}",
                        100.0 * below_air,
                        HU_AIR_RANGE[0]
                    )?;
                }
                Ok(())
            }
        }
    }
}

/// What is known about a volume's values when it is read.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ValueFacts {
    /// DICOM Modality (0008,0060).
    pub modality: Option<String>,
    /// Rescale intercepts (DICOM RescaleIntercept; NIfTI scl_inter where scl_slope ≠ 0).
    pub intercepts: Vec<f64>,
    /// The smallest and largest value.
    pub range: Option<(f64, f64)>,
    /// What the samples say beyond their range (None when they were not read).
    pub samples: Option<SampleFacts>,
    /// A window, rescale or HU conversion already applied (recorded in a `.fvol`).
    pub transformed: bool,
}

impl ValueFacts {
    /// The facts of a reader's header fields (`fvr_volume::Scan::fields`, the metadata of a
    /// `.fvol`) and of the volume's samples.
    pub fn from_fields(fields: &[(String, String)], volume: Option<&Volume>) -> ValueFacts {
        fn get<'a>(fields: &'a [(String, String)], k: &'a str) -> impl Iterator<Item = &'a String> {
            fields
                .iter()
                .filter(move |(key, _)| key == k)
                .map(|(_, v)| v)
        }
        let get = |k: &'static str| get(fields, k);
        let mut intercepts: Vec<f64> = get("RescaleSlope/Intercept")
            .filter_map(|v| v.split_whitespace().nth(1)?.parse().ok())
            .collect();
        let nifti_slope = get("scl_slope").next().and_then(|v| v.parse::<f64>().ok());
        if let (Some(s), Some(b)) = (
            nifti_slope,
            get("scl_inter").next().and_then(|v| v.parse::<f64>().ok()),
        ) {
            if s != 0.0 && s.is_finite() {
                intercepts.push(b);
            }
        }
        let mut facts = ValueFacts {
            modality: get("Modality").next().cloned(),
            intercepts,
            transformed: get("operation").any(|o| {
                o.starts_with("window") || o.starts_with("rescale") || o.starts_with("hu ")
            }),
            ..Default::default()
        };
        if let Some(v) = volume {
            facts.set_samples(v.data());
        }
        facts
    }

    /// Sets [`range`](Self::range) and [`samples`](Self::samples) from the samples (two
    /// passes).
    pub fn set_samples(&mut self, data: &[f32]) {
        let (lo, hi) = data
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &x| {
                (l.min(x), h.max(x))
            });
        if lo > hi {
            return;
        }
        self.range = Some((lo as f64, hi as f64));
        let air = HU_AIR_RANGE[0] as f32;
        let padding = (lo < air).then_some(lo);
        let (mut floor, mut kept, mut below) = (f32::INFINITY, 0usize, 0usize);
        for &x in data {
            if Some(x) != padding {
                floor = floor.min(x);
                kept += 1;
                below += usize::from(x < air);
            }
        }
        self.samples = Some(if kept == 0 {
            // Nothing but the one value: no padding.
            SampleFacts {
                padding: None,
                floor: lo as f64,
                below_air: 1.0,
            }
        } else {
            SampleFacts {
                padding: padding.map(f64::from),
                floor: floor as f64,
                below_air: below as f64 / kept as f64,
            }
        });
    }

    /// Why the volume is plainly CT in HU, or None.
    pub fn ct_evidence(&self) -> Option<CtEvidence> {
        if self.transformed {
            return None;
        }
        if self
            .modality
            .as_deref()
            .is_some_and(|m| m.trim().eq_ignore_ascii_case("CT"))
        {
            return Some(CtEvidence::Modality);
        }
        let within = |x: f64, [a, b]: [f64; 2]| (a..=b).contains(&x);
        if let Some(&b) = self.intercepts.iter().find(|&&b| within(b, HU_INTERCEPT)) {
            return Some(CtEvidence::Intercept(b));
        }
        let (lo, hi) = self.range?;
        if hi <= HU_MIN_MAXIMUM {
            return None;
        }
        let s = self.samples.unwrap_or(SampleFacts {
            padding: None,
            floor: lo,
            below_air: if lo < HU_AIR_RANGE[0] { 1.0 } else { 0.0 },
        });
        (s.floor <= HU_AIR_RANGE[1] && s.below_air <= HU_BELOW_AIR_FRACTION).then_some(
            CtEvidence::Range {
                min: s.floor,
                max: hi,
                padding: s.padding,
                below_air: s.below_air,
            },
        )
    }
}

/// What the samples say about air and padding ([`ValueFacts::set_samples`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleFacts {
    /// The minimum when it lies below the air range: taken as the padding outside the field
    /// of view, its voxels left out of the two facts below.
    pub padding: Option<f64>,
    /// The smallest value other than the padding.
    pub floor: f64,
    /// The fraction of the voxels other than the padding below the air range.
    pub below_air: f64,
}

/// HU → μ/μ_water of one sample, as `--window -1000,BIG --rescale 0.001,1` computes it.
pub(crate) fn hu_to_mu(x: f32) -> f32 {
    rescale(x.max(HU_AIR), 0.001, 1.0)
}

/// x → slope·x + intercept in f64, rounded once.
pub(crate) fn rescale(x: f32, slope: f64, intercept: f64) -> f32 {
    (slope * x as f64 + intercept) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(lo: f64, hi: f64) -> ValueFacts {
        ValueFacts {
            range: Some((lo, hi)),
            ..Default::default()
        }
    }

    fn samples(v: &[f32]) -> ValueFacts {
        let mut f = ValueFacts::default();
        f.set_samples(v);
        f
    }

    #[test]
    fn the_range_rule_at_its_thresholds() {
        for (lo, hi, ct) in [
            (-1024.0, 3070.0, true),
            (-1100.0, 500.0, true),
            (-900.0, 500.0, true),
            (-899.0, 500.0, false),
            (-1100.5, 500.0, false),
            (-1101.0, 500.0, false),
            (-1000.0, 100.0, false), // an MR or a phantom whose maximum is small
            (-1000.0, 100.5, true),
            (0.0, 3000.0, false),
        ] {
            assert_eq!(range(lo, hi).ct_evidence().is_some(), ct, "{lo}..{hi}");
        }
    }

    /// 100 voxels — `air` at −1000, `low` at `low_value`, the rest spread over soft tissue
    /// and bone from −800 — and `pad` voxels of padding −3024.
    fn scan(air: usize, low_value: f32, low: usize, pad: usize) -> ValueFacts {
        let mut v: Vec<f32> = (0..100 - low - air)
            .map(|i| -800.0 + 20.0 * i as f32)
            .collect();
        v.extend(std::iter::repeat_n(-1000.0, air));
        v.extend(std::iter::repeat_n(low_value, low));
        v.extend(std::iter::repeat_n(-3024.0, pad));
        samples(&v)
    }

    #[test]
    fn the_sample_rule_at_its_thresholds() {
        // The floor of the air range: at most −900.
        assert!(scan(0, -900.0, 1, 0).ct_evidence().is_some());
        assert!(scan(0, -899.0, 1, 0).ct_evidence().is_none());
        assert!(scan(0, -1100.0, 50, 0).ct_evidence().is_some());
        // Below −1100, padding left out: at most 2 % of the voxels.
        assert!(scan(10, -1101.0, 2, 10).ct_evidence().is_some());
        assert!(scan(10, -1101.0, 3, 10).ct_evidence().is_none());
        // A minimum below −1100 is the padding: without air beside it, not CT.
        assert!(scan(0, -1101.0, 2, 0).ct_evidence().is_none());
        // CTChest4-like: a fifth padding, air, 1 % blended between them.
        let f = scan(0, -2500.0, 1, 25);
        let e = f.ct_evidence().expect("CT with padding");
        assert_eq!(
            e,
            CtEvidence::Range {
                min: -2500.0,
                max: -800.0 + 20.0 * 98.0,
                padding: Some(-3024.0),
                below_air: 0.01
            }
        );
        assert!(e.to_string().contains("padding value -3024"), "{e}");
        // The padding alone does not make a volume CT: air must be there.
        assert!(samples(&[-3024.0, -3024.0, 0.0, 500.0])
            .ct_evidence()
            .is_none());
        // Nothing but padding-like values: not CT.
        assert!(samples(&[-3024.0; 4]).ct_evidence().is_none());
        // A .fvol's range alone: the minimum within the air range.
        assert!(range(-1101.0, 500.0).ct_evidence().is_none());
        assert!(range(-1100.0, 500.0).ct_evidence().is_some());
    }

    #[test]
    fn modality_and_intercept_count_and_transformed_volumes_do_not() {
        let f = |fields: &[(&str, &str)]| {
            let v: Vec<(String, String)> = fields
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect();
            ValueFacts::from_fields(&v, None).ct_evidence()
        };
        assert_eq!(f(&[("Modality", "CT")]), Some(CtEvidence::Modality));
        assert_eq!(f(&[("Modality", "MR")]), None);
        assert_eq!(
            f(&[("Modality", "MR"), ("RescaleSlope/Intercept", "1 -1024")]),
            Some(CtEvidence::Intercept(-1024.0))
        );
        assert_eq!(f(&[("RescaleSlope/Intercept", "1 -1101")]), None);
        assert_eq!(
            f(&[("RescaleSlope/Intercept", "1 -900")]),
            Some(CtEvidence::Intercept(-900.0))
        );
        assert_eq!(
            f(&[("scl_slope", "1"), ("scl_inter", "-1024")]),
            Some(CtEvidence::Intercept(-1024.0))
        );
        assert_eq!(f(&[("scl_slope", "0"), ("scl_inter", "-1024")]), None);
        assert_eq!(
            f(&[("Modality", "CT"), ("operation", "window -1000,3000")]),
            None
        );
        assert_eq!(
            f(&[("Modality", "CT"), ("operation", "crop 0:1,0:1,0:1")]),
            Some(CtEvidence::Modality)
        );
    }

    #[test]
    fn explicit_flags_win_and_off_keeps_the_values() {
        let ct = range(-1024.0, 3000.0);
        let auto = ValueOptions::default().plan(&ct, "x.nrrd");
        assert!(auto.ops.hu_to_mu && auto.ops.window.is_none());
        let note = auto.note.unwrap();
        assert!(
            note.contains("x.nrrd") && note.contains("--hu off"),
            "{note}"
        );
        let off = ValueOptions {
            hu: HuMode::Off,
            ..Default::default()
        }
        .plan(&ct, "x.nrrd");
        assert!(!off.ops.hu_to_mu);
        assert!(off.note.unwrap().contains("kept as stored"));
        let given = ValueOptions {
            window: Some((-500.0, 500.0)),
            ..Default::default()
        }
        .plan(&ct, "x.nrrd");
        assert!(!given.ops.hu_to_mu);
        assert_eq!(given.ops.window, Some((-500.0, 500.0)));
        assert!(given.note.unwrap().contains("no automatic conversion"));
        let on = ValueOptions {
            hu: HuMode::On,
            ..Default::default()
        }
        .plan(&range(0.0, 10.0), "x.nrrd");
        assert!(on.ops.hu_to_mu);
        // Not CT, nothing asked: nothing done, nothing said.
        let none = ValueOptions::default().plan(&range(0.0, 10.0), "x.nrrd");
        assert!(!none.ops.hu_to_mu && none.note.is_none());
        assert!(ValueOptions {
            hu: HuMode::On,
            rescale: Some((1.0, 0.0)),
            ..Default::default()
        }
        .validate()
        .is_err());
        assert_eq!("OFF".parse::<HuMode>(), Ok(HuMode::Off));
        assert!("yes".parse::<HuMode>().is_err());
    }

    #[test]
    fn the_conversion_is_the_window_and_rescale_it_names() {
        for x in [-3024.0f32, -1000.0, -999.5, 0.0, 40.0, 1234.567, 3070.0] {
            let want = rescale(x.clamp(-1000.0, 1e9), 0.001, 1.0);
            assert_eq!(hu_to_mu(x).to_bits(), want.to_bits(), "{x}");
        }
        assert_eq!(hu_to_mu(-1000.0), 0.0);
        assert_eq!(hu_to_mu(0.0), 1.0);
    }
}
