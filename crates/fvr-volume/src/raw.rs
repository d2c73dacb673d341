//! Headerless raw volumes: the caller supplies what a header would.

use std::io::Write;
use std::path::Path;

use crate::axes::Resolved;
use crate::payload::{self, Encoding, Piece};
use crate::sample::{Endian, ScalarType};
use crate::scan::{self, Scan, Space};
use crate::{Volume, VolumeError};

/// Reads `dims[0]·dims[1]·dims[2]` samples of `scalar_type` (x fastest) from `path` after
/// skipping `header_skip` bytes; `header_skip = -1` takes the samples from the end of the file
/// (whatever precedes them is ignored). Extra bytes after the samples are ignored. The scan has
/// an identity orientation scaled by `spacing`, origin zero and an unknown frame (so
/// [`Scan::to_lps`] keeps the index order).
///
/// Bad arguments are [`VolumeError::Invalid`]; a file too short for the samples is
/// [`VolumeError::Format`].
pub fn read_raw(
    path: &Path,
    dims: [usize; 3],
    scalar_type: ScalarType,
    endian: Endian,
    spacing: [f64; 3],
    header_skip: i64,
) -> Result<Scan, VolumeError> {
    if header_skip < -1 {
        return Err(VolumeError::Invalid(format!(
            "header skip {header_skip} must be >= -1"
        )));
    }
    if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
        return Err(VolumeError::Invalid(format!(
            "voxel spacing must be finite and positive, got {spacing:?}"
        )));
    }
    if dims.contains(&0) {
        return Err(VolumeError::Invalid(format!(
            "volume dimensions must be positive, got {}x{}x{}",
            dims[0], dims[1], dims[2]
        )));
    }
    let sizes = dims.map(|d| d as u64);
    let total = payload::checked_voxels(path, &sizes)?;
    let piece = Piece {
        path: path.to_path_buf(),
        offset: 0,
        line_skip: 0,
        byte_skip: header_skip,
        elements: total,
    };
    let data = payload::read_pieces(
        path,
        &payload::Layout {
            pieces: &[piece],
            encoding: Encoding::Raw,
            ty: scalar_type,
            endian,
            scale: None,
        },
    )?;
    let resolved = Resolved {
        dims: sizes,
        columns: std::array::from_fn(|a| {
            let mut v = [0.0; 3];
            v[a] = spacing[a];
            v
        }),
    };
    scan::build(
        path,
        resolved,
        data,
        scalar_type,
        scalar_type.name().to_string(),
        [0.0; 3],
        Space::Unknown,
        vec![path.to_path_buf()],
        "raw",
        Vec::new(),
    )
}

/// Writes the samples of `vol` as raw little-endian `f32`, x fastest, no header; atomic.
pub fn write_raw(path: &Path, vol: &Volume) -> Result<(), VolumeError> {
    payload::write_file(path, |w: &mut dyn Write| {
        fvr_core::le::write_f32s(w, vol.data())
    })
}
