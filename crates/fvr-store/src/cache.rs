//! A bounded, thread-safe cache of decoded bricks.
//!
//! One slot per brick of a store. A hit takes the slot's read lock and clones an `Arc`; a miss
//! takes the slot's write lock, so concurrent misses on one brick decode it exactly once while
//! other bricks proceed in parallel. Recency is a global clock that advances on every miss
//! (hits only record it when it changed, which keeps the hot path free of shared writes).
//! When the decoded bytes exceed the budget the least recently used bricks are dropped until
//! 7/8 of the budget remains; a brick still referenced by a [`crate::RowRef`] stays alive until
//! that handle drops, so the budget can be exceeded by the bricks in use at that moment.

use rustfft::num_complex::Complex32;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering::Relaxed};
use std::sync::{Arc, Mutex, RwLock, TryLockError};

/// A decoded brick.
pub type BrickData = Arc<[Complex32]>;

struct Slot {
    brick: RwLock<Option<BrickData>>,
    /// Decoded bytes held (0 when empty).
    bytes: AtomicUsize,
    last_used: AtomicU64,
}

/// Counters of a cache.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheStats {
    /// Bricks decoded (checksummed and decompressed) so far.
    pub decodes: u64,
    /// Bytes those decodes produced (decoded samples).
    pub decoded_bytes: u64,
    /// Bricks dropped to stay within the budget.
    pub evictions: u64,
    /// Decoded bytes currently held.
    pub resident_bytes: usize,
    /// The budget.
    pub budget_bytes: usize,
}

/// The brick cache of one store.
pub struct BrickCache {
    slots: Box<[Slot]>,
    budget: usize,
    resident: AtomicUsize,
    clock: AtomicU64,
    decodes: AtomicU64,
    decoded_bytes: AtomicU64,
    evictions: AtomicU64,
    evicting: Mutex<()>,
}

impl BrickCache {
    /// A cache for `bricks` bricks holding at most about `budget` decoded bytes.
    pub fn new(bricks: usize, budget: usize) -> Self {
        BrickCache {
            slots: (0..bricks)
                .map(|_| Slot {
                    brick: RwLock::new(None),
                    bytes: AtomicUsize::new(0),
                    last_used: AtomicU64::new(0),
                })
                .collect(),
            budget,
            resident: AtomicUsize::new(0),
            clock: AtomicU64::new(1),
            decodes: AtomicU64::new(0),
            decoded_bytes: AtomicU64::new(0),
            evictions: AtomicU64::new(0),
            evicting: Mutex::new(()),
        }
    }

    /// The counters.
    pub fn stats(&self) -> CacheStats {
        CacheStats {
            decodes: self.decodes.load(Relaxed),
            decoded_bytes: self.decoded_bytes.load(Relaxed),
            evictions: self.evictions.load(Relaxed),
            resident_bytes: self.resident.load(Relaxed),
            budget_bytes: self.budget,
        }
    }

    /// Marks brick `brick` as used now (for callers that hold it already).
    #[inline]
    pub fn touch(&self, brick: usize) {
        self.touch_slot(&self.slots[brick]);
    }

    #[inline]
    fn touch_slot(&self, slot: &Slot) {
        let now = self.clock.load(Relaxed);
        if slot.last_used.load(Relaxed) != now {
            slot.last_used.store(now, Relaxed);
        }
    }

    /// The brick, decoded by `load` if it is not resident.
    #[inline]
    pub fn get_or_load(&self, brick: usize, load: impl FnOnce() -> BrickData) -> BrickData {
        let slot = &self.slots[brick];
        {
            let g = slot.brick.read().unwrap_or_else(|e| e.into_inner());
            if let Some(b) = g.as_ref() {
                self.touch_slot(slot);
                return b.clone();
            }
        }
        self.load_slow(brick, load)
    }

    #[cold]
    fn load_slow(&self, brick: usize, load: impl FnOnce() -> BrickData) -> BrickData {
        let slot = &self.slots[brick];
        let data = {
            let mut g = slot.brick.write().unwrap_or_else(|e| e.into_inner());
            if let Some(b) = g.as_ref() {
                self.touch_slot(slot);
                return b.clone();
            }
            let data = load();
            self.decodes.fetch_add(1, Relaxed);
            let bytes = std::mem::size_of_val::<[Complex32]>(&data);
            self.decoded_bytes.fetch_add(bytes as u64, Relaxed);
            slot.bytes.store(bytes, Relaxed);
            *g = Some(data.clone());
            self.resident.fetch_add(bytes, Relaxed);
            let now = self.clock.fetch_add(1, Relaxed) + 1;
            slot.last_used.store(now, Relaxed);
            data
        };
        if self.resident.load(Relaxed) > self.budget {
            self.evict(brick);
        }
        data
    }

    /// Drops least recently used bricks (never `keep`) until 7/8 of the budget remains.
    fn evict(&self, keep: usize) {
        let _guard = match self.evicting.try_lock() {
            Ok(g) => g,
            Err(TryLockError::Poisoned(e)) => e.into_inner(),
            Err(TryLockError::WouldBlock) => return, // another thread is evicting
        };
        let target = self.budget - self.budget / 8;
        let mut resident: Vec<(u64, usize)> = self
            .slots
            .iter()
            .enumerate()
            .filter(|&(i, s)| i != keep && s.bytes.load(Relaxed) > 0)
            .map(|(i, s)| (s.last_used.load(Relaxed), i))
            .collect();
        resident.sort_unstable();
        for (_, i) in resident {
            if self.resident.load(Relaxed) <= target {
                break;
            }
            let slot = &self.slots[i];
            let mut g = match slot.brick.try_write() {
                Ok(g) => g,
                Err(TryLockError::Poisoned(e)) => e.into_inner(),
                Err(TryLockError::WouldBlock) => continue, // being read or loaded right now
            };
            if g.take().is_some() {
                let bytes = slot.bytes.swap(0, Relaxed);
                self.resident.fetch_sub(bytes, Relaxed);
                self.evictions.fetch_add(1, Relaxed);
            }
        }
    }

    /// Drops every brick.
    pub fn clear(&self) {
        for slot in self.slots.iter() {
            let mut g = slot.brick.write().unwrap_or_else(|e| e.into_inner());
            if g.take().is_some() {
                let bytes = slot.bytes.swap(0, Relaxed);
                self.resident.fetch_sub(bytes, Relaxed);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brick(n: usize, v: f32) -> BrickData {
        vec![Complex32::new(v, 0.0); n].into()
    }

    #[test]
    fn loads_once_and_stays_within_budget() {
        // Each brick is 100 values = 800 bytes; a budget of 2000 holds two.
        let c = BrickCache::new(10, 2000);
        for round in 0..3 {
            for b in 0..2 {
                let d = c.get_or_load(b, || brick(100, b as f32));
                assert_eq!(d[0].re, b as f32, "round {round}");
            }
        }
        assert_eq!(c.stats().decodes, 2);
        for b in 2..10 {
            c.get_or_load(b, || brick(100, b as f32));
            assert!(c.stats().resident_bytes <= 2000);
        }
        assert_eq!(c.stats().decodes, 10);
        assert!(c.stats().evictions >= 7);
        // The most recent brick survived.
        c.get_or_load(9, || panic!("brick 9 should be resident"));
    }

    #[test]
    fn concurrent_misses_decode_once() {
        let c = BrickCache::new(4, 1 << 20);
        std::thread::scope(|s| {
            for _ in 0..8 {
                s.spawn(|| {
                    for b in 0..4 {
                        c.get_or_load(b, || {
                            std::thread::sleep(std::time::Duration::from_millis(2));
                            brick(10, 1.0)
                        });
                    }
                });
            }
        });
        assert_eq!(c.stats().decodes, 4);
    }
}
