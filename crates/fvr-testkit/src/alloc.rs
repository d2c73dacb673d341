//! Counting what a piece of code allocates, for the tests that a file's header cannot force an
//! allocation (the standard "never an allocation a header can force"): a deterministic check
//! where a time limit would only be a proxy, and a flaky one on a loaded machine.
//!
//! A test binary installs [`CountingAlloc`] as its global allocator,
//!
//! ```text
//! #[global_allocator]
//! static ALLOC: fvr_testkit::CountingAlloc = fvr_testkit::CountingAlloc;
//! ```
//!
//! and wraps the call in [`allocations`], which reports the largest single request and the
//! total bytes requested by the calling thread while the call ran. Requests made on other
//! threads (a reader's own worker threads) are not counted: the bounds assert on what the
//! calling thread asks for, which is where a header's claimed size is read and trusted or not.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The system allocator, counting each thread's requests (see the module docs).
pub struct CountingAlloc;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
    static TOTAL: Cell<usize> = const { Cell::new(0) };
}

fn note(bytes: usize) {
    // `try_with`: allocations during a thread's teardown, after its locals are gone, are not
    // counted rather than aborting.
    let _ = LARGEST.try_with(|l| l.set(l.get().max(bytes)));
    let _ = TOTAL.try_with(|t| t.set(t.get().saturating_add(bytes)));
}

// SAFETY: every call is forwarded to `System` unchanged; the counting only touches
// const-initialised thread locals, which neither allocate nor unwind.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: the caller's contract is System's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: as `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: as `alloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as `alloc`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// What the calling thread requested from the allocator during one call ([`allocations`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Allocations {
    /// The largest single request, in bytes (a reallocation counts its new size).
    pub largest: usize,
    /// All requests added up, in bytes (freed memory is not subtracted).
    pub total: usize,
}

/// Runs `f` and reports what this thread requested while it ran.
///
/// Panics if [`CountingAlloc`] is not the binary's global allocator (a probe request is not
/// seen), so a test cannot pass by counting nothing.
pub fn allocations<T>(f: impl FnOnce() -> T) -> (T, Allocations) {
    let saved = (LARGEST.with(Cell::get), TOTAL.with(Cell::get));
    LARGEST.with(|l| l.set(0));
    TOTAL.with(|t| t.set(0));
    const PROBE: usize = 1 << 12;
    drop(std::hint::black_box(Vec::<u8>::with_capacity(PROBE)));
    assert!(
        LARGEST.with(Cell::get) >= PROBE,
        "fvr_testkit::CountingAlloc is not this test binary's #[global_allocator]"
    );
    LARGEST.with(|l| l.set(0));
    TOTAL.with(|t| t.set(0));
    let value = f();
    let seen = Allocations {
        largest: LARGEST.with(Cell::get),
        total: TOTAL.with(Cell::get),
    };
    LARGEST.with(|l| l.set(saved.0.max(seen.largest)));
    TOTAL.with(|t| t.set(saved.1.saturating_add(seen.total)));
    (value, seen)
}
