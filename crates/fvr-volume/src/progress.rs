//! Progress reporting of the readers (reading large files, resampling, downsampling), over
//! [`fvr_core::Progress`].
//!
//! The library never draws anything: it calls a [`Progress`] the caller supplies (the CLI's
//! progress bars). Steps that take an explicit `&dyn Progress` report to it; the readers, which
//! keep their one-argument signatures, report to the progress installed for the duration of
//! [`OpenOptions`](crate::OpenOptions)-driven opens ([`crate::open_with`]) or by
//! [`with_progress`]. The registry is [`fvr_core::progress`]'s, re-exported here: the other
//! libraries' steps (the atomic writer's flush to disk) report to the same one.

pub(crate) use fvr_core::progress::scoped;
pub use fvr_core::progress::{current, with_progress, NoProgress, Progress, Step};
