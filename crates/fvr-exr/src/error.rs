//! The error type of this crate.

use std::path::{Path, PathBuf};

/// Everything that can go wrong while writing or reading an image file.
///
/// Every variant carries the path of the file concerned (the destination
/// path for writes, never the temporary file) and its message starts with
/// that path.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExrError {
    /// An operating-system I/O operation failed (missing directory, no
    /// permission, disk full, rename failed, ...).
    #[error("{}: {action}: {source}", path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// What was being done, e.g. `cannot create temporary file`.
        action: &'static str,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },

    /// The `exr` library failed to encode or decode the file (for reads this
    /// includes "not an OpenEXR file" and corrupt files).
    #[error("{}: cannot {action} OpenEXR file: {source}", path.display())]
    Exr {
        /// The file concerned.
        path: PathBuf,
        /// `write` or `read`.
        action: &'static str,
        /// The underlying error.
        #[source]
        source: exr::error::Error,
    },

    /// The `png` library failed to encode the preview.
    #[error("{}: cannot write PNG: {source}", path.display())]
    Png {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: png::EncodingError,
    },

    /// The image to write is malformed (zero size, wrong number of samples,
    /// too large for the format).
    #[error("{}: invalid image: {reason}", path.display())]
    InvalidImage {
        /// The file concerned.
        path: PathBuf,
        /// Why the image was rejected.
        reason: String,
    },

    /// A custom attribute cannot be written (bad or reserved name, duplicate
    /// name, text containing NUL, ...).
    #[error("{}: attribute `{name}`: {reason}", path.display())]
    InvalidAttribute {
        /// The file concerned.
        path: PathBuf,
        /// The attribute name as given (possibly escaped for display).
        name: String,
        /// Why the attribute was rejected.
        reason: String,
    },

    /// The file read has no `Y` channel.
    #[error(
        "{}: no channel named `Y` (channels in the file: {})",
        path.display(),
        if channels.is_empty() { "none".to_string() } else { channels.join(", ") }
    )]
    MissingChannel {
        /// The file concerned.
        path: PathBuf,
        /// The channels the file does have.
        channels: Vec<String>,
    },

    /// The PNG preview options are out of range.
    #[error("{}: invalid preview options: {reason}", path.display())]
    InvalidOptions {
        /// The file concerned.
        path: PathBuf,
        /// Why the options were rejected.
        reason: String,
    },
}

impl ExrError {
    /// The path of the file this error concerns.
    pub fn path(&self) -> &Path {
        match self {
            Self::Io { path, .. }
            | Self::Exr { path, .. }
            | Self::Png { path, .. }
            | Self::InvalidImage { path, .. }
            | Self::InvalidAttribute { path, .. }
            | Self::MissingChannel { path, .. }
            | Self::InvalidOptions { path, .. } => path,
        }
    }

    pub(crate) fn io(path: &Path, action: &'static str, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }
}

impl From<fvr_core::AtomicWriteError> for ExrError {
    fn from(e: fvr_core::AtomicWriteError) -> Self {
        ExrError::Io {
            path: e.path,
            action: match e.what {
                "create the temporary file" => "cannot create temporary file",
                "write" => "cannot write",
                "sync" => "cannot sync",
                "rename into place" => "cannot rename temporary file into place",
                _ => "cannot write",
            },
            source: e.source,
        }
    }
}
