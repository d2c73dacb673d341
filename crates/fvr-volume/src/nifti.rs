//! NIfTI-1 reading (`.nii`, `.nii.gz`, `.hdr`/`.img` pairs) and a minimal writer.
//!
//! Both byte orders (detected from `sizeof_hdr` = 348), datatypes uint8, int8, int16, uint16,
//! int32, uint32, int64, uint64, float32 and float64, `scl_slope`/`scl_inter` (slope 0 or
//! non-finite means no scaling), `vox_offset`, and orientation from the sform (when
//! `sform_code > 0`), else the qform quaternion (when `qform_code > 0`), else `pixdim` alone.
//! NIfTI's world frame is RAS. Spatial units in `xyzt_units` of metres or micrometres are
//! converted to millimetres. NIfTI-2, ANALYZE 7.5 (no magic), complex, RGB, binary and
//! float128 data are refused.

use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};

use crate::axes::{self, AxisSpec, Geom};
use crate::payload::{self, Encoding, Piece};
use crate::sample::{Endian, ScalarType};
use crate::scan::{self, Load, Scan, Space};
use crate::{Volume, VolumeError};

const HDR: usize = 348;

struct Bytes<'a> {
    b: &'a [u8],
    e: Endian,
}

impl Bytes<'_> {
    fn arr<const N: usize>(&self, at: usize) -> [u8; N] {
        let mut a = [0u8; N];
        a.copy_from_slice(&self.b[at..at + N]);
        if self.e == Endian::Big {
            a.reverse();
        }
        a
    }
    fn i16(&self, at: usize) -> i16 {
        i16::from_le_bytes(self.arr(at))
    }
    fn f32(&self, at: usize) -> f64 {
        f32::from_le_bytes(self.arr(at)) as f64
    }
}

fn lower_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

fn with_suffix(path: &Path, cut: usize, suffix: &str) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let stem = &name[..name.len() - cut];
    path.with_file_name(format!("{stem}{suffix}"))
}

/// (header file, data file) for a path; the same file for single-file NIfTI.
fn pair_paths(path: &Path) -> (PathBuf, PathBuf) {
    let n = lower_name(path);
    let first_existing = |a: PathBuf, b: PathBuf| if a.exists() || !b.exists() { a } else { b };
    if n.ends_with(".hdr") {
        let img = first_existing(
            with_suffix(path, 4, ".img"),
            with_suffix(path, 4, ".img.gz"),
        );
        (path.to_path_buf(), img)
    } else if n.ends_with(".hdr.gz") {
        let img = first_existing(
            with_suffix(path, 7, ".img.gz"),
            with_suffix(path, 7, ".img"),
        );
        (path.to_path_buf(), img)
    } else if n.ends_with(".img") {
        let hdr = first_existing(
            with_suffix(path, 4, ".hdr"),
            with_suffix(path, 4, ".hdr.gz"),
        );
        (hdr, path.to_path_buf())
    } else if n.ends_with(".img.gz") {
        let hdr = first_existing(
            with_suffix(path, 7, ".hdr.gz"),
            with_suffix(path, 7, ".hdr"),
        );
        (hdr, path.to_path_buf())
    } else {
        (path.to_path_buf(), path.to_path_buf())
    }
}

fn is_gzip(path: &Path) -> Result<bool, VolumeError> {
    let mut f = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let mut m = [0u8; 2];
    let n = payload_fill(&mut f, &mut m).map_err(|e| VolumeError::io(path, e))?;
    Ok(n == 2 && m == [0x1f, 0x8b])
}

fn payload_fill(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

fn read_header(path: &Path, gz: bool) -> Result<Vec<u8>, VolumeError> {
    let f = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let mut buf = vec![0u8; HDR];
    let n = if gz {
        let mut d = flate2::read::MultiGzDecoder::new(BufReader::new(f));
        payload_fill(&mut d, &mut buf).map_err(|e| {
            VolumeError::format(path, format!("gzip data is corrupt or truncated: {e}"))
        })?
    } else {
        let mut f = f;
        payload_fill(&mut f, &mut buf).map_err(|e| VolumeError::io(path, e))?
    };
    if n < HDR {
        return Err(VolumeError::format(
            path,
            format!("file too short for a NIfTI-1 header ({n} of {HDR} bytes)"),
        ));
    }
    Ok(buf)
}

fn datatype(code: i16) -> Result<(ScalarType, &'static str), String> {
    Ok(match code {
        2 => (ScalarType::U8, "uint8"),
        4 => (ScalarType::I16, "int16"),
        8 => (ScalarType::I32, "int32"),
        16 => (ScalarType::F32, "float32"),
        64 => (ScalarType::F64, "float64"),
        256 => (ScalarType::I8, "int8"),
        512 => (ScalarType::U16, "uint16"),
        768 => (ScalarType::U32, "uint32"),
        1024 => (ScalarType::I64, "int64"),
        1280 => (ScalarType::U64, "uint64"),
        1 => return Err("datatype 1 (binary) is not supported".into()),
        32 | 1792 | 2048 => return Err(format!("datatype {code} (complex) is not supported")),
        128 | 2304 => return Err(format!("datatype {code} (RGB/RGBA) is not supported")),
        1536 => return Err("datatype 1536 (float128) is not supported".into()),
        _ => return Err(format!("unknown datatype {code}")),
    })
}

fn quaternion_matrix(b: f64, c: f64, d: f64) -> [[f64; 3]; 3] {
    let (mut b, mut c, mut d) = (b, c, d);
    let mut a2 = 1.0 - (b * b + c * c + d * d);
    if a2 < 1e-7 {
        // |(b,c,d)| ≈ 1: a 180° rotation; renormalise (b, c, d).
        let n = (b * b + c * c + d * d).sqrt();
        if n > 0.0 {
            b /= n;
            c /= n;
            d /= n;
        }
        a2 = 0.0;
    }
    let a = a2.sqrt();
    [
        [
            a * a + b * b - c * c - d * d,
            2.0 * (b * c - a * d),
            2.0 * (b * d + a * c),
        ],
        [
            2.0 * (b * c + a * d),
            a * a + c * c - b * b - d * d,
            2.0 * (c * d - a * b),
        ],
        [
            2.0 * (b * d - a * c),
            2.0 * (c * d + a * b),
            a * a + d * d - b * b - c * c,
        ],
    ]
}

/// Reads a NIfTI-1 volume: `.nii`, `.nii.gz`, or an `.hdr`/`.img` pair (given either name).
pub fn read(path: &Path) -> Result<Scan, VolumeError> {
    read_as(path)
}

/// [`read`] into either kind of [`crate::Samples`].
pub(crate) fn read_as<S: Load>(path: &Path) -> Result<Scan<S>, VolumeError> {
    let (hdr_path, img_path) = pair_paths(path);
    let hdr_path = hdr_path.as_path();
    let err = |m: String| VolumeError::format(hdr_path, m);
    let gz = is_gzip(hdr_path)?;
    let raw = read_header(hdr_path, gz)?;
    let le = i32::from_le_bytes([raw[0], raw[1], raw[2], raw[3]]);
    let be = i32::from_be_bytes([raw[0], raw[1], raw[2], raw[3]]);
    let endian = if le == HDR as i32 {
        Endian::Little
    } else if be == HDR as i32 {
        Endian::Big
    } else if le == 540 || be == 540 {
        return Err(err("NIfTI-2 files are not supported (NIfTI-1 only)".into()));
    } else {
        return Err(err(format!(
            "not a NIfTI-1 file (sizeof_hdr is {le}, expected 348)"
        )));
    };
    let h = Bytes { b: &raw, e: endian };
    let magic = &raw[344..348];
    let single = match magic {
        b"n+1\0" => true,
        b"ni1\0" => false,
        _ => {
            return Err(err(
                "no NIfTI-1 magic ('n+1' or 'ni1'): ANALYZE 7.5 files are not supported".into(),
            ))
        }
    };
    let data_path = if single {
        if hdr_path != img_path {
            return Err(err(
                "header has magic 'n+1' (single file) but was opened as an .hdr/.img pair".into(),
            ));
        }
        hdr_path.to_path_buf()
    } else {
        if hdr_path == img_path {
            return Err(err(
                "header has magic 'ni1': its data are in a separate .img file, open the .hdr"
                    .into(),
            ));
        }
        img_path.clone()
    };

    let dim: [i16; 8] = std::array::from_fn(|i| h.i16(40 + 2 * i));
    let ndim = dim[0];
    if !(1..=7).contains(&ndim) {
        return Err(err(format!("dim[0] = {ndim} is not between 1 and 7")));
    }
    if ndim < 2 {
        return Err(err("a 1-D image is not a volume".into()));
    }
    let ndim = ndim as usize;
    for (i, &d) in dim.iter().enumerate().take(ndim + 1).skip(1) {
        if d < 1 {
            return Err(err(format!("dim[{i}] = {d}: sizes must be positive")));
        }
    }
    let size = |i: usize| if i <= ndim { dim[i] as u64 } else { 1 };
    let sizes: Vec<u64> = (1..=ndim.max(3)).map(size).collect();
    let total = payload::checked_voxels(hdr_path, &sizes)?;
    let code = h.i16(70);
    let (ty, type_name) = datatype(code).map_err(err)?;
    let bitpix = h.i16(72);
    let pixdim: [f64; 8] = std::array::from_fn(|i| h.f32(76 + 4 * i));
    let vox_offset = h.f32(108);
    let slope = h.f32(112);
    let inter = h.f32(116);
    let xyzt_units = raw[123];
    let qform_code = h.i16(252);
    let sform_code = h.i16(254);
    let quat = [h.f32(256), h.f32(260), h.f32(264)];
    let qoffset = [h.f32(268), h.f32(272), h.f32(276)];
    let srow: [[f64; 4]; 3] =
        std::array::from_fn(|r| std::array::from_fn(|c| h.f32(280 + 16 * r + 4 * c)));

    if !vox_offset.is_finite() || vox_offset < 0.0 || vox_offset.fract() != 0.0 {
        return Err(err(format!("vox_offset {vox_offset} is not a byte offset")));
    }
    if single && vox_offset < HDR as f64 {
        return Err(err(format!(
            "vox_offset {vox_offset} is inside the 348-byte header"
        )));
    }
    let vox_offset = vox_offset as u64;
    // NIfTI-1: scl_slope = 0 means the data are unscaled. A NaN or infinite slope or
    // intercept has no meaning in the standard; nifti1_io, the reference library, treats
    // them as 0, which is applied here with a warning.
    let mut warnings = Vec::new();
    if !slope.is_finite() {
        warnings.push(format!(
            "scl_slope = {slope} is not finite: the data are read unscaled (as nifti1_io does)"
        ));
    }
    let inter = if inter.is_finite() {
        inter
    } else {
        if slope.is_finite() && slope != 0.0 {
            warnings.push(format!(
                "scl_inter = {inter} is not finite: 0 used (as nifti1_io does)"
            ));
        }
        0.0
    };
    let scale = if slope.is_finite() && slope != 0.0 && !(slope == 1.0 && inter == 0.0) {
        Some((slope, inter))
    } else {
        None
    };

    // Geometry (RAS).
    let unit = match xyzt_units & 7 {
        1 => 1000.0, // metres
        3 => 0.001,  // micrometres
        _ => 1.0,    // millimetres or unspecified
    };
    let spacing_of = |i: usize| -> Result<f64, VolumeError> {
        let p = pixdim[i].abs();
        if p.is_finite() && p > 0.0 {
            Ok(p)
        } else if size(i) == 1 {
            Ok(1.0)
        } else {
            Err(err(format!(
                "pixdim[{i}] = {} is not a valid spacing",
                pixdim[i]
            )))
        }
    };
    let sform_ok = sform_code > 0
        && srow.iter().flatten().all(|v| v.is_finite())
        && (0..3).all(|c| (0..3).any(|r| srow[r][c] != 0.0));
    let qform_ok = qform_code > 0 && quat.iter().chain(&qoffset).all(|v| v.is_finite());
    if sform_code > 0 && !sform_ok {
        warnings.push(format!(
            "sform_code {sform_code} but srow_x/y/z are not a finite matrix of full rank: \
             the sform is ignored"
        ));
    }
    if qform_code > 0 && !qform_ok && !sform_ok {
        warnings.push(format!(
            "qform_code {qform_code} but the quaternion or offset is not finite: the \
             geometry falls back to pixdim (NIfTI-1 method 1)"
        ));
    }
    let (columns, origin, space, method) = if sform_ok {
        let cols: [[f64; 3]; 3] = std::array::from_fn(|c| std::array::from_fn(|r| srow[r][c]));
        (
            cols,
            [srow[0][3], srow[1][3], srow[2][3]],
            Space::RAS,
            "sform",
        )
    } else if qform_ok {
        let r = quaternion_matrix(quat[0], quat[1], quat[2]);
        let qfac = if pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        let s = [spacing_of(1)?, spacing_of(2)?, spacing_of(3)? * qfac];
        let cols: [[f64; 3]; 3] = std::array::from_fn(|c| std::array::from_fn(|k| r[k][c] * s[c]));
        (cols, qoffset, Space::RAS, "qform")
    } else {
        let s = [spacing_of(1)?, spacing_of(2)?, spacing_of(3)?];
        let cols: [[f64; 3]; 3] = std::array::from_fn(|c| {
            let mut v = [0.0; 3];
            v[c] = s[c];
            v
        });
        (cols, [0.0; 3], Space::Unknown, "pixdim")
    };
    let columns = columns.map(|c| c.map(|v| v * unit));
    let origin = origin.map(|v| v * unit);
    let mut specs: Vec<AxisSpec> = (0..3)
        .map(|a| AxisSpec {
            size: size(a + 1),
            geom: Geom::Vector(columns[a]),
            what: format!("dim[{}]", a + 1),
        })
        .collect();
    for i in 4..=ndim {
        specs.push(AxisSpec {
            size: size(i),
            geom: Geom::NonSpatial,
            what: format!("dim[{i}], {}", if i == 4 { "time" } else { "non-spatial" }),
        });
    }
    let resolved = axes::resolve(hdr_path, &specs)?;

    let data_gz = if single {
        gz
    } else {
        is_gzip(&data_path).map_err(|e| match e {
            VolumeError::Io { source, .. } => VolumeError::format(
                &data_path,
                format!(
                    "cannot open data file named in {}: {source}",
                    hdr_path.display()
                ),
            ),
            e => e,
        })?
    };
    let piece = if data_gz {
        Piece {
            path: data_path.clone(),
            offset: 0,
            line_skip: 0,
            byte_skip: i64::try_from(vox_offset).unwrap_or(i64::MAX),
            elements: total,
        }
    } else {
        Piece {
            path: data_path.clone(),
            offset: vox_offset,
            line_skip: 0,
            byte_skip: 0,
            elements: total,
        }
    };
    let encoding = if data_gz {
        Encoding::Compressed
    } else {
        Encoding::Raw
    };
    let data = S::load(
        hdr_path,
        &payload::Layout {
            pieces: &[piece],
            encoding,
            ty,
            endian,
            scale,
        },
    )?;
    let mut files = vec![hdr_path.to_path_buf()];
    if !single {
        files.push(data_path);
    }
    let descrip = String::from_utf8_lossy(&raw[148..228])
        .trim_end_matches('\0')
        .trim()
        .to_string();
    let fields = vec![
        ("endian".into(), endian.to_string()),
        ("datatype".into(), format!("{code} ({type_name})")),
        ("bitpix".into(), bitpix.to_string()),
        ("dim".into(), format!("{:?}", &dim[..=ndim])),
        ("pixdim".into(), format!("{:?}", &pixdim[..=ndim])),
        ("vox_offset".into(), vox_offset.to_string()),
        ("scl_slope".into(), slope.to_string()),
        ("scl_inter".into(), inter.to_string()),
        ("xyzt_units".into(), xyzt_units.to_string()),
        ("qform_code".into(), qform_code.to_string()),
        ("sform_code".into(), sform_code.to_string()),
        ("orientation from".into(), method.to_string()),
        ("descrip".into(), descrip),
    ];
    let mut scan = scan::build(
        hdr_path,
        resolved,
        data,
        ty,
        type_name.to_string(),
        origin,
        space,
        files,
        "nifti",
        fields,
    )?;
    scan.warnings = warnings;
    Ok(scan)
}

/// Builds the 352-byte NIfTI-1 header (348 + 4 empty extension bytes) for a little-endian
/// float32 volume with `pixdim` spacing and no qform/sform.
fn header_bytes(vol: &Volume) -> Result<Vec<u8>, VolumeError> {
    let d = vol.dims();
    if d.iter().any(|&n| n > i16::MAX as usize) {
        return Err(VolumeError::Invalid(format!(
            "NIfTI-1 sizes are limited to {}, got {}x{}x{}",
            i16::MAX,
            d[0],
            d[1],
            d[2]
        )));
    }
    let s = vol.spacing();
    let mut h = vec![0u8; 352];
    let put = |h: &mut Vec<u8>, at: usize, b: &[u8]| h[at..at + b.len()].copy_from_slice(b);
    put(&mut h, 0, &(HDR as i32).to_le_bytes());
    h[38] = b'r';
    let dim: [i16; 8] = [3, d[0] as i16, d[1] as i16, d[2] as i16, 1, 1, 1, 1];
    for (i, v) in dim.iter().enumerate() {
        put(&mut h, 40 + 2 * i, &v.to_le_bytes());
    }
    put(&mut h, 70, &16i16.to_le_bytes()); // float32
    put(&mut h, 72, &32i16.to_le_bytes());
    let pixdim: [f32; 8] = [
        1.0,
        s[0] as f32,
        s[1] as f32,
        s[2] as f32,
        1.0,
        1.0,
        1.0,
        1.0,
    ];
    for (i, v) in pixdim.iter().enumerate() {
        put(&mut h, 76 + 4 * i, &v.to_le_bytes());
    }
    put(&mut h, 108, &352f32.to_le_bytes());
    put(&mut h, 112, &1f32.to_le_bytes());
    h[123] = 2; // millimetres
    let descrip = b"fvr-volume";
    put(&mut h, 148, descrip);
    put(&mut h, 344, b"n+1\0");
    Ok(h)
}

/// Writes `vol` as single-file NIfTI-1 (`.nii`, or gzip-compressed when the name ends in
/// `.gz`): little-endian float32, `pixdim` spacing in millimetres, `qform_code = sform_code = 0`
/// (so it reads back with an unknown frame and the same index order). Atomic like
/// [`crate::nrrd::write`]. The spacing is stored as `f32`.
pub fn write(path: &Path, vol: &Volume) -> Result<(), VolumeError> {
    let header = header_bytes(vol)?;
    let gz = lower_name(path).ends_with(".gz");
    payload::write_file(path, |w: &mut dyn Write| {
        if gz {
            let mut e = flate2::write::GzEncoder::new(w, flate2::Compression::fast());
            e.write_all(&header)?;
            fvr_core::le::write_f32s(&mut e, vol.data())?;
            e.finish()?;
            Ok(())
        } else {
            w.write_all(&header)?;
            fvr_core::le::write_f32s(w, vol.data())
        }
    })
}
