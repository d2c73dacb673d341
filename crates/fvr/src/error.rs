//! The library's error: every crate's typed error, converted with `#[from]`, plus the
//! library's own refusals.

/// Everything that can go wrong between an input file and a written image.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An argument that cannot be honoured (a bad value, a mode the spectra cannot serve).
    #[error("{0}")]
    Invalid(String),
    /// Reading or writing a volume file.
    #[error(transparent)]
    Volume(#[from] fvr_volume::VolumeError),
    /// A spectrum store, the cache or the out-of-core transform.
    #[error(transparent)]
    Store(#[from] fvr_store::StoreError),
    /// The in-core transform.
    #[error(transparent)]
    Spectrum(#[from] fvr_spectrum::SpectrumError),
    /// Spherical-harmonic and gradient parameters.
    #[error(transparent)]
    Sh(#[from] fvr_sh::ShError),
    /// View and image parameters.
    #[error(transparent)]
    Geometry(#[from] fvr_geometry::GeometryError),
    /// Writing an image.
    #[error(transparent)]
    Exr(#[from] fvr_exr::ExrError),
    /// A volume that violates an invariant.
    #[error(transparent)]
    InvalidVolume(#[from] fvr_core::InvalidVolume),
}

impl From<fvr_render::RenderError> for Error {
    fn from(e: fvr_render::RenderError) -> Self {
        match e {
            // A store's failure keeps its type (file and brick named), so callers can tell a
            // corrupt store from a bad argument.
            fvr_render::RenderError::Source(s) => match s.downcast::<fvr_store::StoreError>() {
                Ok(store) => Error::Store(*store),
                Err(other) => Error::Invalid(other.to_string()),
            },
            e @ (fvr_render::RenderError::Weights { .. }
            | fvr_render::RenderError::MixedDegrees { .. }) => Error::Invalid(e.to_string()),
        }
    }
}

/// Shorthand.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// An [`Error::Invalid`] from anything printable.
pub(crate) fn invalid(m: impl Into<String>) -> Error {
    Error::Invalid(m.into())
}
