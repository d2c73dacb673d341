//! [`Scan`]: a volume as a file stores it, with the header's geometry, and its conversion to the
//! LPS patient frame.

use std::fmt;
use std::path::{Path, PathBuf};

use fvr_core::SampleStats;

use crate::payload::Layout;
use crate::sample::ScalarType;
use crate::{Volume, VolumeError};

/// Largest sine of the angle between an index axis and its nearest patient axis that
/// [`Scan::to_lps`] accepts as axis-aligned (≈ 0.057°). Above it the scan is oblique and refused.
pub const OBLIQUE_TOLERANCE: f64 = 1e-3;

/// An anatomical direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Toward {
    Left,
    Right,
    Anterior,
    Posterior,
    Superior,
    Inferior,
}

impl Toward {
    /// The one-letter code: L R A P S I.
    pub fn letter(self) -> char {
        match self {
            Toward::Left => 'L',
            Toward::Right => 'R',
            Toward::Anterior => 'A',
            Toward::Posterior => 'P',
            Toward::Superior => 'S',
            Toward::Inferior => 'I',
        }
    }

    fn from_letter(c: char) -> Option<Toward> {
        Some(match c.to_ascii_uppercase() {
            'L' => Toward::Left,
            'R' => Toward::Right,
            'A' => Toward::Anterior,
            'P' => Toward::Posterior,
            'S' => Toward::Superior,
            'I' => Toward::Inferior,
            _ => return None,
        })
    }

    /// (LPS axis, sign): Left = (+x), Right = (−x), Posterior = (+y), ...
    fn lps_axis(self) -> (usize, f64) {
        match self {
            Toward::Left => (0, 1.0),
            Toward::Right => (0, -1.0),
            Toward::Posterior => (1, 1.0),
            Toward::Anterior => (1, -1.0),
            Toward::Superior => (2, 1.0),
            Toward::Inferior => (2, -1.0),
        }
    }

    fn name(self) -> &'static str {
        match self {
            Toward::Left => "left",
            Toward::Right => "right",
            Toward::Anterior => "anterior",
            Toward::Posterior => "posterior",
            Toward::Superior => "superior",
            Toward::Inferior => "inferior",
        }
    }
}

/// The world frame a file's geometry is expressed in.
#[derive(Clone, Debug, PartialEq)]
pub enum Space {
    /// A patient frame: world axis d (x, y, z) increases toward `axes[d]`. LPS (DICOM, ITK,
    /// MetaImage) is `[Left, Posterior, Superior]`; RAS (NIfTI, Slicer) is
    /// `[Right, Anterior, Superior]`.
    Patient([Toward; 3]),
    /// A frame the file names that has no anatomical meaning (NRRD `scanner-xyz`,
    /// `3D-right-handed`, `space dimension: 3` without `space`, ...).
    Other(String),
    /// No frame declared.
    Unknown,
}

impl Space {
    /// DICOM's patient frame: +x → Left, +y → Posterior, +z → Superior.
    pub const LPS: Space = Space::Patient([Toward::Left, Toward::Posterior, Toward::Superior]);
    /// NIfTI's world frame: +x → Right, +y → Anterior, +z → Superior.
    pub const RAS: Space = Space::Patient([Toward::Right, Toward::Anterior, Toward::Superior]);

    /// A patient frame from three letters such as `"LPS"`, `"RAS"`, `"LAS"`; `None` unless the
    /// letters name each of the three body axes once.
    pub fn from_letters(s: &str) -> Option<Space> {
        let letters: Vec<char> = s.trim().chars().collect();
        if letters.len() != 3 {
            return None;
        }
        let mut axes = [Toward::Left; 3];
        let mut seen = [false; 3];
        for (d, &c) in letters.iter().enumerate() {
            let t = Toward::from_letter(c)?;
            let (a, _) = t.lps_axis();
            if seen[a] {
                return None;
            }
            seen[a] = true;
            axes[d] = t;
        }
        Some(Space::Patient(axes))
    }

    /// Three-letter code (`"LPS"`) of a patient frame.
    pub fn letters(&self) -> Option<String> {
        match self {
            Space::Patient(a) => Some(a.iter().map(|t| t.letter()).collect()),
            _ => None,
        }
    }

    /// Signed permutation taking a world vector of this frame to LPS: `lps = T · world`.
    /// Frames without anatomical meaning are taken as LPS (identity).
    pub fn to_lps_matrix(&self) -> [[f64; 3]; 3] {
        let mut t = [[0.0; 3]; 3];
        match self {
            Space::Patient(axes) => {
                for (d, a) in axes.iter().enumerate() {
                    let (r, s) = a.lps_axis();
                    t[r][d] = s;
                }
            }
            _ => {
                for (d, row) in t.iter_mut().enumerate() {
                    row[d] = 1.0;
                }
            }
        }
        t
    }
}

impl fmt::Display for Space {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Space::Patient(a) => write!(f, "{}-{}-{}", a[0].name(), a[1].name(), a[2].name()),
            Space::Other(s) => f.write_str(s),
            Space::Unknown => f.write_str("unknown"),
        }
    }
}

/// A volume as read from a file, with the header's facts.
///
/// `volume` keeps the file's index order (x fastest) and its spacing is the length of each
/// index axis's world step (the columns of `index_to_world`). Use [`Scan::to_lps`] to get the
/// volume in the documented patient frame.
///
/// `S` is what the scan holds of its samples: all of them as a [`Volume`] (the default, from
/// [`crate::open`]) or only their [`SampleSummary`] (from [`crate::describe`], which streams
/// them and holds one chunk at a time).
#[derive(Clone, Debug)]
pub struct Scan<S = Volume> {
    /// The samples in the file's index order (or their summary); spacing = norm of each
    /// direction column.
    pub volume: S,
    /// The scalar type the file stored.
    pub scalar_type: ScalarType,
    /// The type as the file spelled it (`int`, `MET_UCHAR`, `int16`, ...).
    pub type_name: String,
    /// Index-to-world matrix, row-major: `index_to_world[r][c]` is world component r of the step
    /// along index axis c, so column c is the world step (spacing included) of index axis c,
    /// in the file's frame `space`. World position of voxel (i, j, k) is
    /// `origin + index_to_world · (i, j, k)`.
    pub index_to_world: [[f64; 3]; 3],
    /// World position of the centre of voxel (0, 0, 0) in the file's frame (zero if the file
    /// gives none).
    pub origin: [f64; 3],
    /// The frame the file declares for `index_to_world` and `origin`.
    pub space: Space,
    /// The files read: the header first, then any detached data files.
    pub files: Vec<PathBuf>,
    /// Which reader produced this scan: `"nrrd"`, `"nifti"`, `"metaimage"`, `"raw"`,
    /// `"dicom"` or `"fvol"`.
    pub reader: &'static str,
    /// Header fields as `(name, value)` text, for information (comments and NRRD key/value
    /// pairs excluded).
    pub fields: Vec<(String, String)>,
    /// Problems the reader noticed but read through (DICOM: gaps, uneven slice spacing,
    /// skipped files, ...), one sentence each. Empty for most files; `fvr ingest` and
    /// `fvr info` print them.
    pub warnings: Vec<String>,
    /// The NaN and ±Inf samples as read, before any replacement ([`crate::NonFiniteVoxels`]); `None`
    /// when every sample was finite.
    pub non_finite: Option<fvr_core::NonFinite>,
}

/// The grid a scan's samples lie on: what every [`Scan`] knows, whether it holds the samples
/// or only their summary.
pub trait Samples {
    /// Samples along each index axis.
    fn dims(&self) -> [usize; 3];
    /// Length of each index axis's world step.
    fn spacing(&self) -> [f64; 3];
}

impl Samples for Volume {
    fn dims(&self) -> [usize; 3] {
        Volume::dims(self)
    }
    fn spacing(&self) -> [f64; 3] {
        Volume::spacing(self)
    }
}

/// A scan's samples described, not held: the grid and the [`SampleStats`] gathered while
/// streaming them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleSummary {
    dims: [usize; 3],
    spacing: [f64; 3],
    /// Count, range and non-finite census of the samples as read.
    pub stats: SampleStats,
}

impl SampleSummary {
    /// Smallest and largest sample (NaN skipped), as [`Volume::value_range`].
    pub fn value_range(&self) -> (f32, f32) {
        (self.stats.min, self.stats.max)
    }
}

impl Samples for SampleSummary {
    fn dims(&self) -> [usize; 3] {
        self.dims
    }
    fn spacing(&self) -> [f64; 3] {
        self.spacing
    }
}

/// How the readers obtain `S` from their data files (crate-private: the two kinds of
/// [`Samples`] are the only ones).
pub(crate) trait Load: Samples + Sized {
    /// What reading the pieces yields before the grid is attached.
    type Payload;
    /// Reads (or streams) the pieces.
    fn load(owner: &Path, layout: &Layout) -> Result<Self::Payload, VolumeError>;
    /// Attaches the grid.
    fn assemble(
        dims: [usize; 3],
        spacing: [f64; 3],
        p: Self::Payload,
    ) -> Result<Self, fvr_core::InvalidVolume>;
    /// An empty payload for `total` samples that a reader pushes in runs (DICOM slices).
    fn collector(owner: &Path, total: u64) -> Result<Self::Payload, VolumeError>;
    /// Adds the next run of samples.
    fn collect(p: &mut Self::Payload, run: &[f32]);
}

impl Load for Volume {
    type Payload = Vec<f32>;
    fn load(owner: &Path, layout: &Layout) -> Result<Vec<f32>, VolumeError> {
        crate::payload::read_pieces(owner, layout)
    }
    fn assemble(
        dims: [usize; 3],
        spacing: [f64; 3],
        p: Vec<f32>,
    ) -> Result<Self, fvr_core::InvalidVolume> {
        Volume::new(dims, spacing, p)
    }
    fn collector(owner: &Path, total: u64) -> Result<Vec<f32>, VolumeError> {
        crate::payload::try_samples(owner, total)
    }
    fn collect(p: &mut Vec<f32>, run: &[f32]) {
        p.extend_from_slice(run);
    }
}

impl Load for SampleSummary {
    type Payload = SampleStats;
    fn load(owner: &Path, layout: &Layout) -> Result<SampleStats, VolumeError> {
        crate::payload::summarize_pieces(owner, layout)
    }
    fn assemble(
        dims: [usize; 3],
        spacing: [f64; 3],
        stats: SampleStats,
    ) -> Result<Self, fvr_core::InvalidVolume> {
        // The same checks as `Volume::new`, on the count instead of a buffer.
        let n = dims
            .iter()
            .try_fold(1u64, |acc, &d| acc.checked_mul(d as u64))
            .filter(|&n| n > 0)
            .ok_or_else(|| fvr_core::InvalidVolume(format!("bad dimensions {dims:?}")))?;
        if n != stats.count {
            return Err(fvr_core::InvalidVolume(format!(
                "volume of {}x{}x{} needs {n} samples, got {}",
                dims[0], dims[1], dims[2], stats.count
            )));
        }
        if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(fvr_core::InvalidVolume(format!(
                "voxel spacing must be finite and positive, got {spacing:?}"
            )));
        }
        Ok(SampleSummary {
            dims,
            spacing,
            stats,
        })
    }
    fn collector(_: &Path, _: u64) -> Result<SampleStats, VolumeError> {
        Ok(SampleStats::default())
    }
    fn collect(p: &mut SampleStats, run: &[f32]) {
        p.add(run);
    }
}

/// How [`Scan::to_lps`] rearranges the index axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LpsMapping {
    /// For each output axis (0 = toward L, 1 = toward P, 2 = toward S), the file's index axis
    /// that becomes it.
    pub source_axis: [usize; 3],
    /// For each output axis, whether the file's axis ran the other way and was reversed.
    pub flipped: [bool; 3],
    /// Largest sine of the angle between an index axis and its patient axis (0 = exactly
    /// aligned; at most [`OBLIQUE_TOLERANCE`]).
    pub obliquity: f64,
    /// Spacing along each output axis.
    pub spacing: [f64; 3],
}

fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

impl<S: Samples> Scan<S> {
    /// The header file (first of `files`).
    pub fn path(&self) -> &Path {
        self.files
            .first()
            .map(|p| p.as_path())
            .unwrap_or(Path::new(""))
    }

    /// World step of index axis `a` (column `a` of `index_to_world`).
    pub fn axis_step(&self, a: usize) -> [f64; 3] {
        std::array::from_fn(|r| self.index_to_world[r][a])
    }

    /// World position (file's frame) of a point given in index coordinates.
    pub fn world_of_index(&self, ijk: [f64; 3]) -> [f64; 3] {
        let w = mat_vec(&self.index_to_world, ijk);
        std::array::from_fn(|r| self.origin[r] + w[r])
    }

    /// Index-to-world matrix in LPS (`T · index_to_world`, see [`Space::to_lps_matrix`]).
    pub fn index_to_lps(&self) -> [[f64; 3]; 3] {
        let t = self.space.to_lps_matrix();
        std::array::from_fn(|r| {
            std::array::from_fn(|c| (0..3).map(|k| t[r][k] * self.index_to_world[k][c]).sum())
        })
    }

    /// LPS position of the volume's centre (the point `to_lps` places at the origin).
    pub fn centre_lps(&self) -> [f64; 3] {
        let d = self.volume.dims();
        let c = std::array::from_fn(|a| (d[a] as f64 - 1.0) / 2.0);
        mat_vec(&self.space.to_lps_matrix(), self.world_of_index(c))
    }

    /// How [`Scan::to_lps`] maps the file's index axes to LPS, or an error naming the file if
    /// the direction matrix is oblique (or degenerate).
    pub fn lps_mapping(&self) -> Result<LpsMapping, VolumeError> {
        let m = self.index_to_lps();
        let mut source_axis = [usize::MAX; 3];
        let mut flipped = [false; 3];
        let mut spacing = [0.0; 3];
        let mut obliquity: f64 = 0.0;
        let cols: [[f64; 3]; 3] = std::array::from_fn(|c| std::array::from_fn(|r| m[r][c]));
        for (c, &col) in cols.iter().enumerate() {
            let n = (col[0] * col[0] + col[1] * col[1] + col[2] * col[2]).sqrt();
            if !n.is_finite() || n == 0.0 {
                return Err(VolumeError::format(
                    self.path(),
                    format!("index axis {c} has a zero or non-finite direction {col:?}"),
                ));
            }
            let (r, u) = (0..3)
                .map(|r| (r, col[r] / n))
                .fold((0, 0.0f64), |best, cur| {
                    if cur.1.abs() > best.1.abs() {
                        cur
                    } else {
                        best
                    }
                });
            let sine = (1.0 - u * u).max(0.0).sqrt();
            if sine > OBLIQUE_TOLERANCE {
                return Err(VolumeError::format(
                    self.path(),
                    format!(
                        "oblique orientation: index axis {c} is {:.3}° from the nearest patient \
                         axis (direction {col:?} in {}); only axis-aligned volumes (up to {:.3}°) \
                         can be put in LPS by moving samples (use Scan::to_lps_resampled or open_lps, \
                         which resample oblique scans onto an LPS grid)",
                        sine.asin().to_degrees(),
                        self.space,
                        OBLIQUE_TOLERANCE.asin().to_degrees()
                    ),
                ));
            }
            if source_axis[r] != usize::MAX {
                return Err(VolumeError::format(
                    self.path(),
                    format!(
                        "index axes {} and {c} both run along patient axis {}: degenerate \
                         direction matrix",
                        source_axis[r],
                        ['L', 'P', 'S'][r]
                    ),
                ));
            }
            obliquity = obliquity.max(sine);
            source_axis[r] = c;
            flipped[r] = u < 0.0;
            spacing[r] = n;
        }
        Ok(LpsMapping {
            source_axis,
            flipped,
            obliquity,
            spacing,
        })
    }
}

impl Scan {
    /// The volume in the LPS patient frame: index x increases toward the patient's Left, y
    /// toward Posterior, z toward Superior, with the spacing of each axis. See the crate docs
    /// for the exact rule.
    pub fn to_lps(&self) -> Result<Volume, VolumeError> {
        let map = self.lps_mapping()?;
        reorder(self.path(), &self.volume, &map)
    }

    /// Like [`Scan::to_lps`], consuming the scan (no copy when the file is already in LPS
    /// index order).
    pub fn into_lps(self) -> Result<Volume, VolumeError> {
        let map = self.lps_mapping()?;
        if map.source_axis == [0, 1, 2] && map.flipped == [false; 3] {
            // The samples as they are: no copy (of shared ones either).
            let path = self.path().to_path_buf();
            return self
                .volume
                .with_spacing(map.spacing)
                .map_err(|e| VolumeError::format(path, e.to_string()));
        }
        reorder(self.path(), &self.volume, &map)
    }
}

fn reorder(path: &Path, vol: &Volume, map: &LpsMapping) -> Result<Volume, VolumeError> {
    let d = vol.dims();
    let strides = [1isize, d[0] as isize, (d[0] * d[1]) as isize];
    let mut out_dims = [0usize; 3];
    let mut start = 0isize;
    let mut step = [0isize; 3];
    for r in 0..3 {
        let c = map.source_axis[r];
        out_dims[r] = d[c];
        if map.flipped[r] {
            start += (d[c] as isize - 1) * strides[c];
            step[r] = -strides[c];
        } else {
            step[r] = strides[c];
        }
    }
    let src = vol.data();
    let mut out = Vec::with_capacity(src.len());
    for o2 in 0..out_dims[2] {
        let b2 = start + o2 as isize * step[2];
        for o1 in 0..out_dims[1] {
            let b1 = b2 + o1 as isize * step[1];
            out.extend((0..out_dims[0]).map(|o0| src[(b1 + o0 as isize * step[0]) as usize]));
        }
    }
    Volume::new(out_dims, map.spacing, out).map_err(|e| VolumeError::format(path, e.to_string()))
}

/// Builds a scan from resolved axes; spacing is the norm of each column.
#[allow(clippy::too_many_arguments)]
pub(crate) fn build<S: Load>(
    path: &Path,
    resolved: crate::axes::Resolved,
    data: S::Payload,
    scalar_type: ScalarType,
    type_name: String,
    origin: [f64; 3],
    space: Space,
    files: Vec<PathBuf>,
    reader: &'static str,
    fields: Vec<(String, String)>,
) -> Result<Scan<S>, VolumeError> {
    let cols = resolved.columns;
    let spacing: [f64; 3] = std::array::from_fn(|a| {
        (cols[a][0] * cols[a][0] + cols[a][1] * cols[a][1] + cols[a][2] * cols[a][2]).sqrt()
    });
    let dims: [usize; 3] = std::array::from_fn(|a| resolved.dims[a] as usize);
    let volume =
        S::assemble(dims, spacing, data).map_err(|e| VolumeError::format(path, e.to_string()))?;
    let index_to_world = std::array::from_fn(|r| std::array::from_fn(|c| cols[c][r]));
    if origin.iter().any(|v| !v.is_finite()) {
        return Err(VolumeError::format(
            path,
            format!("the header's origin {origin:?} is not finite"),
        ));
    }
    Ok(Scan {
        volume,
        scalar_type,
        type_name,
        index_to_world,
        origin,
        space,
        files,
        reader,
        fields,
        warnings: Vec::new(),
        non_finite: None,
    })
}
