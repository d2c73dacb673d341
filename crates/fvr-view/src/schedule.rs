//! Progressive quality: draft frames while the input changes the view, and, once it has been
//! still for a moment, the same view at the still setting (exact by default) — each on a
//! worker thread of its own, fed through a one-slot mailbox, so that input is never blocked
//! and a frame that is late is dropped, not queued.
//!
//! [`Scheduler`] decides, without threads or a clock of its own (the caller passes the time),
//! what to render and which finished frame to show; [`Mailbox`] is the one-slot hand-over.

use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

/// The viewer's two settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Tier {
    /// While the view changes: the draft setting, at a coarser pixel when needed to keep the
    /// frame rate ([`DraftScale`]).
    Draft,
    /// When the input is still: the setting asked for, at the framebuffer's own grid.
    Still,
}

impl Tier {
    pub fn name(self) -> &'static str {
        match self {
            Tier::Draft => "draft",
            Tier::Still => "still",
        }
    }
}

/// Default time the view must stay unchanged before the still frame is asked for.
pub const DEFAULT_SETTLE: Duration = Duration::from_millis(40);

/// Default frame time a draft frame is held to: 60 frames per second with room for the
/// tone mapping and the window's update.
pub const DEFAULT_DRAFT_BUDGET_MS: f64 = 12.0;

/// The coarsest draft: pixels this many times the framebuffer's.
pub const MAX_DRAFT_SCALE: usize = 6;

/// Picks the draft frames' pixel scale from their measured render times: the cost of a frame
/// goes with its pixel count, so a frame of `t` ms at scale `s` predicts `t·s²/s'²` at `s'`;
/// the smallest scale predicted within the budget is taken, from a running mean of the
/// framebuffer-scale cost (so one slow frame does not flip it).
#[derive(Clone, Debug, PartialEq)]
pub struct DraftScale {
    pub budget_ms: f64,
    /// Running mean of the cost of a full-size draft frame (ms), None before the first.
    full_ms: Option<f64>,
    scale: usize,
}

impl DraftScale {
    pub fn new(budget_ms: f64) -> DraftScale {
        DraftScale {
            budget_ms,
            full_ms: None,
            scale: 1,
        }
    }

    /// The scale of the next draft frame.
    pub fn scale(&self) -> usize {
        self.scale
    }

    /// Records a draft frame of `ms` rendered at `scale`.
    pub fn record(&mut self, scale: usize, ms: f64) {
        let s = scale.max(1) as f64;
        let full = ms * s * s;
        let mean = match self.full_ms {
            None => full,
            Some(m) => 0.7 * m + 0.3 * full,
        };
        self.full_ms = Some(mean);
        self.scale = (1..=MAX_DRAFT_SCALE)
            .find(|&s| mean / (s * s) as f64 <= self.budget_ms)
            .unwrap_or(MAX_DRAFT_SCALE);
    }
}

/// A render the scheduler asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Request {
    /// The view's generation (every change makes a new one).
    pub generation: u64,
    pub tier: Tier,
    /// Pixel scale against the framebuffer (1 for still frames).
    pub scale: usize,
}

/// What is on screen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shown {
    pub generation: u64,
    pub tier: Tier,
}

/// The decisions of progressive quality (see the module docs).
#[derive(Clone, Debug)]
pub struct Scheduler {
    settle: Duration,
    generation: u64,
    /// When the view last changed (None: never, the first view, asked for at once).
    changed_at: Option<Instant>,
    draft_asked: Option<u64>,
    still_asked: Option<u64>,
    shown: Option<Shown>,
    pub draft: DraftScale,
}

impl Scheduler {
    pub fn new(settle: Duration, draft_budget_ms: f64) -> Scheduler {
        Scheduler {
            settle,
            generation: 0,
            changed_at: None,
            draft_asked: None,
            still_asked: None,
            shown: None,
            draft: DraftScale::new(draft_budget_ms),
        }
    }

    /// The current view's generation.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// When the view last changed.
    pub fn changed_at(&self) -> Option<Instant> {
        self.changed_at
    }

    /// What is on screen.
    pub fn shown(&self) -> Option<Shown> {
        self.shown
    }

    /// The view changed at `now` (a drag, zoom, key): a new generation.
    pub fn changed(&mut self, now: Instant) {
        self.generation += 1;
        self.changed_at = Some(now);
    }

    /// Forgets what was asked and shown (the spectra changed: a mode's store became ready),
    /// so the current view is asked for again.
    pub fn restart(&mut self) {
        self.draft_asked = None;
        self.still_asked = None;
        self.shown = None;
    }

    /// The renders to ask for at `now`: a draft of a view that changed since the last draft
    /// asked for, and the still frame of a view unchanged for the settle time (the first view
    /// at once), each once per generation.
    pub fn poll(&mut self, now: Instant) -> Vec<Request> {
        let g = self.generation;
        let mut out = Vec::new();
        let moving = self.changed_at.is_some();
        if moving && self.draft_asked != Some(g) {
            self.draft_asked = Some(g);
            out.push(Request {
                generation: g,
                tier: Tier::Draft,
                scale: self.draft.scale(),
            });
        }
        let settled = self
            .changed_at
            .is_none_or(|t| now.saturating_duration_since(t) >= self.settle);
        if settled && self.still_asked != Some(g) {
            self.still_asked = Some(g);
            out.push(Request {
                generation: g,
                tier: Tier::Still,
                scale: 1,
            });
        }
        out
    }

    /// When the still frame of the current view will be asked for, if it has not been (the
    /// caller may sleep until then).
    pub fn still_due(&self) -> Option<Instant> {
        if self.still_asked == Some(self.generation) {
            return None;
        }
        Some(
            self.changed_at
                .map_or_else(Instant::now, |t| t + self.settle),
        )
    }

    /// Whether a finished frame of `generation` and `tier` is shown: a still frame only of the
    /// current view (a stale one is dropped); a draft frame when it is newer than what is on
    /// screen, and never over the still frame of its own view or a later one. Shown frames
    /// become [`Scheduler::shown`].
    pub fn accept(&mut self, generation: u64, tier: Tier) -> bool {
        let ok = match (tier, self.shown) {
            (Tier::Still, _) => generation == self.generation,
            (Tier::Draft, None) => true,
            (Tier::Draft, Some(s)) => generation > s.generation,
        };
        if ok {
            self.shown = Some(Shown { generation, tier });
        }
        ok
    }
}

/// A one-slot hand-over between threads: [`Mailbox::put`] replaces what has not been taken
/// (counted as dropped), [`Mailbox::take`] waits for the next item.
#[derive(Debug, Default)]
pub struct Mailbox<T> {
    slot: Mutex<Slot<T>>,
    ready: Condvar,
}

#[derive(Debug)]
struct Slot<T> {
    item: Option<T>,
    closed: bool,
    dropped: u64,
}

impl<T> Default for Slot<T> {
    fn default() -> Self {
        Slot {
            item: None,
            closed: false,
            dropped: 0,
        }
    }
}

impl<T> Mailbox<T> {
    pub fn new() -> Mailbox<T> {
        Mailbox {
            slot: Mutex::new(Slot::default()),
            ready: Condvar::new(),
        }
    }

    /// Leaves `item` for the taker, dropping an item not yet taken (returns whether one was).
    pub fn put(&self, item: T) -> bool {
        let mut s = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        let replaced = s.item.replace(item).is_some();
        if replaced {
            s.dropped += 1;
        }
        self.ready.notify_one();
        replaced
    }

    /// The next item; None once closed (after the item left, if any, is taken).
    pub fn take(&self) -> Option<T> {
        let mut s = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if let Some(item) = s.item.take() {
                return Some(item);
            }
            if s.closed {
                return None;
            }
            s = self.ready.wait(s).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// Items replaced before they were taken.
    pub fn dropped(&self) -> u64 {
        self.slot.lock().unwrap_or_else(|e| e.into_inner()).dropped
    }

    /// No more items: the taker's next [`Mailbox::take`] returns None.
    pub fn close(&self) {
        let mut s = self.slot.lock().unwrap_or_else(|e| e.into_inner());
        s.closed = true;
        s.item = None;
        self.ready.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn the_first_view_is_asked_still_at_once_without_a_draft() {
        let t0 = Instant::now();
        let mut s = Scheduler::new(40 * MS, 12.0);
        let r = s.poll(t0);
        assert_eq!(r.len(), 1);
        assert_eq!((r[0].tier, r[0].scale), (Tier::Still, 1));
        assert!(s.poll(t0 + 100 * MS).is_empty(), "asked once");
        assert!(s.accept(0, Tier::Still));
    }

    #[test]
    fn drafts_while_moving_then_the_still_frame_after_the_settle_time() {
        let t0 = Instant::now();
        let mut s = Scheduler::new(40 * MS, 12.0);
        s.poll(t0);
        for i in 1..=10 {
            let t = t0 + (8 * i) * MS;
            s.changed(t);
            let r = s.poll(t);
            assert_eq!(r.len(), 1, "only a draft while moving");
            assert_eq!((r[0].tier, r[0].generation), (Tier::Draft, i as u64));
        }
        let last = t0 + 80 * MS;
        assert!(s.poll(last + 39 * MS).is_empty(), "not settled yet");
        assert!(s.still_due() == Some(last + 40 * MS));
        let r = s.poll(last + 40 * MS);
        assert_eq!((r[0].tier, r[0].generation), (Tier::Still, 10));
        assert_eq!(s.still_due(), None);
    }

    #[test]
    fn stale_still_frames_are_dropped_and_old_drafts_never_cover_newer_frames() {
        let t0 = Instant::now();
        let mut s = Scheduler::new(40 * MS, 12.0);
        s.poll(t0);
        s.changed(t0 + MS); // generation 1
        assert!(
            !s.accept(0, Tier::Still),
            "the first view's still frame came too late"
        );
        assert!(
            s.accept(0, Tier::Draft),
            "a draft of an older view beats an empty screen"
        );
        s.changed(t0 + 2 * MS); // generation 2
        assert!(s.accept(1, Tier::Draft));
        assert!(!s.accept(1, Tier::Draft), "nothing new");
        assert!(s.accept(2, Tier::Still));
        assert!(
            !s.accept(2, Tier::Draft),
            "never over the still frame of its own view"
        );
        assert_eq!(
            s.shown(),
            Some(Shown {
                generation: 2,
                tier: Tier::Still
            })
        );
        s.restart();
        assert_eq!(
            s.poll(t0 + 100 * MS).len(),
            2,
            "the view is asked for again"
        );
    }

    #[test]
    fn the_draft_scale_keeps_the_budget() {
        let mut d = DraftScale::new(12.0);
        assert_eq!(d.scale(), 1);
        d.record(1, 10.0);
        assert_eq!(d.scale(), 1);
        d.record(1, 40.0); // mean 19 ms full size: scale 2 predicts 4.75 ms
        assert_eq!(d.scale(), 2);
        for _ in 0..20 {
            d.record(2, 1.0); // full size 4 ms
        }
        assert_eq!(d.scale(), 1);
        d.record(1, 1e6);
        assert_eq!(d.scale(), MAX_DRAFT_SCALE);
    }

    #[test]
    fn a_mailbox_keeps_only_the_latest_item() {
        let m = Arc::new(Mailbox::new());
        assert!(!m.put(1));
        assert!(m.put(2));
        assert!(m.put(3));
        assert_eq!(m.dropped(), 2);
        assert_eq!(m.take(), Some(3));
        let m2 = m.clone();
        let t = std::thread::spawn(move || {
            let mut got = Vec::new();
            while let Some(v) = m2.take() {
                got.push(v);
            }
            got
        });
        m.put(4);
        std::thread::sleep(Duration::from_millis(20));
        m.close();
        let got = t.join().unwrap();
        assert!(got.is_empty() || got == vec![4], "{got:?}");
    }
}
