use std::path::PathBuf;

/// Everything that can go wrong while building, reading or writing a volume.
#[derive(Debug, thiserror::Error)]
pub enum VolumeError {
    /// A volume that violates an invariant (zero size, sample count mismatch, bad spacing).
    #[error("invalid volume: {0}")]
    Invalid(String),
    /// A file that could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file whose content is malformed or unsupported; the message says what and where.
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
}

impl VolumeError {
    /// A format error for `path`.
    pub fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        VolumeError::Format {
            path: path.into(),
            message: message.into(),
        }
    }

    /// An I/O error for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        VolumeError::Io {
            path: path.into(),
            source,
        }
    }
}

impl From<fvr_core::InvalidVolume> for VolumeError {
    fn from(e: fvr_core::InvalidVolume) -> Self {
        VolumeError::Invalid(e.0)
    }
}

impl From<fvr_core::AtomicWriteError> for VolumeError {
    fn from(e: fvr_core::AtomicWriteError) -> Self {
        VolumeError::Io {
            path: e.path,
            source: e.source,
        }
    }
}
