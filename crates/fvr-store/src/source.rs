//! Where a store's bytes come from: a memory-mapped file, or memory (tests, small stores).

use crate::error::{Result, StoreError};
use std::path::{Path, PathBuf};

/// Read access to the bytes of a whole store.
pub trait ByteSource: Send + Sync {
    /// All bytes of the store.
    fn bytes(&self) -> &[u8];
    /// What to call the source in error messages (a path, or a name).
    fn name(&self) -> String;
    /// Hints that bytes `offset..offset + len` will be read soon (a memory map starts reading
    /// them from disk in one request instead of page fault by page fault).
    fn prefetch(&self, _offset: usize, _len: usize) {}
    /// Says that bytes `offset..offset + len` were read and are not needed again soon: a
    /// memory map drops its pages of them from the process (the kernel's page cache keeps
    /// them, so a later read is a minor fault, not a disk read). Decoded bricks are held in
    /// the brick cache, within its budget; without this their mapped bytes would stay
    /// resident beside them and a render of a store larger than `--memory` would peak at the
    /// budget plus every brick it read.
    fn release(&self, _offset: usize, _len: usize) {}
}

/// A store file mapped read-only into memory: bricks are paged in on first touch and dropped
/// by the kernel under memory pressure, so a store larger than RAM can be read.
pub struct MmapSource {
    map: memmap2::Mmap,
    path: PathBuf,
}

impl MmapSource {
    /// Maps `path` read-only.
    pub fn open(path: &Path) -> Result<Self> {
        let file = std::fs::File::open(path).map_err(|e| StoreError::io(path, e))?;
        let map = map_read_only(&file).map_err(|e| StoreError::io(path, e))?;
        Ok(MmapSource {
            map,
            path: path.to_path_buf(),
        })
    }

    /// The mapped file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The crate's `unsafe` (with [`drop_pages`]): mapping a store file.
///
/// # Safety
///
/// `memmap2::Mmap::map` is unsafe because the mapped bytes may change, or the mapping may
/// fault (SIGBUS), if the file is modified or truncated while mapped, in or out of process.
/// Store files are written once under a temporary name and renamed into place when complete
/// (see `writer::write_atomically`); no fvr code ever writes to, truncates or extends a file
/// after that rename, and replacing a store (a concurrent `prepare` of the same key, `fvr
/// cache gc`) renames or unlinks the directory entry, which leaves an existing mapping of the
/// old inode intact. What remains is outside code truncating the file in place — the same
/// hazard any reader of a memory-mapped file accepts. Every read of the mapping is bounds-
/// checked against its length, and every brick is checksummed before it is decoded, so
/// altered contents are detected rather than trusted.
fn map_read_only(file: &std::fs::File) -> std::io::Result<memmap2::Mmap> {
    // SAFETY: see the function's documentation above.
    let map = unsafe { memmap2::Mmap::map(file)? };
    Ok(map)
}

/// `madvise(MADV_DONTNEED)` on the pages of `map` that overlap `offset..offset + len`.
///
/// # Safety
///
/// `MADV_DONTNEED` is an "unchecked" advice in memmap2 because on a private mapping it
/// discards pages the process has modified, which would change bytes a reference still sees.
/// This mapping is read-only (`memmap2::Mmap`, `PROT_READ`): no page of it was ever modified,
/// so a dropped page reads back, on its next touch, exactly the file's bytes it held — the
/// bytes any slice of the mapping sees do not change. (The file itself is never modified
/// while mapped: see [`map_read_only`].)
#[cfg(unix)]
fn drop_pages(map: &memmap2::Mmap, offset: usize, len: usize) {
    let len = len.min(map.len().saturating_sub(offset));
    if len == 0 {
        return;
    }
    // SAFETY: see the function's documentation above. A refusal changes nothing but memory.
    let _ = unsafe { map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, offset, len) };
}

impl ByteSource for MmapSource {
    fn bytes(&self) -> &[u8] {
        &self.map
    }

    fn name(&self) -> String {
        self.path.display().to_string()
    }

    fn prefetch(&self, offset: usize, len: usize) {
        // A hint: a refusal changes nothing but speed.
        #[cfg(unix)]
        let _ = self.map.advise_range(
            memmap2::Advice::WillNeed,
            offset,
            len.min(self.map.len() - offset),
        );
        #[cfg(not(unix))]
        let _ = (offset, len);
    }

    fn release(&self, offset: usize, len: usize) {
        #[cfg(unix)]
        drop_pages(&self.map, offset, len);
        #[cfg(not(unix))]
        let _ = (offset, len);
    }
}

/// A store held in memory.
pub struct MemSource {
    data: Vec<u8>,
    name: String,
}

impl MemSource {
    pub fn new(data: Vec<u8>, name: impl Into<String>) -> Self {
        MemSource {
            data,
            name: name.into(),
        }
    }
}

impl ByteSource for MemSource {
    fn bytes(&self) -> &[u8] {
        &self.data
    }

    fn name(&self) -> String {
        self.name.clone()
    }
}
