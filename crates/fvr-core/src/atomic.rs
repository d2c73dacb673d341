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
use std::sync::Mutex;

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

/// The process id in a temporary name of [`temp_name`]'s form (`.NAME.tmp-PID-NANOS-N`; also
/// `.NAME.tmp-PID-NANOS`, the out-of-core scratch files' form).
pub fn temp_pid(name: &str) -> Option<u32> {
    if !name.starts_with('.') {
        return None;
    }
    let at = name.rfind(TEMP_MARKER)?;
    let mut parts = name[at + TEMP_MARKER.len()..].split('-');
    let pid = parts.next()?.parse().ok()?;
    // NANOS (and N) follow, digits.
    let rest: Vec<&str> = parts.collect();
    ((1..=2).contains(&rest.len())
        && rest
            .iter()
            .all(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit())))
    .then_some(pid)
}

/// Whether process `pid` is alive on this machine: `Some(true)` or `Some(false)` where that
/// can be told (Linux: `/proc/PID`; other Unix systems: `kill(pid, 0)`, [`signal_probe`]),
/// `None` elsewhere. A pid reused by another process counts as alive, which only ever keeps a
/// stale file, never removes a live one.
pub fn process_alive(pid: u32) -> Option<bool> {
    if pid == std::process::id() {
        return Some(true);
    }
    if cfg!(target_os = "linux") {
        return Some(Path::new("/proc").join(pid.to_string()).exists());
    }
    #[cfg(unix)]
    {
        signal_probe(pid)
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// Liveness by `kill(pid, 0)`, which sends nothing: success or EPERM (alive, another user's)
/// is `Some(true)`, ESRCH (no such process) `Some(false)`; a pid beyond `pid_t` or another
/// error `None`.
#[cfg(unix)]
pub fn signal_probe(pid: u32) -> Option<bool> {
    let pid = libc::pid_t::try_from(pid).ok().filter(|&p| p > 0)?;
    // SAFETY: signal 0 performs only the existence and permission checks; nothing is sent.
    if unsafe { libc::kill(pid, 0) } == 0 {
        return Some(true);
    }
    match std::io::Error::last_os_error().raw_os_error() {
        Some(libc::EPERM) => Some(true),
        Some(libc::ESRCH) => Some(false),
        _ => None,
    }
}

/// Removes the temporary files of `path` ([`temp_name`]s beside it) left by processes that are
/// no longer alive — a writer killed before its rename — and returns how many it removed.
/// Temporary files of live processes (another fvr writing the same output now) are kept,
/// and nothing is removed where liveness cannot be told.
pub fn remove_dead_temps(path: &Path) -> usize {
    let Some(file) = path.file_name().map(|f| f.to_string_lossy().into_owned()) else {
        return 0;
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let prefix = format!(".{file}{TEMP_MARKER}");
    let Ok(entries) = fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !name.starts_with(&prefix) {
            continue;
        }
        let dead = temp_pid(&name).and_then(process_alive) == Some(false);
        if dead && fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// The temporary files this process is writing now, and whether it has abandoned its writes
/// ([`abandon_temps`]).
struct Live {
    temps: Vec<PathBuf>,
    abandoned: bool,
}

static LIVE: Mutex<Live> = Mutex::new(Live {
    temps: Vec::new(),
    abandoned: false,
});

fn live() -> std::sync::MutexGuard<'static, Live> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

/// For a process about to end while other threads may still be writing (a viewer window
/// closed while a store is prepared): removes the temporary files of every write in progress
/// and makes every later [`write_atomically`] of this process fail before it creates or
/// renames anything, so no file is left half-written, under a temporary name or the final
/// one. Returns how many temporary files it removed. A write whose rename happened before is
/// complete and stays.
pub fn abandon_temps() -> usize {
    let mut l = live();
    l.abandoned = true;
    let n = l.temps.len();
    for t in l.temps.drain(..) {
        let _ = fs::remove_file(t);
    }
    n
}

fn abandoned(path: &Path) -> AtomicWriteError {
    AtomicWriteError {
        path: path.to_path_buf(),
        what: "write while the process is ending",
        source: std::io::Error::from(std::io::ErrorKind::Interrupted),
    }
}

/// Removes the temporary file when dropped unless disarmed (so also on panic), and takes it
/// off the list of live writes.
struct TempGuard(Option<PathBuf>);

impl Drop for TempGuard {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            let mut l = live();
            l.temps.retain(|t| t != &p);
            let _ = fs::remove_file(p);
        }
    }
}

/// The temporary file of [`write_atomically`]: writes pass straight through, and on Linux
/// every [`WRITEBACK_CHUNK`] bytes written start the disk's writeback of that range
/// (`sync_file_range(SYNC_FILE_RANGE_WRITE)`, which does not wait for it), so the disk works
/// while the rest of a large file is computed instead of all of it at the final fsync. The
/// fsync remains what makes the file durable.
pub struct Writeback {
    file: File,
    /// Bytes written, and the first byte whose writeback has not been started.
    written: u64,
    started: u64,
}

/// Whether [`Writeback::append_mapped`] is available on this system.
pub const APPEND_MAPPED: bool = cfg!(target_os = "linux");

/// The largest range [`Writeback::append_mapped`] maps: half the dirty page cache from which
/// the kernel starts writing back on its own (`vm.dirty_background_bytes`, or
/// `vm.dirty_background_ratio` % of free and cached memory, as the kernel reckons it), 0 if
/// unknown. Pages dirtied through a mapping are written back only by the kernel's flusher,
/// which throttles the writer once they pass that threshold: the 3.3 GiB brick section of 15
/// contour bands, mapped on a 24 GiB VM (threshold ~2.2 GB), prepared in 6–13 s against
/// 3.6–12 s written with [`WRITEBACK_CHUNK`]'s early writeback (BENCHMARKS.md, "Bricks
/// transformed in place"), while the 0.55 GB of 256³ X-ray gained.
pub fn mapped_append_limit() -> u64 {
    #[cfg(target_os = "linux")]
    {
        let read = |name: &str| -> Option<u64> {
            std::fs::read_to_string(format!("/proc/sys/vm/{name}"))
                .ok()?
                .trim()
                .parse()
                .ok()
        };
        let threshold = match read("dirty_background_bytes") {
            Some(b) if b > 0 => Some(b),
            _ => read("dirty_background_ratio").and_then(|r| {
                let free = crate::alloc::meminfo("MemFree")?;
                let cached = crate::alloc::meminfo("Cached").unwrap_or(0);
                Some((free + cached) / 100 * r)
            }),
        };
        threshold.unwrap_or(0) / 2
    }
    #[cfg(not(target_os = "linux"))]
    {
        0
    }
}

/// Bytes between writeback starts (a few per second at disk speed).
pub const WRITEBACK_CHUNK: u64 = 32 << 20;

/// The progress step of the fsync that ends a large atomic write ([`write_atomically`]).
pub const FLUSH_STEP: &str = "flushing to disk";

impl Writeback {
    fn new(file: File) -> Self {
        Writeback {
            file,
            written: 0,
            started: 0,
        }
    }

    /// The file being written.
    pub fn get_ref(&self) -> &File {
        &self.file
    }

    /// Makes the file's bytes durable (fsync). A file of at least [`WRITEBACK_CHUNK`] bytes
    /// reports it as the step [`FLUSH_STEP`] of the current progress
    /// ([`crate::progress::Step`]), counted in bytes: on Linux it waits for the writeback a
    /// chunk at a time (started while writing) before the fsync, so a wait of many seconds for
    /// a slow disk shows how far it is; elsewhere the step ends with the fsync.
    fn flush_to_disk(self) -> std::io::Result<()> {
        if self.written < WRITEBACK_CHUNK {
            return self.file.sync_all();
        }
        let step = crate::progress::Step::begin(FLUSH_STEP, self.written);
        #[cfg(target_os = "linux")]
        {
            let mut off = 0;
            while off < self.written {
                let len = (self.written - off).min(WRITEBACK_CHUNK);
                // Its error is returned, not left to the fsync: a wait that reports a
                // writeback error marks it seen for this open file, and the fsync after it
                // would then succeed.
                sync_range(
                    &self.file,
                    off,
                    len,
                    libc::SYNC_FILE_RANGE_WAIT_BEFORE
                        | libc::SYNC_FILE_RANGE_WRITE
                        | libc::SYNC_FILE_RANGE_WAIT_AFTER,
                )?;
                step.advance(len);
                off += len;
            }
        }
        self.file.sync_all()?;
        #[cfg(not(target_os = "linux"))]
        step.advance(self.written);
        Ok(())
    }

    /// Appends `len` bytes that `fill` writes in place, in a shared mapping of the file's next
    /// `len` bytes: data computed straight into the file's pages is written once, where
    /// computing it into memory and writing it would touch it twice. The range is allocated
    /// on the disk first (`fallocate`), so a full disk is an error here, never a fault while
    /// `fill` writes. After `fill` the writer continues behind the range and its writeback is
    /// started as for written bytes. A writer in front of this one (a `BufWriter`) must be
    /// flushed first. `Ok(None)`, without calling `fill`, where the range is over
    /// [`mapped_append_limit`], the file system cannot allocate ahead, or the system is not
    /// Linux ([`APPEND_MAPPED`]): write the bytes instead.
    pub fn append_mapped<T, E>(
        &mut self,
        len: usize,
        fill: impl FnOnce(&mut [u8]) -> Result<T, E>,
    ) -> Result<Option<T>, E>
    where
        E: From<std::io::Error>,
    {
        #[cfg(target_os = "linux")]
        {
            use std::io::{Seek, SeekFrom};
            use std::os::fd::AsRawFd;
            let start = self.written;
            let (Ok(off), Ok(n)) = (i64::try_from(start), i64::try_from(len)) else {
                return Err(std::io::Error::from(std::io::ErrorKind::InvalidInput).into());
            };
            if len == 0 {
                return fill(&mut []).map(Some);
            }
            if len as u64 > mapped_append_limit() {
                return Ok(None);
            }
            // SAFETY: the descriptor is the open file's; the call only allocates its blocks.
            if unsafe { libc::fallocate(self.file.as_raw_fd(), 0, off, n) } != 0 {
                let e = std::io::Error::last_os_error();
                return match e.raw_os_error() {
                    Some(libc::EOPNOTSUPP) | Some(libc::ENOSYS) => Ok(None),
                    _ => Err(e.into()),
                };
            }
            let value = {
                // SAFETY: the file is this writer's own temporary file, created anew and not
                // yet renamed into place, and nothing else in the process writes, truncates or
                // maps it while the mapping lives; its range is allocated (above), so stores
                // into it cannot fault for space.
                let mut map = unsafe {
                    memmap2::MmapOptions::new()
                        .offset(start)
                        .len(len)
                        .map_mut(&self.file)?
                };
                fill(&mut map)?
            };
            self.file.seek(SeekFrom::Start(start + len as u64))?;
            self.written += len as u64;
            if self.written - self.started >= WRITEBACK_CHUNK {
                self.start_writeback();
            }
            Ok(Some(value))
        }
        #[cfg(not(target_os = "linux"))]
        {
            let _ = (len, fill);
            Ok(None)
        }
    }

    #[cfg(target_os = "linux")]
    fn start_writeback(&mut self) {
        // Only schedules writeback of pages already written (no wait, so no error is
        // consumed): its failure only loses the overlap, and the fsync at the end still
        // reports any error of the data itself.
        let _ = sync_range(
            &self.file,
            self.started,
            self.written - self.started,
            libc::SYNC_FILE_RANGE_WRITE,
        );
        self.started = self.written;
    }

    #[cfg(not(target_os = "linux"))]
    fn start_writeback(&mut self) {
        self.started = self.written;
    }
}

/// `sync_file_range(file, off, len, flags)`.
#[cfg(target_os = "linux")]
fn sync_range(file: &File, off: u64, len: u64, flags: libc::c_uint) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    let (Ok(off), Ok(len)) = (i64::try_from(off), i64::try_from(len)) else {
        return Err(std::io::Error::from(std::io::ErrorKind::InvalidInput));
    };
    // SAFETY: the descriptor is the open file's; the call only starts or waits for the
    // writeback of its pages, touching no memory of this process.
    match unsafe { libc::sync_file_range(file.as_raw_fd(), off, len, flags) } {
        0 => Ok(()),
        _ => Err(std::io::Error::last_os_error()),
    }
}

impl Write for Writeback {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.written += n as u64;
        if self.written - self.started >= WRITEBACK_CHUNK {
            self.start_writeback();
        }
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

/// Creates `path` atomically: `write` fills a buffered temporary file beside it, which is
/// flushed, fsynced and renamed over `path` only if `write` succeeded; then the directory is
/// fsynced. On error (the closure's, or the writer's own as [`AtomicWriteError`] converted
/// into `E`) or panic, `path` is untouched and the temporary file is gone.
pub fn write_atomically<T, E>(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<Writeback>) -> Result<T, E>,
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
    // What an earlier, killed writer of the same output left behind.
    remove_dead_temps(path);
    let tmp = temp_name(path);
    let file = {
        let mut l = live();
        if l.abandoned {
            return Err(abandoned(path).into());
        }
        // Readable as well, for a shared mapping (`Writeback::append_mapped`).
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|e| fail(path, "create the temporary file", e))?;
        l.temps.push(tmp.clone());
        file
    };
    let mut guard = TempGuard(Some(tmp.clone()));
    let mut buf = BufWriter::with_capacity(1 << 20, Writeback::new(file));
    let value = write(&mut buf)?;
    buf.flush().map_err(|e| fail(path, "write", e))?;
    let written = buf
        .into_inner()
        .map_err(|e| fail(path, "write", e.into_error()))?;
    written.flush_to_disk().map_err(|e| fail(path, "sync", e))?;
    {
        // Under the lock: either the rename happens before an abandon, or never.
        let mut l = live();
        if l.abandoned {
            return Err(abandoned(path).into());
        }
        rename_into_place(&tmp, path)?;
        l.temps.retain(|t| t != &tmp);
        guard.0 = None;
    }
    Ok(value)
}

/// The last step of [`write_atomically`], for writers that fill a [`temp_name`] file
/// themselves (several processes writing parts of one file): renames the complete, fsynced
/// `tmp` over `path` and fsyncs the directory so the rename is durable.
pub fn rename_into_place(tmp: &Path, path: &Path) -> Result<(), AtomicWriteError> {
    fs::rename(tmp, path).map_err(|source| AtomicWriteError {
        path: path.to_path_buf(),
        what: "rename into place",
        source,
    })?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    // Makes the rename durable; not every platform can open a directory.
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A large atomic write reports its fsync as the step FLUSH_STEP to the thread's current
    /// progress, counted in bytes to the file's size; a small one reports nothing.
    #[test]
    fn a_large_writes_flush_to_disk_is_a_progress_step() {
        use crate::progress::{with_progress, Progress};
        use std::sync::{Arc, Mutex};
        #[derive(Default)]
        struct Record(Mutex<Vec<(String, u64)>>);
        impl Progress for Record {
            fn begin(&self, what: &str, total: u64) {
                self.0
                    .lock()
                    .unwrap()
                    .push((format!("begin {what}"), total));
            }
            fn advance(&self, n: u64) {
                self.0.lock().unwrap().push(("advance".into(), n));
            }
            fn end(&self) {
                self.0.lock().unwrap().push(("end".into(), 0));
            }
        }
        let d = scratch("flush-step");
        for (name, bytes) in [
            ("small.bin", 1000u64),
            ("large.bin", WRITEBACK_CHUNK * 2 + 12345),
        ] {
            let rec = Arc::new(Record::default());
            let out = d.join(name);
            with_progress(rec.clone(), || {
                write_atomically(&out, |w| {
                    let block = vec![7u8; 1 << 20];
                    let mut left = bytes;
                    while left > 0 {
                        let n = left.min(block.len() as u64) as usize;
                        w.write_all(&block[..n])
                            .map_err(|source| AtomicWriteError {
                                path: out.clone(),
                                what: "write",
                                source,
                            })?;
                        left -= n as u64;
                    }
                    Ok::<(), AtomicWriteError>(())
                })
            })
            .unwrap();
            assert_eq!(fs::metadata(&out).unwrap().len(), bytes);
            let events = rec.0.lock().unwrap().clone();
            if bytes < WRITEBACK_CHUNK {
                assert!(events.is_empty(), "{events:?}");
                continue;
            }
            assert_eq!(
                events.first(),
                Some(&(format!("begin {FLUSH_STEP}"), bytes))
            );
            assert_eq!(events.last(), Some(&("end".to_string(), 0)), "{events:?}");
            let advanced: u64 = events
                .iter()
                .filter(|(e, _)| e == "advance")
                .map(|(_, n)| n)
                .sum();
            assert_eq!(advanced, bytes, "{events:?}");
            if cfg!(target_os = "linux") {
                // A chunk at a time: three advances for two chunks and a bit.
                assert_eq!(events.len(), 5, "{events:?}");
            }
        }
    }

    #[test]
    fn a_killed_writers_temporary_file_is_removed_by_the_next_write_a_live_ones_kept() {
        let d = scratch("dead-temps");
        let out = d.join("out.exr");
        // pid_max is at most 2^22 on Linux: this pid cannot be alive.
        let dead = d.join(".out.exr.tmp-4194999-1765000000000000000-0");
        let live = d.join(format!(".out.exr.tmp-{}-1-7", std::process::id()));
        let other = d.join(".other.exr.tmp-4194999-1-0");
        let not_ours = d.join(".out.exr.tmp-notapid");
        for p in [&dead, &live, &other, &not_ours] {
            fs::write(p, b"partial").unwrap();
        }
        assert_eq!(temp_pid(".out.exr.tmp-4194999-17-0"), Some(4194999));
        assert_eq!(temp_pid("out.exr.tmp-12-17-0"), None);
        assert_eq!(temp_pid(".out.exr.tmp-12-x-0"), None);
        let r: Result<(), AtomicWriteError> = write_atomically(&out, |w| {
            w.write_all(b"done").unwrap();
            Ok(())
        });
        r.unwrap();
        let names = listing(&d);
        if cfg!(target_os = "linux") {
            assert!(!dead.exists(), "{names:?}");
        }
        assert!(
            live.exists() && other.exists() && not_ours.exists(),
            "{names:?}"
        );
        assert_eq!(fs::read(&out).unwrap(), b"done");
    }

    /// The kill(pid, 0) probe other Unix systems use: this process and a live child alive, a
    /// reaped child gone, pid 0 and pids beyond pid_t not told.
    #[cfg(unix)]
    /// A file larger than several writeback chunks, written in uneven pieces, reads back
    /// byte for byte (the writeback starts only schedule what was written).
    #[test]
    fn a_file_past_several_writeback_chunks_is_written_whole() {
        let d = scratch("writeback");
        let out = d.join("big.bin");
        let len = (3 * super::WRITEBACK_CHUNK + 12_345) as usize;
        let data: Vec<u8> = (0..len).map(|i| (i * 31 % 251) as u8).collect();
        let started = write_atomically::<_, AtomicWriteError>(&out, |w| {
            for piece in data.chunks(3_000_017) {
                w.write_all(piece).unwrap();
            }
            w.flush().unwrap();
            Ok((w.get_ref().written, w.get_ref().started))
        })
        .unwrap();
        // Two starts, and what followed the last one is less than a chunk.
        let (written, started) = started;
        assert_eq!(written, len as u64);
        assert!(started >= 2 * super::WRITEBACK_CHUNK, "{started}");
        assert!(
            written - started < super::WRITEBACK_CHUNK,
            "{written} {started}"
        );
        assert_eq!(fs::read(&out).unwrap(), data);
    }

    /// Bytes appended through a mapping land between the written ones, the writer continues
    /// behind them, and a range over the limit is refused without calling its filler (nothing
    /// allocated); off Linux the mapping is never offered.
    #[test]
    fn mapped_appends_land_in_place_and_big_ones_are_declined() {
        let d = scratch("mapped");
        let out = d.join("m.bin");
        let limit = mapped_append_limit();
        let got = write_atomically::<_, AtomicWriteError>(&out, |w| {
            w.write_all(b"head").unwrap();
            w.flush().unwrap();
            let wb = w.get_mut();
            let small = wb
                .append_mapped(10_000, |b: &mut [u8]| -> std::io::Result<usize> {
                    assert!(b.iter().all(|&x| x == 0));
                    for (i, x) in b.iter_mut().enumerate() {
                        *x = (i % 7) as u8;
                    }
                    Ok(b.len())
                })
                .unwrap();
            // Over the limit however the free and cached memory it follows moves while the
            // test runs (other tests allocate and free): the limit is at most half of
            // dirty_background_ratio % (≤ 100 %) of free + cached memory, so below half of
            // all memory, or a fixed dirty_background_bytes / 2.
            let total = crate::alloc::meminfo("MemTotal").unwrap_or(0);
            let over = limit.max(total / 2) + 1;
            let big = wb
                .append_mapped(
                    usize::try_from(over).unwrap(),
                    |_: &mut [u8]| -> std::io::Result<()> { panic!("mapped over the limit") },
                )
                .unwrap();
            w.write_all(b"tail").unwrap();
            Ok((small, big.is_none()))
        })
        .unwrap();
        let bytes = fs::read(&out).unwrap();
        if APPEND_MAPPED && limit >= 10_000 {
            assert_eq!(got, (Some(10_000), true));
            assert_eq!(bytes.len(), 4 + 10_000 + 4);
            assert_eq!(&bytes[..4], b"head");
            assert!((0..10_000).all(|i| bytes[4 + i] == (i % 7) as u8));
            assert_eq!(&bytes[10_004..], b"tail");
        } else {
            assert_eq!(got.0, None);
            assert_eq!(bytes, b"headtail");
        }
    }

    #[test]
    fn the_signal_probe_tells_live_from_dead_processes() {
        use super::signal_probe;
        assert_eq!(signal_probe(std::process::id()), Some(true));
        let mut child = std::process::Command::new("sleep")
            .arg("30")
            .spawn()
            .unwrap();
        assert_eq!(signal_probe(child.id()), Some(true));
        child.kill().unwrap();
        child.wait().unwrap();
        assert_eq!(signal_probe(child.id()), Some(false));
        assert_eq!(signal_probe(0), None);
        assert_eq!(signal_probe(u32::MAX), None);
    }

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

    /// Abandoning is for the rest of a process's life, so the test runs itself in a child
    /// process: a finished write stays, the write in progress leaves no file under either
    /// name, and every later write is refused before it creates one.
    #[test]
    fn abandoned_writes_leave_no_file() {
        let write = |p: &Path, during: &dyn Fn()| -> Result<(), AtomicWriteError> {
            write_atomically(p, |w| {
                w.write_all(b"half").unwrap();
                during();
                Ok(())
            })
        };
        let Some(dir) = std::env::var_os("FVR_ABANDON_CHILD") else {
            let d = scratch("abandon");
            let out = std::process::Command::new(std::env::current_exe().unwrap())
                .args(["--exact", "atomic::tests::abandoned_writes_leave_no_file"])
                .env("FVR_ABANDON_CHILD", &d)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stdout)
            );
            assert!(String::from_utf8_lossy(&out.stdout).contains("1 passed"));
            assert_eq!(listing(&d), ["done.bin"]);
            return;
        };
        let d = PathBuf::from(dir);
        write(&d.join("done.bin"), &|| ()).unwrap();
        // Another thread's abandon while this write is in progress.
        let e = write(&d.join("partial.bin"), &|| assert_eq!(abandon_temps(), 1)).unwrap_err();
        assert_eq!(e.what, "write while the process is ending");
        let e = write(&d.join("later.bin"), &|| panic!("never started")).unwrap_err();
        assert_eq!(e.path, d.join("later.bin"));
        assert_eq!(listing(&d), ["done.bin"]);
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
