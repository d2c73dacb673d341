//! The store cache: where stores live when no output is named, how a render finds one that
//! serves it (exact or superset), what happens to one that fails its checks (it is
//! [quarantined](quarantine) and prepared again), and its housekeeping (list, clear, gc).

use crate::error::{Result, StoreError};
use crate::format::{KernelSpec, Manifest, Precision};
use crate::prepare::{hex, manifest_for, prepare_with_hash, Input, PrepareOptions, PrepareReport};
use crate::reader::{read_manifest, SpectrumStore};
use crate::writer::TEMP_MARKER;
use fvr_sh::GradientOperator;
use fvr_spectrum::{Band, Deapodization, Kernel};
use fvr_volume::Volume;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Extension of store files. Only names ending in it (and not starting with a dot) are ever
/// taken for stores.
pub const STORE_EXT: &str = "fvrs";

/// Temporary files older than this are stale (their writer is gone): `gc` removes them.
pub const STALE_TEMP_AGE: Duration = Duration::from_secs(3600);

/// The cache directory: `$FVR_CACHE`, else `$XDG_CACHE_HOME/fvr`, else `~/.cache/fvr` (else
/// `fvr-cache` in the system temporary directory). Not created here.
pub fn cache_dir() -> PathBuf {
    let var = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    if let Some(p) = var("FVR_CACHE") {
        return p;
    }
    if let Some(x) = var("XDG_CACHE_HOME").filter(|p| p.is_absolute()) {
        return x.join("fvr");
    }
    if let Some(h) = var("HOME") {
        return h.join(".cache").join("fvr");
    }
    std::env::temp_dir().join("fvr-cache")
}

/// What a render needs from a store.
#[derive(Clone, Debug, PartialEq)]
pub struct CacheRequest {
    /// [`content_hash`](fvr_core::content_hash) of the input volume.
    pub content_hash: [u8; 32],
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    pub pad: f64,
    pub kernel: Kernel,
    /// A store deapodized otherwise (a version-1 store: continuous) does not serve it.
    pub deapodization: Deapodization,
    /// A store shaped by views serves only requests for the same combination.
    pub combination: Option<fvr_core::Combination>,
    pub bands: Vec<Band>,
    /// Matters only when an SH band is requested.
    pub gradient: GradientOperator,
    pub precision: Precision,
}

impl CacheRequest {
    /// The request for `volume` prepared with `opts` (hashes the volume).
    pub fn new(volume: &Volume, opts: &PrepareOptions) -> Self {
        Self::with_hash(
            fvr_core::content_hash(volume),
            volume.dims(),
            volume.spacing(),
            opts,
        )
    }

    /// The request for any input (a `.fvol` input is not hashed again: its header has it).
    pub fn for_input(input: &Input, opts: &PrepareOptions) -> Self {
        Self::with_hash(input.content_hash(), input.dims(), input.spacing(), opts)
    }

    /// The request with the content hash already known.
    pub fn with_hash(
        hash: [u8; 32],
        dims: [usize; 3],
        spacing: [f64; 3],
        opts: &PrepareOptions,
    ) -> Self {
        CacheRequest {
            content_hash: hash,
            dims,
            spacing,
            pad: opts.pad,
            kernel: opts.kernel.kernel(opts.pad),
            deapodization: opts.deapodization,
            combination: opts.combination.clone(),
            bands: crate::prepare::canonical_bands(&opts.bands),
            gradient: opts.gradient,
            precision: opts.precision,
        }
    }

    /// Whether a store with manifest `m` serves this request: same input, dims, spacing, pad,
    /// kernel and deapodization, the precision (or f32 for f16), every requested band present, and the same gradient operator if
    /// any requested band depends on gradients. Brick shape, shuffle and compression do not
    /// matter.
    pub fn served_by(&self, m: &Manifest) -> bool {
        let needs_gradient = self.bands.iter().any(|b| matches!(b, Band::Sh { .. }));
        m.content_hash == self.content_hash
            && m.dims == self.dims.map(|d| d as u64)
            && m.spacing == self.spacing
            && m.pad == self.pad
            && m.kernel == KernelSpec::of(&self.kernel)
            && m.deapodization == self.deapodization.name()
            && m.combination == self.combination
            // f32 samples serve a request for f16 ones (they are at least as accurate).
            && (m.precision == self.precision
                || (self.precision == Precision::F16 && m.precision == Precision::F32))
            && self.bands.iter().all(|b| m.bands.contains(b))
            && (!needs_gradient || m.gradient.as_deref() == Some(&self.gradient.to_string()))
    }
}

/// The cache file name of a store: 16 hex digits of the content hash, 16 of the parameters.
pub fn store_file_name(m: &Manifest) -> String {
    let params = format!(
        "v{};dims={:?};spacing={:?};pad={:?};kernel={}:{}:{:?};bands={:?};gradient={:?};\
         precision={};shuffle={};codec={};brick={:?};deapodization={};combination={:?}",
        m.format_version,
        m.dims,
        m.spacing,
        m.pad,
        m.kernel.family,
        m.kernel.width,
        m.kernel.beta,
        m.bands,
        m.gradient,
        m.precision,
        m.shuffle,
        m.codec,
        m.brick,
        m.deapodization,
        m.combination
    );
    let p = blake3::hash(params.as_bytes());
    format!(
        "{}-{}.{STORE_EXT}",
        &hex(&m.content_hash)[..16],
        &hex(p.as_bytes())[..16]
    )
}

fn is_store_name(name: &str) -> bool {
    !name.starts_with('.') && name.ends_with(&format!(".{STORE_EXT}"))
}

fn is_temp_name(name: &str) -> bool {
    name.starts_with('.') && name.contains(TEMP_MARKER)
}

/// Whether the process that writes a temporary file is alive: `Some(false)` — killed, the file
/// can go at once; `Some(true)` — a prepare running now, the file is never removed; `None` —
/// no pid in the name or liveness unknown here, the age rule decides.
fn temp_writer_alive(path: &Path) -> Option<bool> {
    let name = path.file_name()?.to_string_lossy();
    fvr_core::temp_pid(&name).and_then(fvr_core::process_alive)
}

/// Whether clean-up may remove the temporary file `e`: its writer is dead, or (where that
/// cannot be told) it is older than `stale` or `force`d.
fn temp_removable(e: &CacheEntry, now: SystemTime, stale: Duration, force: bool) -> bool {
    match temp_writer_alive(&e.path) {
        Some(alive) => !alive,
        None => force || now.duration_since(e.modified).unwrap_or_default() > stale,
    }
}

/// How far a cached store is checked before it is reused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reuse {
    /// Never: a new store is prepared even when one serves the request (`prepare --force`).
    Never,
    /// A store that serves the request and passes the checks of opening it (magic, versions,
    /// footer, index and manifest checksums, every brick inside the file). Its bricks are
    /// checksummed as they are read: a render that meets a corrupt one quarantines the store
    /// then and prepares it again (`fvr::Spectra::render_healing`).
    Opened,
    /// As [`Opened`](Self::Opened), and every brick matches its checksum and decodes (the
    /// whole store is read once): what `fvr prepare` checks before it reports a store as
    /// serving.
    Verified,
}

/// Prefix of the hidden name a damaged cached store is moved to ([`quarantine`]).
pub const QUARANTINE_PREFIX: &str = ".quarantine-";

fn is_quarantine_name(name: &str) -> bool {
    name.starts_with(QUARANTINE_PREFIX)
}

/// A cached store that failed its checks and was moved aside.
#[derive(Debug)]
pub struct Quarantined {
    /// Where the store was.
    pub path: PathBuf,
    /// Its hidden name now, in the same directory (None: it had gone already, moved aside or
    /// removed by another process).
    pub moved_to: Option<PathBuf>,
    /// What its checks found (naming the file, and the brick if one failed).
    pub error: StoreError,
}

impl std::fmt::Display for Quarantined {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.moved_to {
            Some(to) => write!(
                f,
                "{}; the cached store is quarantined as {} (never used again; \
                 `fvr cache gc` removes it)",
                self.error,
                to.display()
            ),
            None => write!(
                f,
                "{}; the cached store was moved aside already by another process",
                self.error
            ),
        }
    }
}

/// Moves the damaged cached store `path` aside, to the hidden name
/// `.quarantine-<name>-<pid>` in its directory, which no lookup takes for a store and which
/// `gc_cache` and `clear_cache` remove; `error` is what its checks found. The file is kept
/// rather than deleted so that the damage can be looked at, and renaming never disturbs a
/// process still reading it. A file already gone is no error (`moved_to` is then None).
pub fn quarantine(path: &Path, error: StoreError) -> Result<Quarantined> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let to = path.with_file_name(format!("{QUARANTINE_PREFIX}{name}-{}", std::process::id()));
    let moved_to = match std::fs::rename(path, &to) {
        Ok(()) => Some(to),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(StoreError::io(path, e)),
    };
    Ok(Quarantined {
        path: path.to_path_buf(),
        moved_to,
        error,
    })
}

/// What [`lookup_in_dir`] found.
#[derive(Debug, Default)]
pub struct Lookup {
    /// The store that serves the request, if any.
    pub path: Option<PathBuf>,
    /// Stores of the same input that failed their checks, moved aside.
    pub quarantined: Vec<Quarantined>,
}

/// Opens the store at `path` with the checks `reuse` asks for.
fn check_reusable(path: &Path, reuse: Reuse) -> Result<()> {
    let store = SpectrumStore::open_with_cache(path, 0)?;
    if reuse == Reuse::Verified {
        store.verify()?;
    }
    Ok(())
}

/// A store in `dir` that serves `req` and passes the checks of `reuse`, preferring the one
/// with the fewest bands (then the most recently used). Its modification time is set to now
/// (the recency `gc` goes by). Temporary names, stores of newer formats and files that
/// cannot be read are skipped; a store of the same input (by its name) that is damaged — its
/// manifest, its structure or, with [`Reuse::Verified`], a brick fails its checks
/// ([`StoreError::is_damage`]) — is [quarantined](quarantine) and reported. With
/// [`Reuse::Never`] nothing is looked at.
pub fn lookup_in_dir(dir: &Path, req: &CacheRequest, reuse: Reuse) -> Result<Lookup> {
    let mut out = Lookup::default();
    if reuse == Reuse::Never {
        return Ok(out);
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(out);
    };
    let prefix = format!("{}-", &hex(&req.content_hash)[..16]);
    let mut candidates = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if !is_store_name(&name) || !name.starts_with(&prefix) {
            continue;
        }
        let path = entry.path();
        let m = match read_manifest(&path) {
            Ok(m) => m,
            Err(e) if e.is_damage() => {
                out.quarantined.push(quarantine(&path, e)?);
                continue;
            }
            Err(_) => continue,
        };
        if !req.served_by(&m) {
            continue;
        }
        let mtime = entry
            .metadata()
            .and_then(|md| md.modified())
            .unwrap_or(SystemTime::UNIX_EPOCH);
        candidates.push((m.bands.len(), std::cmp::Reverse(mtime), path));
    }
    candidates.sort();
    for (_, _, path) in candidates {
        match check_reusable(&path, reuse) {
            Ok(()) => {
                touch(&path);
                out.path = Some(path);
                break;
            }
            Err(e) if e.is_damage() => out.quarantined.push(quarantine(&path, e)?),
            Err(_) => {}
        }
    }
    Ok(out)
}

/// The store [`lookup_in_dir`] finds with the checks of opening ([`Reuse::Opened`]),
/// quarantining damaged ones without a report (None also when the lookup fails).
pub fn find_in_dir(dir: &Path, req: &CacheRequest) -> Option<PathBuf> {
    lookup_in_dir(dir, req, Reuse::Opened).ok()?.path
}

/// [`find_in_dir`] in [`cache_dir`].
pub fn find_in_cache(req: &CacheRequest) -> Option<PathBuf> {
    find_in_dir(&cache_dir(), req)
}

/// Marks a store as just used.
fn touch(path: &Path) {
    if let Ok(f) = std::fs::OpenOptions::new().append(true).open(path) {
        let _ = f.set_modified(SystemTime::now());
    }
}

/// A store found in or added to the cache.
#[derive(Debug)]
pub struct CachedStore {
    pub path: PathBuf,
    /// None when an existing store served the request.
    pub built: Option<PrepareReport>,
    /// Stores of the input that failed their checks on the way, moved aside
    /// ([`lookup_in_dir`]).
    pub quarantined: Vec<Quarantined>,
}

/// Finds a store in `dir` that serves `input` with `opts` and passes the checks of opening it,
/// or prepares one there (under its [`store_file_name`]).
pub fn prepare_cached_in(dir: &Path, input: &Input, opts: &PrepareOptions) -> Result<CachedStore> {
    prepare_in_cache(dir, input, opts, Reuse::Opened)
}

/// A store in `dir` that serves `input` with `opts` and passes the checks of `reuse`
/// ([`lookup_in_dir`]: damaged stores of the input are quarantined on the way), else a new
/// store prepared there (replacing a store of the same name atomically).
pub fn prepare_in_cache(
    dir: &Path,
    input: &Input,
    opts: &PrepareOptions,
    reuse: Reuse,
) -> Result<CachedStore> {
    let hash = input.content_hash();
    let req = CacheRequest::with_hash(hash, input.dims(), input.spacing(), opts);
    let mut quarantined = Vec::new();
    let reusable = |quarantined: &mut Vec<Quarantined>| -> Result<Option<PathBuf>> {
        let found = lookup_in_dir(dir, &req, reuse)?;
        quarantined.extend(found.quarantined);
        Ok(found.path)
    };
    let reused = |path, quarantined| CachedStore {
        path,
        built: None,
        quarantined,
    };
    if let Some(path) = reusable(&mut quarantined)? {
        return Ok(reused(path, quarantined));
    }
    std::fs::create_dir_all(dir).map_err(|e| StoreError::io(dir, e))?;
    let m = manifest_for(input, opts, hash, opts.brick, opts.transform)?;
    let name = store_file_name(&m);
    let path = dir.join(&name);
    // One process prepares a key; the others wait here (saying so, [`set_lock_wait_hook`])
    // and then reuse its store.
    let _lock = KeyLock::acquire(&dir.join(format!("{LOCK_PREFIX}{name}")), &|w| {
        if let Some(hook) = lock_wait_hook() {
            hook(w)
        }
    })?;
    if let Some(path) = reusable(&mut quarantined)? {
        return Ok(reused(path, quarantined));
    }
    let report = prepare_with_hash(input, opts, hash, &path)?;
    Ok(CachedStore {
        path,
        built: Some(report),
        quarantined,
    })
}

/// Names of the per-key lock files in a cache directory (`.lock-<store name>`: hidden, never
/// taken for a store or a temporary file; holding the decimal pid of the process that last
/// took the lock; removed by `gc` and `clear` when no process holds them,
/// [`remove_idle_locks`]).
pub const LOCK_PREFIX: &str = ".lock-";

/// A process about to wait for another's lock on a cache key.
#[derive(Debug)]
pub struct LockWait<'a> {
    /// The key's lock file.
    pub lock: &'a Path,
    /// The process holding it, as its lock file records (None if it records none yet).
    pub holder: Option<u32>,
}

impl std::fmt::Display for LockWait<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let who = match self.holder {
            Some(pid) => format!("process {pid}"),
            None => "another process".to_string(),
        };
        write!(
            f,
            "waiting for {who}, which is preparing this store in the cache ({}); it will be \
             reused when ready",
            self.lock.display()
        )
    }
}

/// What is told of a wait for a cache key's lock ([`set_lock_wait_hook`]).
pub type LockWaitHook = fn(&LockWait);

static LOCK_WAIT_HOOK: std::sync::RwLock<Option<LockWaitHook>> = std::sync::RwLock::new(None);

/// Sets the function called, once, before a process waits for another's lock on a cache key
/// (None: wait silently, the default). A program with a user to tell (the `fvr` CLI, a
/// binding) sets it once at startup.
pub fn set_lock_wait_hook(hook: Option<LockWaitHook>) {
    *LOCK_WAIT_HOOK.write().unwrap_or_else(|e| e.into_inner()) = hook;
}

fn lock_wait_hook() -> Option<LockWaitHook> {
    *LOCK_WAIT_HOOK.read().unwrap_or_else(|e| e.into_inner())
}

/// An exclusive advisory lock (`flock`) on a cache key's lock file, held while one process
/// prepares that key; released when dropped, and by the system when the process dies, so a
/// killed prepare never blocks the next one. Without `flock` (not Unix) nothing is locked and
/// concurrent prepares of one key each transform (their atomic renames still never collide).
struct KeyLock(#[allow(dead_code)] std::fs::File);

impl KeyLock {
    /// Waits for the lock, calling `waiting` once first if another process holds it, and
    /// records this process's pid in the file. The lock file may be removed by a clean-up
    /// ([`remove_idle_locks`]) between opening and locking it: a lock taken on a file no
    /// longer at `path` is dropped and taken again on the new one, so two processes never
    /// both hold "the" key's lock.
    fn acquire(path: &Path, waiting: &dyn Fn(&LockWait)) -> Result<KeyLock> {
        #[cfg(unix)]
        let mut told = false;
        loop {
            let file = std::fs::OpenOptions::new()
                .create(true)
                .truncate(false)
                .read(true)
                .write(true)
                .open(path)
                .map_err(|e| StoreError::io(path, e))?;
            #[cfg(unix)]
            {
                let io = |e| StoreError::io(path, e);
                match lock_file(&file, libc::LOCK_EX | libc::LOCK_NB) {
                    Ok(()) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                        if !told {
                            told = true;
                            waiting(&LockWait {
                                lock: path,
                                holder: holder_of(&file),
                            });
                        }
                        lock_file(&file, libc::LOCK_EX).map_err(io)?;
                    }
                    Err(e) => return Err(io(e)),
                }
                if !still_at(&file, path) {
                    continue;
                }
                record_pid(&file).map_err(io)?;
            }
            return Ok(KeyLock(file));
        }
    }
}

/// `flock(file, op)`, retried when interrupted.
#[cfg(unix)]
fn lock_file(file: &std::fs::File, op: libc::c_int) -> std::io::Result<()> {
    use std::os::unix::io::AsRawFd;
    loop {
        // SAFETY: flock on a descriptor this File owns; it only changes the lock state.
        let r = unsafe { libc::flock(file.as_raw_fd(), op) };
        if r == 0 {
            return Ok(());
        }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
}

/// The pid a lock file records (written by its holder on taking it).
#[cfg(unix)]
fn holder_of(mut file: &std::fs::File) -> Option<u32> {
    use std::io::{Read, Seek};
    let mut text = String::new();
    file.seek(std::io::SeekFrom::Start(0)).ok()?;
    file.take(32).read_to_string(&mut text).ok()?;
    text.trim().parse().ok()
}

/// Replaces a held lock file's content with this process's pid.
#[cfg(unix)]
fn record_pid(mut file: &std::fs::File) -> std::io::Result<()> {
    use std::io::{Seek, Write};
    file.set_len(0)?;
    file.seek(std::io::SeekFrom::Start(0))?;
    writeln!(file, "{}", std::process::id())
}

/// Whether `path` still names the open `file` (same device and inode).
#[cfg(unix)]
fn still_at(file: &std::fs::File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => (a.dev(), a.ino()) == (b.dev(), b.ino()),
        _ => false,
    }
}

/// Removes the per-key lock files in `dir` that no process holds (each is taken without
/// waiting, then unlinked while held; a held one is left alone). Returns how many were
/// removed. Not Unix: none (nothing locks them there).
pub fn remove_idle_locks(dir: &Path) -> usize {
    let mut removed = 0;
    #[cfg(unix)]
    if let Ok(entries) = std::fs::read_dir(dir) {
        for entry in entries.flatten() {
            let path = entry.path();
            let is_lock = entry
                .file_name()
                .to_str()
                .is_some_and(|n| n.starts_with(LOCK_PREFIX));
            if !is_lock {
                continue;
            }
            let Ok(file) = std::fs::OpenOptions::new().write(true).open(&path) else {
                continue;
            };
            if lock_file(&file, libc::LOCK_EX | libc::LOCK_NB).is_ok()
                && still_at(&file, &path)
                && std::fs::remove_file(&path).is_ok()
            {
                removed += 1;
            }
        }
    }
    removed
}

/// [`prepare_cached_in`] the [`cache_dir`], for a volume in memory.
pub fn prepare_cached(volume: &Volume, opts: &PrepareOptions) -> Result<CachedStore> {
    prepare_cached_in(&cache_dir(), &Input::Memory(volume), opts)
}

/// One file of the cache directory.
#[derive(Debug)]
pub struct CacheEntry {
    pub path: PathBuf,
    pub bytes: u64,
    pub modified: SystemTime,
    /// The manifest of a store (None for temporary and quarantined files, or if it does not
    /// open).
    pub manifest: Option<Manifest>,
    /// A temporary file of an unfinished (or running) prepare.
    pub temporary: bool,
    /// A store that failed its checks, moved aside ([`quarantine`]).
    pub quarantined: bool,
}

/// The stores, temporary files and quarantined stores in `dir`, oldest first. A missing
/// directory is empty.
pub fn list_cache(dir: &Path) -> Result<Vec<CacheEntry>> {
    let mut out = Vec::new();
    let rd = match std::fs::read_dir(dir) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(StoreError::io(dir, e)),
    };
    for entry in rd.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let quarantined = is_quarantine_name(&name);
        let temporary = !quarantined && is_temp_name(&name);
        if !temporary && !quarantined && !is_store_name(&name) {
            continue;
        }
        let Ok(md) = entry.metadata() else { continue };
        if !md.is_file() {
            continue;
        }
        let path = entry.path();
        out.push(CacheEntry {
            manifest: if temporary || quarantined {
                None
            } else {
                read_manifest(&path).ok()
            },
            bytes: md.len(),
            modified: md.modified().unwrap_or(SystemTime::UNIX_EPOCH),
            temporary,
            quarantined,
            path,
        });
    }
    out.sort_by_key(|e| e.modified);
    Ok(out)
}

/// What a clean-up removed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Removed {
    /// Stores, quarantined stores and temporary files removed.
    pub files: usize,
    /// Idle per-key lock files removed (empty files, not counted in `files` or `bytes`).
    pub locks: usize,
    pub bytes: u64,
    /// Bytes of stores left.
    pub kept_bytes: u64,
}

fn remove(e: &CacheEntry, r: &mut Removed) -> Result<()> {
    match std::fs::remove_file(&e.path) {
        Ok(()) => {
            r.files += 1;
            r.bytes += e.bytes;
            Ok(())
        }
        Err(err) if err.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(err) => Err(StoreError::io(&e.path, err)),
    }
}

/// Removes every store, quarantined store and temporary file in `dir` (other files are left
/// alone) — but never a temporary file whose writer is alive (a prepare running now). Where
/// liveness cannot be told (no pid in the name, or not Unix), temporary files younger than
/// [`STALE_TEMP_AGE`] are kept unless `all_temporary`.
pub fn clear_cache(dir: &Path, all_temporary: bool) -> Result<Removed> {
    let mut r = Removed::default();
    let now = SystemTime::now();
    for e in list_cache(dir)? {
        if !e.temporary || temp_removable(&e, now, STALE_TEMP_AGE, all_temporary) {
            remove(&e, &mut r)?;
        }
    }
    r.locks += remove_idle_locks(dir);
    Ok(r)
}

/// Removes quarantined stores, temporary files of writers that are no longer alive (at once;
/// a live writer's are never removed, whatever their age; where liveness cannot be told, those
/// older than `stale`), and then the least recently used stores until the stores in `dir`
/// total at most `max_bytes`.
pub fn gc_cache(dir: &Path, max_bytes: u64, stale: Duration) -> Result<Removed> {
    let policy = GcPolicy {
        max_bytes: Some(max_bytes),
        max_unused: None,
        stale_temporary: stale,
        dry_run: false,
    };
    Ok(gc_cache_with(dir, &policy)?.removed)
}

/// Default total size of the stores [`GcPolicy::default`] keeps (the cache holds stores of
/// ~130× their volumes at f32: two 256³ contour stores, or a dozen 128³ ones).
pub const DEFAULT_GC_MAX_BYTES: u64 = 20 << 30;

/// Default time since its last use after which [`GcPolicy::default`] removes a store.
pub const DEFAULT_GC_MAX_UNUSED: Duration = Duration::from_secs(30 * 86_400);

/// What [`gc_cache_with`] removes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GcPolicy {
    /// Remove the least recently used stores until the stores total at most this (None: no
    /// size limit).
    pub max_bytes: Option<u64>,
    /// Remove stores not used for longer than this (None: no age limit).
    pub max_unused: Option<Duration>,
    /// Where a temporary file's writer's liveness cannot be told, it is stale after this.
    pub stale_temporary: Duration,
    /// Say what would be removed, remove nothing.
    pub dry_run: bool,
}

impl Default for GcPolicy {
    fn default() -> Self {
        GcPolicy {
            max_bytes: Some(DEFAULT_GC_MAX_BYTES),
            max_unused: Some(DEFAULT_GC_MAX_UNUSED),
            stale_temporary: STALE_TEMP_AGE,
            dry_run: false,
        }
    }
}

/// Why a clean-up removed a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GcReason {
    /// A store that failed its checks.
    Quarantined,
    /// A temporary file whose writer is gone.
    StaleTemporary,
    /// A store unused for longer than [`GcPolicy::max_unused`].
    Unused,
    /// A least recently used store, over [`GcPolicy::max_bytes`].
    OverSize,
}

impl std::fmt::Display for GcReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            GcReason::Quarantined => "quarantined",
            GcReason::StaleTemporary => "temporary file of a prepare no longer running",
            GcReason::Unused => "not used within the age limit",
            GcReason::OverSize => "least recently used, over the size limit",
        })
    }
}

/// What [`gc_cache_with`] removed (or, dry, would remove), file by file.
#[derive(Debug, Default)]
pub struct GcReport {
    pub removed: Removed,
    /// Each file removed, with its size and why, in the order removed.
    pub files: Vec<(PathBuf, u64, GcReason)>,
}

/// Removes quarantined stores and temporary files of writers no longer alive (as
/// [`gc_cache`]), stores unused for longer than `policy.max_unused`, then the least recently
/// used stores until the rest total at most `policy.max_bytes`; with `policy.dry_run`,
/// reports the same files and removes nothing (idle lock files are then not removed either).
pub fn gc_cache_with(dir: &Path, policy: &GcPolicy) -> Result<GcReport> {
    let mut report = GcReport::default();
    let now = SystemTime::now();
    let take = |e: &CacheEntry, why: GcReason, report: &mut GcReport| -> Result<()> {
        if policy.dry_run {
            report.removed.files += 1;
            report.removed.bytes += e.bytes;
        } else {
            let before = report.removed.files;
            remove(e, &mut report.removed)?;
            if report.removed.files == before {
                return Ok(()); // gone already
            }
        }
        report.files.push((e.path.clone(), e.bytes, why));
        Ok(())
    };
    let mut stores = Vec::new();
    for e in list_cache(dir)? {
        if e.quarantined {
            take(&e, GcReason::Quarantined, &mut report)?;
        } else if e.temporary {
            if temp_removable(&e, now, policy.stale_temporary, false) {
                take(&e, GcReason::StaleTemporary, &mut report)?;
            }
        } else {
            stores.push(e);
        }
    }
    // Oldest use first (list_cache's order).
    let mut total: u64 = stores.iter().map(|e| e.bytes).sum();
    for e in &stores {
        let unused = now.duration_since(e.modified).unwrap_or_default();
        let why = if policy.max_unused.is_some_and(|age| unused > age) {
            GcReason::Unused
        } else if policy.max_bytes.is_some_and(|max| total > max) {
            GcReason::OverSize
        } else {
            continue;
        };
        take(e, why, &mut report)?;
        total -= e.bytes;
    }
    report.removed.kept_bytes = total;
    if !policy.dry_run {
        report.removed.locks += remove_idle_locks(dir);
    }
    Ok(report)
}

#[cfg(all(test, unix))]
mod tests {
    use super::{KeyLock, LockWait};
    use std::sync::mpsc;
    use std::time::Duration;

    /// A second taker of a held key lock is told once, with the holder's pid, before it
    /// waits; it gets the lock when the holder drops it, and records its own pid. Uncontended,
    /// nothing is told. (flock locks belong to open file descriptions, so two opens in one
    /// process exclude each other as two processes do.)
    #[test]
    fn a_waiter_is_told_who_holds_the_lock_then_gets_it() {
        let dir = fvr_testkit::TempDir::new("key-lock-wait");
        let path = dir.join(".lock-key");
        let held = KeyLock::acquire(&path, &|_| panic!("uncontended: nothing to tell")).unwrap();
        let recorded = std::fs::read_to_string(&path).unwrap();
        assert_eq!(recorded.trim(), std::process::id().to_string());
        let (told_tx, told) = mpsc::channel();
        let (got_tx, got) = mpsc::channel();
        let waiter = {
            let path = path.clone();
            std::thread::spawn(move || {
                let lock = KeyLock::acquire(&path, &|w: &LockWait| {
                    told_tx.send((w.holder, w.to_string())).unwrap();
                })
                .unwrap();
                got_tx.send(()).unwrap();
                drop(lock);
            })
        };
        let (holder, message) = told.recv_timeout(Duration::from_secs(30)).expect("told");
        assert_eq!(holder, Some(std::process::id()));
        assert!(
            message.contains(&format!("process {}", std::process::id())),
            "{message}"
        );
        assert!(message.contains(".lock-key"), "{message}");
        assert!(
            got.recv_timeout(Duration::from_millis(200)).is_err(),
            "the waiter got the lock while it was held"
        );
        drop(held);
        got.recv_timeout(Duration::from_secs(30))
            .expect("the waiter gets the lock");
        waiter.join().unwrap();
        assert!(told.try_recv().is_err(), "told once");
    }
}
