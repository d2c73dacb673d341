//! The crate's error type.

use std::path::PathBuf;

/// Errors of stores, the out-of-core transform and the cache.
///
/// Every error about a store file names the file (`file`: its path, or the name of an
/// in-memory byte source), and errors about one brick name the brick.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// An I/O error on a file.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file does not start (or end) with the store magic.
    #[error("{file}: not an fvr spectrum store (bad magic {found})")]
    BadMagic { file: String, found: String },
    /// The file is shorter than its header, footer or index say.
    #[error("{file}: truncated or incomplete store: {what}")]
    Truncated { file: String, what: String },
    /// Written by a newer fvr.
    #[error(
        "{file}: store format version {found} is newer than this fvr supports (up to {supported}); \
         upgrade fvr or prepare the store again"
    )]
    NewerVersion {
        file: String,
        found: u32,
        supported: u32,
    },
    /// A structural field that no writer produces.
    #[error("{file}: corrupt store: {what}")]
    Corrupt { file: String, what: String },
    /// A brick whose stored bytes do not match its checksum, or that does not decode.
    #[error("{file}: brick {brick} (ky {ky0}..{ky1}, kz {kz0}..{kz1}) is corrupt: {what}")]
    CorruptBrick {
        file: String,
        brick: usize,
        ky0: usize,
        ky1: usize,
        kz0: usize,
        kz1: usize,
        what: String,
    },
    /// Parameters that cannot describe a store.
    #[error("invalid store parameters: {0}")]
    Invalid(String),
    /// The memory budget is too small for the transform.
    #[error("memory budget {budget} bytes is too small: {what}")]
    Budget { budget: u64, what: String },
    /// Building the bands (gradients, SH volumes) failed.
    #[error("cannot build the bands: {0}")]
    Bands(#[from] fvr_sh::ShError),
    /// Reading the input volume failed (its file named in the message).
    #[error(transparent)]
    Volume(#[from] fvr_volume::VolumeError),
    /// From the in-core transform.
    #[error(transparent)]
    Spectrum(#[from] fvr_spectrum::SpectrumError),
    /// A rank of a distributed prepare failed (or could not be told apart from one that did):
    /// the message names the ranks and what each reported.
    #[error("{0}")]
    Distributed(String),
    /// A working buffer of the out-of-core transform that this machine cannot give (the
    /// buffers are sized by the memory budget).
    #[error("{0}; give a smaller `--memory` budget")]
    OutOfMemory(#[from] fvr_core::OutOfMemory),
}

/// Placeholder path of a writer's I/O error until [`StoreError::naming`] names the file.
const UNNAMED: &str = "(store being written)";

impl StoreError {
    /// Whether the error is damage to a store file — bad magic, truncation, a structural
    /// field or checksum that fails, a corrupt brick — rather than a file fvr cannot read
    /// for another reason (an I/O error, a newer format) or a bad argument. A cached store
    /// with such damage is quarantined and prepared again ([`crate::quarantine`]).
    pub fn is_damage(&self) -> bool {
        matches!(
            self,
            StoreError::BadMagic { .. }
                | StoreError::Truncated { .. }
                | StoreError::Corrupt { .. }
                | StoreError::CorruptBrick { .. }
        )
    }

    /// An I/O error of the [`crate::StoreWriter`], which writes to any `Write` and does not
    /// know the file: named with `path` by whoever opened it ([`StoreError::naming`]).
    pub(crate) fn unnamed_io(source: std::io::Error) -> Self {
        StoreError::io(UNNAMED, source)
    }

    /// Names the file of an I/O error raised by the writer ([`StoreError::unnamed_io`]);
    /// other errors are returned as they are.
    pub(crate) fn naming(self, file: &std::path::Path) -> Self {
        match self {
            StoreError::Io { path, source } if path.as_os_str() == UNNAMED => StoreError::Io {
                path: file.to_path_buf(),
                source,
            },
            e => e,
        }
    }

    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        StoreError::Io {
            path: path.into(),
            source,
        }
    }
}

/// Shorthand.
pub type Result<T, E = StoreError> = std::result::Result<T, E>;

impl From<fvr_core::AtomicWriteError> for StoreError {
    fn from(e: fvr_core::AtomicWriteError) -> Self {
        StoreError::Io {
            path: e.path,
            source: e.source,
        }
    }
}
