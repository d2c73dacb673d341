//! fvr-view: the logic of `fvr view`, the interactive viewer, independent of any window.
//!
//! - [`view`]: what is shown — an arcball camera about the volume's centre, the zoom (the
//!   pixel side), a display pan, the mode with its k, L and light, window/level and gamma.
//! - [`event`]: input events, what each does, and the replay format (`formats/replay.md`).
//! - [`schedule`]: progressive quality — draft frames while the view changes, the still
//!   setting (exact by default) once it is still, on worker threads fed by one-slot mailboxes
//!   (a late frame is dropped, not queued, and input never waits for a render).
//! - [`log`]: the frame log line and the paste-back `fvr render` command line.
//! - [`session`]: the running viewer: stores obtained as `fvr render` obtains them, on a
//!   background thread; the workers; saving a view as `fvr render` would write it; the
//!   framebuffer a window shows.
//!
//! A window (the CLI's, over `minifb`) feeds [`session::Session::input`] and shows what
//! [`session::Session::compose`] paints; the tests drive the same calls without one.

pub mod event;
pub mod log;
pub mod schedule;
pub mod session;
pub mod view;

pub use event::{Event, Key, Pointer, Replay, ReplayError};
pub use log::{field, render_command, FrameLog};
pub use schedule::{DraftScale, Mailbox, Request, Scheduler, Tier};
pub use session::{save_view, spectra_options, Session, SessionOptions, Tick};
pub use view::{Degree, Display, ViewState};
