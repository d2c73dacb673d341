//! Shared helpers for the fuzz targets: inputs are written to a reused file in a
//! per-process temp folder so the parsers (which take paths) see them.

use std::path::PathBuf;

/// Inputs above this size are skipped: the parsers' allocation bounds are tested elsewhere.
pub const MAX_INPUT: usize = 1 << 20;

/// Writes `data` to `<temp>/fvr-fuzz-<pid>/input.<ext>` (the same name every call) and
/// returns its path, or `None` if the input is too large or the write failed.
pub fn input_file(data: &[u8], ext: &str) -> Option<PathBuf> {
    if data.len() > MAX_INPUT {
        return None;
    }
    let dir = std::env::temp_dir().join(format!("fvr-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).ok()?;
    let path = dir.join(format!("input.{ext}"));
    std::fs::write(&path, data).ok()?;
    Some(path)
}

/// Splits `data` into files (each a little-endian u16 length, then that many bytes; a short
/// last piece takes what is left; at most 8 files) written as `<temp>/fvr-fuzz-<pid>/series/
/// NN` after emptying the folder, and returns the folder, or `None` if the input is too large
/// or a write failed. A DICOM series fuzz input is its slices this way.
pub fn input_dir(data: &[u8]) -> Option<PathBuf> {
    if data.len() > MAX_INPUT {
        return None;
    }
    let dir = std::env::temp_dir()
        .join(format!("fvr-fuzz-{}", std::process::id()))
        .join("series");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).ok()?;
    let mut rest = data;
    for i in 0..8 {
        if rest.len() < 2 {
            break;
        }
        let n = (u16::from_le_bytes([rest[0], rest[1]]) as usize).min(rest.len() - 2);
        std::fs::write(dir.join(format!("{i:02}")), &rest[2..2 + n]).ok()?;
        rest = &rest[2 + n..];
    }
    Some(dir)
}

/// Largest single allocation a fuzz target may make: 512 MiB. Inputs are at most 64 KiB (see
/// `tools/fuzz.sh`), and the largest legitimate buffer they can describe is a gzip stream's
/// ≤ 1032:1 expansion decoded to f32 (≈ 270 MB); anything above is an allocation a header
/// forced, and aborts so that libFuzzer saves the input (its own `-malloc_limit_mb` needs a
/// sanitizer runtime, which `--sanitizer none` leaves out).
pub const MAX_ALLOCATION: usize = 512 << 20;

struct Bounded;

fn check(size: usize) {
    if size > MAX_ALLOCATION {
        use std::io::Write;
        // Stderr is unbuffered: this writes without allocating.
        let _ = std::io::stderr().write_all(b"fvr-fuzz: an allocation above 512 MiB\n");
        std::process::abort();
    }
}

// SAFETY: every call is forwarded unchanged to the system allocator after the size check.
unsafe impl std::alloc::GlobalAlloc for Bounded {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        check(layout.size());
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: std::alloc::Layout) -> *mut u8 {
        check(layout.size());
        unsafe { std::alloc::System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new: usize) -> *mut u8 {
        check(new);
        unsafe { std::alloc::System.realloc(ptr, layout, new) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Bounded = Bounded;
