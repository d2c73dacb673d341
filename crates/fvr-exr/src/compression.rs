//! The OpenEXR compression methods offered by [`crate::write_exr`].

use std::fmt;
use std::str::FromStr;

/// OpenEXR compression of the `float32` `Y` channel.
///
/// All methods that the `exr` crate (1.74) can encode are offered. For the
/// `float32` data written by this crate:
///
/// | variant | name    | lines/block | `float32` data                                   |
/// |---------|---------|-------------|--------------------------------------------------|
/// | `None`  | `none`  | 1           | lossless (bit-exact)                             |
/// | `Rle`   | `rle`   | 1           | lossless                                         |
/// | `Zips`  | `zips`  | 1           | lossless                                         |
/// | `Zip`   | `zip`   | 16          | lossless (the default)                           |
/// | `Piz`   | `piz`   | 32          | lossless                                         |
/// | `Pxr24` | `pxr24` | 16          | lossy: rounded to 24-bit floats (8-bit exponent, 15-bit mantissa), relative error ≤ 2⁻¹⁶; ±inf kept, NaN stays NaN (payload truncated) |
/// | `B44`   | `b44`   | 32          | lossless: B44 only compresses `half` channels, `float` samples are stored unchanged (no size gain) |
/// | `B44a`  | `b44a`  | 32          | as `B44`                                         |
/// | `Dwaa`  | `dwaa`  | 32          | lossy: `Y` is converted to `half` and DCT-quantized (default level 45): magnitudes beyond ≈65504 are clamped, NaN and infinities are lost, errors typically 0.1–1 % of the signal; for looks only, never for data |
/// | `Dwab`  | `dwab`  | 256         | as `Dwaa`                                        |
///
/// "Lossless" includes NaN and infinity bit patterns for `None` to `Piz`
/// and `B44`/`B44a`. Blocks that a method cannot shrink are stored
/// uncompressed (as OpenEXR does), so tiny images come back exact with any
/// method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Compression {
    /// No compression.
    None,
    /// Run-length encoding (lossless).
    Rle,
    /// zlib, one scan line per block (lossless).
    Zips,
    /// zlib, 16 scan lines per block (lossless). The default.
    #[default]
    Zip,
    /// Wavelet + Huffman, 32 scan lines per block (lossless).
    Piz,
    /// `float32` rounded to 24 bits, then zlib (lossy for `float32`).
    Pxr24,
    /// 4×4 block compression of `half` data; `float32` data is stored
    /// uncompressed (so lossless here).
    B44,
    /// B44 with flat-area optimization; `float32` data is stored uncompressed
    /// (so lossless here).
    B44a,
    /// DreamWorks DCT compression, 32 scan lines per block (lossy; the
    /// `float32` channel is reduced to `half`).
    Dwaa,
    /// DreamWorks DCT compression, 256 scan lines per block (lossy; the
    /// `float32` channel is reduced to `half`).
    Dwab,
}

impl Compression {
    /// Every compression, in the order of the table above.
    pub const ALL: [Compression; 10] = [
        Self::None,
        Self::Rle,
        Self::Zips,
        Self::Zip,
        Self::Piz,
        Self::Pxr24,
        Self::B44,
        Self::B44a,
        Self::Dwaa,
        Self::Dwab,
    ];

    /// The lower-case name accepted by [`FromStr`] and printed by
    /// [`Display`](fmt::Display): `none`, `rle`, `zips`, `zip`, `piz`,
    /// `pxr24`, `b44`, `b44a`, `dwaa`, `dwab` (OpenEXR's own names, minus
    /// the `_COMPRESSION` suffix).
    pub const fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Rle => "rle",
            Self::Zips => "zips",
            Self::Zip => "zip",
            Self::Piz => "piz",
            Self::Pxr24 => "pxr24",
            Self::B44 => "b44",
            Self::B44a => "b44a",
            Self::Dwaa => "dwaa",
            Self::Dwab => "dwab",
        }
    }

    /// Whether `float32` samples read back bit-identical (including NaN and
    /// infinity bit patterns).
    pub const fn is_lossless(self) -> bool {
        !matches!(self, Self::Pxr24 | Self::Dwaa | Self::Dwab)
    }

    pub(crate) const fn to_exr(self) -> exr::meta::attribute::Compression {
        use exr::meta::attribute::Compression as C;
        match self {
            Self::None => C::Uncompressed,
            Self::Rle => C::RLE,
            Self::Zips => C::ZIP1,
            Self::Zip => C::ZIP16,
            Self::Piz => C::PIZ,
            Self::Pxr24 => C::PXR24,
            Self::B44 => C::B44,
            Self::B44a => C::B44A,
            Self::Dwaa => C::DWAA(None),
            Self::Dwab => C::DWAB(None),
        }
    }
}

impl fmt::Display for Compression {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The error of parsing a [`Compression`] name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown EXR compression `{given}` (expected one of: none, rle, zips, zip, piz, pxr24, b44, b44a, dwaa, dwab)")]
pub struct ParseCompressionError {
    /// The string that was not recognized.
    pub given: String,
}

impl FromStr for Compression {
    type Err = ParseCompressionError;

    /// Parses a name of [`Compression::name`], ignoring ASCII case and
    /// surrounding white space; `uncompressed` is accepted for `none`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let lower = s.trim().to_ascii_lowercase();
        if lower == "uncompressed" {
            return Ok(Self::None);
        }
        Self::ALL
            .into_iter()
            .find(|c| c.name() == lower)
            .ok_or_else(|| ParseCompressionError {
                given: s.to_string(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_round_trips_every_name() {
        for c in Compression::ALL {
            assert_eq!(c.name().parse::<Compression>(), Ok(c));
            assert_eq!(c.to_string().to_uppercase().parse::<Compression>(), Ok(c));
        }
        assert_eq!(" Zip ".parse::<Compression>(), Ok(Compression::Zip));
        assert_eq!("uncompressed".parse::<Compression>(), Ok(Compression::None));
        let err = "zip16".parse::<Compression>().unwrap_err();
        assert!(err.to_string().contains("zip16"), "{err}");
        assert!(err.to_string().contains("pxr24"), "{err}");
        assert_eq!(Compression::default(), Compression::Zip);
        assert!(Compression::default().is_lossless());
    }
}
