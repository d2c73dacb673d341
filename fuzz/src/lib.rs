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
