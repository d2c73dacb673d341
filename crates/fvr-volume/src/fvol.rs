//! The `.fvol` volume store: an ingested volume, in LPS, as little-endian `f32` samples behind a
//! 4096-byte-aligned header, with provenance, a content hash and CRC-32 checksums.
//!
//! The byte layout is specified in `formats/volume.md`; this module is its reference
//! implementation. [`write()`] writes atomically; [`read`] verifies both checksums and returns the
//! volume; [`open_mapped`] memory-maps the samples (header checksum always verified, the body
//! checksum on request); [`read_header`] reads only the header.

use std::fs::File;
use std::io::{self, BufReader, Read, Write};
use std::path::Path;

use crate::progress::Step;
use crate::sample::ScalarType;
use crate::scan::{Scan, Space};
use crate::{payload, Volume, VolumeError, MAX_VOXELS};

/// The first 8 bytes of every store.
pub const MAGIC: [u8; 8] = *b"\x89FVOL\r\n\x1a";
/// The last 8 bytes of every store.
pub const FOOTER_MAGIC: [u8; 8] = *b"FVOLEND\n";
/// The format version this code writes, and the newest it reads.
pub const VERSION: u32 = 1;
/// Header sizes are multiples of this (the page size of common systems), so the samples that
/// follow are page-aligned and can be memory-mapped as `f32`.
pub const ALIGN: usize = 4096;
/// Size of the footer.
pub const FOOTER_LEN: usize = 24;
/// Largest metadata section accepted (16 MiB).
pub const MAX_METADATA: usize = 1 << 24;
/// Offset of the metadata section in the header.
const META_OFFSET: usize = 172;

/// Everything a store's header holds.
#[derive(Clone, Debug, PartialEq)]
pub struct FvolHeader {
    /// Format version of the file.
    pub version: u32,
    /// Header size in bytes (offset of the first sample).
    pub header_size: u64,
    /// Voxels along x (toward Left), y (Posterior), z (Superior).
    pub dims: [usize; 3],
    /// Voxel spacing along x, y, z (millimetres for medical data).
    pub spacing: [f64; 3],
    /// Whether the source declared an anatomical frame (false: the source had none and was
    /// taken as LPS, see the crate docs).
    pub frame_declared: bool,
    /// The scalar type the source stored (`None` if unknown).
    pub original_type: Option<ScalarType>,
    /// Smallest and largest sample of the source as read (after any rescale slope/intercept,
    /// before windowing/cropping/filtering).
    pub original_range: [f64; 2],
    /// Smallest and largest stored sample (NaN skipped).
    pub sample_range: [f64; 2],
    /// LPS position (scanner frame) of the volume's centre, for information.
    pub centre_lps: [f64; 3],
    /// BLAKE3 hash of the geometry and samples (see [`content_hash`]).
    pub content_hash: [u8; 32],
    /// Provenance records (`reader`, `source`, `operation`, `warning`, ...), in order.
    pub metadata: Vec<(String, String)>,
}

impl FvolHeader {
    /// The content hash as 64 lowercase hex digits.
    pub fn hash_hex(&self) -> String {
        fvr_core::hex(&self.content_hash)
    }

    /// Values of the metadata records named `key`, in order.
    pub fn values<'a>(&'a self, key: &'a str) -> impl Iterator<Item = &'a str> + 'a {
        self.metadata
            .iter()
            .filter(move |(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// Number of samples.
    pub fn voxels(&self) -> u64 {
        self.dims.iter().map(|&d| d as u64).product()
    }
}

/// What the writer records besides the volume itself.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StoreInfo {
    /// See [`FvolHeader::frame_declared`].
    pub frame_declared: bool,
    /// See [`FvolHeader::original_type`].
    pub original_type: Option<ScalarType>,
    /// See [`FvolHeader::original_range`]; `None`: the stored samples' range.
    pub original_range: Option<[f64; 2]>,
    /// See [`FvolHeader::centre_lps`].
    pub centre_lps: [f64; 3],
    /// Provenance records, in order. Keys are non-empty UTF-8 of at most 255 bytes.
    pub metadata: Vec<(String, String)>,
}

impl StoreInfo {
    /// The provenance of a scan: its frame, type, range, centre, the reader, the source file
    /// names (without folders) and its warnings.
    pub fn from_scan(scan: &Scan) -> StoreInfo {
        let (lo, hi) = scan.volume.value_range();
        let mut metadata = vec![("reader".to_string(), scan.reader.to_string())];
        for f in &scan.files {
            let name = f
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            metadata.push(("source".into(), name));
        }
        metadata.push(("type".into(), scan.type_name.clone()));
        for w in &scan.warnings {
            metadata.push(("warning".into(), w.clone()));
        }
        StoreInfo {
            frame_declared: matches!(scan.space, Space::Patient(_)),
            original_type: Some(scan.scalar_type),
            original_range: Some([lo as f64, hi as f64]),
            centre_lps: scan.centre_lps(),
            metadata,
        }
    }
}

fn type_code(t: Option<ScalarType>) -> u8 {
    match t {
        None => 0,
        Some(t) => ScalarType::ALL.iter().position(|&x| x == t).unwrap_or(0) as u8 + 1,
    }
}

fn type_from_code(c: u8) -> Option<ScalarType> {
    if c == 0 {
        None
    } else {
        ScalarType::ALL.get(c as usize - 1).copied()
    }
}

// The content hash a store's header records is `fvr_core::content_hash`, defined there once.
use fvr_core::content_hash;

fn sample_range(data: &[f32]) -> [f64; 2] {
    let (lo, hi) = data
        .iter()
        .filter(|v| !v.is_nan())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    [lo as f64, hi as f64]
}

/// Serialises the header (without its trailing CRC) and returns the header bytes (CRC filled).
fn encode_header(h: &FvolHeader) -> Result<Vec<u8>, String> {
    let mut meta = Vec::new();
    for (k, v) in &h.metadata {
        if k.is_empty() || k.len() > 255 {
            return Err(format!("metadata key {k:?} must be 1 to 255 bytes"));
        }
        meta.extend_from_slice(&(k.len() as u16).to_le_bytes());
        meta.extend_from_slice(k.as_bytes());
        meta.extend_from_slice(&(v.len() as u32).to_le_bytes());
        meta.extend_from_slice(v.as_bytes());
    }
    if meta.len() > MAX_METADATA {
        return Err(format!(
            "metadata of {} bytes exceeds {MAX_METADATA}",
            meta.len()
        ));
    }
    let size = (META_OFFSET + meta.len() + 4).div_ceil(ALIGN) * ALIGN;
    let mut b = vec![0u8; size];
    b[0..8].copy_from_slice(&MAGIC);
    b[8..12].copy_from_slice(&h.version.to_le_bytes());
    b[12..16].copy_from_slice(&(size as u32).to_le_bytes());
    for a in 0..3 {
        b[16 + 8 * a..24 + 8 * a].copy_from_slice(&(h.dims[a] as u64).to_le_bytes());
        b[40 + 8 * a..48 + 8 * a].copy_from_slice(&h.spacing[a].to_le_bytes());
        b[104 + 8 * a..112 + 8 * a].copy_from_slice(&h.centre_lps[a].to_le_bytes());
    }
    b[64..68].copy_from_slice(b"LPS\0");
    b[68] = h.frame_declared as u8;
    b[69] = type_code(h.original_type);
    b[72..80].copy_from_slice(&h.original_range[0].to_le_bytes());
    b[80..88].copy_from_slice(&h.original_range[1].to_le_bytes());
    b[88..96].copy_from_slice(&h.sample_range[0].to_le_bytes());
    b[96..104].copy_from_slice(&h.sample_range[1].to_le_bytes());
    b[128..160].copy_from_slice(&h.content_hash);
    b[160..168].copy_from_slice(&h.voxels().to_le_bytes());
    b[168..172].copy_from_slice(&(meta.len() as u32).to_le_bytes());
    b[META_OFFSET..META_OFFSET + meta.len()].copy_from_slice(&meta);
    let crc = crc32fast::hash(&b[..size - 4]);
    b[size - 4..].copy_from_slice(&crc.to_le_bytes());
    Ok(b)
}

/// Writes `vol` (which must already be in LPS) as a store, atomically (`<path>.tmp-<pid>`, then
/// rename). Returns the header written.
pub fn write(path: &Path, vol: &Volume, info: &StoreInfo) -> Result<FvolHeader, VolumeError> {
    let sample_range = sample_range(vol.data());
    let header = FvolHeader {
        version: VERSION,
        header_size: 0,
        dims: vol.dims(),
        spacing: vol.spacing(),
        frame_declared: info.frame_declared,
        original_type: info.original_type,
        original_range: info.original_range.unwrap_or(sample_range),
        sample_range,
        centre_lps: info.centre_lps,
        content_hash: content_hash(vol),
        metadata: info.metadata.clone(),
    };
    let head = encode_header(&header).map_err(|m| VolumeError::format(path, m))?;
    let step = Step::begin("writing volume store", vol.data().len() as u64);
    payload::write_file(path, |w: &mut dyn Write| {
        let mut crc = crc32fast::Hasher::new();
        w.write_all(&head)?;
        crc.update(&head);
        let mut buf = Vec::with_capacity(1 << 18);
        for chunk in vol.data().chunks(1 << 16) {
            buf.clear();
            for v in chunk {
                buf.extend_from_slice(&v.to_le_bytes());
            }
            w.write_all(&buf)?;
            crc.update(&buf);
            step.advance(chunk.len() as u64);
        }
        let body = head.len() as u64 + 4 * vol.data().len() as u64;
        let mut foot = [0u8; FOOTER_LEN];
        foot[0..8].copy_from_slice(&body.to_le_bytes());
        foot[8..12].copy_from_slice(&VERSION.to_le_bytes());
        foot[12..16].copy_from_slice(&crc.finalize().to_le_bytes());
        foot[16..24].copy_from_slice(&FOOTER_MAGIC);
        w.write_all(&foot)
    })?;
    Ok(FvolHeader {
        header_size: head.len() as u64,
        ..header
    })
}

/// Whether the file starts with the store magic.
pub fn is_fvol(path: &Path) -> bool {
    let mut m = [0u8; 8];
    File::open(path)
        .and_then(|mut f| f.read_exact(&mut m))
        .map(|_| m == MAGIC)
        .unwrap_or(false)
}

use fvr_core::le::{f64_at as le_f64, u32_at as le_u32, u64_at as le_u64};

/// Parses and checks a header given its first bytes (at least the whole header) and the file
/// length.
fn decode_header(path: &Path, b: &[u8], file_len: u64) -> Result<FvolHeader, VolumeError> {
    let err = |m: String| VolumeError::format(path, m);
    if b.len() < 16 || b[0..8] != MAGIC {
        return Err(err(
            "not an fvr volume store (bad magic: expected \\x89FVOL\\r\\n\\x1a)".into(),
        ));
    }
    let version = le_u32(b, 8);
    if version > VERSION {
        return Err(err(format!(
            "volume store format version {version} is newer than this fvr reads (up to \
             {VERSION}): upgrade fvr"
        )));
    }
    if version == 0 {
        return Err(err("volume store format version 0 is invalid".into()));
    }
    let size = le_u32(b, 12) as u64;
    if size < ALIGN as u64 || size % ALIGN as u64 != 0 || size > (MAX_METADATA + 2 * ALIGN) as u64 {
        return Err(err(format!(
            "header size {size} is invalid (a multiple of {ALIGN})"
        )));
    }
    if file_len < size || (b.len() as u64) < size {
        return Err(err(format!(
            "truncated volume store: {file_len} bytes, shorter than its {size}-byte header"
        )));
    }
    let size = size as usize;
    let stored = le_u32(b, size - 4);
    let actual = crc32fast::hash(&b[..size - 4]);
    if stored != actual {
        return Err(err(format!(
            "header checksum mismatch (stored {stored:08x}, computed {actual:08x}): the file \
             is corrupt"
        )));
    }
    if &b[64..68] != b"LPS\0" {
        return Err(err(format!(
            "unknown frame {:?} (expected LPS)",
            String::from_utf8_lossy(&b[64..68])
        )));
    }
    let mut dims = [0usize; 3];
    let mut n: u64 = 1;
    for (a, d) in dims.iter_mut().enumerate() {
        let v = le_u64(b, 16 + 8 * a);
        if v == 0 {
            return Err(err(format!("dimension {a} is 0")));
        }
        n = n
            .checked_mul(v)
            .filter(|&n| n <= MAX_VOXELS)
            .ok_or_else(|| err(format!("dimensions exceed {MAX_VOXELS} voxels")))?;
        *d = v as usize;
    }
    if le_u64(b, 160) != n {
        return Err(err("sample count does not match the dimensions".into()));
    }
    let spacing: [f64; 3] = std::array::from_fn(|a| le_f64(b, 40 + 8 * a));
    if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
        return Err(err(format!("invalid spacing {spacing:?}")));
    }
    let expect = size as u64 + 4 * n + FOOTER_LEN as u64;
    if file_len < expect {
        return Err(err(format!(
            "truncated volume store: {file_len} bytes, expected {expect} for {}x{}x{} samples",
            dims[0], dims[1], dims[2]
        )));
    }
    if file_len > expect {
        return Err(err(format!(
            "volume store has {} unexpected trailing bytes",
            file_len - expect
        )));
    }
    let meta_len = le_u32(b, 168) as usize;
    if META_OFFSET + meta_len + 4 > size {
        return Err(err("metadata length exceeds the header".into()));
    }
    let mut metadata = Vec::new();
    let m = &b[META_OFFSET..META_OFFSET + meta_len];
    let mut p = 0;
    while p < m.len() {
        let bad = || err("corrupt metadata record".into());
        if m.len() - p < 2 {
            return Err(bad());
        }
        let kl = u16::from_le_bytes([m[p], m[p + 1]]) as usize;
        p += 2;
        if m.len() - p < kl + 4 {
            return Err(bad());
        }
        let k = String::from_utf8_lossy(&m[p..p + kl]).into_owned();
        p += kl;
        let vl = le_u32(m, p) as usize;
        p += 4;
        if m.len() - p < vl {
            return Err(bad());
        }
        let v = String::from_utf8_lossy(&m[p..p + vl]).into_owned();
        p += vl;
        metadata.push((k, v));
    }
    let mut content_hash = [0u8; 32];
    content_hash.copy_from_slice(&b[128..160]);
    Ok(FvolHeader {
        version,
        header_size: size as u64,
        dims,
        spacing,
        frame_declared: b[68] != 0,
        original_type: type_from_code(b[69]),
        original_range: [le_f64(b, 72), le_f64(b, 80)],
        sample_range: [le_f64(b, 88), le_f64(b, 96)],
        centre_lps: std::array::from_fn(|a| le_f64(b, 104 + 8 * a)),
        content_hash,
        metadata,
    })
}

/// The footer's magic, body length and version (everything but the checksum).
fn check_footer_structure(path: &Path, foot: &[u8], body: u64) -> Result<(), VolumeError> {
    let err = |m: String| VolumeError::format(path, m);
    if foot[16..24] != FOOTER_MAGIC {
        return Err(err(
            "bad footer magic (truncated or overwritten volume store)".into(),
        ));
    }
    if le_u64(foot, 0) != body {
        return Err(err(format!(
            "footer body length {} does not match the header ({body})",
            le_u64(foot, 0)
        )));
    }
    let v = le_u32(foot, 8);
    if v > VERSION {
        return Err(err(format!(
            "volume store footer version {v} is newer than this fvr reads (up to {VERSION})"
        )));
    }
    if v == 0 {
        return Err(err("volume store footer version 0 is invalid".into()));
    }
    Ok(())
}

fn check_footer(path: &Path, foot: &[u8], body: u64, crc: u32) -> Result<(), VolumeError> {
    check_footer_structure(path, foot, body)?;
    let err = |m: String| VolumeError::format(path, m);
    let stored = le_u32(foot, 12);
    if stored != crc {
        return Err(err(format!(
            "checksum mismatch (stored {stored:08x}, computed {crc:08x}): the file is corrupt"
        )));
    }
    Ok(())
}

fn read_head(
    path: &Path,
    f: &mut impl Read,
    len: u64,
) -> Result<(Vec<u8>, FvolHeader), VolumeError> {
    let mut first = vec![0u8; ALIGN.min(len as usize)];
    f.read_exact(&mut first)
        .map_err(|e| VolumeError::io(path, e))?;
    if first.len() < 16 || first[0..8] != MAGIC {
        return decode_header(path, &first, len).map(|h| (first, h));
    }
    let size = le_u32(&first, 12) as usize;
    if size > ALIGN && size as u64 <= len && size <= MAX_METADATA + 2 * ALIGN {
        first.resize(size, 0);
        f.read_exact(&mut first[ALIGN..])
            .map_err(|e| VolumeError::io(path, e))?;
    }
    let h = decode_header(path, &first, len)?;
    Ok((first, h))
}

/// Reads only the header (its checksum verified; the file length checked against it).
pub fn read_header(path: &Path) -> Result<FvolHeader, VolumeError> {
    let mut f = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let len = f.metadata().map_err(|e| VolumeError::io(path, e))?.len();
    read_head(path, &mut f, len).map(|(_, h)| h)
}

/// Reads a store: header and body checksums verified, samples returned as a [`Volume`].
pub fn read(path: &Path) -> Result<(FvolHeader, Volume), VolumeError> {
    let r = FvolReader::open(path)?;
    let vol = r.read_volume()?;
    Ok((r.header, vol))
}

/// The one reader of `.fvol` files that streams (everyone who reads samples without mapping
/// them goes through it: [`read`], [`crate::open`], [`crate::describe`], and the out-of-core
/// prepare, which reads slabs of planes).
///
/// [`open`](Self::open) reads and checks the header (magic, version, size, checksum, frame,
/// dims, spacing, file length) and the footer's structure (magic, version, body length) —
/// cheap, so a cache lookup by the header's content hash never reads the samples;
/// [`verify`](Self::verify) checks the body checksum in one sequential pass;
/// [`read_planes`](Self::read_planes) reads any range of z-planes;
/// [`read_volume`](Self::read_volume) reads all of them, checksum verified on the way, and
/// [`stream`](Self::stream) hands them on a chunk at a time (`fvr info`'s summary).
#[derive(Debug)]
pub struct FvolReader {
    path: std::path::PathBuf,
    file: File,
    header: FvolHeader,
}

impl FvolReader {
    /// Opens `path`: header and footer structure checked, samples not read.
    pub fn open(path: &Path) -> Result<Self, VolumeError> {
        let mut file = File::open(path).map_err(|e| VolumeError::io(path, e))?;
        let len = file.metadata().map_err(|e| VolumeError::io(path, e))?.len();
        let (_, header) = read_head(path, &mut file, len)?;
        let r = FvolReader {
            path: path.to_path_buf(),
            file,
            header,
        };
        let foot = r.footer()?;
        check_footer_structure(path, &foot, r.body_len())?;
        Ok(r)
    }

    /// The header.
    pub fn header(&self) -> &FvolHeader {
        &self.header
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn body_len(&self) -> u64 {
        self.header.header_size + 4 * self.header.voxels()
    }

    fn read_at(&self, buf: &mut [u8], at: u64) -> Result<(), VolumeError> {
        #[cfg(unix)]
        {
            use std::os::unix::fs::FileExt;
            self.file
                .read_exact_at(buf, at)
                .map_err(|e| match e.kind() {
                    io::ErrorKind::UnexpectedEof => VolumeError::format(
                        &self.path,
                        "truncated volume store (file shrank while reading)",
                    ),
                    _ => VolumeError::io(&self.path, e),
                })
        }
        #[cfg(not(unix))]
        {
            use std::io::{Seek, SeekFrom};
            let mut f = &self.file;
            f.seek(SeekFrom::Start(at))
                .and_then(|_| f.read_exact(buf))
                .map_err(|e| VolumeError::io(&self.path, e))
        }
    }

    fn footer(&self) -> Result<[u8; FOOTER_LEN], VolumeError> {
        let mut foot = [0u8; FOOTER_LEN];
        self.read_at(&mut foot, self.body_len())?;
        Ok(foot)
    }

    /// Checks the CRC-32 of header and samples against the footer, in one sequential pass
    /// with a small buffer.
    pub fn verify(&self) -> Result<(), VolumeError> {
        let body = self.body_len();
        let crc = self.body_crc(0..body)?;
        check_footer(&self.path, &self.footer()?, body, crc)
    }

    /// The bytes of the checksummed body (header and samples) that share `part` of `parts`
    /// covers: consecutive, together the whole body ([`verify_parts`](Self::verify_parts)).
    pub fn body_part(&self, part: usize, parts: usize) -> std::ops::Range<u64> {
        let (body, parts) = (self.body_len() as u128, parts.max(1) as u128);
        let at = |i: usize| (body * i as u128 / parts) as u64;
        at(part)..at(part + 1)
    }

    /// The CRC-32 of the body bytes `range`, read sequentially with a small buffer (one
    /// process's share of [`verify`](Self::verify) when several check one file).
    pub fn body_crc(&self, range: std::ops::Range<u64>) -> Result<u32, VolumeError> {
        let mut crc = crc32fast::Hasher::new();
        let len = range.end.saturating_sub(range.start);
        let mut buf = vec![0u8; (len as usize).min(4 << 20)];
        let step = Step::begin("verifying volume store", len);
        let mut at = range.start;
        while at < range.end {
            let n = (range.end - at).min(buf.len() as u64) as usize;
            self.read_at(&mut buf[..n], at)?;
            crc.update(&buf[..n]);
            step.advance(n as u64);
            at += n as u64;
        }
        Ok(crc.finalize())
    }

    /// [`verify`](Self::verify) from the CRC-32s of consecutive parts of the body, in order,
    /// each with its length (as [`body_crc`](Self::body_crc) of [`body_part`](Self::body_part)
    /// gives them): they must cover the body, and their combination match the footer.
    pub fn verify_parts(&self, parts: &[(u32, u64)]) -> Result<(), VolumeError> {
        let body = self.body_len();
        let total: u64 = parts.iter().map(|p| p.1).sum();
        if total != body {
            return Err(VolumeError::Invalid(format!(
                "{}: checksummed parts of {total} bytes do not cover the body of {body}",
                self.path.display()
            )));
        }
        let mut crc = crc32fast::Hasher::new();
        for &(c, len) in parts {
            crc.combine(&crc32fast::Hasher::new_with_initial_len(c, len));
        }
        check_footer(&self.path, &self.footer()?, body, crc.finalize())
    }

    /// Reads voxel planes `z` (x fastest) into `out`, which holds `nx·ny·z.len()` samples.
    /// Unverified: call [`verify`](Self::verify) first where the samples must be trusted.
    pub fn read_planes(
        &self,
        z: std::ops::Range<usize>,
        out: &mut [f32],
    ) -> Result<(), VolumeError> {
        let [nx, ny, nz] = self.header.dims;
        if z.start > z.end || z.end > nz || out.len() != nx * ny * z.len() {
            return Err(VolumeError::Invalid(format!(
                "planes {z:?} of a volume of {nz} planes into {} samples",
                out.len()
            )));
        }
        if out.is_empty() {
            return Ok(());
        }
        let mut bytes = vec![0u8; (4 * out.len()).min(1 << 20)];
        let start = self.header.header_size + 4 * (nx * ny * z.start) as u64;
        let mut done = 0;
        for chunk in out.chunks_mut(bytes.len() / 4) {
            let b = &mut bytes[..4 * chunk.len()];
            self.read_at(b, start + 4 * done as u64)?;
            fvr_core::le::f32s_from_le(b, chunk);
            done += chunk.len();
        }
        refuse_non_finite(
            &self.path,
            self.header.dims,
            out,
            (nx * ny * z.start) as u64,
        )
    }

    /// All samples as a [`Volume`], header and body checksums verified while reading.
    pub fn read_volume(&self) -> Result<Volume, VolumeError> {
        self.load()
    }

    /// The samples [`stream`](Self::stream)ed into a volume or its summary (`S`). The file
    /// length was checked against the header, so the buffer is what the file holds.
    pub(crate) fn load<S: crate::scan::Load>(&self) -> Result<S, VolumeError> {
        let h = &self.header;
        let mut payload = S::collector(&self.path, h.voxels())?;
        self.stream("reading volume store", |chunk| {
            S::collect(&mut payload, chunk)
        })?;
        S::assemble(h.dims, h.spacing, payload)
            .map_err(|e| VolumeError::format(&self.path, e.to_string()))
    }

    /// Every sample in file order, handed to `sink` one chunk at a time (at most 2^18 samples:
    /// one 1 MiB buffer of bytes and one of samples, whatever the volume's size), header and
    /// body checksums verified on the way. A checksum mismatch, or a non-finite sample (fvr
    /// writes none; the census counts them over the whole file), is an error after the last
    /// chunk, so the sink must not act on the samples before this returns `Ok`. `stage`
    /// names the progress step.
    pub fn stream(&self, stage: &str, mut sink: impl FnMut(&[f32])) -> Result<(), VolumeError> {
        let h = &self.header;
        let path = &self.path;
        let mut crc = crc32fast::Hasher::new();
        let mut head = vec![0u8; h.header_size as usize];
        self.read_at(&mut head, 0)?;
        crc.update(&head);
        let n = h.voxels() as usize;
        let step = Step::begin(stage, n as u64);
        let mut r = BufReader::with_capacity(1 << 16, &self.file);
        io::Seek::seek(&mut r, io::SeekFrom::Start(h.header_size))
            .map_err(|e| VolumeError::io(path, e))?;
        let mut buf = vec![0u8; (4 * n).min(1 << 20)];
        let mut samples = vec![0f32; buf.len() / 4];
        let (mut done, mut census) = (0usize, None);
        while done < n {
            let chunk = &mut samples[..(n - done).min(buf.len() / 4)];
            let b = &mut buf[..4 * chunk.len()];
            r.read_exact(b).map_err(|e| match e.kind() {
                io::ErrorKind::UnexpectedEof => {
                    VolumeError::format(path, "truncated volume store (file shrank while reading)")
                }
                _ => VolumeError::io(path, e),
            })?;
            crc.update(b);
            fvr_core::le::f32s_from_le(b, chunk);
            census =
                fvr_core::NonFinite::merge(census, fvr_core::NonFinite::census(chunk, done as u64));
            sink(chunk);
            done += chunk.len();
            step.advance(chunk.len() as u64);
        }
        drop(step);
        check_footer(path, &self.footer()?, self.body_len(), crc.finalize())?;
        match census {
            None => Ok(()),
            Some(c) => Err(non_finite_in_store(path, h.dims, &c)),
        }
    }
}

/// Refuses samples `data` (the first at index `offset`) of a store of `dims` if one is NaN or
/// ±Inf: fvr writes none ([`crate::NonFiniteVoxels`] refuses or replaces them on reading), so
/// a store holding one was written by something else or damaged in a way its checksum missed.
fn refuse_non_finite(
    path: &Path,
    dims: [usize; 3],
    data: &[f32],
    offset: u64,
) -> Result<(), VolumeError> {
    match fvr_core::NonFinite::census(data, offset) {
        None => Ok(()),
        Some(c) => Err(non_finite_in_store(path, dims, &c)),
    }
}

fn non_finite_in_store(path: &Path, dims: [usize; 3], c: &fvr_core::NonFinite) -> VolumeError {
    VolumeError::format(
        path,
        format!("{} in the volume store (fvr writes none)", c.describe(dims)),
    )
}

/// A store whose samples are memory-mapped.
pub struct MappedFvol {
    header: FvolHeader,
    map: memmap2::Mmap,
    path: std::path::PathBuf,
}

impl std::fmt::Debug for MappedFvol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MappedFvol")
            .field("header", &self.header)
            .field("mapped_bytes", &self.map.len())
            .finish()
    }
}

impl MappedFvol {
    /// The header.
    pub fn header(&self) -> &FvolHeader {
        &self.header
    }

    /// The samples, x fastest, straight from the mapped file.
    pub fn samples(&self) -> &[f32] {
        let start = self.header.header_size as usize;
        let n = self.header.voxels() as usize;
        let bytes = &self.map[start..start + 4 * n];
        // SAFETY: `open_mapped` checked that the target is little-endian (so the file's
        // little-endian f32 bytes are native f32 values), that the mapping holds `4·n` bytes
        // from `start`, and that `bytes` is 4-byte aligned (the mapping is page-aligned and
        // `start` is a multiple of 4096). Every bit pattern is a valid f32.
        let (pre, mid, post) = unsafe { bytes.align_to::<f32>() };
        debug_assert!(pre.is_empty() && post.is_empty());
        mid
    }

    /// A copy of the samples as a [`Volume`] (refused if one is NaN or ±Inf).
    pub fn to_volume(&self) -> Result<Volume, VolumeError> {
        refuse_non_finite(&self.path, self.header.dims, self.samples(), 0)?;
        Ok(Volume::new(
            self.header.dims,
            self.header.spacing,
            self.samples().to_vec(),
        )?)
    }
}

/// Memory-maps a store. The header checksum and the file length are always checked; with
/// `verify` the body checksum too (which reads the whole file once), and the samples are
/// refused if one is NaN or ±Inf (fvr writes none; another writer's file could hold them with
/// a matching checksum). Without `verify` the samples are handed out as the file holds them,
/// and [`MappedFvol::to_volume`] refuses non-finite ones.
///
/// Only on little-endian machines (elsewhere: an error; use [`read`]). The file must not be
/// modified while mapped: stores are written once, by rename, and never changed in place by
/// fvr.
pub fn open_mapped(path: &Path, verify: bool) -> Result<MappedFvol, VolumeError> {
    if cfg!(target_endian = "big") {
        return Err(VolumeError::format(
            path,
            "memory-mapping a volume store needs a little-endian machine; use fvol::read",
        ));
    }
    let mut f = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let len = f.metadata().map_err(|e| VolumeError::io(path, e))?.len();
    let (_, header) = read_head(path, &mut f, len)?;
    // SAFETY: the mapping is read-only and lives as long as `MappedFvol`. Mutating the file
    // while it is mapped would be undefined behaviour; fvr never writes a store in place (new
    // stores replace old ones by rename, leaving mapped inodes untouched), and the docs
    // require the same of other writers.
    let map = unsafe { memmap2::Mmap::map(&f) }.map_err(|e| VolumeError::io(path, e))?;
    if (map.len() as u64) != len || map.as_ptr() as usize % 4 != 0 {
        return Err(VolumeError::format(path, "file changed while mapping it"));
    }
    let body = header.header_size as usize + 4 * header.voxels() as usize;
    if verify {
        let step = Step::begin("verifying volume store", body as u64);
        let mut crc = crc32fast::Hasher::new();
        for chunk in map[..body].chunks(1 << 22) {
            crc.update(chunk);
            step.advance(chunk.len() as u64);
        }
        check_footer(
            path,
            &map[body..body + FOOTER_LEN],
            body as u64,
            crc.finalize(),
        )?;
    } else {
        check_footer_structure(path, &map[body..body + FOOTER_LEN], body as u64)?;
    }
    let mapped = MappedFvol {
        header,
        map,
        path: path.to_path_buf(),
    };
    if verify {
        refuse_non_finite(path, mapped.header.dims, mapped.samples(), 0)?;
    }
    Ok(mapped)
}

/// Reads a store as a [`Scan`] (for [`crate::open`]): reader `"fvol"`, LPS frame, identity
/// directions scaled by the spacing, origin so that the centre is at `centre_lps`; the
/// metadata records become `fields`, the `warning` records `warnings`.
pub fn read_scan(path: &Path) -> Result<Scan, VolumeError> {
    read_scan_as(path)
}

/// [`read_scan`] into either kind of samples: the volume, or (for [`crate::describe`]) its
/// summary, streamed one chunk at a time without holding the samples.
pub(crate) fn read_scan_as<S: crate::scan::Load>(path: &Path) -> Result<Scan<S>, VolumeError> {
    let r = FvolReader::open(path)?;
    let volume = r.load::<S>()?;
    let h = r.header.clone();
    let sp = h.spacing;
    let index_to_world = std::array::from_fn(|r| {
        let mut row = [0.0; 3];
        row[r] = sp[r];
        row
    });
    let origin = std::array::from_fn(|a| h.centre_lps[a] - (h.dims[a] as f64 - 1.0) / 2.0 * sp[a]);
    let scalar_type = h.original_type.unwrap_or(ScalarType::F32);
    let warnings = h.values("warning").map(str::to_string).collect();
    let mut fields = vec![
        ("version".to_string(), h.version.to_string()),
        ("content hash".to_string(), h.hash_hex()),
        (
            "original range".to_string(),
            format!("{} {}", h.original_range[0], h.original_range[1]),
        ),
    ];
    fields.extend(h.metadata.iter().cloned());
    Ok(Scan {
        volume,
        scalar_type,
        type_name: "f32 (volume store)".to_string(),
        index_to_world,
        origin,
        space: Space::LPS,
        files: vec![path.to_path_buf()],
        reader: "fvol",
        fields,
        warnings,
        non_finite: None,
    })
}
