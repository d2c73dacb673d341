//! MetaImage (ITK) reading and a minimal writer.
//!
//! `.mha` (attached, `ElementDataFile = LOCAL`) and `.mhd` (detached: one file name, `LIST`
//! with the names on the following lines, or a `pattern min max step` form), `NDims` 2, 3 or 4
//! (the 4th axis of size 1), `DimSize`, `ElementSpacing` (else `ElementSize`), every scalar
//! `ElementType` (`MET_UCHAR`, `MET_CHAR`, `MET_SHORT`, `MET_USHORT`, `MET_INT`, `MET_UINT`,
//! `MET_LONG`/`MET_ULONG` as 32-bit, `MET_LONG_LONG`, `MET_ULONG_LONG`, `MET_FLOAT`,
//! `MET_DOUBLE`), `ElementByteOrderMSB`/`BinaryDataByteOrderMSB`, `BinaryData = False` (text),
//! `CompressedData = True` (zlib or gzip stream), `HeaderSize` (bytes skipped in each detached
//! data file; `-1`: the data are the file's last bytes), `TransformMatrix`/`Orientation`/
//! `Rotation` (N×N, the first N values are the direction of index axis 0, as ITK reads them),
//! `Offset`/`Position`/`Origin`. MetaImage's world frame is LPS. `AnatomicalOrientation` is
//! recorded in [`Scan::fields`] but not used (ITK ignores it too). Multi-channel images
//! (`ElementNumberOfChannels` > 1) are refused.

use std::io::Write;
use std::path::Path;

use crate::axes::{self, AxisSpec, Geom};
use crate::payload::{self, Encoding, Piece, MAX_HEADER};
use crate::sample::{Endian, ScalarType};
use crate::scan::{self, Load, Scan, Space};
use crate::{Volume, VolumeError};

fn element_type(s: &str) -> Option<ScalarType> {
    Some(match s.to_ascii_uppercase().as_str() {
        "MET_UCHAR" => ScalarType::U8,
        "MET_CHAR" => ScalarType::I8,
        "MET_SHORT" => ScalarType::I16,
        "MET_USHORT" => ScalarType::U16,
        "MET_INT" | "MET_LONG" => ScalarType::I32,
        "MET_UINT" | "MET_ULONG" => ScalarType::U32,
        "MET_LONG_LONG" => ScalarType::I64,
        "MET_ULONG_LONG" => ScalarType::U64,
        "MET_FLOAT" => ScalarType::F32,
        "MET_DOUBLE" => ScalarType::F64,
        _ => return None,
    })
}

struct Header {
    /// (key, value) in file order, up to and including ElementDataFile.
    fields: Vec<(String, String)>,
    /// Offset just after the ElementDataFile line.
    data_offset: u64,
    /// Lines after ElementDataFile (the LIST form's file names).
    trailing: Vec<String>,
}

fn parse_header(path: &Path, bytes: &[u8], file_len: u64) -> Result<Header, VolumeError> {
    let whole = bytes.len() as u64 == file_len;
    let mut fields = Vec::new();
    let mut start = 0usize;
    loop {
        if start >= bytes.len() {
            if whole {
                return Err(VolumeError::format(
                    path,
                    if fields.is_empty() {
                        "empty file: not a MetaImage header"
                    } else {
                        "missing 'ElementDataFile' (it must be the last header field)"
                    },
                ));
            }
            return Err(VolumeError::format(
                path,
                format!("header is longer than {MAX_HEADER} bytes without 'ElementDataFile'"),
            ));
        }
        let (line, next) = match bytes[start..].iter().position(|&b| b == b'\n') {
            Some(k) => (&bytes[start..start + k], start + k + 1),
            None if whole => (&bytes[start..], bytes.len()),
            None => {
                return Err(VolumeError::format(
                    path,
                    format!("header is longer than {MAX_HEADER} bytes without 'ElementDataFile'"),
                ))
            }
        };
        let text = String::from_utf8_lossy(line);
        let t = text.trim();
        start = next;
        if t.is_empty() {
            continue;
        }
        let Some(eq) = t.find('=') else {
            let shown: String = t.chars().take(40).collect();
            return Err(VolumeError::format(
                path,
                format!(
                    "malformed header line '{}' (expected 'Key = Value'){}",
                    shown.escape_debug(),
                    if fields.is_empty() {
                        ": not a MetaImage file?"
                    } else {
                        ""
                    }
                ),
            ));
        };
        let key = t[..eq].trim().to_string();
        let value = t[eq + 1..].trim().to_string();
        let is_data = key.eq_ignore_ascii_case("ElementDataFile");
        fields.push((key, value));
        if is_data {
            let mut trailing = Vec::new();
            let rest = &bytes[start.min(bytes.len())..];
            let is_list = fields
                .last()
                .and_then(|(_, v)| v.split_whitespace().next())
                .is_some_and(|w| w.eq_ignore_ascii_case("LIST"));
            if is_list {
                if !whole {
                    return Err(VolumeError::format(
                        path,
                        format!("LIST header is longer than {MAX_HEADER} bytes"),
                    ));
                }
                for l in String::from_utf8_lossy(rest).lines() {
                    let l = l.trim();
                    if !l.is_empty() {
                        trailing.push(l.to_string());
                    }
                }
            }
            return Ok(Header {
                fields,
                data_offset: start as u64,
                trailing,
            });
        }
    }
}

fn parse_bool(path: &Path, key: &str, v: &str) -> Result<bool, VolumeError> {
    match v.to_ascii_lowercase().as_str() {
        "true" | "1" | "yes" => Ok(true),
        "false" | "0" | "no" => Ok(false),
        _ => Err(VolumeError::format(
            path,
            format!("{key} = '{v}' is not True or False"),
        )),
    }
}

fn parse_numbers(path: &Path, key: &str, v: &str, n: usize) -> Result<Vec<f64>, VolumeError> {
    let vals: Vec<f64> = v
        .split_whitespace()
        .map(|w| {
            w.parse::<f64>()
                .map_err(|_| VolumeError::format(path, format!("{key}: '{w}' is not a number")))
        })
        .collect::<Result<_, _>>()?;
    if let Some(w) = vals.iter().find(|w| !w.is_finite()) {
        return Err(VolumeError::format(
            path,
            format!("{key}: {w} is not a finite number"),
        ));
    }
    if vals.len() != n {
        return Err(VolumeError::format(
            path,
            format!("{key} has {} values, expected {n}", vals.len()),
        ));
    }
    Ok(vals)
}

fn parse_subdim(path: &Path, s: Option<&str>, ndims: usize) -> Result<Option<usize>, VolumeError> {
    let Some(s) = s else { return Ok(None) };
    let t = s.trim_end_matches(['D', 'd']);
    match t.parse::<usize>() {
        Ok(d) if (1..=ndims).contains(&d) => Ok(Some(d)),
        _ => Err(VolumeError::format(
            path,
            format!("ElementDataFile subdimension '{s}' must be between 1 and {ndims}"),
        )),
    }
}

/// Reads a MetaImage file (`.mha` or `.mhd`).
pub fn read(path: &Path) -> Result<Scan, VolumeError> {
    read_as(path)
}

/// [`read`] into either kind of [`crate::Samples`].
pub(crate) fn read_as<S: Load>(path: &Path) -> Result<Scan<S>, VolumeError> {
    let (prefix, file_len) = payload::read_prefix(path, MAX_HEADER + 1)?;
    let header = parse_header(path, &prefix, file_len)?;
    drop(prefix);
    let err = |m: String| VolumeError::format(path, m);
    let get = |names: &[&str]| {
        header
            .fields
            .iter()
            .find(|(k, _)| names.iter().any(|n| k.eq_ignore_ascii_case(n)))
            .map(|(_, v)| v.as_str())
    };
    if let Some(o) = get(&["ObjectType"]) {
        if !o.eq_ignore_ascii_case("Image") {
            return Err(err(format!("ObjectType = {o} is not an Image")));
        }
    }
    let nd_s = get(&["NDims"]).ok_or_else(|| err("missing 'NDims'".into()))?;
    let nd: usize = nd_s
        .parse()
        .map_err(|_| err(format!("NDims = '{nd_s}' is not a positive integer")))?;
    if !(2..=4).contains(&nd) {
        return Err(err(format!(
            "NDims = {nd} is not supported: need 3 (or 2 for a single slice, or 4 with the 4th \
             size 1)"
        )));
    }
    let ds = get(&["DimSize"]).ok_or_else(|| err("missing 'DimSize'".into()))?;
    let sizes: Vec<u64> = ds
        .split_whitespace()
        .map(|w| match w.parse::<u64>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(err(format!(
                "DimSize '{ds}': '{w}' is not a positive integer"
            ))),
        })
        .collect::<Result<_, _>>()?;
    if sizes.len() != nd {
        return Err(err(format!(
            "DimSize has {} values but NDims is {nd}",
            sizes.len()
        )));
    }
    let total = payload::checked_voxels(path, &sizes)?;
    let ts = get(&["ElementType"]).ok_or_else(|| err("missing 'ElementType'".into()))?;
    let ty = element_type(ts).ok_or_else(|| err(format!("unsupported ElementType '{ts}'")))?;
    if let Some(c) = get(&["ElementNumberOfChannels"]) {
        if c.trim() != "1" {
            return Err(err(format!(
                "ElementNumberOfChannels = {c}: only single-channel images are supported"
            )));
        }
    }
    let msb = match get(&["ElementByteOrderMSB", "BinaryDataByteOrderMSB"]) {
        Some(v) => parse_bool(path, "ElementByteOrderMSB", v)?,
        None => false,
    };
    let endian = if msb { Endian::Big } else { Endian::Little };
    let binary = match get(&["BinaryData"]) {
        Some(v) => parse_bool(path, "BinaryData", v)?,
        None => true,
    };
    let compressed = match get(&["CompressedData"]) {
        Some(v) => parse_bool(path, "CompressedData", v)?,
        None => false,
    };
    let encoding = match (binary, compressed) {
        (_, true) => Encoding::Compressed,
        (true, false) => Encoding::Raw,
        (false, false) => Encoding::Ascii,
    };
    let header_size: i64 = match get(&["HeaderSize"]) {
        None => 0,
        Some(s) => match s.parse::<i64>() {
            Ok(h) if h >= -1 => h,
            _ => return Err(err(format!("HeaderSize = '{s}' is not an integer >= -1"))),
        },
    };
    let spacing = match get(&["ElementSpacing"]).or(get(&["ElementSize"])) {
        Some(v) => parse_numbers(path, "ElementSpacing", v, nd)?,
        None => vec![1.0; nd],
    };
    let matrix = match get(&["TransformMatrix", "Orientation", "Rotation"]) {
        Some(v) => parse_numbers(path, "TransformMatrix", v, nd * nd)?,
        None => (0..nd * nd)
            .map(|i| if i / nd == i % nd { 1.0 } else { 0.0 })
            .collect(),
    };
    let origin = match get(&["Offset", "Position", "Origin"]) {
        Some(v) => {
            let o = parse_numbers(path, "Offset", v, nd)?;
            std::array::from_fn(|i| o.get(i).copied().unwrap_or(0.0))
        }
        None => [0.0; 3],
    };
    let specs: Vec<AxisSpec> = (0..nd)
        .map(|a| AxisSpec {
            size: sizes[a],
            geom: if a < 3 {
                let col = &matrix[a * nd..a * nd + nd];
                Geom::Vector(std::array::from_fn(|r| {
                    col.get(r).copied().unwrap_or(0.0) * spacing[a]
                }))
            } else {
                Geom::NonSpatial
            },
            what: format!("axis {a} of NDims {nd}"),
        })
        .collect();
    let resolved = axes::resolve(path, &specs)?;

    let df = get(&["ElementDataFile"]).unwrap_or("");
    let words: Vec<&str> = df.split_whitespace().collect();
    let mut files = vec![path.to_path_buf()];
    let pieces: Vec<Piece> = if df.eq_ignore_ascii_case("LOCAL") {
        vec![Piece {
            path: path.to_path_buf(),
            offset: header.data_offset,
            line_skip: 0,
            byte_skip: 0,
            elements: total,
        }]
    } else {
        let (names, sub): (Vec<String>, Option<usize>) = if words
            .first()
            .is_some_and(|w| w.eq_ignore_ascii_case("LIST"))
        {
            if words.len() > 2 {
                return Err(err(format!("malformed 'ElementDataFile = {df}'")));
            }
            if header.trailing.is_empty() {
                return Err(err(
                    "'ElementDataFile = LIST' is not followed by file names".into(),
                ));
            }
            (
                header.trailing.clone(),
                parse_subdim(path, words.get(1).copied(), nd)?,
            )
        } else if (4..=5).contains(&words.len()) && words[0].contains('%') {
            let num = |w: &str| {
                w.parse::<i64>()
                    .map_err(|_| err(format!("ElementDataFile pattern: '{w}' is not an integer")))
            };
            let (min, max, step) = (num(words[1])?, num(words[2])?, num(words[3])?);
            let names = payload::expand_pattern(words[0], min, max, step, total.min(1 << 20))
                .map_err(|m| err(format!("ElementDataFile: {m}")))?;
            (names, parse_subdim(path, words.get(4).copied(), nd)?)
        } else if df.is_empty() {
            return Err(err("empty 'ElementDataFile'".into()));
        } else {
            (vec![df.to_string()], None)
        };
        let n = names.len() as u64;
        let per = payload::per_file(&sizes, n, sub).map_err(err)?;
        names
            .iter()
            .map(|name| {
                let p = payload::relative_to(path, name).map_err(err)?;
                files.push(p.clone());
                Ok(Piece {
                    path: p,
                    offset: 0,
                    line_skip: 0,
                    byte_skip: header_size,
                    elements: per,
                })
            })
            .collect::<Result<Vec<_>, VolumeError>>()?
    };
    let data = S::load(
        path,
        &payload::Layout {
            pieces: &pieces,
            encoding,
            ty,
            endian,
            scale: None,
        },
    )?;
    scan::build(
        path,
        resolved,
        data,
        ty,
        ts.to_string(),
        origin,
        Space::LPS,
        files,
        "metaimage",
        header.fields,
    )
}

fn header_text(vol: &Volume, data_file: &str) -> String {
    let d = vol.dims();
    let s = vol.spacing();
    let off: [f64; 3] = std::array::from_fn(|a| -(d[a] as f64 - 1.0) / 2.0 * s[a]);
    format!(
        "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n\
         CompressedData = False\nTransformMatrix = 1 0 0 0 1 0 0 0 1\nOffset = {} {} {}\n\
         ElementSpacing = {} {} {}\nDimSize = {} {} {}\nElementType = MET_FLOAT\n\
         ElementDataFile = {data_file}\n",
        off[0], off[1], off[2], s[0], s[1], s[2], d[0], d[1], d[2]
    )
}

/// Writes `vol` as MetaImage, little-endian `MET_FLOAT`, identity `TransformMatrix`, `Offset`
/// placing the volume's centre at the origin (the crate's geometry contract). A `.mhd` name
/// writes a detached header and `<stem>.raw` beside it; any other name (normally `.mha`) an
/// attached file. Each file is written atomically.
pub fn write(path: &Path, vol: &Volume) -> Result<(), VolumeError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if name.to_ascii_lowercase().ends_with(".mhd") {
        let stem = &name[..name.len() - 4];
        let raw_name = format!("{stem}.raw");
        let raw_path = path.with_file_name(&raw_name);
        payload::write_file(&raw_path, |w: &mut dyn Write| {
            fvr_core::le::write_f32s(w, vol.data())
        })?;
        let text = header_text(vol, &raw_name);
        payload::write_file(path, |w: &mut dyn Write| w.write_all(text.as_bytes()))
    } else {
        let text = header_text(vol, "LOCAL");
        payload::write_file(path, |w: &mut dyn Write| {
            w.write_all(text.as_bytes())?;
            fvr_core::le::write_f32s(w, vol.data())
        })
    }
}
