//! The on-disk layout of a store (formats/spectrum.md): header, bricks, index, manifest,
//! footer. Everything is little-endian.

use crate::error::{Result, StoreError};
use fvr_spectrum::{Band, Deapodization, Kernel, SpectrumMeta};
use serde::{Deserialize, Serialize};

/// The first and last eight bytes of every store.
pub const MAGIC: [u8; 8] = *b"FVRSPEC\0";
/// The newest format version this code reads and writes. A store is written in the lowest
/// version that holds what it records (`version_for`): version 2 for an ordinary volume
/// prepared without provenance, 3 when its values are scaled ([`Manifest::value_exponent`]),
/// 4 when it records where it came from and when it was made ([`Manifest::source`],
/// [`Manifest::created_unix`]) — what `fvr` records for every store it prepares —, and 5
/// when its bands are split into several brick sets ([`Manifest::groups`]).
pub const FORMAT_VERSION: u32 = 5;

/// The version a store of values scaled by 2^−`exponent`, with provenance or without, its
/// bands in one brick set or in several (`grouped`), is written in (see [`FORMAT_VERSION`]).
pub fn version_for(exponent: u32, provenance: bool, grouped: bool) -> u32 {
    match (grouped, provenance, exponent) {
        (true, _, _) => 5,
        (false, true, _) => 4,
        (false, false, 0) => 2,
        (false, false, _) => 3,
    }
}

/// The band groups a store of `bands` (in storage order) is written with: each run of bands
/// of one kind (the density; the SH bands; the moments; combined bands) its own brick set,
/// so a request for one kind reads only its bricks. Empty (one brick set, as before version
/// 5) when the bands are all of one kind.
pub fn band_groups(bands: &[Band]) -> Vec<u32> {
    let kind = |b: &Band| std::mem::discriminant(b);
    let mut groups: Vec<u32> = Vec::new();
    for (i, b) in bands.iter().enumerate() {
        match groups.last_mut() {
            Some(n) if kind(&bands[i - 1]) == kind(b) => *n += 1,
            _ => groups.push(1),
        }
    }
    if groups.len() < 2 {
        groups.clear();
    }
    groups
}
/// Bytes of the header: magic, version, flags.
pub const HEADER_LEN: usize = 16;
/// Bytes of the footer.
pub const FOOTER_LEN: usize = 64;
/// Bytes of one index entry.
pub const INDEX_ENTRY_LEN: usize = 24;
/// Bricks start at multiples of this (zero bytes between them).
pub const BRICK_ALIGN: u64 = 8;

/// How samples are stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Precision {
    /// IEEE binary32 real and imaginary parts.
    F32,
    /// IEEE binary16 real and imaginary parts, scaled per brick and band by a power of two.
    F16,
}

impl Precision {
    /// Bytes of one real number.
    pub fn bytes(self) -> usize {
        match self {
            Precision::F32 => 4,
            Precision::F16 => 2,
        }
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Precision::F32 => "f32",
            Precision::F16 => "f16",
        })
    }
}

impl std::str::FromStr for Precision {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "f32" | "float" | "float32" => Ok(Precision::F32),
            "f16" | "half" | "float16" => Ok(Precision::F16),
            _ => Err(format!("unknown precision {s:?}: expected f32 or f16")),
        }
    }
}

/// How brick payloads are compressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Codec {
    /// Stored as they are.
    None,
    /// One zstd frame per brick.
    Zstd { level: i32 },
}

impl std::fmt::Display for Codec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Codec::None => f.write_str("none"),
            Codec::Zstd { level } => write!(f, "zstd:{level}"),
        }
    }
}

/// A band as the manifest records it: [`Band`] itself, whose serde form (variant order and
/// fields) is part of the format (`formats/spectrum.md`; the compatibility test opens stores
/// written before the type moved to `fvr-core`).
pub type BandSpec = Band;

/// The interpolation kernel whose deapodization the spectrum carries.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KernelSpec {
    /// `nearest`, `linear`, `cubic`, `kaiser-bessel` or `es`.
    pub family: String,
    /// Taps per axis.
    pub width: u32,
    /// Shape parameter (0 for the families without one).
    pub beta: f64,
}

impl KernelSpec {
    /// The record of a kernel.
    pub fn of(k: &Kernel) -> Self {
        let (family, beta) = match *k {
            Kernel::Nearest => ("nearest", 0.0),
            Kernel::Linear => ("linear", 0.0),
            Kernel::Cubic => ("cubic", 0.0),
            Kernel::KaiserBessel { beta, .. } => ("kaiser-bessel", beta),
            Kernel::ExpSemicircle { beta, .. } => ("es", beta),
        };
        KernelSpec {
            family: family.into(),
            width: k.width() as u32,
            beta,
        }
    }

    /// The kernel it records.
    pub fn kernel(&self) -> Option<Kernel> {
        let width = self.width as usize;
        let k = match self.family.as_str() {
            "nearest" => Kernel::Nearest,
            "linear" => Kernel::Linear,
            "cubic" => Kernel::Cubic,
            "kaiser-bessel" => Kernel::KaiserBessel {
                width,
                beta: self.beta,
            },
            "es" => Kernel::ExpSemicircle {
                width,
                beta: self.beta,
            },
            _ => return None,
        };
        (k.width() == width).then_some(k)
    }
}

/// Everything a store records about how it was made (serialised with bincode 2, standard
/// configuration; see formats/spectrum.md for the field order).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Repeats the footer's version.
    pub format_version: u32,
    /// `CARGO_PKG_VERSION` of the writer.
    pub fvr_version: String,
    /// BLAKE3 of the input volume ([`fvr_core::content_hash`]).
    pub content_hash: [u8; 32],
    /// Voxels per axis.
    pub dims: [u64; 3],
    /// Voxel spacing in world units.
    pub spacing: [f64; 3],
    /// The pad factor asked for.
    pub pad: f64,
    /// Padded FFT size per axis.
    pub padded: [u64; 3],
    /// The deapodization kernel.
    pub kernel: KernelSpec,
    /// The interleaved bands, in storage order.
    pub bands: Vec<BandSpec>,
    /// Canonical name of the gradient operator (`central`, `sobel`, `gaussian:σ`) when a band
    /// depends on gradients, else None.
    pub gradient: Option<String>,
    /// Sample precision.
    pub precision: Precision,
    /// Whether brick values were byte-shuffled before compression.
    pub shuffle: bool,
    /// Brick compression.
    pub codec: Codec,
    /// Brick extent in rows: `[by, bz]` (ky, kz).
    pub brick: [u32; 2],
    /// Stored columns per row (`⌊padded[0]/2⌋ + 1 + 2·halo`).
    pub row_len: u64,
    /// Halo columns on each side.
    pub halo: u32,
    /// `in-core` or `out-of-core` (informative).
    pub transform: String,
    /// Which transform of the kernel the voxels were divided by: `continuous` (1/ψ̂) or
    /// `discrete` (1/D, the transform of its integer taps). New in version 2; a version-1
    /// manifest has no such field and is read as `continuous`.
    pub deapodization: String,
    /// For a store shaped by its views: what its `Combined` bands combine. New in version 2.
    pub combination: Option<fvr_core::Combination>,
    /// The bands hold the transforms of ρ·2^−e ([`fvr_core::ValueScale`]): e > 0 only for
    /// values whose transform would overflow f32. New in version 3; earlier manifests imply 0.
    pub value_exponent: u32,
    /// Where the volume came from, as the preparing program names it (fvr: the input file's
    /// absolute path); empty when unknown. New in version 4; earlier manifests imply empty.
    pub source: String,
    /// When the store was made, seconds since 1970-01-01 UTC; 0 when unknown. New in
    /// version 4; earlier manifests imply 0.
    pub created_unix: u64,
    /// The band groups: how many consecutive bands (in storage order) each brick set holds,
    /// at least two groups summing to the band count; empty for one brick set of every band
    /// ([`band_groups`]). New in version 5; earlier manifests imply empty.
    pub groups: Vec<u32>,
}

/// The manifest fields that version 2 appended, as a version-1 manifest implies them:
/// bincode's encoding of the string `continuous` and of no combination.
fn version1_tail() -> Vec<u8> {
    let tail: (&str, Option<fvr_core::Combination>) = (Deapodization::Continuous.name(), None);
    bincode::serde::encode_to_vec(tail, bincode::config::standard())
        .expect("a string always serialises")
}

/// The manifest field that version 3 appended, as earlier manifests imply it: bincode's
/// encoding of the exponent 0.
fn version2_tail() -> Vec<u8> {
    bincode::serde::encode_to_vec(0u32, bincode::config::standard())
        .expect("an integer always serialises")
}

/// The manifest fields that version 4 appended, as earlier manifests imply them: bincode's
/// encoding of the empty source and of the creation time 0.
fn version3_tail() -> Vec<u8> {
    bincode::serde::encode_to_vec(("", 0u64), bincode::config::standard())
        .expect("a string and an integer always serialise")
}

/// The manifest field that version 5 appended, as earlier manifests imply it: bincode's
/// encoding of no groups (an empty sequence).
fn version4_tail() -> Vec<u8> {
    bincode::serde::encode_to_vec(Vec::<u32>::new(), bincode::config::standard())
        .expect("a sequence always serialises")
}

impl Manifest {
    /// The slicer's view of the store.
    pub fn meta(&self, file: &str) -> Result<SpectrumMeta> {
        let corrupt = |what: String| StoreError::Corrupt {
            file: file.to_string(),
            what,
        };
        let kernel = self
            .kernel
            .kernel()
            .ok_or_else(|| corrupt(format!("unknown kernel {:?}", self.kernel)))?;
        let meta = SpectrumMeta {
            dims: self.dims.map(|d| d as usize),
            spacing: self.spacing,
            padded: self.padded.map(|d| d as usize),
            pad: self.pad,
            kernel,
            deapodization: Deapodization::from_name(&self.deapodization).ok_or_else(|| {
                corrupt(format!("unknown deapodization {:?}", self.deapodization))
            })?,
            bands: self.bands.clone(),
            value_scale: fvr_core::ValueScale::from_exponent(self.value_exponent).ok_or_else(
                || {
                    corrupt(format!(
                        "value exponent {} beyond {}",
                        self.value_exponent,
                        fvr_core::value_scale::MAX_EXPONENT
                    ))
                },
            )?,
        };
        let exponent_fits = match self.format_version {
            1 | 2 => self.value_exponent == 0,
            3 => self.value_exponent > 0,
            _ => true,
        };
        if !exponent_fits {
            return Err(corrupt(format!(
                "value exponent {} in a version {} manifest",
                self.value_exponent, self.format_version
            )));
        }
        if meta.halo() != self.halo as usize || meta.row_len() as u64 != self.row_len {
            return Err(corrupt(format!(
                "row length {} / halo {} disagree with the kernel",
                self.row_len, self.halo
            )));
        }
        if meta.bands.is_empty() {
            return Err(corrupt("no bands".into()));
        }
        let combined = meta
            .bands
            .iter()
            .any(|b| matches!(b, Band::Combined { .. }));
        match &self.combination {
            Some(c) => {
                if let Some(p) = c.problem() {
                    return Err(corrupt(format!("band combination: {p}")));
                }
                if meta.bands != c.bands() {
                    return Err(corrupt("bands disagree with the band combination".into()));
                }
            }
            None if combined => return Err(corrupt("combined bands without a combination".into())),
            None => {}
        }
        if self.brick.contains(&0) {
            return Err(corrupt("zero brick extent".into()));
        }
        let grouped = !self.groups.is_empty();
        if grouped != (self.format_version >= 5) {
            return Err(corrupt(format!(
                "{} band groups in a version {} manifest",
                self.groups.len(),
                self.format_version
            )));
        }
        if grouped {
            let total = self.groups.iter().map(|&g| g as u64).sum::<u64>();
            if self.groups.len() < 2 || self.groups.contains(&0) || total != meta.bands.len() as u64
            {
                return Err(corrupt(format!(
                    "band groups {:?} do not split the {} bands into at least two",
                    self.groups,
                    meta.bands.len()
                )));
            }
        }
        let sane = |v: u64| (1..=1 << 20).contains(&v);
        if !self.padded.iter().chain(&self.dims).all(|&v| sane(v)) {
            return Err(corrupt(format!(
                "implausible sizes {:?} / {:?}",
                self.dims, self.padded
            )));
        }
        Ok(meta)
    }

    /// Whether it records where the volume came from or when the store was made (version 4).
    pub fn has_provenance(&self) -> bool {
        !self.source.is_empty() || self.created_unix != 0
    }

    /// The bands of each brick set, as ranges of band indices in storage order: one range of
    /// every band for a store without [groups](Manifest::groups).
    pub fn group_ranges(&self) -> Vec<std::ops::Range<usize>> {
        if self.groups.is_empty() {
            return std::iter::once(0..self.bands.len()).collect();
        }
        let mut at = 0;
        self.groups
            .iter()
            .map(|&n| {
                let r = at..at + n as usize;
                at = r.end;
                r
            })
            .collect()
    }

    /// Bytes of the manifest as stored: a version-4 manifest ends before
    /// [`Manifest::groups`], which version 5 appended, a version-3 one also before
    /// [`Manifest::source`], which version 4 appended, and a version-2 one (no value scale)
    /// also before [`Manifest::value_exponent`], which version 3 appended.
    pub fn encode(&self) -> Vec<u8> {
        let mut b = bincode::serde::encode_to_vec(self, bincode::config::standard())
            .expect("a manifest always serialises");
        if self.format_version < 5 && self.groups.is_empty() {
            let tail = version4_tail();
            debug_assert!(b.ends_with(&tail));
            b.truncate(b.len() - tail.len());
        }
        if self.format_version < 4 && !self.has_provenance() {
            let tail = version3_tail();
            debug_assert!(b.ends_with(&tail));
            b.truncate(b.len() - tail.len());
            if self.format_version < 3 && self.value_exponent == 0 {
                let tail = version2_tail();
                debug_assert!(b.ends_with(&tail));
                b.truncate(b.len() - tail.len());
            }
        }
        b
    }

    /// Decodes stored manifest bytes, of any version (a version-1 manifest is a version-2
    /// one without the fields version 2 appended, which it implies — see
    /// [`Manifest::deapodization`] —, a version-2 one lacks [`Manifest::value_exponent`], a
    /// version-3 one [`Manifest::source`] and [`Manifest::created_unix`], and a version-4
    /// one [`Manifest::groups`]).
    pub fn decode(bytes: &[u8], file: &str) -> Result<Self> {
        let upgraded;
        let bytes = match bytes.first() {
            Some(&1) => {
                upgraded = [
                    bytes,
                    &version1_tail(),
                    &version2_tail(),
                    &version3_tail(),
                    &version4_tail(),
                ]
                .concat();
                &upgraded[..]
            }
            Some(&2) => {
                upgraded = [bytes, &version2_tail(), &version3_tail(), &version4_tail()].concat();
                &upgraded[..]
            }
            Some(&3) => {
                upgraded = [bytes, &version3_tail(), &version4_tail()].concat();
                &upgraded[..]
            }
            Some(&4) => {
                upgraded = [bytes, &version4_tail()].concat();
                &upgraded[..]
            }
            _ => bytes,
        };
        let (m, used): (Manifest, usize) =
            bincode::serde::decode_from_slice(bytes, bincode::config::standard()).map_err(|e| {
                StoreError::Corrupt {
                    file: file.to_string(),
                    what: format!("manifest does not decode: {e}"),
                }
            })?;
        if used != bytes.len() {
            return Err(StoreError::Corrupt {
                file: file.to_string(),
                what: format!("manifest has {} trailing bytes", bytes.len() - used),
            });
        }
        Ok(m)
    }
}

/// Where one brick lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IndexEntry {
    /// Byte offset of the stored brick from the start of the file.
    pub offset: u64,
    /// Stored (compressed) bytes.
    pub stored_len: u32,
    /// Bytes after decompression (before unshuffling and conversion).
    pub raw_len: u32,
    /// CRC-32 (IEEE) of the stored bytes.
    pub crc32: u32,
}

impl IndexEntry {
    pub(crate) fn write(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.offset.to_le_bytes());
        out.extend_from_slice(&self.stored_len.to_le_bytes());
        out.extend_from_slice(&self.raw_len.to_le_bytes());
        out.extend_from_slice(&self.crc32.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
    }

    pub(crate) fn read(b: &[u8]) -> Self {
        IndexEntry {
            offset: u64_at(b, 0),
            stored_len: u32_at(b, 8),
            raw_len: u32_at(b, 12),
            crc32: u32_at(b, 16),
        }
    }
}

/// The fixed-size trailer that locates everything else.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Footer {
    pub index_offset: u64,
    pub brick_count: u64,
    pub manifest_offset: u64,
    pub manifest_len: u64,
    pub index_crc32: u32,
    pub manifest_crc32: u32,
    pub version: u32,
}

impl Footer {
    pub(crate) fn encode(&self) -> [u8; FOOTER_LEN] {
        let mut b = [0u8; FOOTER_LEN];
        b[0..8].copy_from_slice(&self.index_offset.to_le_bytes());
        b[8..16].copy_from_slice(&self.brick_count.to_le_bytes());
        b[16..24].copy_from_slice(&self.manifest_offset.to_le_bytes());
        b[24..32].copy_from_slice(&self.manifest_len.to_le_bytes());
        b[32..36].copy_from_slice(&self.index_crc32.to_le_bytes());
        b[36..40].copy_from_slice(&self.manifest_crc32.to_le_bytes());
        b[40..44].copy_from_slice(&self.version.to_le_bytes());
        // 44..48 reserved, zero.
        let crc = crc32fast::hash(&b[0..48]);
        b[48..52].copy_from_slice(&crc.to_le_bytes());
        // 52..56 reserved, zero.
        b[56..64].copy_from_slice(&MAGIC);
        b
    }

    /// Parses the last [`FOOTER_LEN`] bytes of a file: magic first, then the version (so a newer
    /// file reports its version, whatever else changed), then the footer's own checksum.
    pub(crate) fn decode(b: &[u8], file: &str) -> Result<Self> {
        debug_assert_eq!(b.len(), FOOTER_LEN);
        if b[56..64] != MAGIC {
            return Err(StoreError::Truncated {
                file: file.into(),
                what: "the footer magic is missing (the file was cut short or never finished)"
                    .into(),
            });
        }
        let version = u32_at(b, 40);
        check_version(version, file)?;
        if crc32fast::hash(&b[0..48]) != u32_at(b, 48) {
            return Err(StoreError::Corrupt {
                file: file.into(),
                what: "footer checksum mismatch".into(),
            });
        }
        Ok(Footer {
            index_offset: u64_at(b, 0),
            brick_count: u64_at(b, 8),
            manifest_offset: u64_at(b, 16),
            manifest_len: u64_at(b, 24),
            index_crc32: u32_at(b, 32),
            manifest_crc32: u32_at(b, 36),
            version,
        })
    }
}

/// The header: magic, version, flags (zero).
pub(crate) fn encode_header(version: u32) -> [u8; HEADER_LEN] {
    let mut b = [0u8; HEADER_LEN];
    b[0..8].copy_from_slice(&MAGIC);
    b[8..12].copy_from_slice(&version.to_le_bytes());
    b
}

/// Checks the header's magic and version.
pub(crate) fn decode_header(b: &[u8], file: &str) -> Result<u32> {
    let n = b.len().min(8);
    if b[..n] != MAGIC[..n] {
        return Err(StoreError::BadMagic {
            file: file.into(),
            found: printable(&b[..n]),
        });
    }
    if b.len() < HEADER_LEN {
        return Err(StoreError::Truncated {
            file: file.into(),
            what: format!("{} bytes is shorter than the header", b.len()),
        });
    }
    let version = u32_at(b, 8);
    check_version(version, file)?;
    Ok(version)
}

fn check_version(version: u32, file: &str) -> Result<()> {
    if version > FORMAT_VERSION {
        return Err(StoreError::NewerVersion {
            file: file.into(),
            found: version,
            supported: FORMAT_VERSION,
        });
    }
    if version == 0 {
        return Err(StoreError::Corrupt {
            file: file.into(),
            what: "format version 0".into(),
        });
    }
    Ok(())
}

fn printable(b: &[u8]) -> String {
    let s: String = b
        .iter()
        .map(|&c| {
            if c.is_ascii_graphic() {
                (c as char).to_string()
            } else {
                format!("\\x{c:02x}")
            }
        })
        .collect();
    format!("\"{s}\"")
}

pub(crate) fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

pub(crate) fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}
