//! NRRD reading and writing (see the crate docs and `formats/nrrd-subset.md` for coverage).
//!
//! [`write()`] stores a [`Volume`] as `NRRD0004`, `type: float`, `encoding: raw`,
//! `endian: little`, attached data, `spacings` per axis, atomically. [`read`] reads attached
//! and detached headers, every scalar type, raw/gzip/ascii/hex encodings, both byte orders and
//! the full orientation information.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use crate::axes::{self, AxisSpec, Geom};
use crate::payload::{self, Encoding, Piece, MAX_HEADER};
use crate::sample::{Endian, ScalarType};
use crate::scan::{self, Load, Scan, Space};
use crate::{Volume, VolumeError};

/// Writes `vol` as an attached-header NRRD (`NRRD0004`, little-endian raw `float`, `spacings`),
/// atomically: the file is written to `<path>.tmp-<pid>` and renamed over `path`, and on any
/// error the temporary file is removed.
pub fn write(path: &Path, vol: &Volume) -> Result<(), VolumeError> {
    let d = vol.dims();
    let s = vol.spacing();
    let header = format!(
        "NRRD0004\n# written by fvr-volume\ntype: float\ndimension: 3\nsizes: {} {} {}\n\
         spacings: {} {} {}\nkinds: domain domain domain\nendian: little\nencoding: raw\n\n",
        d[0], d[1], d[2], s[0], s[1], s[2]
    );
    payload::write_file(path, |w: &mut dyn Write| {
        w.write_all(header.as_bytes())?;
        fvr_core::le::write_f32s(w, vol.data())
    })
}

/// The NRRD type names (all of the format's aliases, case-insensitive, inner spaces collapsed).
pub fn parse_type(name: &str) -> Option<ScalarType> {
    let t = name
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .to_ascii_lowercase();
    Some(match t.as_str() {
        "signed char" | "int8" | "int8_t" => ScalarType::I8,
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => ScalarType::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            ScalarType::I16
        }
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => {
            ScalarType::U16
        }
        "int" | "signed int" | "int32" | "int32_t" => ScalarType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => ScalarType::U32,
        "longlong"
        | "long long"
        | "long long int"
        | "signed long long"
        | "signed long long int"
        | "int64"
        | "int64_t" => ScalarType::I64,
        "ulonglong" | "unsigned long long" | "unsigned long long int" | "uint64" | "uint64_t" => {
            ScalarType::U64
        }
        "float" => ScalarType::F32,
        "double" => ScalarType::F64,
        _ => return None,
    })
}

struct Header {
    lines: Vec<String>,
    /// Where attached data starts (after the blank line); `None` when the header runs to the end
    /// of the file (a detached header).
    data_offset: Option<u64>,
}

fn split_header(path: &Path, bytes: &[u8], file_len: u64) -> Result<Header, VolumeError> {
    let whole = bytes.len() as u64 == file_len;
    let first_nl = bytes.iter().position(|&b| b == b'\n');
    let magic_end = match first_nl {
        Some(p) => p,
        None if whole => bytes.len(),
        None => return Err(VolumeError::format(path, "not a NRRD file (no magic line)")),
    };
    let magic = String::from_utf8_lossy(&bytes[..magic_end]);
    let magic = magic.trim_end_matches('\r').trim();
    if !magic.starts_with("NRRD") {
        let shown: String = magic.chars().take(16).collect();
        return Err(VolumeError::format(
            path,
            format!(
                "not a NRRD file (magic '{}', expected NRRD000X)",
                shown.escape_debug()
            ),
        ));
    }
    match &magic[4..] {
        "0001" | "0002" | "0003" | "0004" | "0005" | "00.01" => {}
        v => {
            return Err(VolumeError::format(
                path,
                format!(
                    "unsupported NRRD version '{}' (1 to 5 are read)",
                    v.escape_debug()
                ),
            ))
        }
    }
    let mut lines = Vec::new();
    let mut start = magic_end + 1;
    loop {
        if start >= bytes.len() {
            if whole {
                return Ok(Header {
                    lines,
                    data_offset: None,
                });
            }
            return Err(header_too_long(path));
        }
        match bytes[start..].iter().position(|&b| b == b'\n') {
            Some(k) => {
                let line = &bytes[start..start + k];
                let line = line.strip_suffix(b"\r").unwrap_or(line);
                if line.is_empty() {
                    return Ok(Header {
                        lines,
                        data_offset: Some((start + k + 1) as u64),
                    });
                }
                lines.push(String::from_utf8_lossy(line).into_owned());
                start += k + 1;
            }
            None => {
                if !whole {
                    return Err(header_too_long(path));
                }
                let line = &bytes[start..];
                let line = line.strip_suffix(b"\r").unwrap_or(line);
                if !line.is_empty() {
                    lines.push(String::from_utf8_lossy(line).into_owned());
                }
                return Ok(Header {
                    lines,
                    data_offset: None,
                });
            }
        }
    }
}

fn header_too_long(path: &Path) -> VolumeError {
    VolumeError::format(
        path,
        format!("header is longer than {MAX_HEADER} bytes without a blank line ending it"),
    )
}

/// Canonical (space-free, lower-case) names of the fields this reader knows.
const KNOWN: &[&str] = &[
    "dimension",
    "type",
    "blocksize",
    "encoding",
    "endian",
    "content",
    "min",
    "max",
    "oldmin",
    "oldmax",
    "datafile",
    "lineskip",
    "byteskip",
    "number",
    "sampleunits",
    "space",
    "spacedimension",
    "spaceunits",
    "spaceorigin",
    "spacedirections",
    "measurementframe",
    "sizes",
    "spacings",
    "thicknesses",
    "axismins",
    "axismaxs",
    "centers",
    "centerings",
    "labels",
    "units",
    "kinds",
];

struct Fields {
    map: HashMap<String, String>,
    order: Vec<(String, String)>,
    list_files: Vec<String>,
}

fn parse_fields(path: &Path, lines: &[String]) -> Result<Fields, VolumeError> {
    let mut map = HashMap::new();
    let mut order = Vec::new();
    let mut list_files = Vec::new();
    let mut it = lines.iter();
    while let Some(line) = it.next() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let Some(colon) = t.find(':') else {
            return Err(VolumeError::format(
                path,
                format!(
                    "malformed header line '{}' (expected 'field: value')",
                    t.escape_debug()
                ),
            ));
        };
        if t[colon + 1..].starts_with('=') {
            continue; // key:=value
        }
        let name = t[..colon].trim().to_string();
        let value = t[colon + 1..].trim().to_string();
        let key: String = name
            .chars()
            .filter(|c| !c.is_whitespace())
            .collect::<String>()
            .to_ascii_lowercase();
        if !KNOWN.contains(&key.as_str()) {
            order.push((name, value));
            continue;
        }
        if map.contains_key(&key) {
            return Err(VolumeError::format(
                path,
                format!("field '{name}' is given twice"),
            ));
        }
        order.push((name, value.clone()));
        let is_list =
            key == "datafile" && value.split_whitespace().next().is_some_and(|w| w == "LIST");
        map.insert(key, value);
        if is_list {
            // Every following line is a data file name.
            for l in it.by_ref() {
                let l = l.trim();
                if !l.is_empty() {
                    list_files.push(l.to_string());
                }
            }
            break;
        }
    }
    Ok(Fields {
        map,
        order,
        list_files,
    })
}

fn parse_space(v: &str) -> Option<(Space, usize)> {
    let l = v.trim().to_ascii_lowercase();
    Some(match l.as_str() {
        "right-anterior-superior" | "ras" => (Space::RAS, 3),
        "left-anterior-superior" | "las" => (Space::from_letters("LAS")?, 3),
        "left-posterior-superior" | "lps" => (Space::LPS, 3),
        "right-anterior-superior-time" | "rast" => (Space::RAS, 4),
        "left-anterior-superior-time" | "last" => (Space::from_letters("LAS")?, 4),
        "left-posterior-superior-time" | "lpst" => (Space::LPS, 4),
        "scanner-xyz" | "3d-right-handed" | "3d-left-handed" => (Space::Other(l.clone()), 3),
        "scanner-xyz-time" | "3d-right-handed-time" | "3d-left-handed-time" => {
            (Space::Other(l.clone()), 4)
        }
        _ => return None,
    })
}

fn parse_f64(s: &str) -> Option<f64> {
    s.trim().parse::<f64>().ok()
}

/// Parses `(a,b,c) (d,e,f) none ...` into vectors (`None` for `none`).
fn parse_vectors(s: &str) -> Result<Vec<Option<Vec<f64>>>, String> {
    let mut out = Vec::new();
    let mut rest = s.trim_start();
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix('(') {
            let Some(close) = r.find(')') else {
                return Err(format!("unclosed '(' in '{s}'"));
            };
            let comps: Result<Vec<f64>, String> = r[..close]
                .split(',')
                .map(|c| parse_f64(c).ok_or_else(|| format!("bad number '{}' in '{s}'", c.trim())))
                .collect();
            out.push(Some(comps?));
            rest = r[close + 1..].trim_start();
        } else if rest
            .get(..4)
            .is_some_and(|w| w.eq_ignore_ascii_case("none"))
        {
            out.push(None);
            rest = rest[4..].trim_start();
        } else {
            let shown: String = rest.chars().take(20).collect();
            return Err(format!("expected '(x,y,z)' or 'none', found '{shown}'"));
        }
        if out.len() > 64 {
            return Err("too many vectors".into());
        }
    }
    Ok(out)
}

fn first3(v: &[f64]) -> [f64; 3] {
    std::array::from_fn(|i| v.get(i).copied().unwrap_or(0.0))
}

/// NRRD kinds that do not describe a spatial (domain) axis.
fn kind_is_spatial(kind: &str) -> bool {
    matches!(
        kind.to_ascii_lowercase().as_str(),
        "domain" | "space" | "???" | "none" | ""
    )
}

enum DataFiles {
    Attached,
    Single(String),
    Many(Vec<String>, Option<usize>),
}

fn parse_subdim(path: &Path, s: Option<&str>, dim: usize) -> Result<Option<usize>, VolumeError> {
    let Some(s) = s else { return Ok(None) };
    match s.parse::<usize>() {
        Ok(d) if (1..=dim).contains(&d) => Ok(Some(d)),
        _ => Err(VolumeError::format(
            path,
            format!("data file subdimension '{s}' must be between 1 and {dim}"),
        )),
    }
}

/// Reads a NRRD file (`.nrrd` attached, or `.nhdr` detached header).
pub fn read(path: &Path) -> Result<Scan, VolumeError> {
    read_as(path)
}

/// [`read`] into either kind of [`crate::Samples`].
pub(crate) fn read_as<S: Load>(path: &Path) -> Result<Scan<S>, VolumeError> {
    let (prefix, file_len) = payload::read_prefix(path, MAX_HEADER + 1)?;
    let header = split_header(path, &prefix, file_len)?;
    drop(prefix);
    let f = parse_fields(path, &header.lines)?;
    let get = |k: &str| f.map.get(k).map(|s| s.as_str());
    let err = |m: String| VolumeError::format(path, m);

    let dim_s = get("dimension").ok_or_else(|| err("missing 'dimension' field".into()))?;
    let dim: usize = dim_s
        .parse()
        .map_err(|_| err(format!("dimension '{dim_s}' is not a positive integer")))?;
    if !(2..=4).contains(&dim) {
        return Err(err(format!(
            "dimension {dim} is not supported: need 3 (or 2 for a single slice, or 4 with an \
             axis of size 1)"
        )));
    }
    let type_s = get("type").ok_or_else(|| err("missing 'type' field".into()))?;
    let ty = match parse_type(type_s) {
        Some(t) => t,
        None if type_s.eq_ignore_ascii_case("block") => {
            return Err(err(
                "type 'block' is not supported (scalar types only)".into()
            ))
        }
        None => return Err(err(format!("unknown type '{type_s}'"))),
    };
    let enc_s = get("encoding").ok_or_else(|| err("missing 'encoding' field".into()))?;
    let encoding = match enc_s.to_ascii_lowercase().as_str() {
        "raw" => Encoding::Raw,
        "gzip" | "gz" => Encoding::Compressed,
        "txt" | "text" | "ascii" => Encoding::Ascii,
        "hex" => Encoding::Hex,
        "bzip2" | "bz2" => {
            return Err(err(format!(
                "encoding '{enc_s}' is not supported (raw, gzip, ascii and hex are)"
            )))
        }
        _ => return Err(err(format!("unknown encoding '{enc_s}'"))),
    };
    let sizes_s = get("sizes").ok_or_else(|| err("missing 'sizes' field".into()))?;
    let sizes: Vec<u64> = sizes_s
        .split_whitespace()
        .map(|w| match w.parse::<u64>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(err(format!(
                "sizes '{sizes_s}': '{w}' is not a positive integer"
            ))),
        })
        .collect::<Result<_, _>>()?;
    if sizes.len() != dim {
        return Err(err(format!(
            "sizes '{sizes_s}' has {} values but dimension is {dim}",
            sizes.len()
        )));
    }
    let total = payload::checked_voxels(path, &sizes)?;
    if dim == 4 && !sizes.contains(&1) {
        return Err(err(format!(
            "4-D data (sizes {sizes_s}) is only accepted when one axis has size 1"
        )));
    }
    let endian = match get("endian") {
        Some(e) => match e.to_ascii_lowercase().as_str() {
            "little" => Endian::Little,
            "big" => Endian::Big,
            _ => return Err(err(format!("unknown endian '{e}' (little or big)"))),
        },
        None if ty.size() == 1 || encoding == Encoding::Ascii => Endian::Little,
        None => {
            return Err(err(format!(
                "missing 'endian' field (needed for {type_s} with {enc_s} encoding)"
            )))
        }
    };
    let line_skip: u64 = match get("lineskip") {
        None => 0,
        Some(s) => s
            .parse()
            .map_err(|_| err(format!("line skip '{s}' is not a non-negative integer")))?,
    };
    let byte_skip: i64 = match get("byteskip") {
        None => 0,
        Some(s) => match s.parse::<i64>() {
            Ok(b) if b >= -1 => b,
            _ => return Err(err(format!("byte skip '{s}' is not an integer >= -1"))),
        },
    };

    // Geometry.
    let mut space = Space::Unknown;
    let mut space_dim: Option<usize> = None;
    if let Some(s) = get("space") {
        let (sp, sd) = parse_space(s).ok_or_else(|| err(format!("unknown space '{s}'")))?;
        space = sp;
        space_dim = Some(sd);
    }
    if let Some(s) = get("spacedimension") {
        let sd: usize = match s.parse() {
            Ok(n) if (1..=8).contains(&n) => n,
            _ => return Err(err(format!("space dimension '{s}' is invalid"))),
        };
        if let Some(prev) = space_dim {
            if prev != sd {
                return Err(err(format!(
                    "space dimension {sd} disagrees with space '{}'",
                    get("space").unwrap_or("")
                )));
            }
        } else {
            space = Space::Other(format!("{sd}-D space"));
        }
        space_dim = Some(sd);
    }
    let kinds: Option<Vec<String>> = get("kinds").map(|k| {
        k.split_whitespace()
            .map(|w| w.trim_matches('"').to_string())
            .collect()
    });
    if let Some(k) = &kinds {
        if k.len() != dim {
            return Err(err(format!(
                "kinds has {} values but dimension is {dim}",
                k.len()
            )));
        }
    }
    let kind_of = |k: usize| kinds.as_ref().map(|v| v[k].as_str()).unwrap_or("");
    let mut warnings: Vec<String> = Vec::new();
    let mut geoms: Vec<Geom> = Vec::with_capacity(dim);
    if let Some(s) = get("spacedirections") {
        let sd = space_dim.ok_or_else(|| {
            err("'space directions' given without 'space' or 'space dimension'".into())
        })?;
        let vs = parse_vectors(s).map_err(|m| err(format!("space directions: {m}")))?;
        if vs.len() != dim {
            return Err(err(format!(
                "space directions has {} entries but dimension is {dim}",
                vs.len()
            )));
        }
        for (k, v) in vs.into_iter().enumerate() {
            geoms.push(match v {
                None => Geom::NonSpatial,
                Some(v) if v.len() == sd => Geom::Vector(first3(&v)),
                Some(v) => {
                    return Err(err(format!(
                        "space direction of axis {k} has {} components, space dimension is {sd}",
                        v.len()
                    )))
                }
            });
        }
    } else {
        let spacings: Option<Vec<f64>> = match get("spacings") {
            None => None,
            Some(s) => {
                let v: Vec<f64> = s
                    .split_whitespace()
                    .map(|w| parse_f64(w).ok_or_else(|| err(format!("bad spacing '{w}'"))))
                    .collect::<Result<_, _>>()?;
                if v.len() != dim {
                    return Err(err(format!(
                        "spacings has {} values but dimension is {dim}",
                        v.len()
                    )));
                }
                Some(v)
            }
        };
        for k in 0..dim {
            if !kind_is_spatial(kind_of(k)) {
                geoms.push(Geom::NonSpatial);
                continue;
            }
            let s = spacings.as_ref().map(|v| v[k]).unwrap_or(f64::NAN);
            // NRRD's own fallback: NaN (or no spacings field) means the spacing is unknown.
            if s.is_nan() && spacings.is_some() {
                warnings.push(format!(
                    "spacings: axis {k} is NaN (unknown spacing): 1 assumed"
                ));
            }
            geoms.push(Geom::Spacing(if s.is_nan() { 1.0 } else { s }));
        }
    }
    let mut origin = [0.0; 3];
    if let Some(s) = get("spaceorigin") {
        let sd = space_dim.ok_or_else(|| {
            err("'space origin' given without 'space' or 'space dimension'".into())
        })?;
        let vs = parse_vectors(s).map_err(|m| err(format!("space origin: {m}")))?;
        match vs.as_slice() {
            [Some(v)] if v.len() == sd && v.iter().all(|c| c.is_finite()) => origin = first3(v),
            [Some(v)] if v.len() == sd => {
                return Err(err(format!(
                    "space origin '{s}' is not finite (no fallback is defined for it)"
                )))
            }
            _ => {
                return Err(err(format!(
                    "space origin '{s}' is not one vector of {sd} components"
                )))
            }
        }
    }
    let specs: Vec<AxisSpec> = (0..dim)
        .map(|k| AxisSpec {
            size: sizes[k],
            geom: geoms[k].clone(),
            what: if kind_of(k).is_empty() {
                if matches!(geoms[k], Geom::NonSpatial) {
                    "space direction 'none'".to_string()
                } else {
                    "spatial".to_string()
                }
            } else {
                format!("kind '{}'", kind_of(k))
            },
        })
        .collect();
    let resolved = axes::resolve(path, &specs)?;

    // Data files.
    let data_files = match get("datafile") {
        None => DataFiles::Attached,
        Some(v) => {
            let words: Vec<&str> = v.split_whitespace().collect();
            if words.first() == Some(&"LIST") {
                if words.len() > 2 {
                    return Err(err(format!("malformed 'data file: {v}'")));
                }
                let sub = parse_subdim(path, words.get(1).copied(), dim)?;
                if f.list_files.is_empty() {
                    return Err(err(
                        "'data file: LIST' is not followed by any file names".into()
                    ));
                }
                DataFiles::Many(f.list_files.clone(), sub)
            } else if words.len() >= 4 && words.len() <= 5 && words[0].contains('%') {
                let num = |w: &str| {
                    w.parse::<i64>()
                        .map_err(|_| err(format!("data file pattern: '{w}' is not an integer")))
                };
                let (min, max, step) = (num(words[1])?, num(words[2])?, num(words[3])?);
                let sub = parse_subdim(path, words.get(4).copied(), dim)?;
                let names = payload::expand_pattern(words[0], min, max, step, total.min(1 << 20))
                    .map_err(|m| err(format!("data file: {m}")))?;
                DataFiles::Many(names, sub)
            } else if v.is_empty() {
                return Err(err("empty 'data file' field".into()));
            } else {
                DataFiles::Single(v.to_string())
            }
        }
    };
    let mut files = vec![path.to_path_buf()];
    let pieces: Vec<Piece> = match data_files {
        DataFiles::Attached => {
            let Some(offset) = header.data_offset else {
                return Err(err(
                    "no data: the header has no 'data file' field and no blank line before \
                     attached data (truncated file?)"
                        .into(),
                ));
            };
            vec![Piece {
                path: path.to_path_buf(),
                offset,
                line_skip,
                byte_skip,
                elements: total,
            }]
        }
        DataFiles::Single(name) => {
            let p = payload::relative_to(path, &name).map_err(err)?;
            files.push(p.clone());
            vec![Piece {
                path: p,
                offset: 0,
                line_skip,
                byte_skip,
                elements: total,
            }]
        }
        DataFiles::Many(names, sub) => {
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
                        line_skip,
                        byte_skip,
                        elements: per,
                    })
                })
                .collect::<Result<Vec<_>, VolumeError>>()?
        }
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
    let mut scan = scan::build(
        path,
        resolved,
        data,
        ty,
        type_s.to_string(),
        origin,
        space,
        files,
        "nrrd",
        f.order,
    )?;
    scan.warnings = warnings;
    Ok(scan)
}
