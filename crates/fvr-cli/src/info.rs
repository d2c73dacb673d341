//! `fvr info`: the header of any supported file — volumes (NRRD, NIfTI-1, MetaImage, DICOM
//! files and folders), `.fvol` volume stores, `.fvrs` spectrum stores, EXR images — as text or
//! JSON.

use crate::common::INPUT_FORMATS;
use anyhow::{bail, Result};
use fvr_volume::{fvol, Samples};
use serde_json::{json, Value};
use std::io::Read;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
#[command(after_help = format!("Inputs: {INPUT_FORMATS}, or an fvr spectrum store (.fvrs)."))]
pub struct InfoArgs {
    /// The file (or DICOM folder) to describe.
    pub file: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// DICOM: the SeriesInstanceUID to describe when the folder holds several series.
    #[arg(long)]
    pub series: Option<String>,
    /// Read data files that a header names outside its own folder; refused otherwise.
    #[arg(long)]
    pub allow_external_data: bool,
}

/// What kind of file `fvr info` was given.
enum Kind {
    Volume,
    Store,
    Exr,
    /// A spectrum store of `fvr-store` (`.fvrs`, magic `FVRSPEC\0`).
    Spectrum,
}

fn kind(path: &Path) -> Kind {
    if path.is_dir() {
        return Kind::Volume;
    }
    let mut head = [0u8; 8];
    let n = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .unwrap_or(0);
    let head = &head[..n];
    let name = path
        .file_name()
        .map(|s| s.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if head.starts_with(&fvol::MAGIC) {
        Kind::Store
    } else if head.starts_with(&[0x76, 0x2f, 0x31, 0x01]) || name.ends_with(".exr") {
        Kind::Exr
    } else if head.starts_with(b"FVRSPEC\0") || name.ends_with(".fvrs") {
        Kind::Spectrum
    } else {
        Kind::Volume
    }
}

pub fn run(a: InfoArgs) -> Result<()> {
    if !a.file.exists() {
        bail!("{}: no such file or directory", a.file.display());
    }
    let fields: Fields = match kind(&a.file) {
        Kind::Volume => volume_info(&a.file, a.series.as_deref(), a.allow_external_data)?,
        Kind::Store => store_info(&a.file)?,
        Kind::Exr => exr_info(&a.file)?,
        Kind::Spectrum => spectrum_info(&a.file)?,
    };
    if a.json {
        let obj: serde_json::Map<String, Value> = fields.into_iter().collect();
        println!("{}", serde_json::to_string_pretty(&Value::Object(obj))?);
    } else {
        for (k, v) in &fields {
            print_entry(k, v, 0);
        }
    }
    Ok(())
}

/// Header entries in display order (JSON objects inside are printed sorted by key).
type Fields = Vec<(String, Value)>;

macro_rules! fields {
    ($($k:expr => $v:expr),* $(,)?) => {
        vec![$(($k.to_string(), json!($v))),*]
    };
}

fn print_entry(k: &str, x: &Value, indent: usize) {
    let pad = " ".repeat(indent);
    match x {
        Value::Object(m) => {
            println!("{pad}{k}:");
            for (k2, x2) in m {
                print_entry(k2, x2, indent + 2);
            }
        }
        Value::Array(items) if items.iter().any(|i| i.is_object() || i.is_string()) => {
            println!("{pad}{k}:");
            for i in items {
                match i {
                    Value::String(s) => println!("{pad}  - {s}"),
                    other => println!("{pad}  - {other}"),
                }
            }
        }
        Value::Array(items) if items.is_empty() => println!("{pad}{k}: none"),
        Value::String(s) => println!("{pad}{k}: {s}"),
        Value::Null => println!("{pad}{k}: -"),
        other => println!("{pad}{k}: {other}"),
    }
}

fn volume_info(path: &Path, series: Option<&str>, allow_external_data: bool) -> Result<Fields> {
    // Streams the samples (memory bounded at any size); NaN and ±Inf samples are described,
    // not refused: `non_finite` below.
    let opts = fvr_volume::OpenOptions {
        series: series.map(str::to_string),
        allow_external_data,
        ..Default::default()
    };
    let scan = fvr_volume::describe(path, &opts)?;
    let (lo, hi) = scan.volume.value_range();
    let files: Vec<String> = scan.files.iter().map(|p| p.display().to_string()).collect();
    let lps = if scan.is_oblique() {
        let h = scan
            .volume
            .spacing()
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min);
        json!({
            "oblique": true,
            "obliquity_degrees": scan.obliquity_degrees(),
            "placement": format!("resampled (trilinear) onto an LPS grid of {h} mm"),
        })
    } else {
        match scan.lps_mapping() {
            Ok(m) => json!({
                "oblique": false,
                "source_axis": m.source_axis,
                "flipped": m.flipped,
                "spacing": m.spacing,
                "placement": "samples moved (axis-aligned)",
            }),
            Err(e) => json!({ "error": e.to_string() }),
        }
    };
    let fields: serde_json::Map<String, Value> = scan
        .fields
        .iter()
        .map(|(k, v)| (k.clone(), Value::String(v.clone())))
        .collect();
    Ok(fields! {
        "file" => path.display().to_string(),
        "kind" => "volume",
        "reader" => scan.reader,
        "files" => files.len(),
        "first_file" => files.first(),
        "dims" => scan.volume.dims(),
        "spacing" => scan.volume.spacing(),
        "type" => scan.scalar_type.name(),
        "type_name" => scan.type_name,
        "frame" => scan.space.to_string(),
        "index_to_world" => scan.index_to_world,
        "origin" => scan.origin,
        "centre_lps" => scan.centre_lps(),
        "value_range" => [lo, hi],
        "non_finite" => scan.non_finite.map(|c| json!({
            "count": c.count(),
            "nan": c.nan,
            "inf": c.inf,
            "first_voxel": c.first_voxel(scan.volume.dims()),
            "first_value": c.first_value.to_string(),
        })),
        "lps" => lps,
        "fields" => fields,
        "warnings" => scan.warnings,
    })
}

fn store_info(path: &Path) -> Result<Fields> {
    let h = fvol::read_header(path)?;
    let meta: Vec<Value> = h
        .metadata
        .iter()
        .map(|(k, v)| Value::String(format!("{k}: {v}")))
        .collect();
    Ok(fields! {
        "file" => path.display().to_string(),
        "kind" => "volume store (.fvol)",
        "version" => h.version,
        "header_size" => h.header_size,
        "dims" => h.dims,
        "spacing" => h.spacing,
        "frame" => if h.frame_declared { "LPS" } else { "LPS (source had no frame: taken as LPS)" },
        "original_type" => h.original_type.map(|t| t.name()).unwrap_or("unknown"),
        "original_range" => h.original_range,
        "sample_range" => h.sample_range,
        "centre_lps" => h.centre_lps,
        "content_hash" => h.hash_hex(),
        "metadata" => meta,
    })
}

/// A spectrum store's manifest (read without mapping the bricks; the header and footer
/// checksums are verified, the bricks' when they are read).
fn spectrum_info(path: &Path) -> Result<Fields> {
    let m = fvr_store::read_manifest(path)?;
    let file_bytes = std::fs::metadata(path)?.len();
    // Complex samples of every band: two reals of the stored precision each.
    let raw_bytes = m.row_len
        * m.bands.len() as u64
        * m.padded[1]
        * m.padded[2]
        * 2
        * m.precision.bytes() as u64;
    let kernel = if m.kernel.beta != 0.0 {
        format!(
            "{}:{} (β = {})",
            m.kernel.family, m.kernel.width, m.kernel.beta
        )
    } else {
        format!("{}:{}", m.kernel.family, m.kernel.width)
    };
    Ok(fields! {
        "file" => path.display().to_string(),
        "kind" => "spectrum store (.fvrs)",
        "format_version" => m.format_version,
        "fvr_version" => m.fvr_version,
        "source" => if m.source.is_empty() { "(not recorded)".to_string() } else { m.source.clone() },
        "created" => if m.created_unix == 0 {
            "(not recorded)".to_string()
        } else {
            fvr_core::utc_iso8601(m.created_unix)
        },
        "dims" => m.dims,
        "spacing" => m.spacing,
        "pad" => m.pad,
        "padded" => m.padded,
        "kernel" => kernel,
        "deapodization" => m.deapodization,
        "value_exponent" => m.value_exponent,
        "bands" => m.bands.len(),
        "band_groups" => m.group_ranges().iter().map(|r| r.len()).collect::<Vec<_>>(),
        "bands_summary" => crate::cache::bands_summary(&m),
        "gradient" => m.gradient,
        "precision" => m.precision.to_string(),
        "codec" => format!("{}{}", m.codec, if m.shuffle { " + byte shuffle" } else { "" }),
        "brick_rows" => m.brick,
        "row_len" => m.row_len,
        "halo" => m.halo,
        "transform" => m.transform,
        "content_hash" => fvr_store::hex(&m.content_hash),
        "file_bytes" => file_bytes,
        "samples_bytes" => raw_bytes,
    })
}

fn exr_info(path: &Path) -> Result<Fields> {
    let (image, attrs) = fvr_exr::read_exr(path)?;
    let list: Vec<Value> = attrs
        .iter()
        .map(|(k, v)| Value::String(format!("{k} ({}): {v}", v.type_name())))
        .collect();
    let (lo, hi) = image
        .data
        .iter()
        .filter(|v| !v.is_nan())
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    Ok(fields! {
        "file" => path.display().to_string(),
        "kind" => "EXR image",
        "width" => image.width,
        "height" => image.height,
        "channel" => fvr_exr::CHANNEL_NAME,
        "value_range" => [lo, hi],

        "attributes" => list,
    })
}
