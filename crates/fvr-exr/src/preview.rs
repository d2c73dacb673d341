//! Tone-mapped 16-bit grayscale PNG previews.

use std::path::Path;

use crate::{ExrError, Image};
use fvr_core::write_atomically;

/// Negative values down to this fraction of the white point count as ringing, not content,
/// and are shown black (contour images of sharp phantoms reach −5 % of their peak).
pub const RINGING: f32 = 0.25;

/// Parameters of the preview tone mapping (see [`ToneMap`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreviewOptions {
    /// Percentile of the finite samples used as the white point `hi`, in
    /// `(0, 100]`. Default `99.9`, so that a few hot pixels do not darken
    /// the whole preview; `100` uses the maximum.
    pub percentile: f64,
    /// Exponent applied to the normalized value: `out = t^gamma`. Default
    /// `1/2.2` (≈ 0.4545, an approximate sRGB-like encoding of linear
    /// data); `1.0` writes linear values. Must be finite and `> 0`.
    pub gamma: f64,
}

impl Default for PreviewOptions {
    fn default() -> Self {
        Self {
            percentile: 99.9,
            gamma: 1.0 / 2.2,
        }
    }
}

impl PreviewOptions {
    /// Checks the ranges documented on the fields.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.percentile > 0.0 && self.percentile <= 100.0) {
            return Err(format!(
                "percentile {} is outside (0, 100]",
                self.percentile
            ));
        }
        if !(self.gamma.is_finite() && self.gamma > 0.0) {
            return Err(format!(
                "gamma {} is not a finite positive number",
                self.gamma
            ));
        }
        Ok(())
    }
}

/// The mapping from `f32` samples to 16-bit preview values.
///
/// Computed from the finite samples of an image ([`ToneMap::new`]):
///
/// * `lo = min` of the finite samples if that minimum is negative by more than
///   `RINGING` of the white point, else `0`;
/// * `hi =` the `percentile`-th percentile of the finite samples by nearest
///   rank (the `ceil(p/100 · n)`-th smallest of `n`); if that is `≤ lo`
///   (mostly-empty images), `hi =` the maximum instead;
/// * if there is no finite sample or all finite samples are equal (a
///   constant image), the map is *degenerate* and every output is `0`.
///
/// A sample `v` then maps to ([`ToneMap::apply`])
///
/// ```text
/// NaN, ±inf            → 0
/// t   = clamp((v - lo) / (hi - lo), 0, 1)      (in f64)
/// out = round(t^gamma · 65535)
/// ```
///
/// so `lo` (and below) is black, `hi` (and above) is white.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToneMap {
    /// Black point.
    pub lo: f32,
    /// White point; `hi <= lo` marks a degenerate (all-zero) map.
    pub hi: f32,
    /// Exponent applied after normalization.
    pub gamma: f64,
}

impl ToneMap {
    /// Derives the mapping for `image` as documented on [`ToneMap`].
    ///
    /// Options outside their documented ranges are clamped (percentile into
    /// `(0, 100]`; an invalid gamma becomes `1`); [`write_png_preview`]
    /// rejects them instead.
    pub fn new(image: &Image, options: &PreviewOptions) -> Self {
        let gamma = if options.gamma.is_finite() && options.gamma > 0.0 {
            options.gamma
        } else {
            1.0
        };
        let degenerate = Self {
            lo: 0.0,
            hi: 0.0,
            gamma,
        };
        let mut finite: Vec<f32> = image
            .data
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        if finite.is_empty() {
            return degenerate;
        }
        let (min, max) = finite
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        if min == max {
            return degenerate;
        }
        let p = if options.percentile.is_nan() {
            100.0
        } else {
            options.percentile.clamp(f64::MIN_POSITIVE, 100.0)
        };
        let n = finite.len();
        let rank = ((p / 100.0 * n as f64).ceil() as usize).clamp(1, n);
        let (_, &mut pct, _) = finite.select_nth_unstable_by(rank - 1, f32::total_cmp);
        // Band-limited reconstructions ring below zero around sharp edges, and a truncated
        // spherical-harmonic series (contour images) has negative lobes: negatives smaller
        // than RINGING of the white point are not content, and mapping them to black would
        // turn an empty background grey.
        let lo = if min < 0.0 && (pct <= 0.0 || -min > RINGING * pct) {
            min
        } else {
            0.0
        };
        let hi = if pct > lo { pct } else { max };
        Self { lo, hi, gamma }
    }

    /// Whether every sample maps to 0 (no finite samples, or a constant
    /// image).
    pub fn is_degenerate(&self) -> bool {
        self.hi.partial_cmp(&self.lo) != Some(std::cmp::Ordering::Greater)
    }

    /// Maps one sample to its 16-bit preview value (formula on
    /// [`ToneMap`]).
    pub fn apply(&self, v: f32) -> u16 {
        if !v.is_finite() || self.is_degenerate() {
            return 0;
        }
        let (lo, hi) = (f64::from(self.lo), f64::from(self.hi));
        let t = ((f64::from(v) - lo) / (hi - lo)).clamp(0.0, 1.0);
        let t = if self.gamma == 1.0 {
            t
        } else {
            t.powf(self.gamma)
        };
        (t * 65535.0).round() as u16
    }
}

/// Tone-maps `image` for a preview: the mapping used and the 16-bit values,
/// row-major, top row first (what [`write_png_preview`] stores).
pub fn tone_map(image: &Image, options: &PreviewOptions) -> (ToneMap, Vec<u16>) {
    let map = ToneMap::new(image, options);
    let values = image.data.iter().map(|&v| map.apply(v)).collect();
    (map, values)
}

/// Writes a 16-bit grayscale PNG preview of `image`, tone-mapped as
/// documented on [`ToneMap`], atomically like [`crate::write_exr`].
///
/// The PNG carries a `gAMA` chunk equal to `options.gamma` and a `Comment`
/// text chunk recording `lo`, `hi`, the percentile and the gamma used.
///
/// # Errors
///
/// [`ExrError::InvalidImage`] for a malformed image (or one wider or taller
/// than `u32::MAX`), [`ExrError::InvalidOptions`] for out-of-range options,
/// [`ExrError::Io`] / [`ExrError::Png`] when writing fails; no file is left
/// behind on error.
pub fn write_png_preview(
    path: &Path,
    image: &Image,
    options: &PreviewOptions,
) -> Result<(), ExrError> {
    let invalid_image = |reason: String| ExrError::InvalidImage {
        path: path.to_path_buf(),
        reason,
    };
    image.check().map_err(invalid_image)?;
    let (Ok(width), Ok(height)) = (u32::try_from(image.width), u32::try_from(image.height)) else {
        return Err(invalid_image(format!(
            "image is {}x{}: too large for PNG",
            image.width, image.height
        )));
    };
    options
        .validate()
        .map_err(|reason| ExrError::InvalidOptions {
            path: path.to_path_buf(),
            reason,
        })?;

    let (map, values) = tone_map(image, options);
    let mut bytes = Vec::with_capacity(values.len() * 2);
    for v in values {
        bytes.extend_from_slice(&v.to_be_bytes());
    }
    let comment = format!(
        "fvr preview: lo={} hi={} percentile={} gamma={}{}",
        map.lo,
        map.hi,
        options.percentile,
        map.gamma,
        if map.is_degenerate() {
            " (constant image: all zero)"
        } else {
            ""
        }
    );

    let png_error = |source| ExrError::Png {
        path: path.to_path_buf(),
        source,
    };
    write_atomically(path, |out| {
        let mut encoder = png::Encoder::new(out, width, height);
        encoder.set_color(png::ColorType::Grayscale);
        encoder.set_depth(png::BitDepth::Sixteen);
        encoder.set_source_gamma(png::ScaledFloat::new(map.gamma as f32));
        encoder
            .add_text_chunk("Comment".to_string(), comment)
            .map_err(png_error)?;
        let mut writer = encoder.write_header().map_err(png_error)?;
        writer.write_image_data(&bytes).map_err(png_error)?;
        writer.finish().map_err(png_error)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(data: Vec<f32>) -> Image {
        Image {
            width: data.len(),
            height: 1,
            data,
        }
    }

    #[test]
    fn linear_ramp() {
        let opts = PreviewOptions {
            percentile: 100.0,
            gamma: 1.0,
        };
        let (map, v) = tone_map(&image(vec![0.0, 1.0, 2.0, 4.0]), &opts);
        assert_eq!((map.lo, map.hi), (0.0, 4.0));
        assert_eq!(v, vec![0, 16384, 32768, 65535]);
    }

    #[test]
    fn small_negative_ringing_is_black() {
        let opts = PreviewOptions {
            percentile: 100.0,
            gamma: 1.0,
        };
        let (map, v) = tone_map(&image(vec![-0.01, 0.0, 2.0]), &opts);
        assert_eq!((map.lo, map.hi), (0.0, 2.0));
        assert_eq!(v, vec![0, 0, 65535]);
    }

    #[test]
    fn negative_values_use_min_as_black() {
        let opts = PreviewOptions {
            percentile: 100.0,
            gamma: 1.0,
        };
        let (map, v) = tone_map(&image(vec![-2.0, 0.0, 2.0]), &opts);
        assert_eq!((map.lo, map.hi), (-2.0, 2.0));
        assert_eq!(v, vec![0, 32768, 65535]);
    }

    #[test]
    fn hot_pixel_is_ignored_by_percentile() {
        let mut data: Vec<f32> = (0..10_000).map(|i| (i % 100) as f32 / 99.0).collect();
        data[1234] = 1.0e6;
        let (map, v) = tone_map(&image(data), &PreviewOptions::default());
        assert_eq!(map.lo, 0.0);
        assert_eq!(map.hi, 1.0);
        assert_eq!(v[1234], 65535);
        assert_eq!(v[99], 65535);
        assert_eq!(v[0], 0);
    }

    #[test]
    fn sparse_image_falls_back_to_max() {
        let mut data = vec![0.0f32; 100_000];
        data[7] = 3.0;
        let (map, v) = tone_map(&image(data), &PreviewOptions::default());
        assert_eq!((map.lo, map.hi), (0.0, 3.0));
        assert_eq!(v[7], 65535);
        assert_eq!(v[8], 0);
    }

    #[test]
    fn constant_and_non_finite_give_zero() {
        for data in [
            vec![5.0f32; 9],
            vec![0.0; 9],
            vec![-1.0; 9],
            vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY],
            vec![2.0, f32::NAN, 2.0],
        ] {
            let (map, v) = tone_map(&image(data.clone()), &PreviewOptions::default());
            assert!(map.is_degenerate(), "{data:?}");
            assert!(v.iter().all(|&x| x == 0), "{data:?}");
        }
        let (_, v) = tone_map(
            &image(vec![0.0, f32::NAN, 1.0, f32::INFINITY, f32::NEG_INFINITY]),
            &PreviewOptions::default(),
        );
        assert_eq!(v, vec![0, 0, 65535, 0, 0]);
    }

    #[test]
    fn gamma_is_applied() {
        let opts = PreviewOptions {
            percentile: 100.0,
            gamma: 0.5,
        };
        let (_, v) = tone_map(&image(vec![0.0, 0.25, 1.0]), &opts);
        assert_eq!(v, vec![0, 32768, 65535]);
    }

    #[test]
    fn options_are_validated() {
        assert!(PreviewOptions::default().validate().is_ok());
        for (percentile, gamma) in [
            (0.0, 1.0),
            (100.1, 1.0),
            (f64::NAN, 1.0),
            (50.0, 0.0),
            (50.0, f64::INFINITY),
        ] {
            assert!(PreviewOptions { percentile, gamma }.validate().is_err());
        }
    }
}
