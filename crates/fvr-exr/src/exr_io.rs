//! Writing and reading the single-channel OpenEXR files.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Cursor, Write};
use std::path::Path;

use exr::image::{AnyChannel, AnyChannels, Blocks, Encoding, FlatSamples, Layer};
use exr::meta::attribute::{LineOrder, Text};
use exr::meta::header::LayerAttributes;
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
    check_image(path, image)?;

    let layer_attributes = LayerAttributes {
        other: exr_attributes(path, attrs)?,
        ..LayerAttributes::default()
    };
    let encoding = Encoding {
        compression: compression.to_exr(),
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    };
    let mut list = SmallVec::new();
    list.push(AnyChannel::new(
        CHANNEL_NAME,
        FlatSamples::F32(image.data.clone()),
    ));
    let layer = Layer::new(
        (image.width, image.height),
        layer_attributes,
        encoding,
        AnyChannels::sort(list),
    );
    let exr_image = exr::image::Image::from_layer(layer);

    let exr_error = |source| ExrError::Exr {
        path: path.to_path_buf(),
        action: "write",
        source,
    };
    let mut bytes = Vec::with_capacity(image.data.len() * 4 + 4096);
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
/// `Y` channel.
pub fn read_exr(path: &Path) -> Result<(Image, Vec<(String, AttrValue)>), ExrError> {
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
    let channels = &layer.channel_data.list;
    let Some(channel) = channels
        .iter()
        .find(|c| c.name.as_slice() == CHANNEL_NAME.as_bytes())
    else {
        return Err(ExrError::MissingChannel {
            path: path.to_path_buf(),
            channels: channels.iter().map(|c| c.name.to_string()).collect(),
        });
    };
    let data: Vec<f32> = match &channel.sample_data {
        FlatSamples::F32(v) => v.clone(),
        FlatSamples::F16(v) => v.iter().map(|h| h.to_f32()).collect(),
        // Integer ids: converted numerically (exact up to 2^24).
        FlatSamples::U32(v) => v.iter().map(|&u| u as f32).collect(),
    };
    let image = Image {
        width: layer.size.width(),
        height: layer.size.height(),
        data,
    };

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
    Ok((image, attrs))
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
