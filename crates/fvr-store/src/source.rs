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

/// The crate's only `unsafe`: mapping a store file.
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
