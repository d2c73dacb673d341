//! Float image output for fvr: OpenEXR files and 16-bit PNG previews.
//!
//! Renders leave fvr as `float32` OpenEXR images meant for compositing tools
//! (Nuke, Blender, `oiiotool`). Every file written here ([`write_exr`],
//! [`write_exr_frame`]) has
//!
//! * exactly one part (no multi-part, no `name` attribute) of scan lines in
//!   increasing line order (row 0 of [`Image`] is the top row),
//! * one `FLOAT` channel `Y` (which OpenEXR, OpenImageIO and Blender read as
//!   luminance), or one `NAME.Y` per layer of an [`ExrFrame`], which they read
//!   as layers, and optionally a coverage alpha `A`,
//! * a display window at origin `0,0` of the images' size, and a data window
//!   equal to it or a rectangle inside it ([`PixelRect`]),
//! * optionally the standard camera attributes `worldToCamera` and
//!   `worldToNDC` ([`CameraMatrices`]),
//! * the requested [`Compression`] (default [`Compression::Zip`], lossless),
//! * the caller's custom header attributes ([`AttrValue`]), stored as ordinary
//!   typed header attributes (`int`, `float`, `double`, `string`, `v2i`,
//!   `v2f`, `v3i`, `v3f`, `m33f`, `m44f`; text as UTF-8), so `exrheader`,
//!   `iinfo -v` and the OpenEXR Python bindings list them next to the
//!   standard ones,
//! * header attributes sorted by name (as the OpenEXR C++ library writes
//!   them), so identical inputs give byte-identical files.
//!
//! Files are written atomically: the bytes go to a hidden temporary file in
//! the destination directory, which is flushed, synced and then renamed over
//! the destination. On any error the temporary file is removed and the
//! destination is left untouched (an existing file is not replaced and no
//! partial file appears).
//!
//! [`write_png_preview`] writes a tone-mapped 16-bit grayscale PNG of the
//! same image for quick looks; see [`ToneMap`] for the exact mapping.
//!
//! Every error ([`ExrError`]) names the file it concerns.

#![warn(missing_docs)]

mod attr;
mod compression;
mod error;
mod exr_io;
mod preview;

pub use attr::{AttrValue, MAX_ATTRIBUTE_NAME_LEN};
pub use compression::{Compression, ParseCompressionError};
pub use error::ExrError;
pub use exr_io::{
    read_exr, read_exr_frame, write_exr, write_exr_frame, CameraMatrices, ExrContents, ExrFrame,
    PixelRect, ALPHA_CHANNEL, CHANNEL_NAME,
};
pub use preview::{
    tone_map, write_png_preview, write_png_with_map, PreviewOptions, PreviewWindow,
    SequencePreview, ToneMap,
};

/// A single-channel `f32` image, row-major, row 0 is the top row.
///
/// The value of pixel `(x, y)` (column `x`, row `y`) is
/// `data[y * width + x]`. A valid image has `width >= 1`, `height >= 1` and
/// `data.len() == width * height`; the writers check this and report an
/// [`ExrError::InvalidImage`] otherwise.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Number of columns.
    pub width: usize,
    /// Number of rows.
    pub height: usize,
    /// `width * height` samples, row by row, top row first.
    pub data: Vec<f32>,
}

impl Image {
    /// An image of the given size filled with zeros.
    pub fn zeros(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            data: vec![0.0; width * height],
        }
    }

    /// An image whose pixel `(x, y)` is `f(x, y)` (column `x`, row `y`, row 0
    /// at the top).
    pub fn from_fn(width: usize, height: usize, mut f: impl FnMut(usize, usize) -> f32) -> Self {
        let mut data = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Self {
            width,
            height,
            data,
        }
    }

    /// The value at column `x`, row `y` (row 0 at the top), or `None` when
    /// outside the image.
    pub fn get(&self, x: usize, y: usize) -> Option<f32> {
        if x < self.width && y < self.height {
            self.data.get(y * self.width + x).copied()
        } else {
            None
        }
    }

    /// Checks the invariants described on [`Image`]; returns the reason when
    /// they do not hold.
    pub fn check(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "image is {}x{}: width and height must be at least 1",
                self.width, self.height
            ));
        }
        match self.width.checked_mul(self.height) {
            Some(n) if n == self.data.len() => Ok(()),
            Some(n) => Err(format!(
                "image is {}x{} = {n} pixels but has {} samples",
                self.width,
                self.height,
                self.data.len()
            )),
            None => Err(format!(
                "image size {}x{} overflows",
                self.width, self.height
            )),
        }
    }
}
