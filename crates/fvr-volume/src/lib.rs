//! DOCS_PLACEHOLDER

mod axes;
mod error;
pub mod metaimage;
pub mod nifti;
pub mod nrrd;
mod payload;
pub mod raw;
mod sample;
mod scan;

use std::path::Path;

pub use error::VolumeError;
pub use raw::{read_raw, write_raw};
pub use sample::{Endian, ScalarType};
pub use scan::{LpsMapping, Scan, Space, Toward, OBLIQUE_TOLERANCE};

/// Upper bound on the number of voxels any reader will accept (2^34 ≈ 1.7e10, i.e. 64 GiB of
/// f32). Anything larger is refused before allocation, whatever the header claims.
pub const MAX_VOXELS: u64 = 1 << 34;

/// A dense scalar volume in the coordinate contract of `formats/geometry.md`.
#[derive(Clone, Debug, PartialEq)]
pub struct Volume {
    dims: [usize; 3],
    spacing: [f64; 3],
    data: Vec<f32>,
}

impl Volume {
    /// Builds a volume from samples in x-fastest order.
    ///
    /// Fails when a dimension is zero, when `data.len()` is not the product of the dims, or when
    /// a spacing is not finite and positive.
    pub fn new(dims: [usize; 3], spacing: [f64; 3], data: Vec<f32>) -> Result<Self, VolumeError> {
        if dims.contains(&0) {
            return Err(VolumeError::Invalid(format!(
                "volume dimensions must be positive, got {}x{}x{}",
                dims[0], dims[1], dims[2]
            )));
        }
        let n = dims
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or_else(|| VolumeError::Invalid("volume dimensions overflow".into()))?;
        if n != data.len() {
            return Err(VolumeError::Invalid(format!(
                "volume of {}x{}x{} needs {} samples, got {}",
                dims[0],
                dims[1],
                dims[2],
                n,
                data.len()
            )));
        }
        if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(VolumeError::Invalid(format!(
                "voxel spacing must be finite and positive, got {:?}",
                spacing
            )));
        }
        Ok(Volume {
            dims,
            spacing,
            data,
        })
    }

    /// Builds a volume by evaluating `f(i, j, k)` at every voxel.
    pub fn from_fn(
        dims: [usize; 3],
        spacing: [f64; 3],
        mut f: impl FnMut(usize, usize, usize) -> f32,
    ) -> Result<Self, VolumeError> {
        let mut data = Vec::with_capacity(dims.iter().product());
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    data.push(f(i, j, k));
                }
            }
        }
        Volume::new(dims, spacing, data)
    }

    /// Number of voxels along x, y and z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Voxel spacing along x, y and z in world units.
    pub fn spacing(&self) -> [f64; 3] {
        self.spacing
    }

    /// The samples, x fastest.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// Mutable access to the samples, x fastest.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Consumes the volume and returns its samples.
    pub fn into_data(self) -> Vec<f32> {
        self.data
    }

    /// Linear index of voxel (i, j, k).
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Sample at voxel (i, j, k).
    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> f32 {
        self.data[self.index(i, j, k)]
    }

    /// World position of the centre of voxel (i, j, k): `(i − (Nx−1)/2)·sx` and likewise.
    pub fn voxel_centre(&self, i: usize, j: usize, k: usize) -> [f64; 3] {
        let idx = [i, j, k];
        std::array::from_fn(|d| {
            (idx[d] as f64 - (self.dims[d] as f64 - 1.0) / 2.0) * self.spacing[d]
        })
    }

    /// Volume of one voxel in world units cubed.
    pub fn voxel_volume(&self) -> f64 {
        self.spacing.iter().product()
    }

    /// ∫ρ over the volume, with ρ the sum of voxel samples times the voxel volume (f64 sum).
    pub fn integral(&self) -> f64 {
        self.data.iter().map(|&v| v as f64).sum::<f64>() * self.voxel_volume()
    }

    /// Smallest and largest sample (NaN samples are skipped).
    pub fn value_range(&self) -> (f32, f32) {
        self.data
            .iter()
            .filter(|v| !v.is_nan())
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            })
    }

    /// Physical extent (Nd·sd) along each axis.
    pub fn extent(&self) -> [f64; 3] {
        std::array::from_fn(|d| self.dims[d] as f64 * self.spacing[d])
    }
}

/// Reads a scan, choosing the reader from the file name (`.nrrd`, `.nhdr` → NRRD; `.nii`,
/// `.nii.gz`, `.hdr`, `.img` → NIfTI-1; `.mha`, `.mhd` → MetaImage) or, for other names, from
/// the file's first bytes (`NRRD` magic, NIfTI-1 magic, gzip → NIfTI, `NDims =` → MetaImage).
pub fn open(path: &Path) -> Result<Scan, VolumeError> {
    let n = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let ends = |exts: &[&str]| exts.iter().any(|e| n.ends_with(e));
    if ends(&[".nrrd", ".nhdr"]) {
        return nrrd::read(path);
    }
    if ends(&[".nii", ".nii.gz", ".hdr", ".hdr.gz", ".img", ".img.gz"]) {
        return nifti::read(path);
    }
    if ends(&[".mha", ".mhd"]) {
        return metaimage::read(path);
    }
    let (head, _) = payload::read_prefix(path, 4096)?;
    if head.starts_with(b"NRRD") {
        return nrrd::read(path);
    }
    if head.len() >= 348 && (&head[344..348] == b"n+1\0" || &head[344..348] == b"ni1\0") {
        return nifti::read(path);
    }
    if head.starts_with(&[0x1f, 0x8b]) {
        return nifti::read(path);
    }
    let text = String::from_utf8_lossy(&head);
    if text
        .lines()
        .any(|l| l.trim_start().to_ascii_lowercase().starts_with("ndims"))
    {
        return metaimage::read(path);
    }
    Err(VolumeError::format(
        path,
        "unrecognised file format (expected NRRD .nrrd/.nhdr, NIfTI-1 .nii/.nii.gz/.hdr, or \
         MetaImage .mha/.mhd)",
    ))
}

/// The scan's volume in the LPS patient frame; see [`Scan::to_lps`] and the crate docs.
pub fn to_lps(scan: &Scan) -> Result<Volume, VolumeError> {
    scan.to_lps()
}

/// [`open`] followed by [`Scan::into_lps`].
pub fn open_lps(path: &Path) -> Result<Volume, VolumeError> {
    open(path)?.into_lps()
}
