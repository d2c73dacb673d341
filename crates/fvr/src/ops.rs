//! Operations on a volume before its spectra are made (`fvr ingest`, and the value
//! operations of every command that reads a volume, through [`crate::ValueOptions`]): HU
//! conversion, window, rescale, crop, downsample, resize — each applied in that order and
//! recorded as a provenance line.

use crate::error::{invalid, Result};
use fvr_core::Volume;
use fvr_volume::{ops, Progress};

/// What `--crop` asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Crop {
    /// The bounding box of the voxels above a background threshold (default: the minimum
    /// plus 1 % of the value range).
    Auto { threshold: Option<f32> },
    /// A box of voxel ranges [start, end) per axis.
    Box(ops::CropBox),
}

/// The provenance line of the HU conversion (a `.fvol` records it as an `operation`).
pub const HU_PROVENANCE: &str = "hu to mu/mu_water: 0.001*max(HU,-1000)+1";

/// The operations, each optional.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VolumeOps {
    /// CT Hounsfield units → μ/μ_water: x → 0.001·max(x, −1000) + 1 (in f64, rounded once;
    /// `crate::values`), before any window or rescale.
    pub hu_to_mu: bool,
    /// Clamp samples to [lo, hi].
    pub window: Option<(f32, f32)>,
    /// x → slope·x + intercept (in f64, rounded once), e.g. HU → μ/μ_water.
    pub rescale: Option<(f64, f64)>,
    pub crop: Option<Crop>,
    /// Box filter over F×F×F blocks (F ≥ 1).
    pub downsample: Option<usize>,
    /// Longest side to N voxels, antialiased.
    pub resize: Option<usize>,
}

impl VolumeOps {
    /// Checks the values before any work is done.
    pub fn validate(&self) -> Result<()> {
        if let Some((lo, hi)) = self.window {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(invalid(format!(
                    "--window {lo},{hi}: expected MIN,MAX with MIN < MAX"
                )));
            }
        }
        if let Some((a, b)) = self.rescale {
            if !(a.is_finite() && b.is_finite()) {
                return Err(invalid(format!(
                    "--rescale {a},{b}: expected finite numbers"
                )));
            }
        }
        if self.downsample == Some(0) {
            return Err(invalid("--downsample must be an integer >= 1"));
        }
        if self.resize == Some(0) {
            return Err(invalid("--resize must be an integer >= 1"));
        }
        Ok(())
    }

    /// Applies the operations, returning the volume and one provenance line per operation
    /// applied (`window -1000,3000`, `crop 0:10,…`).
    pub fn apply(&self, mut vol: Volume, progress: &dyn Progress) -> Result<(Volume, Vec<String>)> {
        self.validate()?;
        let mut done = Vec::new();
        if self.hu_to_mu {
            for x in vol.data_mut() {
                *x = crate::values::hu_to_mu(*x);
            }
            done.push(HU_PROVENANCE.to_string());
        }
        if let Some((lo, hi)) = self.window {
            ops::window(&mut vol, lo, hi)?;
            done.push(format!("window {lo},{hi}"));
        }
        if let Some((slope, intercept)) = self.rescale {
            for x in vol.data_mut() {
                *x = crate::values::rescale(*x, slope, intercept);
            }
            done.push(format!("rescale {slope},{intercept}"));
        }
        if let Some(c) = self.crop {
            let b = match c {
                Crop::Box(b) => b,
                Crop::Auto { threshold } => {
                    let t = threshold.unwrap_or_else(|| ops::default_background(&vol));
                    ops::auto_crop_box(&vol, t).ok_or_else(|| {
                        invalid(format!(
                            "--crop auto: no voxel above the background threshold {t} (the \
                             volume is empty; give --crop-threshold)"
                        ))
                    })?
                }
            };
            vol = ops::crop(&vol, &b).map_err(|e| invalid(format!("--crop: {e}")))?;
            done.push(format!(
                "crop {}:{},{}:{},{}:{}",
                b[0][0], b[0][1], b[1][0], b[1][1], b[2][0], b[2][1]
            ));
        }
        if let Some(f) = self.downsample.filter(|&f| f > 1) {
            vol = ops::downsample(&vol, f, progress)?;
            done.push(format!("downsample {f} (box)"));
        }
        if let Some(n) = self.resize {
            vol = ops::resize(&vol, n, progress)?;
            done.push(format!("resize {n} (tent filter)"));
        }
        Ok((vol, done))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn operations_apply_in_order_and_are_recorded() {
        let v = Volume::from_fn([6, 5, 4], [1.0; 3], |i, j, k| {
            if (2..4).contains(&i) && (1..3).contains(&j) && k == 2 {
                3000.0
            } else {
                -1000.0
            }
        })
        .unwrap();
        let ops = VolumeOps {
            window: Some((-1000.0, 2000.0)),
            rescale: Some((0.001, 1.0)),
            crop: Some(Crop::Auto { threshold: None }),
            ..Default::default()
        };
        let (out, done) = ops.apply(v, &fvr_volume::NoProgress).unwrap();
        assert_eq!(
            done,
            ["window -1000,2000", "rescale 0.001,1", "crop 2:4,1:3,2:3"]
        );
        assert_eq!(out.dims(), [2, 2, 1]);
        assert!(
            out.data().iter().all(|&x| (x - 3.0).abs() < 1e-6),
            "{:?}",
            out.data()
        );
        for bad in [
            VolumeOps {
                window: Some((1.0, 1.0)),
                ..Default::default()
            },
            VolumeOps {
                downsample: Some(0),
                ..Default::default()
            },
            VolumeOps {
                rescale: Some((f64::NAN, 0.0)),
                ..Default::default()
            },
        ] {
            assert!(bad.validate().is_err());
        }
    }
}
