//! Custom header attributes.

use std::fmt;

use exr::math::Vec2;
use exr::meta::attribute::{AttributeValue, Text};

/// Longest attribute name accepted by [`crate::write_exr`], in bytes.
///
/// OpenEXR files whose attribute names exceed 31 bytes need the "long names"
/// flag, which readers older than OpenEXR 1.7 reject; 31 keeps every file
/// readable everywhere.
pub const MAX_ATTRIBUTE_NAME_LEN: usize = 31;

/// The value of a custom header attribute.
///
/// Each variant is written as the OpenEXR attribute type in parentheses,
/// which is how `exrheader`, `iinfo -v` and the OpenEXR Python bindings
/// report it.
///
/// Text is stored as UTF-8 bytes: the OpenEXR format leaves the encoding of
/// `string` attributes open, but OpenEXR 3's Python bindings decode them as
/// UTF-8 (they cannot even open a file whose strings are not valid UTF-8)
/// and OpenImageIO (`iinfo`, `oiiotool`) passes the bytes through to UTF-8
/// terminals.
/// Any Unicode text is therefore accepted (`"θ = 30°"`), except text
/// containing NUL, which is rejected with
/// [`crate::ExrError::InvalidAttribute`] (C readers would truncate it).
/// The `exr` crate's own `Text::from`/`new_or_panic` constructors would
/// store one byte per character (Latin-1) and panic on anything else; this
/// crate does not use them for values.
#[derive(Debug, Clone, PartialEq)]
pub enum AttrValue {
    /// A 32-bit signed integer (`int`).
    I32(i32),
    /// A 32-bit float (`float`).
    F32(f32),
    /// A 64-bit float (`double`).
    F64(f64),
    /// A text (`string`), stored as UTF-8.
    Text(String),
    /// A 2D integer vector (`v2i`).
    V2I([i32; 2]),
    /// A 2D float vector (`v2f`).
    V2F([f32; 2]),
    /// A 3D integer vector (`v3i`).
    V3I([i32; 3]),
    /// A 3D float vector (`v3f`), e.g. a view direction.
    V3F([f32; 3]),
    /// A row-major 3×3 float matrix (`m33f`).
    M33F([f32; 9]),
    /// A row-major 4×4 float matrix (`m44f`).
    M44F([f32; 16]),
}

impl AttrValue {
    /// The OpenEXR type name this value is stored as (`int`, `float`,
    /// `double`, `string`, `v2i`, `v2f`, `v3i`, `v3f`, `m33f`, `m44f`).
    pub const fn type_name(&self) -> &'static str {
        match self {
            Self::I32(_) => "int",
            Self::F32(_) => "float",
            Self::F64(_) => "double",
            Self::Text(_) => "string",
            Self::V2I(_) => "v2i",
            Self::V2F(_) => "v2f",
            Self::V3I(_) => "v3i",
            Self::V3F(_) => "v3f",
            Self::M33F(_) => "m33f",
            Self::M44F(_) => "m44f",
        }
    }

    /// Converts to the `exr` crate's value; `Err` holds the reason for
    /// rejecting a text.
    pub(crate) fn to_exr(&self) -> Result<AttributeValue, String> {
        Ok(match self {
            Self::I32(v) => AttributeValue::I32(*v),
            Self::F32(v) => AttributeValue::F32(*v),
            Self::F64(v) => AttributeValue::F64(*v),
            Self::Text(s) => AttributeValue::Text(text_from_str(s)?),
            Self::V2I([x, y]) => AttributeValue::IntVec2(Vec2(*x, *y)),
            Self::V2F([x, y]) => AttributeValue::FloatVec2(Vec2(*x, *y)),
            Self::V3I([x, y, z]) => AttributeValue::IntVec3((*x, *y, *z)),
            Self::V3F([x, y, z]) => AttributeValue::FloatVec3((*x, *y, *z)),
            Self::M33F(m) => AttributeValue::Matrix3x3(*m),
            Self::M44F(m) => AttributeValue::Matrix4x4(*m),
        })
    }

    /// Converts from the `exr` crate's value; `None` for types this crate
    /// does not represent.
    pub(crate) fn from_exr(value: &AttributeValue) -> Option<Self> {
        Some(match value {
            AttributeValue::I32(v) => Self::I32(*v),
            AttributeValue::F32(v) => Self::F32(*v),
            AttributeValue::F64(v) => Self::F64(*v),
            AttributeValue::Text(t) => Self::Text(text_to_string(t.as_slice())),
            AttributeValue::IntVec2(Vec2(x, y)) => Self::V2I([*x, *y]),
            AttributeValue::FloatVec2(Vec2(x, y)) => Self::V2F([*x, *y]),
            AttributeValue::IntVec3((x, y, z)) => Self::V3I([*x, *y, *z]),
            AttributeValue::FloatVec3((x, y, z)) => Self::V3F([*x, *y, *z]),
            AttributeValue::Matrix3x3(m) => Self::M33F(*m),
            AttributeValue::Matrix4x4(m) => Self::M44F(*m),
            _ => return None,
        })
    }
}

/// Formats like `exrheader` does: numbers with Rust's shortest exact
/// representation, vectors as `(x, y, z)`, matrices as rows, text quoted.
impl fmt::Display for AttrValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fn list<T: fmt::Display>(f: &mut fmt::Formatter<'_>, items: &[T]) -> fmt::Result {
            f.write_str("(")?;
            for (i, item) in items.iter().enumerate() {
                if i > 0 {
                    f.write_str(", ")?;
                }
                write!(f, "{item}")?;
            }
            f.write_str(")")
        }
        fn matrix(f: &mut fmt::Formatter<'_>, m: &[f32], n: usize) -> fmt::Result {
            f.write_str("(")?;
            for (i, row) in m.chunks(n).enumerate() {
                if i > 0 {
                    f.write_str(", ")?;
                }
                list(f, row)?;
            }
            f.write_str(")")
        }
        match self {
            Self::I32(v) => write!(f, "{v}"),
            Self::F32(v) => write!(f, "{v}"),
            Self::F64(v) => write!(f, "{v}"),
            Self::Text(s) => write!(f, "\"{s}\""),
            Self::V2I(v) => list(f, v),
            Self::V2F(v) => list(f, v),
            Self::V3I(v) => list(f, v),
            Self::V3F(v) => list(f, v),
            Self::M33F(m) => matrix(f, m, 3),
            Self::M44F(m) => matrix(f, m, 4),
        }
    }
}

/// Encodes `s` as UTF-8 bytes, rejecting NUL.
fn text_from_str(s: &str) -> Result<Text, String> {
    if s.contains('\0') {
        return Err("text contains a NUL character, which OpenEXR readers would truncate".into());
    }
    Ok(Text::from_bytes_unchecked(s.as_bytes().into()))
}

/// Decodes a text attribute: UTF-8 when the bytes are valid UTF-8 (every
/// file written by this crate), else Latin-1 (one character per byte), as
/// older writers, including the `exr` crate's own `Text::from`, produce.
pub(crate) fn text_to_string(bytes: &[u8]) -> String {
    match std::str::from_utf8(bytes) {
        Ok(s) => s.to_owned(),
        Err(_) => bytes.iter().map(|&b| char::from(b)).collect(),
    }
}

/// Checks a custom attribute name: 1 to [`MAX_ATTRIBUTE_NAME_LEN`] ASCII
/// letters, digits or `_`, not starting with a digit, and not a name that
/// OpenEXR defines itself.
pub(crate) fn check_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("attribute name is empty".into());
    }
    if name.len() > MAX_ATTRIBUTE_NAME_LEN {
        return Err(format!(
            "attribute name is {} bytes long, at most {MAX_ATTRIBUTE_NAME_LEN} are allowed",
            name.len()
        ));
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_'))
    {
        return Err(format!(
            "attribute name contains {c:?}: only ASCII letters, digits and `_` are allowed"
        ));
    }
    if name.as_bytes()[0].is_ascii_digit() {
        return Err("attribute name starts with a digit".into());
    }
    if exr::meta::header::standard_names::ALL.contains(&name.as_bytes()) {
        return Err("this name is a standard OpenEXR attribute and cannot be custom".into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        for ok in [
            "fvrDir",
            "fvr_mode",
            "a",
            "x1",
            "_private",
            "A234567890123456789012345678901",
        ] {
            assert_eq!(check_name(ok), Ok(()), "{ok}");
        }
        for bad in [
            "",
            "fvr.dir",
            "fvr dir",
            "1abc",
            "θ",
            "channels",
            "compression",
            "owner",
            "software",
            "A2345678901234567890123456789012",
        ] {
            assert!(check_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn text_is_utf8() {
        let t = text_from_str("café θ 🙂").unwrap();
        assert_eq!(t.as_slice(), "café θ 🙂".as_bytes());
        assert_eq!(text_to_string(t.as_slice()), "café θ 🙂");
        assert!(text_from_str("a\0b").is_err());
        // Latin-1 bytes from other writers are still decoded.
        assert_eq!(text_to_string(b"caf\xe9 \xb1"), "café ±");
        assert_eq!(text_to_string(b""), "");
    }

    #[test]
    fn display_and_types() {
        assert_eq!(AttrValue::V3F([0.0, -1.5, 2.0]).to_string(), "(0, -1.5, 2)");
        assert_eq!(AttrValue::Text("x".into()).to_string(), "\"x\"");
        let m = AttrValue::M33F([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
        assert_eq!(m.to_string(), "((1, 0, 0), (0, 1, 0), (0, 0, 1))");
        assert_eq!(m.type_name(), "m33f");
        assert_eq!(AttrValue::F64(0.1).type_name(), "double");
    }
}
