//! Inputs: any volume format fvr reads, a `.fvol` volume store (streamed, never loaded whole
//! to find its spectra), or a `.fvrs` spectrum store.

use crate::error::{invalid, Result};
use fvr_core::Volume;
use fvr_volume::fvol::FvolReader;
use std::path::{Path, PathBuf};

/// What [`open`] found.
pub enum Input {
    /// A volume in memory (read from any format, in LPS; or built by the caller).
    Volume {
        volume: Volume,
        /// The file it came from, if any.
        path: Option<PathBuf>,
        /// What the reader noticed and read through (a fallback a standard defines, NaN
        /// samples replaced, ...), one sentence each: a caller shows them to the user.
        warnings: Vec<String>,
    },
    /// A `.fvol` volume store: only its header is read until spectra are prepared from it.
    Fvol(FvolReader),
    /// A `.fvrs` spectrum store.
    Store {
        path: PathBuf,
        manifest: Box<fvr_store::Manifest>,
    },
}

/// Whether `path` starts with the spectrum-store magic (whatever its name).
pub fn is_spectrum_store(path: &Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .map(|_| magic == fvr_store::MAGIC)
        .unwrap_or(false)
}

/// Options of [`open_with`].
#[derive(Clone, Debug, Default)]
pub struct OpenOptions {
    /// Read a `.fvol` into memory instead of streaming it (for callers that need the voxels,
    /// such as the spatial reference).
    pub load_fvol: bool,
    /// Reader options (DICOM series, progress).
    pub volume: fvr_volume::OpenOptions,
}

/// Opens `path` as the right kind of input: a spectrum store or a `.fvol` by their magic,
/// else a volume of any format `fvr_volume::open` reads, oriented into LPS (oblique scans
/// resampled).
pub fn open(path: &Path) -> Result<Input> {
    open_with(path, &OpenOptions::default())
}

/// [`open`] with options.
pub fn open_with(path: &Path, opts: &OpenOptions) -> Result<Input> {
    if !path.exists() {
        return Err(invalid(format!(
            "{}: no such file or directory",
            path.display()
        )));
    }
    if is_spectrum_store(path) {
        let manifest = fvr_store::read_manifest(path)?;
        return Ok(Input::Store {
            path: path.to_path_buf(),
            manifest: Box::new(manifest),
        });
    }
    if !opts.load_fvol && fvr_volume::fvol::is_fvol(path) {
        return Ok(Input::Fvol(FvolReader::open(path)?));
    }
    let (scan, volume, _) = fvr_volume::open_lps_with(path, &opts.volume)?;
    Ok(Input::Volume {
        volume,
        path: Some(path.to_path_buf()),
        warnings: scan.warnings,
    })
}

impl Input {
    /// A volume built in memory.
    pub fn from_volume(volume: Volume) -> Self {
        Input::Volume {
            volume,
            path: None,
            warnings: Vec::new(),
        }
    }

    /// Voxels per axis of the volume (of a store: of the volume it was prepared from).
    pub fn dims(&self) -> [usize; 3] {
        match self {
            Input::Volume { volume, .. } => volume.dims(),
            Input::Fvol(f) => f.header().dims,
            Input::Store { manifest, .. } => manifest.dims.map(|d| d as usize),
        }
    }

    /// Voxel spacing.
    pub fn spacing(&self) -> [f64; 3] {
        match self {
            Input::Volume { volume, .. } => volume.spacing(),
            Input::Fvol(f) => f.header().spacing,
            Input::Store { manifest, .. } => manifest.spacing,
        }
    }

    /// The volume, when it is in memory.
    pub fn volume(&self) -> Option<&Volume> {
        match self {
            Input::Volume { volume, .. } => Some(volume),
            _ => None,
        }
    }

    /// What the reader noticed and read through (empty but for a volume read from a file).
    pub fn warnings(&self) -> &[String] {
        match self {
            Input::Volume { warnings, .. } => warnings,
            _ => &[],
        }
    }

    /// The file it came from.
    pub fn path(&self) -> Option<&Path> {
        match self {
            Input::Volume { path, .. } => path.as_deref(),
            Input::Fvol(f) => Some(f.path()),
            Input::Store { path, .. } => Some(path),
        }
    }

    /// What prepare reads from (None for a spectrum store).
    pub fn prepare_input(&self) -> Option<fvr_store::Input<'_>> {
        match self {
            Input::Volume { volume, .. } => Some(fvr_store::Input::Memory(volume)),
            Input::Fvol(f) => Some(fvr_store::Input::Fvol(f)),
            Input::Store { .. } => None,
        }
    }
}
