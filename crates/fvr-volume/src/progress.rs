//! Progress reporting of the readers (reading large files, resampling, downsampling), over
//! [`fvr_core::Progress`].
//!
//! The library never draws anything: it calls a [`Progress`] the caller supplies (the CLI's
//! progress bars). Steps that take an explicit `&dyn Progress` report to it; the readers, which
//! keep their one-argument signatures, report to the progress installed for the duration of
//! [`OpenOptions`](crate::OpenOptions)-driven opens ([`crate::open_with`]) or by
//! [`with_progress`].

use std::cell::RefCell;
use std::sync::Arc;

pub use fvr_core::progress::{NoProgress, Progress};

thread_local! {
    static CURRENT: RefCell<Option<Arc<dyn Progress + Send + Sync>>> = const { RefCell::new(None) };
}

/// Runs `f` with `p` as the thread's current progress: the readers, [`crate::dicom`] and
/// [`crate::fvol`] called inside `f` report to it. The previous one is restored afterwards,
/// even on panic.
pub fn with_progress<T>(p: Arc<dyn Progress + Send + Sync>, f: impl FnOnce() -> T) -> T {
    scoped(Some(p), f)
}

/// Runs `f` with `p` as the thread's current progress (restored afterwards, even on panic).
pub(crate) fn scoped<T>(p: Option<Arc<dyn Progress + Send + Sync>>, f: impl FnOnce() -> T) -> T {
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
