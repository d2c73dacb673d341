//! Volume ingest: the in-memory [`Volume`] every later stage consumes, the readers and writers
//! of the file formats scans arrive in, and their orientation into one patient frame.
//!
//! A [`Volume`] is a dense grid of `f32` samples, x fastest, then y, then z, with the voxel
//! spacing in world units (millimetres for medical data). Where the volume sits in the world is
//! fixed by `formats/geometry.md`: voxel centres are centred on the origin, so a volume carries
//! no origin of its own.
//!
//! # Reading
//!
//! Every reader returns a [`Scan`]: the [`Volume`] in the file's own index order (spacing of
//! each axis = length of its world step), plus the header's facts — the stored scalar type
//! ([`Scan::scalar_type`], [`Scan::type_name`]), the index-to-world matrix
//! ([`Scan::index_to_world`], columns = world step of each index axis, in the file's frame),
//! the origin (world position of voxel (0,0,0)), the declared frame ([`Space`]), the files read,
//! the reader's name and the reader's warnings ([`Scan::warnings`]). [`open`] picks the reader
//! from the path: a folder is a DICOM series, else the extension (`.nrrd`, `.nhdr`, `.nii`,
//! `.nii.gz`, `.hdr`/`.img`, `.mha`, `.mhd`, `.fvol`, `.dcm`) or the file's magic; [`open_lps`]
//! also puts the volume in LPS ([`Scan::into_lps_resampled`]: oblique scans are resampled).
//! [`open_with`] takes [`OpenOptions`]: the DICOM series to choose and a [`Progress`]
//! receiver (the CLI's progress bars).
//!
//! All scalar types (u8, i8, i16, u16, i32, u32, i64, u64, f32, f64) are converted to `f32` on
//! load (i32/u32/i64/u64 values beyond 2^24 round to the nearest `f32`).
//!
//! ## Safety rules common to all readers
//!
//! Bad input gives [`VolumeError::Format`] naming the file and the problem — never a panic and
//! never an allocation sized by an unchecked header claim:
//!
//! - the voxel count is computed with checked arithmetic and refused above [`MAX_VOXELS`];
//! - raw data: each data file's size is checked against the bytes the header implies before the
//!   sample buffer is allocated (a file too short is an error; extra trailing bytes are
//!   ignored);
//! - compressed data (gzip, zlib): refused at once if the stored bytes could not expand to the
//!   claimed size (DEFLATE expands at most ~1032:1); otherwise decompressed incrementally,
//!   reading exactly the expected byte count, with the buffer grown only as data arrives; a
//!   stream that ends early, is corrupt, or is cut before its checksum is an error;
//! - text headers are limited to 1 MiB ([`nrrd`]: without the blank line that ends it;
//!   [`metaimage`]: without `ElementDataFile`);
//! - a missing data file named by a header is a `Format` error naming both files; a missing
//!   top-level file is [`VolumeError::Io`].
//!
//! ## NRRD ([`nrrd::read`])
//!
//! Magics `NRRD0001`…`NRRD0005`; attached headers (data after the first blank line) and
//! detached headers with `data file: NAME` (relative to the header's folder, or absolute),
//! `data file: LIST [subdim]` (file names on the following lines) and
//! `data file: FORMAT MIN MAX STEP [subdim]` (printf `%d`/`%i`/`%u` with flags, width,
//! precision; negative steps allowed). Without a subdim the files share the samples evenly, in
//! whole slices. Encodings `raw`, `gzip`/`gz`, `ascii`/`text`/`txt`, `hex` (bzip2 is refused).
//! Every type name of the format (`uchar`, `unsigned char`, `uint8`, `uint8_t`, `signed char`,
//! `int8`, `short`, `short int`, `signed short`, `int16`, `ushort`, `uint16`, `int`,
//! `signed int`, `int32`, `uint`, `uint32`, `longlong`, `long long`, `int64`, `ulonglong`,
//! `uint64`, `float`, `double`, …); `endian: little|big` (required for multi-byte types except
//! text). `line skip` (lines of the stored file, before decompression) and `byte skip` (after the
//! line skip; of the decompressed stream for gzip; `-1` = the data are the file's last bytes,
//! raw only), applied to every data file. Geometry: `space` (`RAS`/`LAS`/`LPS` and their long
//! and `-time` forms, `scanner-xyz`, `3D-right-handed`, `3D-left-handed`), `space dimension`,
//! `space directions` (with `none` for non-spatial axes), `space origin`, `kinds`, `spacings`
//! (used when there are no space directions; `nan` = 1, negative = reversed axis). Comments,
//! `key:=value` lines and other fields (`content`, `units`, `centers`, `thicknesses`, `min`, …)
//! are ignored; a field given twice is an error. `dimension` 3; 2 is read as one slice
//! (nz = 1; the added axis has the direction of the cross product of the in-plane axes and the
//! smaller in-plane spacing); 4 only when one axis has size 1 (a non-spatial axis — direction
//! `none` or a non-spatial kind such as `list`, `vector`, `time`, `RGB-color` — of size 1, or a
//! size-1 axis when there are four spatial ones). A non-spatial axis of size > 1 (multi-component
//! data) is refused. [`nrrd::write`] writes `NRRD0004`, `type: float`, `dimension: 3`, `sizes`,
//! `spacings`, `kinds: domain domain domain`, `endian: little`, `encoding: raw`, attached data,
//! atomically (`<path>.tmp-<pid>` then rename; the temporary file is removed on error).
//! `formats/nrrd-subset.md` lists the same in the project's format notes.
//!
//! ## NIfTI-1 ([`nifti::read`])
//!
//! `.nii`, `.nii.gz` (magic `n+1`) and `.hdr`/`.img` pairs (magic `ni1`, either name opens the
//! pair, `.img.gz` allowed); byte order detected from `sizeof_hdr` = 348; datatypes uint8,
//! int8, int16, uint16, int32, uint32, int64, uint64, float32, float64; `scl_slope`/`scl_inter`
//! applied (slope 0 or non-finite: none); `vox_offset`; `dim[0]` 2 to 7 with every axis past the
//! third of size 1. Geometry in RAS: the sform when `sform_code > 0`, else the qform (quaternion,
//! `pixdim`, `qfac = pixdim[0]`) when `qform_code > 0`, else `pixdim` alone with an unknown
//! frame. Metres and micrometres (`xyzt_units`) are converted to millimetres. Refused: NIfTI-2,
//! ANALYZE 7.5 without magic, binary/complex/RGB/float128 datatypes. [`nifti::write`] writes a
//! single-file little-endian float32 NIfTI-1 (`.nii`, gzip for `.gz`) with `pixdim` only.
//!
//! ## MetaImage ([`metaimage::read`])
//!
//! `.mha` with `ElementDataFile = LOCAL` and `.mhd` with a detached file, `LIST [subdim]` or a
//! `FORMAT MIN MAX STEP [subdim]` pattern; `NDims` 2 to 4 (the 4th axis of size 1), `DimSize`,
//! `ElementSpacing` (else `ElementSize`), `ElementType` `MET_UCHAR`, `MET_CHAR`, `MET_SHORT`,
//! `MET_USHORT`, `MET_INT`, `MET_UINT`, `MET_LONG`/`MET_ULONG` (32-bit), `MET_LONG_LONG`,
//! `MET_ULONG_LONG`, `MET_FLOAT`, `MET_DOUBLE`; `ElementByteOrderMSB`/`BinaryDataByteOrderMSB`;
//! `BinaryData = False` (text); `CompressedData = True` (zlib or gzip stream); `HeaderSize`
//! (bytes skipped in each detached data file, `-1` = data at the end, raw only);
//! `TransformMatrix`/`Orientation`/`Rotation` (the first `NDims` values are the direction of
//! index axis 0, as ITK reads them) and `Offset`/`Position`/`Origin`, in LPS.
//! `AnatomicalOrientation` is kept in [`Scan::fields`] but not used. Multi-channel data is
//! refused. [`metaimage::write`] writes `MET_FLOAT` `.mha` or `.mhd` + `.raw`.
//!
//! ## DICOM series ([`dicom::read_dir`], [`dicom::read_files`])
//!
//! A folder (every regular, non-hidden file in it, not recursive; files that are not DICOM
//! Part 10 — no `DICM` after the 128-byte preamble — are skipped with a warning) or a list of
//! files, one 2-D grayscale image per file. Attributes are read with `dicom-object` up to the
//! pixel data; before that, every element length of the file is checked against the bytes
//! left in it by a small walker of our own (so no element can make the parser allocate more
//! than the file holds), which also locates the pixel data, read directly from the file.
//!
//! - Transfer syntaxes: Implicit VR Little Endian, Explicit VR Little Endian, Explicit VR Big
//!   Endian (16/32-bit samples). Compressed (encapsulated) pixel data — JPEG, JPEG-LS,
//!   JPEG 2000, RLE, HTJ2K — and deflated data sets are refused with the syntax's name.
//! - Samples: `SamplesPerPixel` 1, `MONOCHROME1`/`MONOCHROME2`, `BitsAllocated` 8, 16 or 32,
//!   `BitsStored`/`HighBit` masks, `PixelRepresentation` (sign extension), one frame per file;
//!   `RescaleSlope`/`RescaleIntercept` applied per slice ([`Scan::scalar_type`] stays the
//!   stored type, as for NIfTI's `scl_slope`).
//! - Series: grouped by `SeriesInstanceUID`. Several series among the files are refused with a
//!   message listing each (UID, file count, size, modality, number, description) and how to
//!   choose (`--series UID`, [`OpenOptions::series`]); [`dicom::list_series`] lists them.
//!   A folder without any DICOM image is an error naming the folder.
//! - Geometry: slice normal n = row direction × column direction (`ImageOrientationPatient`,
//!   which must be the same in every slice); slices sorted by `ImagePositionPatient · n`;
//!   in-plane spacing from `PixelSpacing` (row spacing = y step, column spacing = x step);
//!   two slices at the same position are refused (multi-echo or temporal series). The slice
//!   step: with no gap, the mean step `(P_last − P_first)/(N − 1)` (which places both ends
//!   exactly; the median of steps is biased when the scanner rounds positions); with gaps, the
//!   median step along n. Index-to-world = `[row·Δc, col·Δr, step]`, origin = the first
//!   slice's position, frame LPS (DICOM's patient frame). A step vector that is not along n
//!   (gantry tilt) is kept, so the scan counts as oblique and is resampled.
//! - Warnings, in [`Scan::warnings`] (the CLI prints them): a **gap** when a step exceeds
//!   [`dicom::GAP_FACTOR`] = 1.5 median steps (the slices are then stacked at the median
//!   spacing and the message says how far the slices after the gap are displaced); **uneven
//!   spacing** when a slice is more than [`dicom::UNEVEN_TOLERANCE`] = 2 % of the spacing from
//!   its uniformly stacked place; `SliceThickness` smaller than the spacing (unimaged **gaps
//!   between slices**) or larger (overlap); drifting positions; skipped files; a single slice
//!   (spacing from `SliceThickness`); `MONOCHROME1`.
//!
//! ## Volume stores ([`fvol`])
//!
//! `.fvol` files hold an ingested volume (in LPS) as page-aligned little-endian `f32` with its
//! provenance, a BLAKE3 content hash and CRC-32 checksums; `formats/volume.md` specifies the
//! bytes. [`open`] reads them as a [`Scan`] (reader `"fvol"`); [`fvol::open_mapped`]
//! memory-maps the samples.
//!
//! ## Raw ([`read_raw`])
//!
//! The caller gives dims, [`ScalarType`], [`Endian`], spacing and a header skip (`-1`: the data
//! are the file's last bytes); the scan has an identity orientation and an unknown frame.
//! [`write_raw`] writes little-endian `f32`.
//!
//! # The LPS rule
//!
//! The project's patient frame is LPS, DICOM's: +x toward the patient's **L**eft, +y toward
//! **P**osterior, +z toward **S**uperior. [`Scan::to_lps`] (also [`to_lps`],
//! [`Scan::into_lps`], [`open_lps`]) returns the volume with its index axes permuted and
//! reversed so that **index x increases toward Left, y toward Posterior, z toward Superior**,
//! and the spacing of each output axis is that of the file axis that became it. Exactly:
//!
//! 1. `T`, the signed permutation from the file's frame to LPS ([`Space::to_lps_matrix`]): for a
//!    patient frame, world axis d pointing toward L/R becomes ±x, P/A ±y, S/I ±z (RAS, NIfTI's
//!    frame: x and y negated; LPS, MetaImage's and DICOM's: identity). Frames without
//!    anatomical meaning (NRRD `scanner-xyz`, `3D-right-handed`, or no `space`; NIfTI without
//!    qform/sform; raw) are **taken as LPS** (identity).
//! 2. `M' = T · index_to_world`; for each file index axis c, `u = M'[:, c] / |M'[:, c]|` and
//!    `r` = the LPS axis of `u`'s largest component.
//! 3. If for some axis `sqrt(1 − u_r²)` (the sine of its angle to the patient axis) exceeds
//!    [`OBLIQUE_TOLERANCE`] = 1e-3 (≈ 0.057°), the scan is oblique and `to_lps` refuses it
//!    with a `Format` error naming the file (see "Oblique scans" below for the resampling
//!    alternative); two axes along the same patient axis are refused as degenerate. Smaller
//!    obliquity is ignored (the axes are snapped).
//! 4. File axis c becomes output axis r, reversed when `u_r < 0`; `dims[r] = N_c`,
//!    `spacing[r] = |M[:, c]|`. Samples are moved, never interpolated.
//!
//! So output voxel (a, b, c) is the sample whose LPS position (in the file's world) is
//! `corner + (a·sx, b·sy, c·sz)`, with `corner` the voxel centre nearest the patient's right,
//! anterior, inferior. The geometry contract then centres the volume on the origin; the LPS
//! position of that centre in the scanner's world is [`Scan::centre_lps`], and
//! [`Scan::lps_mapping`] reports the permutation, reversals and obliquity.
//!
//! # Oblique scans
//!
//! An oblique scan (for example the "axial oblique" MR of `../shared/data/mr-brain-series`,
//! tilted 7.7° about x) cannot be put in LPS by moving samples. [`Scan::to_lps_resampled`],
//! [`Scan::lps_volume`] and therefore [`open_lps`] (and every `fvr` command) **resample** it
//! onto an LPS-aligned grid instead — never silently snapping it, which would misplace it:
//!
//! - spacing: isotropic, the smallest spacing of the source;
//! - extent: the LPS bounding box of the source's voxel centres, the grid centred on the
//!   source's centre ([`Scan::centre_lps`] is unchanged), so `ceil(extent / spacing) + 1`
//!   points per axis;
//! - values: trilinear interpolation of the source at each grid point; points up to half a
//!   voxel outside the source's voxel-centre box take the border value, points further out get
//!   the source's smallest sample (its background);
//! - [`LpsPlacement::Resampled`] reports the obliquity, grid and background; `fvr ingest`
//!   prints a note and records it in the store.
//!
//! Axis-aligned scans are never interpolated. [`Scan::to_lps`] keeps refusing oblique scans
//! for callers that need exact samples.
//!
//! # Ingest operations ([`ops`])
//!
//! [`ops::window`] clamps; [`ops::crop`] cuts a box and [`ops::auto_crop_box`] finds the
//! bounding box of the voxels above a background threshold ([`ops::default_background`]: the
//! minimum plus 1 % of the value range); [`ops::downsample`] is a box filter over `F×F×F`
//! blocks; [`ops::resize`] scales the longest side to N with a separable tent filter widened
//! by the reduction factor (an antialiasing low-pass that cannot overshoot the value range).
//! Long steps report to a [`Progress`].

mod axes;
pub mod dicom;
mod error;
pub mod fvol;
pub mod metaimage;
pub mod nifti;
pub mod nrrd;
pub mod ops;
mod payload;
pub mod progress;
pub mod raw;
mod resample;
mod sample;
mod scan;

use std::path::Path;
use std::sync::Arc;

pub use error::VolumeError;
pub use fvr_core::NonFinite;
/// The volume type of every stage; it lives in `fvr-core` so math crates need no readers.
pub use fvr_core::Volume;
pub use progress::{with_progress, NoProgress, Progress};
pub use raw::{read_raw, write_raw};
pub use resample::{LpsPlacement, Resampling};
pub use sample::{Endian, ScalarType};
use scan::Load;
pub use scan::{LpsMapping, SampleSummary, Samples, Scan, Space, Toward, OBLIQUE_TOLERANCE};

/// Upper bound on the number of voxels any reader will accept (2^34 ≈ 1.7e10, i.e. 64 GiB of
/// f32). Anything larger is refused before allocation, whatever the header claims.
pub const MAX_VOXELS: u64 = 1 << 34;

/// Options of [`open_with`] and [`open_lps_with`].
#[derive(Clone, Default)]
pub struct OpenOptions {
    /// DICOM: the SeriesInstanceUID to read when the folder holds several series (ignored by
    /// the other readers).
    pub series: Option<String>,
    /// Receives the progress of the read (and of the resampling of [`open_lps_with`]).
    pub progress: Option<Arc<dyn Progress + Send + Sync>>,
    /// What to do with NaN and ±Inf samples (refused by default).
    pub non_finite: NonFiniteVoxels,
    /// Read data files that a header (NRRD `data file`, MetaImage `ElementDataFile`) names
    /// outside its own folder. Off by default: such a name is refused.
    pub allow_external_data: bool,
}

/// What a read does with NaN and ±Inf samples (a finite value beyond f32's range read from a
/// wider type, or scaled past it by the header's slope, counts as ±Inf). Either way
/// [`Scan::non_finite`] holds their census as read.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum NonFiniteVoxels {
    /// Refuse the file, naming how many there are and where the first is: a projection
    /// through one NaN voxel is NaN along the whole ray, and a spectrum holding one is NaN
    /// everywhere.
    #[default]
    Refuse,
    /// Replace each by this value, with a warning in [`Scan::warnings`].
    Replace(f32),
    /// Keep them (for describing a file, as `fvr info` does; never for rendering).
    Keep,
}

impl std::fmt::Debug for OpenOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenOptions")
            .field("series", &self.series)
            .field("progress", &self.progress.is_some())
            .field("non_finite", &self.non_finite)
            .field("allow_external_data", &self.allow_external_data)
            .finish()
    }
}

/// Reads a scan, choosing the reader from the path: a folder → DICOM series ([`dicom`]);
/// file names `.nrrd`, `.nhdr` → NRRD; `.nii`, `.nii.gz`, `.hdr`, `.img` → NIfTI-1; `.mha`,
/// `.mhd` → MetaImage; `.fvol` → volume store ([`fvol`]); `.dcm` → that one DICOM file as a
/// one-slice series; for other names, from the file's first bytes (`NRRD` magic, store magic,
/// `DICM` at byte 128, NIfTI-1 magic, gzip → NIfTI, `NDims =` → MetaImage).
pub fn open(path: &Path) -> Result<Scan, VolumeError> {
    open_with(path, &OpenOptions::default())
}

/// [`open`] with options: the DICOM series to choose, and a progress receiver.
pub fn open_with(path: &Path, opts: &OpenOptions) -> Result<Scan, VolumeError> {
    progress::scoped(opts.progress.clone(), || open_impl(path, opts))
}

fn open_impl(path: &Path, opts: &OpenOptions) -> Result<Scan, VolumeError> {
    let mut scan = payload::with_external_data(opts.allow_external_data, || read_any(path, opts))?;
    scan.apply_non_finite(opts.non_finite)?;
    Ok(scan)
}

/// Describes a scan without holding its samples: the header's facts as [`open_with`] gives
/// them, and a [`SampleSummary`] (range, non-finite census) gathered while streaming the data
/// one chunk at a time, so memory stays bounded whatever the volume's size (NRRD, NIfTI,
/// MetaImage, DICOM, `.fvol`: one chunk or slice at a time).
///
/// Non-finite samples are never refused here: their census is in [`Scan::non_finite`] and a
/// warning says they were found. `opts.non_finite` is ignored.
pub fn describe(path: &Path, opts: &OpenOptions) -> Result<Scan<SampleSummary>, VolumeError> {
    progress::scoped(opts.progress.clone(), || {
        let mut scan: Scan<SampleSummary> =
            payload::with_external_data(opts.allow_external_data, || read_any(path, opts))?;
        if let Some(census) = scan.volume.stats.non_finite {
            scan.non_finite = Some(census);
            scan.warnings
                .push(kept_as_read(&census.describe(scan.volume.dims())));
        }
        Ok(scan)
    })
}

impl Scan {
    /// Counts the scan's NaN and ±Inf samples into [`Scan::non_finite`] and applies `policy`
    /// ([`open_with`] does; readers called directly, such as [`read_raw`] and
    /// [`dicom::read_files`], leave it to the caller). The error names the scan's first file.
    pub fn apply_non_finite(&mut self, policy: NonFiniteVoxels) -> Result<(), VolumeError> {
        let path = self.files.first().cloned().unwrap_or_default();
        apply_non_finite(self, &path, policy)
    }
}

fn apply_non_finite(
    scan: &mut Scan,
    path: &Path,
    policy: NonFiniteVoxels,
) -> Result<(), VolumeError> {
    let Some(census) = scan.volume.non_finite() else {
        return Ok(());
    };
    scan.non_finite = Some(census);
    let what = census.describe(scan.volume.dims());
    match policy {
        NonFiniteVoxels::Refuse => Err(VolumeError::format(
            path,
            format!(
                "{what} (NaN or ±Inf in the file, or a finite value beyond f32's range \
                 ±3.4e38); a projection through one is NaN or Inf: refused (`--nan-as VALUE` \
                 replaces them)"
            ),
        )),
        NonFiniteVoxels::Replace(value) => {
            if !value.is_finite() {
                return Err(VolumeError::Invalid(format!(
                    "the replacement for non-finite samples must be finite, got {value}"
                )));
            }
            for v in scan.volume.data_mut() {
                if !v.is_finite() {
                    *v = value;
                }
            }
            scan.warnings.push(format!("{what}: replaced by {value}"));
            Ok(())
        }
        NonFiniteVoxels::Keep => {
            scan.warnings.push(kept_as_read(&what));
            Ok(())
        }
    }
}

/// The warning for non-finite samples left as they are (`what` their census).
fn kept_as_read(what: &str) -> String {
    format!("{what}: kept as read")
}

fn read_any<S: Load>(path: &Path, opts: &OpenOptions) -> Result<Scan<S>, VolumeError> {
    if path.is_dir() {
        return dicom::read_dir_as(path, opts.series.as_deref());
    }
    let n = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let ends = |exts: &[&str]| exts.iter().any(|e| n.ends_with(e));
    if ends(&[".nrrd", ".nhdr"]) {
        return nrrd::read_as(path);
    }
    if ends(&[".nii", ".nii.gz", ".hdr", ".hdr.gz", ".img", ".img.gz"]) {
        return nifti::read_as(path);
    }
    if ends(&[".mha", ".mhd"]) {
        return metaimage::read_as(path);
    }
    if ends(&[".fvol"]) {
        return fvol::read_scan_as(path);
    }
    if ends(&[".dcm"]) {
        return dicom::read_files_as(&[path.to_path_buf()], opts.series.as_deref());
    }
    let (head, _) = payload::read_prefix(path, 4096)?;
    if head.starts_with(b"NRRD") {
        return nrrd::read_as(path);
    }
    if head.starts_with(&fvol::MAGIC) {
        return fvol::read_scan_as(path);
    }
    if head.len() >= 132 && &head[128..132] == b"DICM" {
        return dicom::read_files_as(&[path.to_path_buf()], opts.series.as_deref());
    }
    if head.len() >= 348 && (&head[344..348] == b"n+1\0" || &head[344..348] == b"ni1\0") {
        return nifti::read_as(path);
    }
    if head.starts_with(&[0x1f, 0x8b]) {
        return nifti::read_as(path);
    }
    let text = String::from_utf8_lossy(&head);
    if text
        .lines()
        .any(|l| l.trim_start().to_ascii_lowercase().starts_with("ndims"))
    {
        return metaimage::read_as(path);
    }
    Err(VolumeError::format(
        path,
        "unrecognised file format (expected NRRD .nrrd/.nhdr, NIfTI-1 .nii/.nii.gz/.hdr, \
         MetaImage .mha/.mhd, a volume store .fvol, a DICOM file or a folder of DICOM files)",
    ))
}

/// The scan's volume in the LPS patient frame; see [`Scan::to_lps`] and the crate docs.
/// Oblique scans are refused (use [`Scan::to_lps_resampled`]).
pub fn to_lps(scan: &Scan) -> Result<Volume, VolumeError> {
    scan.to_lps()
}

/// [`open`] followed by [`Scan::into_lps_resampled`]: the volume in LPS, axis-aligned scans
/// by moving samples, oblique ones resampled (see "Oblique scans" in the crate docs).
pub fn open_lps(path: &Path) -> Result<Volume, VolumeError> {
    open(path)?.into_lps_resampled()
}

/// [`open_with`] followed by [`Scan::lps_volume`] (which reports resampling to the progress):
/// the scan (its volume still in file order), the volume in LPS and how it was placed.
pub fn open_lps_with(
    path: &Path,
    opts: &OpenOptions,
) -> Result<(Scan, Volume, LpsPlacement), VolumeError> {
    let scan = open_with(path, opts)?;
    let progress: &dyn Progress = match &opts.progress {
        Some(p) => p.as_ref(),
        None => &NoProgress,
    };
    let (vol, placement) = scan.lps_volume(progress)?;
    Ok((scan, vol, placement))
}
