//! The crate's error type.

use thiserror::Error;

/// Errors reported by `fvr-sh`.
///
/// Programming errors on hot paths (an output buffer that is too short for
/// [`crate::real_sh_all`]) panic instead; everything a caller can get wrong from user input
/// (operator strings, tolerances, slab ranges) is reported here.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ShError {
    /// A gradient-operator string did not parse (see [`crate::GradientOperator`]).
    #[error("invalid gradient operator '{input}': {reason}")]
    ParseGradientOperator {
        /// The string as given.
        input: String,
        /// What was wrong with it.
        reason: String,
    },
    /// A Gaussian derivative width that is not a finite positive number of voxels (or is
    /// so large that the kernel would be absurd).
    #[error("gaussian sigma must be finite, positive and at most {max} voxels, got {sigma}")]
    InvalidSigma {
        /// The rejected σ.
        sigma: f64,
        /// The largest accepted σ.
        max: f64,
    },
    /// A tolerance (on the captured fraction of a transfer function's norm, see
    /// [`crate::lmax_for_tolerance`]) that is negative or not a finite number.
    #[error("tolerance must be a finite number >= 0, got {0}")]
    InvalidTolerance(f64),
    /// The tolerance cannot be met with any band limit up to the given one.
    #[error("no L <= {max_lmax} captures 1 - {tol} of the transfer function's norm")]
    ToleranceUnreachable {
        /// The requested tolerance.
        tol: f64,
        /// The largest band limit that was tried.
        max_lmax: usize,
    },
    /// A z range that is empty, reversed or outside the volume.
    #[error("invalid z range {start}..{end} for a volume with {nz} slices")]
    InvalidSlab {
        /// Range start.
        start: usize,
        /// Range end (exclusive).
        end: usize,
        /// Number of z slices of the volume.
        nz: usize,
    },
    /// A band (l, m) with |m| > l, or l beyond [`crate::MAX_LMAX`].
    #[error("invalid band (l = {l}, m = {m})")]
    InvalidBand {
        /// Degree.
        l: usize,
        /// Order.
        m: isize,
    },
    /// An output buffer of the wrong length.
    #[error("output buffer has {got} elements, expected {expected}")]
    OutputLength {
        /// Length passed in.
        got: usize,
        /// Length required.
        expected: usize,
    },
    /// Bands whose SH members are not contiguous (see [`crate::bands::fill_bands`]).
    #[error("the SH bands must be contiguous (canonical band order)")]
    BandOrder,
    /// A combined band, which is filled from its sources by the store's writer.
    #[error("a combined band is filled from the SH bands it combines, not directly")]
    CombinedBand,
    /// Voxel values whose bands no power-of-two scale keeps finite in f32.
    #[error(
        "voxel values up to {max_abs:e} are beyond any scale of the f32 transform (a non-finite \
         gradient gain: a zero or subnormal voxel spacing?)"
    )]
    ValueRange {
        /// The volume's largest |ρ|.
        max_abs: f64,
    },
    /// A gradient field larger than this machine's memory (`fvr prepare --memory SIZE` builds
    /// the bands slab by slab within a budget).
    #[error("{0}; prepare out of core instead (`fvr prepare --memory SIZE`)")]
    OutOfMemory(#[from] fvr_core::OutOfMemory),
}
