//! The one atomic file writer: every file fvr creates (volume stores, spectrum stores, EXR
//! and PNG images, converted scans) is written through [`write_atomically`], so a reader
//! never sees a half-written file under the final name.
//!
//! 1. The content goes to a temporary file in the destination's directory (so the rename
//!    never crosses file systems), named by [`temp_name`]: hidden (leading dot), carrying
//!    [`TEMP_MARKER`], unique per process, time and call, and never ending in the final
//!    extension, so no lookup mistakes it for a finished file.
//! 2. It is flushed and fsynced, renamed over the destination, and the directory is fsynced
//!    so the rename itself is durable.
//! 3. On any error, and on a panic inside the writing closure, the temporary file is removed
//!    and the destination is untouched.

use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Marker in every temporary name (what `fvr cache gc` looks for).
pub const TEMP_MARKER: &str = ".tmp-";

/// An I/O failure of the writer itself (creating, flushing, syncing or renaming), naming
/// the file it concerns.
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot {what}: {source}", path.display())]
pub struct AtomicWriteError {
    /// The destination (the file the user asked for, not the temporary name).
    pub path: PathBuf,
    /// What failed: `create the temporary file`, `write`, `sync`, `rename into place`.
    pub what: &'static str,
    #[source]
    pub source: std::io::Error,
}

/// The temporary name `path` is written under: `.NAME.tmp-PID-NANOS-N` beside it.
pub fn temp_name(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let file = path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    let name = format!(
        ".{file}{TEMP_MARKER}{}-{nanos}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    );
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    dir.join(name)
}

/// Removes the temporary file when dropped unless disarmed (so also on panic).
struct TempGuard(Option<PathBuf>);

impl Drop for TempGuard {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = fs::remove_file(p);
        }
    }
}

/// Creates `path` atomically: `write` fills a buffered temporary file beside it, which is
/// flushed, fsynced and renamed over `path` only if `write` succeeded; then the directory is
/// fsynced. On error (the closure's, or the writer's own as [`AtomicWriteError`] converted
/// into `E`) or panic, `path` is untouched and the temporary file is gone.
pub fn write_atomically<T, E>(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<T, E>,
) -> Result<T, E>
where
    E: From<AtomicWriteError>,
{
    let fail = |path: &Path, what, source| AtomicWriteError {
        path: path.to_path_buf(),
        what,
        source,
    };
    if path.file_name().is_none() {
        return Err(fail(
            path,
            "write a file without a name",
            std::io::Error::from(std::io::ErrorKind::InvalidInput),
        )
        .into());
    }
    let tmp = temp_name(path);
    let file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(|e| fail(path, "create the temporary file", e))?;
    let mut guard = TempGuard(Some(tmp.clone()));
    let mut buf = BufWriter::with_capacity(1 << 20, file);
    let value = write(&mut buf)?;
    buf.flush().map_err(|e| fail(path, "write", e))?;
    let file = buf
        .into_inner()
        .map_err(|e| fail(path, "write", e.into_error()))?;
    file.sync_all().map_err(|e| fail(path, "sync", e))?;
    drop(file);
    fs::rename(&tmp, path).map_err(|e| fail(path, "rename into place", e))?;
    guard.0 = None;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    // Makes the rename durable; not every platform can open a directory.
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("fvr-core-atomic-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        fs::create_dir_all(&d).unwrap();
        d
    }

    fn listing(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn names_are_hidden_unique_siblings() {
        let a = temp_name(Path::new("/a/b/out.fvrs"));
        let b = temp_name(Path::new("/a/b/out.fvrs"));
        assert_ne!(a, b);
        assert_eq!(a.parent(), Some(Path::new("/a/b")));
        let n = a.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            n.starts_with(".out.fvrs.tmp-") && !n.ends_with(".fvrs"),
            "{n}"
        );
        assert_eq!(temp_name(Path::new("x.exr")).parent(), Some(Path::new(".")));
    }

    #[test]
    fn success_error_and_panic() {
        let d = scratch("cases");
        let out = d.join("f.bin");
        fs::write(&out, b"old").unwrap();
        // An error leaves the old file and no temporary.
        let r: Result<(), AtomicWriteError> = write_atomically(&out, |w| {
            w.write_all(b"partial").unwrap();
            Err(AtomicWriteError {
                path: out.clone(),
                what: "test",
                source: std::io::Error::other("boom"),
            })
        });
        assert!(r.is_err());
        assert_eq!(fs::read(&out).unwrap(), b"old");
        assert_eq!(listing(&d), vec!["f.bin"]);
        // A panic too.
        let p = std::panic::catch_unwind(|| {
            let _: Result<(), AtomicWriteError> = write_atomically(&out, |w| {
                w.write_all(b"partial").unwrap();
                panic!("inside the writer")
            });
        });
        assert!(p.is_err());
        assert_eq!(listing(&d), vec!["f.bin"]);
        // Success replaces it.
        let n: Result<u8, AtomicWriteError> = write_atomically(&out, |w| {
            w.write_all(b"new").unwrap();
            Ok(7)
        });
        assert_eq!(n.unwrap(), 7);
        assert_eq!(fs::read(&out).unwrap(), b"new");
        assert_eq!(listing(&d), vec!["f.bin"]);
        // A missing directory is an error naming the temporary file.
        let e = write_atomically::<(), AtomicWriteError>(&d.join("no/x"), |_| Ok(())).unwrap_err();
        assert!(
            e.to_string().contains("cannot create the temporary file"),
            "{e}"
        );
        fs::remove_dir_all(&d).unwrap();
    }
}
