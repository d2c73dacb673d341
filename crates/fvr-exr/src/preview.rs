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
    let (width, height) = png_size(path, image)?;
    options
        .validate()
        .map_err(|reason| ExrError::InvalidOptions {
            path: path.to_path_buf(),
            reason,
        })?;

    let map = ToneMap::new(image, options);
    let how = format!("percentile={}", options.percentile);
    write_png(path, image, &map, &how, width, height)
}

/// Writes a PNG preview of `image` with a given mapping (a window shared by the frames of a
/// sequence, see [`SequencePreview`]), atomically; its `Comment` chunk records `lo`, `hi` and
/// the gamma, and that the window was fixed.
///
/// # Errors
/// As [`write_png_preview`]; [`ExrError::InvalidOptions`] for a non-finite window or gamma.
pub fn write_png_with_map(path: &Path, image: &Image, map: &ToneMap) -> Result<(), ExrError> {
    write_mapped(path, image, map, "window=given")
}

/// [`write_png_with_map`], `how` saying how the window was chosen.
fn write_mapped(path: &Path, image: &Image, map: &ToneMap, how: &str) -> Result<(), ExrError> {
    let (width, height) = png_size(path, image)?;
    if !(map.lo.is_finite() && map.hi.is_finite() && map.gamma.is_finite() && map.gamma > 0.0) {
        return Err(ExrError::InvalidOptions {
            path: path.to_path_buf(),
            reason: format!(
                "preview window {}..{} with gamma {} is not finite",
                map.lo, map.hi, map.gamma
            ),
        });
    }
    write_png(path, image, map, how, width, height)
}

/// The PNG width and height of a valid `image` (an error naming `path` otherwise).
fn png_size(path: &Path, image: &Image) -> Result<(u32, u32), ExrError> {
    let invalid_image = |reason: String| ExrError::InvalidImage {
        path: path.to_path_buf(),
        reason,
    };
    image.check().map_err(invalid_image)?;
    match (u32::try_from(image.width), u32::try_from(image.height)) {
        (Ok(width), Ok(height)) => Ok((width, height)),
        _ => Err(invalid_image(format!(
            "image is {}x{}: too large for PNG",
            image.width, image.height
        ))),
    }
}

/// The PNG of `image` under `map`; `how` says how the window was chosen (for the comment).
fn write_png(
    path: &Path,
    image: &Image,
    map: &ToneMap,
    how: &str,
    width: u32,
    height: u32,
) -> Result<(), ExrError> {
    let mut bytes = Vec::with_capacity(image.data.len() * 2);
    for &v in &image.data {
        bytes.extend_from_slice(&map.apply(v).to_be_bytes());
    }
    let comment = format!(
        "fvr preview: lo={} hi={} {how} gamma={}{}",
        map.lo,
        map.hi,
        map.gamma,
        if map.is_degenerate() {
            " (constant image or empty window: all zero)"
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

/// How the previews of a sequence are windowed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PreviewWindow {
    /// The window of the first frame ([`ToneMap::new`]) for every frame: a turntable does not
    /// flicker (the default).
    First,
    /// Each frame's own window from its percentiles, as a single image's.
    PerFrame,
    /// A fixed window.
    Fixed {
        /// Black (and below).
        lo: f32,
        /// White (and above).
        hi: f32,
    },
}

impl std::str::FromStr for PreviewWindow {
    type Err = String;

    /// `first`, `auto` (each frame its own) or `LO,HI` with LO < HI, both finite.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "first" => return Ok(PreviewWindow::First),
            "auto" => return Ok(PreviewWindow::PerFrame),
            _ => {}
        }
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let [lo, hi] = parts[..] else {
            return Err(format!(
                "preview window '{s}': expected first, auto or LO,HI"
            ));
        };
        let num = |t: &str| {
            t.parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("preview window '{s}': '{t}' is not a finite number"))
        };
        let (lo, hi) = (num(lo)?, num(hi)?);
        if lo >= hi {
            return Err(format!("preview window '{s}': LO must be below HI"));
        }
        Ok(PreviewWindow::Fixed { lo, hi })
    }
}

/// The previews of one sequence: the window policy and, for [`PreviewWindow::First`], the
/// window the first frame set.
#[derive(Debug, Clone)]
pub struct SequencePreview {
    window: PreviewWindow,
    options: PreviewOptions,
    first: Option<ToneMap>,
}

impl SequencePreview {
    /// Checks `options` ([`PreviewOptions::validate`]).
    pub fn new(window: PreviewWindow, options: PreviewOptions) -> Result<Self, String> {
        options.validate()?;
        Ok(SequencePreview {
            window,
            options,
            first: None,
        })
    }

    /// The mapping of the next frame `image`.
    pub fn map_for(&mut self, image: &Image) -> ToneMap {
        match self.window {
            PreviewWindow::PerFrame => ToneMap::new(image, &self.options),
            PreviewWindow::Fixed { lo, hi } => ToneMap {
                lo,
                hi,
                gamma: self.options.gamma,
            },
            PreviewWindow::First => *self
                .first
                .get_or_insert_with(|| ToneMap::new(image, &self.options)),
        }
    }

    /// Writes the preview of the next frame.
    pub fn write(&mut self, path: &Path, image: &Image) -> Result<(), ExrError> {
        if self.window == PreviewWindow::PerFrame {
            return write_png_preview(path, image, &self.options);
        }
        let map = self.map_for(image);
        let how = match self.window {
            PreviewWindow::Fixed { .. } => "window=fixed",
            _ => "window=first-frame",
        };
        write_mapped(path, image, &map, how)
    }
}

impl Default for SequencePreview {
    fn default() -> Self {
        SequencePreview {
            window: PreviewWindow::First,
            options: PreviewOptions::default(),
            first: None,
        }
    }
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
    #[test]
    fn a_sequence_keeps_the_first_frames_window() {
        let bright = image(vec![0.0, 1.0, 2.0, 4.0]);
        let dim = image(vec![0.0, 0.5, 1.0, 2.0]);
        let linear = PreviewOptions {
            percentile: 100.0,
            gamma: 1.0,
        };
        let mut seq = SequencePreview::new(PreviewWindow::First, linear).unwrap();
        assert_eq!(seq.map_for(&bright).hi, 4.0);
        // The dimmer second frame keeps the first's white point: it is shown half as bright.
        let second = seq.map_for(&dim);
        assert_eq!((second.lo, second.hi), (0.0, 4.0));
        assert_eq!(second.apply(2.0), 32768);
        let mut own = SequencePreview::new(PreviewWindow::PerFrame, linear).unwrap();
        own.map_for(&bright);
        assert_eq!(own.map_for(&dim).hi, 2.0);
        let mut fixed: SequencePreview =
            SequencePreview::new("-1,3".parse().unwrap(), linear).unwrap();
        let m = fixed.map_for(&bright);
        assert_eq!((m.lo, m.hi), (-1.0, 3.0));
        assert_eq!(m.apply(1.0), 32768);
    }

    #[test]
    fn preview_windows_parse_and_refuse() {
        assert_eq!("first".parse(), Ok(PreviewWindow::First));
        assert_eq!("auto".parse(), Ok(PreviewWindow::PerFrame));
        assert_eq!(
            " 0.5 , 2 ".trim().parse(),
            Ok(PreviewWindow::Fixed { lo: 0.5, hi: 2.0 })
        );
        for bad in ["", "1", "2,1", "1,1", "0,inf", "nan,1", "a,b", "1,2,3"] {
            assert!(bad.parse::<PreviewWindow>().is_err(), "{bad}");
        }
        let bad_gamma = PreviewOptions {
            percentile: 50.0,
            gamma: 0.0,
        };
        assert!(SequencePreview::new(PreviewWindow::First, bad_gamma).is_err());
    }
}
