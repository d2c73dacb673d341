//! DICOM series: one 2-D image per file, stacked into a volume.
//!
//! See the crate docs ("DICOM") for the rules. Reading is done in two passes: the first reads
//! every file's attributes up to the pixel data (with `dicom-object`), after checking the
//! element lengths with a small walker of our own; the second reads the pixel bytes of the
//! chosen series straight from the offsets the walker found.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use dicom_core::dictionary::{DataDictionary, DataDictionaryEntry};
use dicom_core::{Tag, VR};
use dicom_dictionary_std::{tags, StandardDataDictionary};
use dicom_object::{DefaultDicomObject, OpenFileOptions};

use crate::progress::Step;
use crate::sample::ScalarType;
use crate::scan::{Load, Scan, Space};
use crate::{VolumeError, MAX_VOXELS};

/// A slice farther than this fraction of the slice spacing from where uniform stacking puts it
/// makes the spacing reported as uneven (2 %). Scanners round positions (often to 0.1 mm), so
/// single steps vary more than that without any slice being misplaced.
pub const UNEVEN_TOLERANCE: f64 = 0.02;

/// A step larger than this many median steps is reported as a gap (missing slices).
pub const GAP_FACTOR: f64 = 1.5;

/// Most files a folder may hold for a series read.
pub const MAX_FILES: usize = 100_000;

/// One series found among the files.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesInfo {
    /// SeriesInstanceUID (0020,000E); empty when the files have none.
    pub uid: String,
    /// Files of the series (sorted by name).
    pub files: Vec<PathBuf>,
    /// Modality (0008,0060).
    pub modality: String,
    /// SeriesDescription (0008,103E).
    pub description: String,
    /// SeriesNumber (0020,0011).
    pub number: Option<i64>,
    /// Rows × Columns of the first file.
    pub size: (u32, u32),
}

impl SeriesInfo {
    fn line(&self) -> String {
        let mut s = format!(
            "  {} — {} file(s), {}x{}",
            if self.uid.is_empty() {
                "(no SeriesInstanceUID)"
            } else {
                &self.uid
            },
            self.files.len(),
            self.size.1,
            self.size.0
        );
        if !self.modality.is_empty() {
            let _ = write!(s, ", {}", self.modality);
        }
        if let Some(n) = self.number {
            let _ = write!(s, ", series {n}");
        }
        if !self.description.is_empty() {
            let _ = write!(s, ", \"{}\"", self.description);
        }
        s
    }
}

/// Where a file's pixel data is, and how the data set around it is encoded.
#[derive(Clone, Debug)]
struct Layout {
    transfer_syntax: String,
    little_endian: bool,
    /// Offset and length of the (top-level, native) pixel data value, if any.
    pixel: Option<(u64, u64)>,
}

/// One image file's attributes.
#[derive(Clone, Debug)]
struct Slice {
    path: PathBuf,
    series: String,
    modality: String,
    description: String,
    series_number: Option<i64>,
    instance: Option<i64>,
    rows: u32,
    cols: u32,
    bits_allocated: u32,
    bits_stored: u32,
    high_bit: u32,
    signed: bool,
    ipp: Option<[f64; 3]>,
    iop: Option<[f64; 6]>,
    pixel_spacing: Option<[f64; 2]>,
    thickness: Option<f64>,
    spacing_between: Option<f64>,
    slope: f64,
    intercept: f64,
    photometric: String,
    layout: Layout,
    pixel: (u64, u64),
}

fn fmt_tag(group: u16, elem: u16) -> String {
    format!("({group:04X},{elem:04X})")
}

/// Whether `path` starts like a DICOM Part 10 file (128-byte preamble then `DICM`).
pub fn is_dicom_file(path: &Path) -> bool {
    let Ok(mut f) = File::open(path) else {
        return false;
    };
    let mut head = [0u8; 132];
    f.read_exact(&mut head).is_ok() && &head[128..132] == b"DICM"
}

/// A little reader over a file with bounds checks, for the element walker.
struct Walker<R> {
    r: R,
    pos: u64,
    len: u64,
    path: PathBuf,
}

impl<R: Read + Seek> Walker<R> {
    fn err(&self, msg: impl Into<String>) -> VolumeError {
        VolumeError::format(&self.path, msg.into())
    }

    fn bytes<const N: usize>(&mut self, what: &str) -> Result<[u8; N], VolumeError> {
        if self.len - self.pos < N as u64 {
            return Err(self.err(format!(
                "file ends inside {what} at byte {} (truncated DICOM file)",
                self.pos
            )));
        }
        let mut b = [0u8; N];
        self.r
            .read_exact(&mut b)
            .map_err(|e| VolumeError::io(&self.path, e))?;
        self.pos += N as u64;
        Ok(b)
    }

    fn u16(&mut self, le: bool, what: &str) -> Result<u16, VolumeError> {
        let b = self.bytes::<2>(what)?;
        Ok(if le {
            u16::from_le_bytes(b)
        } else {
            u16::from_be_bytes(b)
        })
    }

    fn u32(&mut self, le: bool, what: &str) -> Result<u32, VolumeError> {
        let b = self.bytes::<4>(what)?;
        Ok(if le {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    fn skip(&mut self, n: u64, tag: (u16, u16)) -> Result<(), VolumeError> {
        if self.len - self.pos < n {
            return Err(self.err(format!(
                "element {} at byte {} claims {n} bytes but only {} remain in the file \
                 (truncated or corrupt DICOM file)",
                fmt_tag(tag.0, tag.1),
                self.pos,
                self.len - self.pos
            )));
        }
        self.r
            .seek(SeekFrom::Current(n as i64))
            .map_err(|e| VolumeError::io(&self.path, e))?;
        self.pos += n;
        Ok(())
    }
}

const UNDEFINED: u32 = 0xFFFF_FFFF;

/// Whether an explicit-VR element header has 2 reserved bytes and a 4-byte length: every VR
/// but the standard's short ones (PS3.5 §7.1.2). A VR the standard does not define is read as
/// long, as the DICOM library (and PS3.5's rule for unknown VRs, as for UN) reads it, so this
/// walk checks the same length the library will allocate.
fn long_vr(vr: &[u8; 2]) -> bool {
    !matches!(
        vr,
        b"AE"
            | b"AS"
            | b"AT"
            | b"CS"
            | b"DA"
            | b"DS"
            | b"DT"
            | b"FL"
            | b"FD"
            | b"IS"
            | b"LO"
            | b"LT"
            | b"PN"
            | b"SH"
            | b"SL"
            | b"SS"
            | b"ST"
            | b"TM"
            | b"UI"
            | b"UL"
            | b"US"
    )
}

fn transfer_syntax_name(uid: &str) -> Option<&'static str> {
    Some(match uid {
        "1.2.840.10008.1.2" => "Implicit VR Little Endian",
        "1.2.840.10008.1.2.1" => "Explicit VR Little Endian",
        "1.2.840.10008.1.2.2" => "Explicit VR Big Endian",
        "1.2.840.10008.1.2.1.99" => "Deflated Explicit VR Little Endian",
        "1.2.840.10008.1.2.4.50" => "JPEG Baseline",
        "1.2.840.10008.1.2.4.51" => "JPEG Extended",
        "1.2.840.10008.1.2.4.57" => "JPEG Lossless",
        "1.2.840.10008.1.2.4.70" => "JPEG Lossless SV1",
        "1.2.840.10008.1.2.4.80" => "JPEG-LS Lossless",
        "1.2.840.10008.1.2.4.81" => "JPEG-LS Near-Lossless",
        "1.2.840.10008.1.2.4.90" => "JPEG 2000 Lossless",
        "1.2.840.10008.1.2.4.91" => "JPEG 2000",
        "1.2.840.10008.1.2.4.201" => "HTJ2K Lossless",
        "1.2.840.10008.1.2.4.203" => "HTJ2K",
        "1.2.840.10008.1.2.5" => "RLE Lossless",
        _ => return None,
    })
}

/// Walks the file's elements up to the top-level pixel data, checking that every length fits
/// in the file (so the parser never allocates more than the file holds), and finds the
/// transfer syntax and the pixel data.
fn walk(path: &Path) -> Result<Layout, VolumeError> {
    let file = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let len = file.metadata().map_err(|e| VolumeError::io(path, e))?.len();
    let mut w = Walker {
        r: BufReader::with_capacity(1 << 14, file),
        pos: 0,
        len,
        path: path.to_path_buf(),
    };
    let head = w.bytes::<132>("the preamble")?;
    if &head[128..132] != b"DICM" {
        return Err(w.err("not a DICOM file (no 'DICM' after the 128-byte preamble)"));
    }
    // File meta group: explicit VR little endian, group 0002.
    let mut ts: Option<String> = None;
    let mut group_end: Option<u64> = None;
    loop {
        if w.len - w.pos < 8 {
            break;
        }
        let g = w.u16(true, "an element header")?;
        if g != 0x0002 {
            w.r.seek(SeekFrom::Current(-2))
                .map_err(|e| VolumeError::io(path, e))?;
            w.pos -= 2;
            break;
        }
        let e = w.u16(true, "an element header")?;
        let vr = w.bytes::<2>("an element header")?;
        let l = if long_vr(&vr) {
            w.bytes::<2>("an element header")?;
            w.u32(true, "an element header")?
        } else {
            w.u16(true, "an element header")? as u32
        };
        if l == UNDEFINED {
            return Err(w.err(format!(
                "file meta element {} has an undefined length",
                fmt_tag(g, e)
            )));
        }
        if e == 0x0000 && l == 4 {
            // The group length: the DICOM library reads the meta group by it, so it must
            // agree with where the group's elements end (checked below).
            let v = w.u32(true, "the file meta group length")?;
            group_end = Some(w.pos + v as u64);
        } else if e == 0x0010 {
            if l > 1024 {
                return Err(w.err("transfer syntax UID is longer than 1 KiB"));
            }
            let mut b = vec![0u8; l as usize];
            if w.len - w.pos < l as u64 {
                return Err(w.err("file ends inside the file meta group"));
            }
            w.r.read_exact(&mut b)
                .map_err(|e| VolumeError::io(path, e))?;
            w.pos += l as u64;
            ts = Some(
                String::from_utf8_lossy(&b)
                    .trim_end_matches(['\0', ' '])
                    .trim()
                    .to_string(),
            );
        } else {
            w.skip(l as u64, (g, e))?;
        }
    }
    if let Some(end) = group_end.filter(|&end| end != w.pos) {
        return Err(w.err(format!(
            "the file meta group length (0002,0000) puts the group's end at byte {end}, but \
             its elements end at byte {}: corrupt file meta group",
            w.pos
        )));
    }
    let ts = ts.ok_or_else(|| w.err("the file meta group has no transfer syntax (0002,0010)"))?;
    let (explicit, le) =
        match ts.as_str() {
            "1.2.840.10008.1.2" => (false, true),
            "1.2.840.10008.1.2.2" => (true, false),
            "1.2.840.10008.1.2.1.99" => return Err(w.err(
                "transfer syntax Deflated Explicit VR Little Endian (1.2.840.10008.1.2.1.99) is \
                 not supported: decompress the file first (e.g. dcmconv +te / gdcmconv --raw)",
            )),
            _ => (true, true),
        };
    let dict = StandardDataDictionary;
    // Open containers: Some(end offset) for defined lengths, None for undefined ones.
    let mut stack: Vec<Option<u64>> = Vec::new();
    let mut pixel = None;
    loop {
        while let Some(Some(end)) = stack.last() {
            if w.pos >= *end {
                stack.pop();
            } else {
                break;
            }
        }
        if w.pos == w.len {
            break;
        }
        let at = w.pos;
        let g = w.u16(le, "an element header")?;
        let e = w.u16(le, "an element header")?;
        if g == 0xFFFE {
            let l = w.u32(le, "an item header")?;
            match e {
                0xE000 => {
                    if l == UNDEFINED {
                        stack.push(None);
                    } else {
                        if w.len - w.pos < l as u64 {
                            return Err(w.err(format!(
                                "sequence item at byte {} claims {l} bytes but only {} remain",
                                w.pos - 8,
                                w.len - w.pos
                            )));
                        }
                        stack.push(Some(w.pos + l as u64));
                    }
                }
                0xE00D | 0xE0DD => {
                    if let Some(None) = stack.last() {
                        stack.pop();
                    }
                }
                _ => {
                    return Err(w.err(format!(
                        "unexpected delimiter {} at byte {}",
                        fmt_tag(g, e),
                        w.pos - 8
                    )))
                }
            }
            continue;
        }
        let (vr, l) = if explicit {
            let vr = w.bytes::<2>("an element header")?;
            let l = if long_vr(&vr) {
                w.bytes::<2>("an element header")?;
                w.u32(le, "an element header")?
            } else {
                w.u16(le, "an element header")? as u32
            };
            (Some(vr), l)
        } else {
            (None, w.u32(le, "an element header")?)
        };
        // PS3.5 §7.1.1: value lengths are even, and binary values come whole. The DICOM
        // library reads a binary element value by value: one whose length is not a multiple
        // of its value size leaves it out of step with this walk, which would then no longer
        // check the lengths it allocates (a fuzz finding).
        // (A length beyond the file is reported by the checks below.)
        if l != UNDEFINED && u64::from(l) <= w.len - w.pos {
            let unit = match vr.as_ref().map(|v| &v[..]) {
                Some(b"FD") => 8,
                Some(b"SL" | b"UL" | b"FL" | b"AT") => 4,
                _ => 2,
            };
            if l % unit != 0 {
                let why = match &vr {
                    Some(v) if unit > 2 => format!(
                        "not a multiple of {unit} (its VR {} holds {unit}-byte values)",
                        String::from_utf8_lossy(v)
                    ),
                    _ => "odd (DICOM value lengths are even)".to_string(),
                };
                return Err(w.err(format!(
                    "element {} at byte {at} has length {l}, {why}: corrupt DICOM file",
                    fmt_tag(g, e)
                )));
            }
        }
        let is_pixel = (g, e) == (0x7FE0, 0x0010);
        if is_pixel && stack.is_empty() {
            if l == UNDEFINED {
                let name = transfer_syntax_name(&ts).unwrap_or("an unknown transfer syntax");
                return Err(w.err(format!(
                    "compressed (encapsulated) pixel data, transfer syntax {name} ({ts}), is \
                     not supported: only uncompressed DICOM can be read (convert with e.g. \
                     'gdcmconv --raw' or 'dcmdjpeg')"
                )));
            }
            if w.len - w.pos < l as u64 {
                return Err(w.err(format!(
                    "pixel data claims {l} bytes but only {} remain in the file (truncated \
                     DICOM file)",
                    w.len - w.pos
                )));
            }
            pixel = Some((w.pos, l as u64));
            break;
        }
        let is_sq = match vr {
            Some(v) => &v == b"SQ" || (l == UNDEFINED && &v == b"UN"),
            None => {
                l == UNDEFINED
                    || dict
                        .by_tag(Tag(g, e))
                        .map(|en| en.vr().exact() == Some(VR::SQ))
                        .unwrap_or(false)
            }
        };
        if is_pixel && l == UNDEFINED {
            // Nested encapsulated pixel data (an icon): skip its fragments.
            loop {
                let ig = w.u16(le, "a fragment header")?;
                let ie = w.u16(le, "a fragment header")?;
                let il = w.u32(le, "a fragment header")?;
                if (ig, ie) == (0xFFFE, 0xE0DD) {
                    break;
                }
                if (ig, ie) != (0xFFFE, 0xE000) || il == UNDEFINED {
                    return Err(w.err("corrupt encapsulated pixel data in a nested item"));
                }
                w.skip(il as u64, (ig, ie))?;
            }
            continue;
        }
        if is_sq {
            if l == UNDEFINED {
                stack.push(None);
            } else {
                if w.len - w.pos < l as u64 {
                    return Err(w.err(format!(
                        "sequence {} at byte {} claims {l} bytes but only {} remain",
                        fmt_tag(g, e),
                        w.pos,
                        w.len - w.pos
                    )));
                }
                stack.push(Some(w.pos + l as u64));
            }
            continue;
        }
        if l == UNDEFINED {
            return Err(w.err(format!(
                "element {} at byte {} has an undefined length but is not a sequence",
                fmt_tag(g, e),
                w.pos
            )));
        }
        w.skip(l as u64, (g, e))?;
    }
    Ok(Layout {
        transfer_syntax: ts,
        little_endian: le,
        pixel,
    })
}

/// The error text of a `dicom-object` error with its causes.
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let _ = write!(s, ": {c}");
        cur = c.source();
    }
    s
}

fn text(obj: &DefaultDicomObject, tag: Tag) -> String {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.to_str().ok().map(|s| s.trim().to_string()))
        .unwrap_or_default()
}

fn floats(obj: &DefaultDicomObject, tag: Tag) -> Option<Vec<f64>> {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.to_multi_float64().ok())
}

fn float(obj: &DefaultDicomObject, tag: Tag) -> Option<f64> {
    floats(obj, tag).and_then(|v| v.first().copied())
}

fn int(obj: &DefaultDicomObject, tag: Tag) -> Option<i64> {
    obj.element_opt(tag)
        .ok()
        .flatten()
        .and_then(|e| e.to_int::<i64>().ok())
}

/// Reads one file's attributes; `Ok(None)` for a DICOM file without image data (DICOMDIR,
/// structured reports, ...).
fn read_slice(path: &Path) -> Result<Option<Slice>, VolumeError> {
    let layout = walk(path)?;
    let Some(pixel) = layout.pixel else {
        return Ok(None);
    };
    let obj = OpenFileOptions::new()
        .read_until(tags::PIXEL_DATA)
        .open_file(path)
        .map_err(|e| VolumeError::format(path, format!("cannot parse DICOM: {}", chain(&e))))?;
    let bad = |m: String| VolumeError::format(path, m);
    let req = |tag: Tag, name: &str| -> Result<i64, VolumeError> {
        int(&obj, tag).ok_or_else(|| bad(format!("missing or invalid {name}")))
    };
    let rows = req(tags::ROWS, "Rows (0028,0010)")?;
    let cols = req(tags::COLUMNS, "Columns (0028,0011)")?;
    if rows <= 0 || cols <= 0 || rows > 65535 || cols > 65535 {
        return Err(bad(format!(
            "image size {cols}x{rows} (Columns x Rows) is invalid: both must be in 1..=65535"
        )));
    }
    let ba = req(tags::BITS_ALLOCATED, "BitsAllocated (0028,0100)")?;
    if !matches!(ba, 8 | 16 | 32) {
        return Err(bad(format!(
            "BitsAllocated {ba} is not supported (8, 16 or 32)"
        )));
    }
    let bs = int(&obj, tags::BITS_STORED).unwrap_or(ba);
    if bs < 1 || bs > ba {
        return Err(bad(format!(
            "BitsStored {bs} is invalid for BitsAllocated {ba}"
        )));
    }
    let hb = int(&obj, tags::HIGH_BIT).unwrap_or(bs - 1);
    if hb < bs - 1 || hb >= ba {
        return Err(bad(format!(
            "HighBit {hb} is invalid for BitsStored {bs} and BitsAllocated {ba}"
        )));
    }
    let pr = int(&obj, tags::PIXEL_REPRESENTATION).unwrap_or(0);
    if !matches!(pr, 0 | 1) {
        return Err(bad(format!("PixelRepresentation {pr} is invalid (0 or 1)")));
    }
    let spp = int(&obj, tags::SAMPLES_PER_PIXEL).unwrap_or(1);
    let photometric = text(&obj, tags::PHOTOMETRIC_INTERPRETATION);
    if spp != 1 || !(photometric.is_empty() || photometric.starts_with("MONOCHROME")) {
        return Err(bad(format!(
            "{spp} samples per pixel, photometric interpretation '{photometric}': only \
             grayscale (MONOCHROME1/MONOCHROME2, one sample per pixel) images are supported"
        )));
    }
    let frames = int(&obj, tags::NUMBER_OF_FRAMES).unwrap_or(1);
    if frames != 1 {
        return Err(bad(format!(
            "NumberOfFrames is {frames}: multi-frame DICOM files are not supported (one image \
             per file only)"
        )));
    }
    if !layout.little_endian && ba == 8 {
        return Err(bad(
            "8-bit pixel data in the retired Explicit VR Big Endian transfer syntax is not \
             supported"
                .into(),
        ));
    }
    let need = rows as u64 * cols as u64 * (ba as u64 / 8);
    if pixel.1 < need {
        return Err(bad(format!(
            "pixel data holds {} bytes, but {cols}x{rows} samples of {ba} bits need {need}",
            pixel.1
        )));
    }
    let three = |v: Option<Vec<f64>>, n: usize, name: &str| -> Result<Option<Vec<f64>>, _> {
        match v {
            None => Ok(None),
            Some(v) if v.len() >= n && v[..n].iter().all(|x| x.is_finite()) => Ok(Some(v)),
            Some(v) => Err(bad(format!(
                "{name} has {} value(s) {v:?}, expected {n} finite numbers",
                v.len()
            ))),
        }
    };
    let ipp = three(
        floats(&obj, tags::IMAGE_POSITION_PATIENT),
        3,
        "ImagePositionPatient (0020,0032)",
    )?
    .map(|v| [v[0], v[1], v[2]]);
    let iop = three(
        floats(&obj, tags::IMAGE_ORIENTATION_PATIENT),
        6,
        "ImageOrientationPatient (0020,0037)",
    )?
    .map(|v| [v[0], v[1], v[2], v[3], v[4], v[5]]);
    let ps = three(
        floats(&obj, tags::PIXEL_SPACING),
        2,
        "PixelSpacing (0028,0030)",
    )?
    .map(|v| [v[0], v[1]]);
    if let Some(p) = ps {
        if p.iter().any(|&s| s <= 0.0) {
            return Err(bad(format!(
                "PixelSpacing {p:?} must be positive (0028,0030)"
            )));
        }
    }
    let slope = float(&obj, tags::RESCALE_SLOPE).unwrap_or(1.0);
    let intercept = float(&obj, tags::RESCALE_INTERCEPT).unwrap_or(0.0);
    // No fallback is defined for these: a value that cannot be right is refused, not
    // replaced by the identity (which would render raw stored values as if they were HU).
    if !slope.is_finite() || slope == 0.0 {
        return Err(bad(format!(
            "RescaleSlope (0028,1053) = {slope} is not a finite non-zero number"
        )));
    }
    if !intercept.is_finite() {
        return Err(bad(format!(
            "RescaleIntercept (0028,1052) = {intercept} is not a finite number"
        )));
    }
    Ok(Some(Slice {
        path: path.to_path_buf(),
        series: text(&obj, tags::SERIES_INSTANCE_UID)
            .trim_end_matches('\0')
            .to_string(),
        modality: text(&obj, tags::MODALITY),
        description: text(&obj, tags::SERIES_DESCRIPTION),
        series_number: int(&obj, tags::SERIES_NUMBER),
        instance: int(&obj, tags::INSTANCE_NUMBER),
        rows: rows as u32,
        cols: cols as u32,
        bits_allocated: ba as u32,
        bits_stored: bs as u32,
        high_bit: hb as u32,
        signed: pr == 1,
        ipp,
        iop,
        pixel_spacing: ps,
        thickness: float(&obj, tags::SLICE_THICKNESS).filter(|t| t.is_finite() && *t > 0.0),
        spacing_between: float(&obj, tags::SPACING_BETWEEN_SLICES)
            .filter(|t| t.is_finite() && *t > 0.0),
        slope,
        intercept,
        photometric,
        layout,
        pixel,
    }))
}

/// The files of a folder (not recursive), sorted by name, hidden files skipped.
fn folder_files(dir: &Path) -> Result<Vec<PathBuf>, VolumeError> {
    let rd = std::fs::read_dir(dir).map_err(|e| VolumeError::io(dir, e))?;
    let mut files = Vec::new();
    for entry in rd {
        let entry = entry.map_err(|e| VolumeError::io(dir, e))?;
        let p = entry.path();
        let hidden = entry.file_name().to_string_lossy().starts_with('.');
        if !hidden && p.is_file() {
            files.push(p);
            if files.len() > MAX_FILES {
                return Err(VolumeError::format(
                    dir,
                    format!("more than {MAX_FILES} files in the folder"),
                ));
            }
        }
    }
    files.sort();
    Ok(files)
}

/// What the first pass found.
struct Found {
    slices: Vec<Slice>,
    not_dicom: usize,
    no_image: usize,
}

fn survey(owner: &Path, files: &[PathBuf], explicit: bool) -> Result<Found, VolumeError> {
    let step = Step::begin("reading DICOM headers", files.len() as u64);
    let mut found = Found {
        slices: Vec::new(),
        not_dicom: 0,
        no_image: 0,
    };
    for p in files {
        step.advance(1);
        if !is_dicom_file(p) {
            if explicit {
                if !p.exists() {
                    return Err(VolumeError::io(
                        p,
                        std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
                    ));
                }
                return Err(VolumeError::format(
                    p,
                    "not a DICOM file (no 'DICM' after the 128-byte preamble)",
                ));
            }
            found.not_dicom += 1;
            continue;
        }
        match read_slice(p)? {
            Some(s) => found.slices.push(s),
            None => found.no_image += 1,
        }
    }
    if found.slices.is_empty() {
        let what = if files.is_empty() {
            "it is empty".to_string()
        } else if found.no_image > 0 {
            format!(
                "{} DICOM file(s) without image data and {} other file(s)",
                found.no_image, found.not_dicom
            )
        } else {
            format!("{} file(s), none of them DICOM", found.not_dicom)
        };
        return Err(VolumeError::format(
            owner,
            format!("no DICOM image file found: {what}"),
        ));
    }
    Ok(found)
}

fn group(slices: &[Slice]) -> Vec<SeriesInfo> {
    let mut out: Vec<SeriesInfo> = Vec::new();
    for s in slices {
        match out.iter_mut().find(|i| i.uid == s.series) {
            Some(i) => i.files.push(s.path.clone()),
            None => out.push(SeriesInfo {
                uid: s.series.clone(),
                files: vec![s.path.clone()],
                modality: s.modality.clone(),
                description: s.description.clone(),
                number: s.series_number,
                size: (s.rows, s.cols),
            }),
        }
    }
    out
}

fn files_of(input: &Path) -> Result<(Vec<PathBuf>, bool), VolumeError> {
    if input.is_dir() {
        Ok((folder_files(input)?, false))
    } else {
        Ok((vec![input.to_path_buf()], true))
    }
}

/// The series among the DICOM files of a folder (or one file), in order of first appearance.
pub fn list_series(input: &Path) -> Result<Vec<SeriesInfo>, VolumeError> {
    let (files, explicit) = files_of(input)?;
    Ok(group(&survey(input, &files, explicit)?.slices))
}

/// Reads the DICOM series in a folder (every regular, non-hidden file of it; files that are
/// not DICOM are skipped). With several series in the folder, `series` (a SeriesInstanceUID)
/// chooses one; without it the read is refused with a message listing them.
pub fn read_dir(dir: &Path, series: Option<&str>) -> Result<Scan, VolumeError> {
    read_dir_as(dir, series)
}

/// [`read_dir`] into either kind of [`crate::Samples`].
pub(crate) fn read_dir_as<S: Load>(
    dir: &Path,
    series: Option<&str>,
) -> Result<Scan<S>, VolumeError> {
    let (files, explicit) = files_of(dir)?;
    read_impl(dir, &files, explicit, series)
}

/// Reads a DICOM series from the given files (each must be a DICOM file); `series` as in
/// [`read_dir`].
pub fn read_files(files: &[PathBuf], series: Option<&str>) -> Result<Scan, VolumeError> {
    read_files_as(files, series)
}

/// [`read_files`] into either kind of [`crate::Samples`].
pub(crate) fn read_files_as<S: Load>(
    files: &[PathBuf],
    series: Option<&str>,
) -> Result<Scan<S>, VolumeError> {
    let owner = files.first().cloned().unwrap_or_default();
    if files.is_empty() {
        return Err(VolumeError::Invalid("no DICOM file given".into()));
    }
    read_impl(&owner, files, true, series)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

fn name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| p.display().to_string())
}

fn read_impl<S: Load>(
    owner: &Path,
    files: &[PathBuf],
    explicit: bool,
    want: Option<&str>,
) -> Result<Scan<S>, VolumeError> {
    let found = survey(owner, files, explicit)?;
    let series = group(&found.slices);
    let chosen = match want {
        Some(uid) => {
            let uid = uid.trim();
            match series.iter().find(|s| s.uid == uid) {
                Some(s) => s.uid.clone(),
                None => {
                    let list: Vec<String> = series.iter().map(|s| s.line()).collect();
                    return Err(VolumeError::format(
                        owner,
                        format!(
                            "no series with SeriesInstanceUID {uid}; the files hold:\n{}",
                            list.join("\n")
                        ),
                    ));
                }
            }
        }
        None if series.len() > 1 => {
            let list: Vec<String> = series.iter().map(|s| s.line()).collect();
            return Err(VolumeError::format(
                owner,
                format!(
                    "{} DICOM series are mixed here; choose one with --series UID (fvr ingest, \
                     fvr info) or OpenOptions::series:\n{}",
                    series.len(),
                    list.join("\n")
                ),
            ));
        }
        None => series[0].uid.clone(),
    };
    let mut slices: Vec<Slice> = found
        .slices
        .into_iter()
        .filter(|s| s.series == chosen)
        .collect();
    let mut warnings = Vec::new();
    if found.not_dicom > 0 {
        warnings.push(format!(
            "skipped {} file(s) that are not DICOM",
            found.not_dicom
        ));
    }
    if found.no_image > 0 {
        warnings.push(format!(
            "skipped {} DICOM file(s) without image data",
            found.no_image
        ));
    }
    build_scan(owner, &mut slices, warnings)
}

fn build_scan<S: Load>(
    owner: &Path,
    slices: &mut [Slice],
    mut warnings: Vec<String>,
) -> Result<Scan<S>, VolumeError> {
    let first = slices[0].clone();
    // Every slice must share the image geometry and sample format.
    for s in slices.iter() {
        let differs = |what: &str, a: String, b: String| {
            VolumeError::format(
                &s.path,
                format!(
                    "{what} is {b} here but {a} in {} (same series): inconsistent series",
                    name(&first.path)
                ),
            )
        };
        if (s.rows, s.cols) != (first.rows, first.cols) {
            return Err(differs(
                "image size",
                format!("{}x{}", first.cols, first.rows),
                format!("{}x{}", s.cols, s.rows),
            ));
        }
        if (s.bits_allocated, s.bits_stored, s.high_bit, s.signed)
            != (
                first.bits_allocated,
                first.bits_stored,
                first.high_bit,
                first.signed,
            )
        {
            return Err(differs(
                "the sample format",
                format!("{} bits", first.bits_allocated),
                format!("{} bits", s.bits_allocated),
            ));
        }
        let close =
            |a: &[f64], b: &[f64], tol: f64| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol);
        match (s.iop, first.iop) {
            (Some(a), Some(b)) if close(&a, &b, 1e-4) => {}
            (None, None) => {}
            (a, b) => {
                return Err(differs(
                    "ImageOrientationPatient",
                    format!("{b:?}"),
                    format!("{a:?}"),
                ))
            }
        }
        match (s.pixel_spacing, first.pixel_spacing) {
            (Some(a), Some(b)) if close(&a, &b, 1e-4 * a[0].max(a[1])) => {}
            (None, None) => {}
            (a, b) => return Err(differs("PixelSpacing", format!("{b:?}"), format!("{a:?}"))),
        }
    }
    let n = slices.len();
    let voxels = (first.rows as u64) * (first.cols as u64) * n as u64;
    if voxels > MAX_VOXELS {
        return Err(VolumeError::format(
            owner,
            format!("{voxels} voxels, more than the limit of {MAX_VOXELS}"),
        ));
    }
    let (row_dir, col_dir) = match first.iop {
        Some(o) => {
            let r = [o[0], o[1], o[2]];
            let c = [o[3], o[4], o[5]];
            let (nr, nc) = (norm(r), norm(c));
            if !(0.9..1.1).contains(&nr) || !(0.9..1.1).contains(&nc) || dot(r, c).abs() > 1e-2 {
                return Err(VolumeError::format(
                    &first.path,
                    format!("ImageOrientationPatient {o:?} is not two orthogonal unit vectors"),
                ));
            }
            (r.map(|x| x / nr), c.map(|x| x / nc))
        }
        None => {
            warnings.push(
                "no ImageOrientationPatient: rows taken along +x (left), columns along +y \
                 (posterior)"
                    .into(),
            );
            ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        }
    };
    let normal = cross(row_dir, col_dir);
    let normal = normal.map(|x| x / norm(normal));
    // PixelSpacing = (between rows, between columns): along y then x of the image.
    let (sy, sx) = match first.pixel_spacing {
        Some(p) => (p[0], p[1]),
        None => {
            warnings.push("no PixelSpacing: 1 mm in-plane assumed".into());
            (1.0, 1.0)
        }
    };
    // Sort by position along the normal (or instance number without positions).
    let has_pos = slices.iter().all(|s| s.ipp.is_some());
    if !has_pos && n > 1 {
        let missing = slices.iter().find(|s| s.ipp.is_none()).unwrap();
        return Err(VolumeError::format(
            &missing.path,
            "no ImagePositionPatient (0020,0032): the slices of the series cannot be placed",
        ));
    }
    let pos = |s: &Slice| s.ipp.unwrap_or([0.0; 3]);
    slices.sort_by(|a, b| {
        dot(pos(a), normal)
            .total_cmp(&dot(pos(b), normal))
            .then(a.instance.cmp(&b.instance))
            .then(a.path.cmp(&b.path))
    });
    let d: Vec<f64> = slices.iter().map(|s| dot(pos(s), normal)).collect();
    let mut steps: Vec<f64> = d.windows(2).map(|w| w[1] - w[0]).collect();
    let tiny = 1e-3 * sx.min(sy);
    if let Some(k) = steps.iter().position(|&s| s <= tiny) {
        return Err(VolumeError::format(
            &slices[k + 1].path,
            format!(
                "has the same position along the slice normal as {} ({:.4} mm): the series \
                 holds several images per position (echoes, phases or time points), which is \
                 not supported",
                name(&slices[k].path),
                d[k]
            ),
        ));
    }
    let (slice_step, spacing_z) = if n > 1 {
        let raw = steps.clone();
        let med = median(&mut steps);
        let (lo, hi) = raw
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &s| {
                (l.min(s), h.max(s))
            });
        let gaps: Vec<usize> = (0..raw.len())
            .filter(|&k| raw[k] > GAP_FACTOR * med)
            .collect();
        for &k in &gaps {
            let s = raw[k];
            let missing = (s / med).round() as i64 - 1;
            warnings.push(format!(
                "gap: {} and {} are {s:.3} mm apart, {:.1} times the median slice spacing \
                 {med:.3} mm (about {missing} slice(s) missing); the volume stacks the slices \
                 at the median spacing, so the {} slice(s) after the gap are placed {:.3} mm \
                 closer than they were acquired",
                name(&slices[k].path),
                name(&slices[k + 1].path),
                s / med,
                n - k - 1,
                s - med
            ));
        }
        let (step_vec, spacing) = if gaps.is_empty() {
            // A regular series: the mean step (first to last position), which places both
            // ends exactly (the median of steps rounded by the scanner can be biased).
            let (a, b) = (pos(&slices[0]), pos(&slices[n - 1]));
            let v: [f64; 3] = std::array::from_fn(|c| (b[c] - a[c]) / (n - 1) as f64);
            let along = dot(v, normal);
            let worst = d
                .iter()
                .enumerate()
                .map(|(k, &dk)| (dk - d[0] - k as f64 * along).abs())
                .fold(0.0, f64::max);
            if worst > UNEVEN_TOLERANCE * along {
                warnings.push(format!(
                    "uneven slice spacing: steps between slice positions range from {lo:.4} to \
                     {hi:.4} mm (median {med:.4} mm); stacked at the mean spacing {along:.4} \
                     mm, a slice is up to {worst:.3} mm from its recorded position"
                ));
            }
            (v, along)
        } else {
            // Gaps: the median spacing, with the mean direction of the regular steps.
            let mut acc = [0.0; 3];
            let mut cnt = 0.0;
            for (k, &s) in raw.iter().enumerate() {
                if s <= GAP_FACTOR * med {
                    let a = pos(&slices[k]);
                    let b = pos(&slices[k + 1]);
                    for (c, v) in acc.iter_mut().enumerate() {
                        *v += (b[c] - a[c]) / s;
                    }
                    cnt += 1.0;
                }
            }
            let dir = if cnt > 0.0 {
                acc.map(|v| v / cnt * med)
            } else {
                normal.map(|x| x * med)
            };
            let uneven = raw
                .iter()
                .filter(|&&s| s <= GAP_FACTOR * med)
                .any(|&s| (s - med).abs() > UNEVEN_TOLERANCE * med);
            if uneven {
                warnings.push(format!(
                    "uneven slice spacing besides the gap(s): steps range from {lo:.4} to \
                     {hi:.4} mm (median {med:.4} mm)"
                ));
            }
            (dir, med)
        };
        // Positions drifting across the image plane: the slice axis is not the normal.
        let along = dot(step_vec, normal);
        let drift = norm(std::array::from_fn(|c| step_vec[c] - normal[c] * along));
        let angle = drift.atan2(along);
        if angle.sin() > crate::OBLIQUE_TOLERANCE {
            warnings.push(format!(
                "slice positions shift {drift:.4} mm per slice across the image plane (gantry \
                 tilt or rounded positions): the slice axis is {:.3}° from the image normal; \
                 kept in the geometry, so the scan is resampled when put in LPS",
                angle.to_degrees()
            ));
        }
        (step_vec, spacing)
    } else {
        let t = first
            .thickness
            .or(first.spacing_between)
            .unwrap_or(sx.min(sy));
        warnings.push(format!(
            "single slice: slice spacing taken as {t} mm (SliceThickness, else \
             SpacingBetweenSlices, else the in-plane spacing)"
        ));
        (normal.map(|x| x * t), t)
    };
    if let Some(t) = first.thickness {
        if n > 1 && t < spacing_z * (1.0 - UNEVEN_TOLERANCE) {
            warnings.push(format!(
                "gaps between slices: slices are {t} mm thick (SliceThickness) but {spacing_z:.3} \
                 mm apart, so {:.3} mm between neighbouring slices were not imaged",
                spacing_z - t
            ));
        } else if n > 1 && t > spacing_z * (1.0 + UNEVEN_TOLERANCE) {
            warnings.push(format!(
                "overlapping slices: slices are {t} mm thick but {spacing_z:.3} mm apart"
            ));
        }
    }
    // Pass 2: pixel data.
    let per = first.rows as usize * first.cols as usize;
    let step = Step::begin("reading DICOM pixel data", n as u64);
    let mut data = S::collector(owner, (per as u64).saturating_mul(n as u64))?;
    let mut slice = Vec::with_capacity(per);
    let mut slopes = Vec::new();
    for s in slices.iter() {
        slice.clear();
        read_pixels(s, per, &mut slice)?;
        S::collect(&mut data, &slice);
        if (s.slope, s.intercept) != (1.0, 0.0) && !slopes.contains(&(s.slope, s.intercept)) {
            slopes.push((s.slope, s.intercept));
        }
        step.advance(1);
    }
    drop(step);
    let scalar_type = match (first.bits_allocated, first.signed) {
        (8, false) => ScalarType::U8,
        (8, true) => ScalarType::I8,
        (16, false) => ScalarType::U16,
        (16, true) => ScalarType::I16,
        (32, false) => ScalarType::U32,
        _ => ScalarType::I32,
    };
    let type_name = format!(
        "{} bits allocated, {} stored, {}",
        first.bits_allocated,
        first.bits_stored,
        if first.signed { "signed" } else { "unsigned" }
    );
    let index_to_world: [[f64; 3]; 3] =
        std::array::from_fn(|r| [row_dir[r] * sx, col_dir[r] * sy, slice_step[r]]);
    let spacing = [sx, sy, norm(slice_step)];
    let volume = S::assemble([first.cols as usize, first.rows as usize, n], spacing, data)
        .map_err(|e| VolumeError::format(owner, e.to_string()))?;
    let mut fields = vec![
        ("SeriesInstanceUID".to_string(), first.series.clone()),
        ("Modality".to_string(), first.modality.clone()),
        ("SeriesDescription".to_string(), first.description.clone()),
        (
            "TransferSyntaxUID".to_string(),
            first.layout.transfer_syntax.clone(),
        ),
        (
            "PhotometricInterpretation".to_string(),
            first.photometric.clone(),
        ),
        (
            "ImageOrientationPatient".to_string(),
            format!("{:?}", first.iop.unwrap_or([1.0, 0.0, 0.0, 0.0, 1.0, 0.0])),
        ),
        ("PixelSpacing".to_string(), format!("{sy} {sx}")),
        ("slice spacing (median)".to_string(), format!("{spacing_z}")),
        ("slices".to_string(), n.to_string()),
    ];
    if let Some(t) = first.thickness {
        fields.push(("SliceThickness".to_string(), t.to_string()));
    }
    for (m, b) in &slopes {
        fields.push(("RescaleSlope/Intercept".to_string(), format!("{m} {b}")));
    }
    if first.photometric == "MONOCHROME1" {
        warnings
            .push("MONOCHROME1: low values display white; samples are kept as stored".to_string());
    }
    Ok(Scan {
        volume,
        scalar_type,
        type_name,
        index_to_world,
        origin: pos(&slices[0]),
        space: Space::LPS,
        files: slices.iter().map(|s| s.path.clone()).collect(),
        reader: "dicom",
        fields,
        warnings,
        non_finite: None,
    })
}

/// Reads one slice's samples (rescaled) and appends them to `out`.
fn read_pixels(s: &Slice, per: usize, out: &mut Vec<f32>) -> Result<(), VolumeError> {
    let bytes_per = (s.bits_allocated / 8) as usize;
    let need = per * bytes_per;
    let mut f = File::open(&s.path).map_err(|e| VolumeError::io(&s.path, e))?;
    let len = f.metadata().map_err(|e| VolumeError::io(&s.path, e))?.len();
    if s.pixel.0 + need as u64 > len {
        return Err(VolumeError::format(
            &s.path,
            "file is shorter than its pixel data (changed while reading?)",
        ));
    }
    f.seek(SeekFrom::Start(s.pixel.0))
        .map_err(|e| VolumeError::io(&s.path, e))?;
    let mut buf = vec![0u8; need];
    f.read_exact(&mut buf)
        .map_err(|e| VolumeError::format(&s.path, format!("cannot read the pixel data: {e}")))?;
    let shift = s.high_bit + 1 - s.bits_stored;
    let bits = s.bits_stored;
    let le = s.layout.little_endian;
    let (m, b) = (s.slope, s.intercept);
    out.extend(buf.chunks_exact(bytes_per).map(|c| {
        let mut raw: u64 = 0;
        for (k, &byte) in c.iter().enumerate() {
            let sh = if le { 8 * k } else { 8 * (bytes_per - 1 - k) };
            raw |= (byte as u64) << sh;
        }
        let v = (raw >> shift) & ((1u64 << bits) - 1);
        let v = if s.signed && (v >> (bits - 1)) & 1 == 1 {
            v as i64 - (1i64 << bits)
        } else {
            v as i64
        };
        (v as f64 * m + b) as f32
    }));
    Ok(())
}
