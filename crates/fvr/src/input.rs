//! Inputs: any volume format fvr reads, a `.fvol` volume store (streamed, never loaded whole
//! to find its spectra), or a `.fvrs` spectrum store.

use crate::error::{invalid, Result};
use crate::values::{HuMode, ValueFacts, ValueOptions};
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
        /// What was done to the values on reading and why ([`crate::ValueOptions`]: CT in
        /// HU converted, a window given, ...), one log line each.
        notes: Vec<String>,
        /// The value operations applied, one provenance line each (`hu to mu/mu_water: …`,
        /// `window -1000,3000`).
        operations: Vec<String>,
    },
    /// A `.fvol` volume store: only its header is read until spectra are prepared from it.
    Fvol {
        reader: FvolReader,
        /// The warnings recorded in the file when it was made (DICOM gaps, ...), and what
        /// opening it noticed (values that look like CT in HU, streamed as stored).
        warnings: Vec<String>,
    },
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
    /// What to do with the values (`--window`, `--rescale`, `--hu`; CT in Hounsfield units
    /// is converted by default). A spectrum store or a streamed `.fvol` refuses a window,
    /// rescale or `--hu on`: their values are fixed.
    pub values: ValueOptions,
}

/// Opens `path` as the right kind of input: a spectrum store or a `.fvol` by their magic,
/// else a volume of any format `fvr_volume::open` reads, oriented into LPS (oblique scans
/// resampled), its values converted by the default [`ValueOptions`] (CT in Hounsfield units
/// to μ/μ_water).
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
    opts.values.validate()?;
    let refuse = |what: &str, instead: &str| {
        invalid(format!(
            "{}: {} changes the voxel values, and {what}: {instead}",
            path.display(),
            opts.values.flags()
        ))
    };
    if is_spectrum_store(path) {
        if opts.values.explicit() {
            return Err(refuse(
                "a spectrum store (.fvrs) was prepared from values already",
                "give the volume it was prepared from instead",
            ));
        }
        let manifest = fvr_store::read_manifest(path)?;
        return Ok(Input::Store {
            path: path.to_path_buf(),
            manifest: Box::new(manifest),
        });
    }
    if !opts.load_fvol && fvr_volume::fvol::is_fvol(path) {
        if opts.values.explicit() {
            return Err(refuse(
                "a .fvol is streamed as stored, never loaded whole",
                "apply them when making it (`fvr ingest` takes the same flags), or give the \
                 original file",
            ));
        }
        let reader = FvolReader::open(path)?;
        let h = reader.header();
        let mut warnings: Vec<String> = h.values("warning").map(str::to_string).collect();
        let mut facts = ValueFacts::from_fields(&h.metadata, None);
        facts.range = Some((h.sample_range[0], h.sample_range[1]));
        if let (HuMode::Auto, Some(e)) = (opts.values.hu, facts.ct_evidence()) {
            warnings.push(format!(
                "the values look like CT in Hounsfield units ({e}), but a .fvol is streamed as \
                 stored, so they are not converted to μ/μ_water: make it again with `fvr \
                 ingest` (which converts them by default), or give the original file; --hu \
                 off silences this"
            ));
        }
        return Ok(Input::Fvol { reader, warnings });
    }
    let (scan, volume, _) = fvr_volume::open_lps_with(path, &opts.volume)?;
    let facts = ValueFacts::from_fields(&scan.fields, Some(&volume));
    let plan = opts.values.plan(&facts, &path.display().to_string());
    let (volume, operations) = plan.ops.apply(volume, &fvr_volume::NoProgress)?;
    Ok(Input::Volume {
        volume,
        path: Some(path.to_path_buf()),
        warnings: scan.warnings,
        notes: plan.note.into_iter().collect(),
        operations,
    })
}

impl Input {
    /// A volume built in memory.
    pub fn from_volume(volume: Volume) -> Self {
        Input::Volume {
            volume,
            path: None,
            warnings: Vec::new(),
            notes: Vec::new(),
            operations: Vec::new(),
        }
    }

    /// Voxels per axis of the volume (of a store: of the volume it was prepared from).
    pub fn dims(&self) -> [usize; 3] {
        match self {
            Input::Volume { volume, .. } => volume.dims(),
            Input::Fvol { reader: f, .. } => f.header().dims,
            Input::Store { manifest, .. } => manifest.dims.map(|d| d as usize),
        }
    }

    /// Voxel spacing.
    pub fn spacing(&self) -> [f64; 3] {
        match self {
            Input::Volume { volume, .. } => volume.spacing(),
            Input::Fvol { reader: f, .. } => f.header().spacing,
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

    /// What the reader noticed and read through, or a `.fvol` recorded when it was made
    /// (the same warnings `fvr info` lists), and what opening it noticed; empty for a store.
    pub fn warnings(&self) -> &[String] {
        match self {
            Input::Volume { warnings, .. } | Input::Fvol { warnings, .. } => warnings,
            Input::Store { .. } => &[],
        }
    }

    /// What was done to the values on reading, and why: one log line each.
    pub fn notes(&self) -> &[String] {
        match self {
            Input::Volume { notes, .. } => notes,
            _ => &[],
        }
    }

    /// The value operations applied on reading, one provenance line each.
    pub fn operations(&self) -> &[String] {
        match self {
            Input::Volume { operations, .. } => operations,
            _ => &[],
        }
    }

    /// Every operation on the values behind this input, one provenance line each: those
    /// applied on reading, or those a `.fvol` records (a spectrum store records none).
    pub fn value_provenance(&self) -> Vec<String> {
        match self {
            Input::Fvol { reader, .. } => reader
                .header()
                .values("operation")
                .map(str::to_string)
                .collect(),
            _ => self.operations().to_vec(),
        }
    }

    /// The file it came from.
    pub fn path(&self) -> Option<&Path> {
        match self {
            Input::Volume { path, .. } => path.as_deref(),
            Input::Fvol { reader: f, .. } => Some(f.path()),
            Input::Store { path, .. } => Some(path),
        }
    }

    /// What prepare reads from (None for a spectrum store).
    pub fn prepare_input(&self) -> Option<fvr_store::Input<'_>> {
        match self {
            Input::Volume { volume, .. } => Some(fvr_store::Input::Memory(volume)),
            Input::Fvol { reader: f, .. } => Some(fvr_store::Input::Fvol(f)),
            Input::Store { .. } => None,
        }
    }
}
