//! Atomic file replacement: write to a temporary file in the destination
//! directory, sync, rename over the destination.

use std::ffi::OsString;
use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::ExrError;

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// Removes the temporary file when dropped, unless disarmed (also on panic).
struct TempGuard(Option<PathBuf>);

impl Drop for TempGuard {
    fn drop(&mut self) {
        if let Some(path) = self.0.take() {
            let _ = fs::remove_file(path);
        }
    }
}

/// The temporary name used for `path`: `.<file name>.<pid>-<n>.tmp` in the
/// same directory, so that the final rename never crosses file systems.
fn temp_path(path: &Path) -> Result<PathBuf, ExrError> {
    let Some(file_name) = path.file_name() else {
        return Err(ExrError::io(
            path,
            "output path has no file name",
            std::io::Error::from(std::io::ErrorKind::InvalidInput),
        ));
    };
    let dir = match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    };
    let mut name = OsString::from(".");
    name.push(file_name);
    name.push(format!(
        ".{}-{}.tmp",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    Ok(dir.join(name))
}

/// Runs `write` on a buffered temporary file next to `path`, then syncs it
/// and renames it to `path`. On any error (or panic) the temporary file is
/// removed and `path` is untouched.
pub(crate) fn write_atomically<F>(path: &Path, write: F) -> Result<(), ExrError>
where
    F: FnOnce(&mut BufWriter<File>) -> Result<(), ExrError>,
{
    let temp = temp_path(path)?;
    let file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&temp)
        .map_err(|e| ExrError::io(path, "cannot create temporary file", e))?;
    let mut guard = TempGuard(Some(temp.clone()));

    let mut writer = BufWriter::with_capacity(1 << 16, file);
    write(&mut writer)?;
    writer
        .flush()
        .map_err(|e| ExrError::io(path, "cannot write", e))?;
    let file = writer
        .into_inner()
        .map_err(|e| ExrError::io(path, "cannot write", e.into_error()))?;
    file.sync_all()
        .map_err(|e| ExrError::io(path, "cannot sync", e))?;
    drop(file);

    fs::rename(&temp, path)
        .map_err(|e| ExrError::io(path, "cannot rename temporary file into place", e))?;
    guard.0 = None;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_path_is_hidden_sibling() {
        let t = temp_path(Path::new("/a/b/out.exr")).unwrap();
        assert_eq!(t.parent(), Some(Path::new("/a/b")));
        let name = t.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            name.starts_with(".out.exr.") && name.ends_with(".tmp"),
            "{name}"
        );

        let t = temp_path(Path::new("out.exr")).unwrap();
        assert_eq!(t.parent(), Some(Path::new(".")));
        assert!(temp_path(Path::new("/")).is_err());
    }
}
