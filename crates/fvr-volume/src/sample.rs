//! Scalar sample types and byte orders shared by every reader.

use std::fmt;
use std::str::FromStr;

/// The scalar type of the samples stored in a file. Every reader converts to `f32` on load; this
/// records what the file held.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ScalarType {
    U8,
    I8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl ScalarType {
    /// Every supported type.
    pub const ALL: [ScalarType; 10] = [
        ScalarType::U8,
        ScalarType::I8,
        ScalarType::I16,
        ScalarType::U16,
        ScalarType::I32,
        ScalarType::U32,
        ScalarType::I64,
        ScalarType::U64,
        ScalarType::F32,
        ScalarType::F64,
    ];

    /// Bytes per sample.
    pub fn size(self) -> usize {
        match self {
            ScalarType::U8 | ScalarType::I8 => 1,
            ScalarType::I16 | ScalarType::U16 => 2,
            ScalarType::I32 | ScalarType::U32 | ScalarType::F32 => 4,
            ScalarType::I64 | ScalarType::U64 | ScalarType::F64 => 8,
        }
    }

    /// Short Rust-style name: `u8`, `i16`, `f32`, ...
    pub fn name(self) -> &'static str {
        match self {
            ScalarType::U8 => "u8",
            ScalarType::I8 => "i8",
            ScalarType::I16 => "i16",
            ScalarType::U16 => "u16",
            ScalarType::I32 => "i32",
            ScalarType::U32 => "u32",
            ScalarType::I64 => "i64",
            ScalarType::U64 => "u64",
            ScalarType::F32 => "f32",
            ScalarType::F64 => "f64",
        }
    }

    /// Whether the type is a floating-point type.
    pub fn is_float(self) -> bool {
        matches!(self, ScalarType::F32 | ScalarType::F64)
    }
}

impl fmt::Display for ScalarType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ScalarType {
    type Err = String;

    /// Parses `u8 i8 i16 u16 i32 u32 i64 u64 f32 f64` and the common C / NumPy spellings
    /// (`uint8`, `uchar`, `int8`, `int16`, `short`, `ushort`, `int`, `int32`, `uint`, `int64`,
    /// `uint64`, `float`, `float32`, `double`, `float64`, ...), case-insensitively.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim().to_ascii_lowercase();
        Ok(match t.as_str() {
            "u8" | "uint8" | "uint8_t" | "uchar" | "unsigned char" => ScalarType::U8,
            "i8" | "int8" | "int8_t" | "schar" | "signed char" | "char" => ScalarType::I8,
            "i16" | "int16" | "int16_t" | "short" | "signed short" => ScalarType::I16,
            "u16" | "uint16" | "uint16_t" | "ushort" | "unsigned short" => ScalarType::U16,
            "i32" | "int32" | "int32_t" | "int" | "signed int" => ScalarType::I32,
            "u32" | "uint32" | "uint32_t" | "uint" | "unsigned int" => ScalarType::U32,
            "i64" | "int64" | "int64_t" | "longlong" | "long long" => ScalarType::I64,
            "u64" | "uint64" | "uint64_t" | "ulonglong" | "unsigned long long" => ScalarType::U64,
            "f32" | "float" | "float32" => ScalarType::F32,
            "f64" | "double" | "float64" => ScalarType::F64,
            _ => {
                return Err(format!(
                    "unknown scalar type '{}' (expected u8, i8, i16, u16, i32, u32, i64, u64, f32 or f64)",
                    s.trim()
                ))
            }
        })
    }
}

/// Byte order of multi-byte samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Endian {
    Little,
    Big,
}

impl Endian {
    /// The byte order of the machine running this code.
    pub fn native() -> Endian {
        if cfg!(target_endian = "big") {
            Endian::Big
        } else {
            Endian::Little
        }
    }
}

impl fmt::Display for Endian {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Endian::Little => "little",
            Endian::Big => "big",
        })
    }
}

impl FromStr for Endian {
    type Err = String;

    /// Parses `little`/`le`/`lsb` and `big`/`be`/`msb`, case-insensitively.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "little" | "le" | "lsb" | "little-endian" => Ok(Endian::Little),
            "big" | "be" | "msb" | "big-endian" => Ok(Endian::Big),
            _ => Err(format!(
                "unknown byte order '{}' (expected little or big)",
                s.trim()
            )),
        }
    }
}

/// Linear map applied to raw sample values on load (`value · slope + intercept`), as NIfTI's
/// `scl_slope`/`scl_inter`.
pub(crate) type Scale = Option<(f64, f64)>;

macro_rules! decode_as {
    ($bytes:expr, $endian:expr, $scale:expr, $out:expr, $t:ty, $n:expr) => {{
        let it = $bytes.chunks_exact($n).map(|c| {
            let mut a = [0u8; $n];
            a.copy_from_slice(c);
            match $endian {
                Endian::Little => <$t>::from_le_bytes(a),
                Endian::Big => <$t>::from_be_bytes(a),
            }
        });
        match $scale {
            None => $out.extend(it.map(|v| v as f32)),
            Some((m, b)) => $out.extend(it.map(|v| (v as f64 * m + b) as f32)),
        }
    }};
}

/// Decodes whole samples of `ty` from `bytes` (a trailing partial sample is ignored) and appends
/// them to `out` as `f32`.
pub(crate) fn decode_into(
    bytes: &[u8],
    ty: ScalarType,
    endian: Endian,
    scale: Scale,
    out: &mut Vec<f32>,
) {
    match ty {
        ScalarType::U8 => decode_as!(bytes, endian, scale, out, u8, 1),
        ScalarType::I8 => decode_as!(bytes, endian, scale, out, i8, 1),
        ScalarType::I16 => decode_as!(bytes, endian, scale, out, i16, 2),
        ScalarType::U16 => decode_as!(bytes, endian, scale, out, u16, 2),
        ScalarType::I32 => decode_as!(bytes, endian, scale, out, i32, 4),
        ScalarType::U32 => decode_as!(bytes, endian, scale, out, u32, 4),
        ScalarType::I64 => decode_as!(bytes, endian, scale, out, i64, 8),
        ScalarType::U64 => decode_as!(bytes, endian, scale, out, u64, 8),
        ScalarType::F32 => decode_as!(bytes, endian, scale, out, f32, 4),
        ScalarType::F64 => decode_as!(bytes, endian, scale, out, f64, 8),
    }
}
