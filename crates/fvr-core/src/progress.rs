//! The one progress-reporting interface of every long step (reading large files, resampling,
//! the transform and brick encoding of a prepare).
//!
//! The libraries never draw anything: they call a [`Progress`] the caller supplies (the CLI's
//! progress bars, or its plain periodic lines when stderr is not a terminal). Steps may report
//! from several threads at once, so a receiver shared with them is `Sync`.
//!
//! Steps that take an explicit `&dyn Progress` report to it; code that keeps a plain
//! signature (the volume readers, the atomic writer's flush to disk) reports to the thread's
//! current progress, installed for the duration of a call by [`with_progress`], through a
//! [`Step`].

use std::cell::RefCell;
use std::sync::Arc;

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

thread_local! {
    static CURRENT: RefCell<Option<Arc<dyn Progress + Send + Sync>>> = const { RefCell::new(None) };
}

/// Runs `f` with `p` as the thread's current progress: the [`Step`]s begun inside `f` on this
/// thread report to it. The previous one is restored afterwards, even on panic.
pub fn with_progress<T>(p: Arc<dyn Progress + Send + Sync>, f: impl FnOnce() -> T) -> T {
    scoped(Some(p), f)
}

/// Runs `f` with `p` (or none) as the thread's current progress, restored afterwards, even on
/// panic.
pub fn scoped<T>(p: Option<Arc<dyn Progress + Send + Sync>>, f: impl FnOnce() -> T) -> T {
    struct Restore(Option<Arc<dyn Progress + Send + Sync>>);
    impl Drop for Restore {
        fn drop(&mut self) {
            let old = self.0.take();
            CURRENT.with(|c| *c.borrow_mut() = old);
        }
    }
    let old = CURRENT.with(|c| c.replace(p));
    let _restore = Restore(old);
    f()
}

/// The thread's current progress, if any.
pub fn current() -> Option<Arc<dyn Progress + Send + Sync>> {
    CURRENT.with(|c| c.borrow().clone())
}

/// Reports to the current progress (if any) for the lifetime of the value.
pub struct Step(Option<Arc<dyn Progress + Send + Sync>>);

impl Step {
    pub fn begin(what: &str, total: u64) -> Step {
        let p = current();
        if let Some(p) = &p {
            p.begin(what, total);
        }
        Step(p)
    }

    pub fn advance(&self, n: u64) {
        if let Some(p) = &self.0 {
            p.advance(n);
        }
    }
}

impl Drop for Step {
    fn drop(&mut self) {
        if let Some(p) = &self.0 {
            p.end();
        }
    }
}
