//! The one progress-reporting interface of every long step (reading large files, resampling,
//! the transform and brick encoding of a prepare).
//!
//! The libraries never draw anything: they call a [`Progress`] the caller supplies (the CLI's
//! progress bars, or its plain periodic lines when stderr is not a terminal). Steps may report
//! from several threads at once, so a receiver shared with them is `Sync`.

/// Receives progress reports. Every method has an empty default, so an implementation only
/// overrides what it shows.
pub trait Progress {
    /// A step named `what` starts; `total` is its amount of work (bytes, voxels, slices — the
    /// unit is the step's), 0 if unknown.
    fn begin(&self, what: &str, total: u64) {
        let _ = (what, total);
    }
    /// `n` more units of the current step are done.
    fn advance(&self, n: u64) {
        let _ = n;
    }
    /// The current step is over.
    fn end(&self) {}
}

/// A [`Progress`] that ignores everything.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoProgress;

impl Progress for NoProgress {}
