//! Writing and reading the single-channel OpenEXR files.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Cursor, Write};
use std::path::Path;

use exr::image::{AnyChannel, AnyChannels, Blocks, Encoding, FlatSamples, Layer};
use exr::math::Vec2;
use exr::meta::attribute::{IntegerBounds, LineOrder, Text};
use exr::meta::header::{ImageAttributes, LayerAttributes};
use exr::prelude::{ReadChannels, ReadLayers, SmallVec, WritableImage};

use crate::attr::{check_name, text_to_string};
use crate::{AttrValue, Compression, ExrError, Image};
use fvr_core::write_atomically;

/// The name of the one channel written (and read) by this crate: `Y`, which
/// OpenEXR, OpenImageIO, Nuke and Blender treat as luminance.
pub const CHANNEL_NAME: &str = "Y";

/// Largest width or height accepted; the OpenEXR data window must fit in
/// `i32` coordinates with room to spare (the `exr` crate's own limit).
const MAX_DIMENSION: usize = 1 << 30;

/// The name of the coverage alpha channel of a file written with [`ExrFrame::alpha`]: `A`,
/// which OpenEXR, OpenImageIO, Nuke and Blender read as the image's alpha.
pub const ALPHA_CHANNEL: &str = "A";

/// A rectangle of pixels: columns `x..x + width`, rows `y..y + height` (row 0 at the top).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRect {
    /// First column.
    pub x: usize,
    /// First row.
    pub y: usize,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
}

/// The standard OpenEXR camera attributes `worldToCamera` and `worldToNDC` (`m44f`): 4×4
/// matrices stored row by row and applied to row vectors, `p' = (x, y, z, 1) · M`, as
/// OpenEXR's Imath does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraMatrices {
    /// World to camera space (left-handed: x right, y up, z the viewing direction).
    pub world_to_camera: [f32; 16],
    /// World to normalized device coordinates: (0, 0) the display window's top-left corner,
    /// (1, 1) its bottom-right corner (z is the camera-space depth).
    pub world_to_ndc: [f32; 16],
}

/// Everything one OpenEXR file holds: one or more named single-channel layers, an optional
/// alpha, an optional data window, the camera and the custom attributes.
#[derive(Clone, Copy, Debug)]
pub struct ExrFrame<'a> {
    /// `(layer name, image)`. One layer named `""` is written as the plain channel `Y`;
    /// otherwise each layer `NAME` becomes the channel `NAME.Y`, which OpenImageIO, Nuke and
    /// Blender read as a layer (or pass) `NAME`. All images have one size, the display window.
    pub layers: &'a [(&'a str, &'a Image)],
    /// A coverage alpha channel `A`, of the layers' size.
    pub alpha: Option<&'a Image>,
    /// Store only these pixels (the data window); the display window stays the full image.
    pub data_window: Option<PixelRect>,
    /// The standard camera attributes, if known.
    pub camera: Option<CameraMatrices>,
    /// Custom header attributes (see [`write_exr`]).
    pub attrs: &'a [(String, AttrValue)],
}

/// Writes `image` as a one-part scan-line OpenEXR file with a single
/// `float32` channel `Y`, the given compression and the custom header
/// attributes `attrs`, atomically (see the [crate] docs).
///
/// Attribute names must be 1 to [`crate::MAX_ATTRIBUTE_NAME_LEN`] ASCII
/// letters, digits or `_` (not starting with a digit), must not repeat and
/// must not be one of OpenEXR's standard attribute names (`channels`,
/// `compression`, `owner`, `software`, ...). Text values are stored as
/// UTF-8 and must not contain NUL. Violations give [`ExrError::InvalidAttribute`] before any
/// file is created.
///
/// # Errors
///
/// [`ExrError::InvalidImage`] for a malformed image,
/// [`ExrError::InvalidAttribute`] as above, [`ExrError::Io`] when the
/// temporary file cannot be created, written, synced or renamed (e.g. the
/// directory does not exist), [`ExrError::Exr`] when encoding fails. In every
/// error case no file is left behind and an existing file at `path` is kept.
pub fn write_exr(
    path: &Path,
    image: &Image,
    attrs: &[(String, AttrValue)],
    compression: Compression,
) -> Result<(), ExrError> {
    let frame = ExrFrame {
        layers: &[("", image)],
        alpha: None,
        data_window: None,
        camera: None,
        attrs,
    };
    write_exr_frame(path, &frame, compression)
}

/// Checks a layer name: 1 to 64 ASCII letters, digits, `_` or `-`, not starting with a digit.
fn check_layer_name(name: &str) -> Result<(), String> {
    if name.is_empty() || name.len() > 64 {
        return Err(format!("layer name {name:?} must have 1 to 64 characters"));
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
    {
        return Err(format!(
            "layer name {name:?} contains {c:?}: only ASCII letters, digits, `_` and `-`"
        ));
    }
    if name.as_bytes()[0].is_ascii_digit() {
        return Err(format!("layer name {name:?} starts with a digit"));
    }
    Ok(())
}

/// The samples of `image` inside `rect`, row by row.
fn crop(image: &Image, rect: PixelRect) -> Vec<f32> {
    let mut out = Vec::with_capacity(rect.width * rect.height);
    for y in rect.y..rect.y + rect.height {
        let row = y * image.width + rect.x;
        out.extend_from_slice(&image.data[row..row + rect.width]);
    }
    out
}

/// Writes an [`ExrFrame`]: one part of scan lines holding every layer's channel (and `A`),
/// atomically, with the rules of [`write_exr`] for attributes and errors. The display window
/// is the layers' size at origin 0,0; the data window is [`ExrFrame::data_window`] or the
/// whole image.
///
/// # Errors
///
/// As [`write_exr`]; besides, [`ExrError::InvalidImage`] for no layers, layers (or alpha) of
/// different sizes, a bad or repeated layer name, an unnamed layer beside others, or a data
/// window that is empty or not inside the image.
pub fn write_exr_frame(
    path: &Path,
    frame: &ExrFrame<'_>,
    compression: Compression,
) -> Result<(), ExrError> {
    let invalid = |reason: String| ExrError::InvalidImage {
        path: path.to_path_buf(),
        reason,
    };
    let Some(&(_, first)) = frame.layers.first() else {
        return Err(invalid("no image to write".into()));
    };
    let images = frame.layers.iter().map(|l| l.1).chain(frame.alpha);
    for image in images {
        check_image(path, image)?;
        if (image.width, image.height) != (first.width, first.height) {
            return Err(invalid(format!(
                "images of {}x{} and {}x{} in one file: every layer has the same size",
                first.width, first.height, image.width, image.height
            )));
        }
    }
    let mut names: Vec<String> = Vec::with_capacity(frame.layers.len() + 1);
    for (layer, _) in frame.layers {
        let name = if layer.is_empty() && frame.layers.len() == 1 {
            CHANNEL_NAME.to_string()
        } else {
            check_layer_name(layer).map_err(&invalid)?;
            format!("{layer}.{CHANNEL_NAME}")
        };
        if names.contains(&name) {
            return Err(invalid(format!("layer {layer:?} given twice")));
        }
        names.push(name);
    }
    let rect = frame.data_window.unwrap_or(PixelRect {
        x: 0,
        y: 0,
        width: first.width,
        height: first.height,
    });
    let inside = rect.width >= 1
        && rect.height >= 1
        && rect
            .x
            .checked_add(rect.width)
            .is_some_and(|e| e <= first.width)
        && rect
            .y
            .checked_add(rect.height)
            .is_some_and(|e| e <= first.height);
    if !inside {
        return Err(invalid(format!(
            "data window {}x{} at {},{} is not inside the {}x{} image",
            rect.width, rect.height, rect.x, rect.y, first.width, first.height
        )));
    }

    let mut layer_attributes = LayerAttributes {
        other: exr_attributes(path, frame.attrs)?,
        // Within the 1 << 30 size limit checked above.
        layer_position: Vec2(rect.x as i32, rect.y as i32),
        ..LayerAttributes::default()
    };
    if let Some(c) = frame.camera {
        layer_attributes.world_to_camera = Some(c.world_to_camera);
        layer_attributes.world_to_normalized_device = Some(c.world_to_ndc);
    }
    let encoding = Encoding {
        compression: compression.to_exr(),
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    };
    let mut list = SmallVec::new();
    for (name, (_, image)) in names.iter().zip(frame.layers) {
        list.push(AnyChannel::new(
            name.as_str(),
            FlatSamples::F32(crop(image, rect)),
        ));
    }
    if let Some(alpha) = frame.alpha {
        list.push(AnyChannel::new(
            ALPHA_CHANNEL,
            FlatSamples::F32(crop(alpha, rect)),
        ));
    }
    let layer = Layer::new(
        (rect.width, rect.height),
        layer_attributes,
        encoding,
        AnyChannels::sort(list),
    );
    let display = IntegerBounds::from_dimensions((first.width, first.height));
    let exr_image = exr::image::Image::new(ImageAttributes::new(display), layer);

    let exr_error = |source| ExrError::Exr {
        path: path.to_path_buf(),
        action: "write",
        source,
    };
    let samples = rect.width * rect.height * (names.len() + usize::from(frame.alpha.is_some()));
    let mut bytes = Vec::with_capacity(samples * 4 + 4096);
    exr_image
        .write()
        .to_buffered(Cursor::new(&mut bytes))
        .map_err(exr_error)?;
    sort_header_attributes(&mut bytes)
        .map_err(|reason| exr_error(exr::error::Error::Invalid(reason.into())))?;

    write_atomically(path, |out| {
        out.write_all(&bytes)
            .map_err(|e| ExrError::io(path, "cannot write", e))
    })
}

/// Sorts the attributes of a single-part header by name, in place.
///
/// The `exr` crate keeps custom attributes in a `HashMap`, so it writes them
/// in a different order on every call; sorting (as the OpenEXR C++ library
/// does) makes identical inputs give byte-identical files. The header keeps
/// its length, so the offset table after it stays valid.
fn sort_header_attributes(bytes: &mut [u8]) -> Result<(), String> {
    fn c_string(bytes: &[u8], at: usize) -> Result<usize, String> {
        let rest = bytes.get(at..).unwrap_or_default();
        rest.iter()
            .position(|&b| b == 0)
            .map(|n| at + n)
            .ok_or_else(|| "unterminated header string".to_string())
    }
    const MULTIPART: u8 = 0x10; // bit 12 of the version field
    if bytes.len() < 8 || bytes[..4] != [0x76, 0x2f, 0x31, 0x01] || bytes[5] & MULTIPART != 0 {
        return Err("unexpected OpenEXR file layout from the encoder".into());
    }
    let start = 8;
    let mut entries: Vec<(usize, usize, usize)> = Vec::new(); // (start, name end, end)
    let mut at = start;
    while *bytes.get(at).ok_or("header has no end")? != 0 {
        let name_end = c_string(bytes, at)?;
        let type_end = c_string(bytes, name_end + 1)?;
        let size_at = type_end + 1;
        let size = bytes
            .get(size_at..size_at + 4)
            .ok_or("truncated attribute size")?;
        let size = usize::try_from(i32::from_le_bytes([size[0], size[1], size[2], size[3]]))
            .map_err(|_| "negative attribute size")?;
        let end = size_at + 4 + size;
        if end > bytes.len() {
            return Err("truncated attribute value".into());
        }
        entries.push((at, name_end, end));
        at = end;
    }
    let mut sorted = entries.clone();
    sorted.sort_by(|a, b| bytes[a.0..a.1].cmp(&bytes[b.0..b.1]));
    if sorted != entries {
        let reordered: Vec<u8> = sorted
            .iter()
            .flat_map(|&(s, _, e)| bytes[s..e].iter().copied())
            .collect();
        bytes[start..at].copy_from_slice(&reordered);
    }
    Ok(())
}

/// What [`read_exr_frame`] found in a file.
#[derive(Clone, Debug, PartialEq)]
pub struct ExrContents {
    /// Width and height of the display window.
    pub display_size: [usize; 2],
    /// Where the data window starts, relative to the display window's top-left corner.
    pub data_origin: [i64; 2],
    /// Every channel of the first part (data-window sized, converted to `f32`), sorted by
    /// name: `Y`, or `NAME.Y` per layer, and `A`.
    pub channels: Vec<(String, Image)>,
    /// The custom attributes, sorted by name (see [`read_exr`]).
    pub attrs: Vec<(String, AttrValue)>,
    /// `worldToCamera` and `worldToNDC`, when the file has both.
    pub camera: Option<CameraMatrices>,
}

impl ExrContents {
    /// The channel of that name.
    pub fn channel(&self, name: &str) -> Option<&Image> {
        self.channels.iter().find(|c| c.0 == name).map(|c| &c.1)
    }
}

/// Reads an OpenEXR file: the `Y` channel of its first part as an [`Image`]
/// (`half` and `uint` samples are converted to `f32`) and its custom header
/// attributes, sorted by name.
///
/// "Custom" means every attribute that is not one of OpenEXR's standard
/// attributes; those of a type [`AttrValue`] cannot represent (e.g.
/// `chromaticities`, `timecode`, opaque types) are skipped. Text attributes
/// are decoded as UTF-8 (as [`write_exr`] stores them), falling back to
/// Latin-1 for bytes that are not valid UTF-8. Attribute names are decoded
/// the same way.
///
/// # Errors
///
/// [`ExrError::Io`] when the file cannot be opened, [`ExrError::Exr`] when it
/// is not a readable OpenEXR file, [`ExrError::MissingChannel`] when it has no
/// `Y` channel (a layered file: [`read_exr_frame`]).
pub fn read_exr(path: &Path) -> Result<(Image, Vec<(String, AttrValue)>), ExrError> {
    let contents = read_exr_frame(path)?;
    let Some(i) = contents.channels.iter().position(|c| c.0 == CHANNEL_NAME) else {
        return Err(ExrError::MissingChannel {
            path: path.to_path_buf(),
            channels: contents.channels.into_iter().map(|c| c.0).collect(),
        });
    };
    let mut channels = contents.channels;
    Ok((channels.swap_remove(i).1, contents.attrs))
}

/// Reads every channel of an OpenEXR file's first part, with its windows, custom attributes
/// and camera (as [`read_exr`]).
///
/// # Errors
///
/// [`ExrError::Io`] when the file cannot be opened, [`ExrError::Exr`] when it is not a
/// readable OpenEXR file.
pub fn read_exr_frame(path: &Path) -> Result<ExrContents, ExrError> {
    let file = File::open(path).map_err(|e| ExrError::io(path, "cannot open", e))?;
    let exr_image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_buffered(BufReader::with_capacity(1 << 16, file))
        .map_err(|source| ExrError::Exr {
            path: path.to_path_buf(),
            action: "read",
            source,
        })?;

    let layer = &exr_image.layer_data;
    let (width, height) = (layer.size.width(), layer.size.height());
    let mut channels: Vec<(String, Image)> = layer
        .channel_data
        .list
        .iter()
        .map(|c| {
            let data: Vec<f32> = match &c.sample_data {
                FlatSamples::F32(v) => v.clone(),
                FlatSamples::F16(v) => v.iter().map(|h| h.to_f32()).collect(),
                // Integer ids: converted numerically (exact up to 2^24).
                FlatSamples::U32(v) => v.iter().map(|&u| u as f32).collect(),
            };
            let image = Image {
                width,
                height,
                data,
            };
            (text_to_string(c.name.as_slice()), image)
        })
        .collect();
    channels.sort_by(|a, b| a.0.cmp(&b.0));

    let mut attrs: Vec<(String, AttrValue)> = exr_image
        .attributes
        .other
        .iter()
        .chain(layer.attributes.other.iter())
        .filter_map(|(name, value)| {
            let name = text_to_string(name.as_slice());
            AttrValue::from_exr(value).map(|v| (name, v))
        })
        .collect();
    attrs.sort_by(|a, b| a.0.cmp(&b.0));
    let display = exr_image.attributes.display_window;
    let position = layer.attributes.layer_position;
    let camera = match (
        layer.attributes.world_to_camera,
        layer.attributes.world_to_normalized_device,
    ) {
        (Some(world_to_camera), Some(world_to_ndc)) => Some(CameraMatrices {
            world_to_camera,
            world_to_ndc,
        }),
        _ => None,
    };
    Ok(ExrContents {
        display_size: [display.size.width(), display.size.height()],
        data_origin: [
            i64::from(position.x()) - i64::from(display.position.x()),
            i64::from(position.y()) - i64::from(display.position.y()),
        ],
        channels,
        attrs,
        camera,
    })
}

fn check_image(path: &Path, image: &Image) -> Result<(), ExrError> {
    let invalid = |reason: String| ExrError::InvalidImage {
        path: path.to_path_buf(),
        reason,
    };
    image.check().map_err(invalid)?;
    if image.width > MAX_DIMENSION || image.height > MAX_DIMENSION {
        return Err(invalid(format!(
            "image is {}x{}: OpenEXR sizes are limited to {MAX_DIMENSION}",
            image.width, image.height
        )));
    }
    Ok(())
}

/// Validates and converts the custom attributes.
fn exr_attributes(
    path: &Path,
    attrs: &[(String, AttrValue)],
) -> Result<HashMap<Text, exr::meta::attribute::AttributeValue>, ExrError> {
    let invalid = |name: &str, reason: String| ExrError::InvalidAttribute {
        path: path.to_path_buf(),
        name: name.escape_debug().to_string(),
        reason,
    };
    let mut map = HashMap::with_capacity(attrs.len());
    for (name, value) in attrs {
        check_name(name).map_err(|r| invalid(name, r))?;
        let value = value.to_exr().map_err(|r| invalid(name, r))?;
        // `check_name` admits ASCII only, so this cannot fail.
        let text = Text::new_or_none(name)
            .ok_or_else(|| invalid(name, "attribute name is not ASCII".into()))?;
        if map.insert(text, value).is_some() {
            return Err(invalid(name, "attribute name given twice".into()));
        }
    }
    Ok(map)
}

#[cfg(test)]
mod tests {
    use super::sort_header_attributes;

    fn attribute(name: &str, kind: &str, value: &[u8]) -> Vec<u8> {
        let mut v = Vec::new();
        v.extend_from_slice(name.as_bytes());
        v.push(0);
        v.extend_from_slice(kind.as_bytes());
        v.push(0);
        v.extend_from_slice(&(value.len() as i32).to_le_bytes());
        v.extend_from_slice(value);
        v
    }

    #[test]
    fn sorts_attributes_and_keeps_the_rest() {
        let mut file = vec![0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0];
        file.extend(attribute("zeta", "int", &[1, 0, 0, 0]));
        file.extend(attribute("alpha", "string", b"abc"));
        file.extend(attribute("Mid", "float", &[0, 0, 128, 63]));
        file.push(0);
        file.extend_from_slice(b"offsets and pixels");
        let mut sorted = file[..8].to_vec();
        sorted.extend(attribute("Mid", "float", &[0, 0, 128, 63]));
        sorted.extend(attribute("alpha", "string", b"abc"));
        sorted.extend(attribute("zeta", "int", &[1, 0, 0, 0]));
        sorted.push(0);
        sorted.extend_from_slice(b"offsets and pixels");
        sort_header_attributes(&mut file).unwrap();
        assert_eq!(file, sorted);
    }

    #[test]
    fn rejects_unexpected_layouts() {
        assert!(sort_header_attributes(&mut [0; 4]).is_err());
        let mut multipart = vec![0x76, 0x2f, 0x31, 0x01, 2, 0x10, 0, 0, 0];
        assert!(sort_header_attributes(&mut multipart).is_err());
        let mut truncated = vec![0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0];
        truncated.extend(attribute("a", "int", &[1, 0, 0, 0]));
        truncated.truncate(truncated.len() - 2);
        assert!(sort_header_attributes(&mut truncated).is_err());
        let mut unterminated = vec![0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0, b'a'];
        assert!(sort_header_attributes(&mut unterminated).is_err());
    }
}
