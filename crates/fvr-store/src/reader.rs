//! Opening a store and reading rows through the brick cache.

use crate::brick::{decode_brick, BandGroups, BrickGrid, Encoding};
use crate::cache::{BrickCache, BrickData, CacheStats};
use crate::error::{Result, StoreError};
use crate::format::{
    decode_header, Footer, IndexEntry, Manifest, FOOTER_LEN, HEADER_LEN, INDEX_ENTRY_LEN,
};
use crate::source::{ByteSource, MemSource, MmapSource};
use fvr_spectrum::{Band, HalfSpectrum, SpectrumMeta, SpectrumSource};
use rayon::prelude::*;
use rustfft::num_complex::Complex32;
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};

/// Default brick-cache budget of [`SpectrumStore::open`]: 1 GiB.
pub const DEFAULT_CACHE_BYTES: usize = 1 << 30;

/// A spectrum store opened for reading: memory-mapped (or in memory), bricks decoded on first
/// use into a bounded cache.
///
/// A store whose bands are split into band groups (format version 5) is read for a selection
/// of its groups ([`open_selecting`](Self::open_selecting)): its [`meta`](SpectrumSource::meta)
/// lists the selected groups' bands, and only their bricks are read. The rows are tiled as
/// [`grid`](Self::grid) says; the cache holds one decoded tile of the selected bands each.
///
/// Implements [`SpectrumSource`], so `fvr_render::Projector::render(&store, …)` renders it
/// directly. `row` cannot return an error: a brick that fails its checksum or does not decode
/// yields rows of NaN (never plausible-looking wrong values) and records the error, which
/// [`check`](Self::check) returns — call it after every render.
pub struct SpectrumStore {
    source: Box<dyn ByteSource>,
    name: String,
    manifest: Manifest,
    /// The selected bands' layout.
    meta: SpectrumMeta,
    index: Vec<IndexEntry>,
    /// The tiling of the rows, values per row those of the selected bands.
    grid: BrickGrid,
    /// The store's band groups, and those read (in order).
    groups: BandGroups,
    selected: Vec<usize>,
    /// The store's encoding (of every band).
    encoding: Encoding,
    cache: BrickCache,
    /// Tiles that failed to decode: the brick and the reason (sticky: cached as NaN).
    failed: Mutex<BTreeMap<usize, (usize, String)>>,
    any_failed: AtomicBool,
    id: u64,
}

/// One row of a store: keeps its brick alive and dereferences to the row's values.
#[derive(Clone)]
pub struct RowRef {
    brick: Arc<LocalBrick>,
    start: usize,
    len: usize,
}

impl std::ops::Deref for RowRef {
    type Target = [Complex32];
    #[inline]
    fn deref(&self) -> &[Complex32] {
        &self.brick.0[self.start..self.start + self.len]
    }
}

/// One thread's handle on a shared brick. The slicer asks for a row at every kernel tap (W²
/// per sample); handing out clones of the shared `Arc` would make all threads increment and
/// decrement the same reference count, and that cache line bouncing between cores cost more
/// than the taps. Each thread keeps its own handle of its recent bricks instead, whose count
/// only it touches.
struct LocalBrick(BrickData);

/// Recent bricks per thread (direct-mapped by brick index). Each entry keeps a brick alive
/// after the shared cache may have dropped it, so the memory beyond the cache budget is at most
/// this many bricks per thread.
const LOCAL_SLOTS: usize = 8;

type LocalSlots = [Option<(u64, usize, Arc<LocalBrick>)>; LOCAL_SLOTS];

thread_local! {
    static LOCAL: RefCell<LocalSlots> = const { RefCell::new([const { None }; LOCAL_SLOTS]) };
}

/// Store identities for the thread-local slots (never reused).
static NEXT_STORE_ID: AtomicU64 = AtomicU64::new(1);

impl SpectrumStore {
    /// Maps and opens a store file with the default cache budget.
    pub fn open(path: &Path) -> Result<Self> {
        Self::open_with_cache(path, DEFAULT_CACHE_BYTES)
    }

    /// Maps and opens a store file; at most about `cache_bytes` of decoded bricks are held.
    pub fn open_with_cache(path: &Path, cache_bytes: usize) -> Result<Self> {
        Self::open_selecting(path, cache_bytes, None)
    }

    /// [`open_with_cache`](Self::open_with_cache), reading only the band groups that hold
    /// any of `bands` (every group when None, or when the store holds none of them).
    pub fn open_selecting(path: &Path, cache_bytes: usize, bands: Option<&[Band]>) -> Result<Self> {
        let len = std::fs::metadata(path)
            .map_err(|e| StoreError::io(path, e))?
            .len();
        if len < (HEADER_LEN + FOOTER_LEN) as u64 {
            // Check the magic of what is there first, for a clearer message on other files.
            let head = std::fs::read(path).map_err(|e| StoreError::io(path, e))?;
            decode_header(&head, &path.display().to_string())?;
            return Err(StoreError::Truncated {
                file: path.display().to_string(),
                what: format!("{len} bytes is shorter than a header and a footer"),
            });
        }
        Self::from_source_selecting(Box::new(MmapSource::open(path)?), cache_bytes, bands)
    }

    /// Opens a store held in memory.
    pub fn from_bytes(bytes: Vec<u8>, name: &str, cache_bytes: usize) -> Result<Self> {
        Self::from_source(Box::new(MemSource::new(bytes, name)), cache_bytes)
    }

    /// Opens a store from any byte source: checks magic, versions, footer, index and
    /// manifest checksums, and that every brick lies inside the file.
    pub fn from_source(source: Box<dyn ByteSource>, cache_bytes: usize) -> Result<Self> {
        Self::from_source_selecting(source, cache_bytes, None)
    }

    /// [`from_source`](Self::from_source), reading only the band groups that hold any of
    /// `bands` (every group when None, or when the store holds none of them).
    pub fn from_source_selecting(
        source: Box<dyn ByteSource>,
        cache_bytes: usize,
        bands: Option<&[Band]>,
    ) -> Result<Self> {
        let name = source.name();
        let bytes = source.bytes();
        let (manifest, index) = parse(bytes, &name)?;
        let mut meta = manifest.meta(&name)?;
        let groups = BandGroups::of(&manifest);
        let wanted: Vec<usize> = bands
            .unwrap_or(&[])
            .iter()
            .filter_map(|b| meta.bands.iter().position(|h| h == b))
            .collect();
        let mut selected = groups.holding(&wanted);
        if bands.is_none() || selected.is_empty() {
            selected = (0..groups.count()).collect();
        }
        meta.bands = selected
            .iter()
            .flat_map(|&g| meta.bands[groups.range(g)].to_vec())
            .collect();
        let grid = BrickGrid::new(
            meta.padded[1],
            meta.padded[2],
            manifest.brick[0] as usize,
            manifest.brick[1] as usize,
            meta.row_len() * meta.band_count(),
        );
        let corrupt = |what: String| StoreError::Corrupt {
            file: name.clone(),
            what,
        };
        if grid.count() * groups.count() != index.len() {
            return Err(corrupt(format!(
                "{} index entries for {} bricks",
                index.len(),
                grid.count() * groups.count()
            )));
        }
        let encoding = crate::writer::encoding_of(&manifest);
        // At least a few of the largest bricks, or rows would be decoded again at every tap.
        let floor = 4 * grid.max_values() * std::mem::size_of::<Complex32>();
        let cache = BrickCache::new(grid.count(), cache_bytes.max(floor));
        Ok(SpectrumStore {
            source,
            name,
            manifest,
            meta,
            index,
            grid,
            groups,
            selected,
            encoding,
            cache,
            failed: Mutex::new(BTreeMap::new()),
            any_failed: AtomicBool::new(false),
            id: NEXT_STORE_ID.fetch_add(1, Relaxed),
        })
    }

    /// How the store was made.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The file (or source name) the store reads.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Where brick `brick` is stored in the file (bytes), for tools and tests that inspect
    /// or damage one brick.
    pub fn brick_bytes(&self, brick: usize) -> Option<std::ops::Range<u64>> {
        self.index
            .get(brick)
            .map(|e| e.offset..e.offset + e.stored_len as u64)
    }

    /// The tiling of the rows (values per row: those of the selected bands). Without band
    /// groups a tile is a brick.
    pub fn grid(&self) -> &BrickGrid {
        &self.grid
    }

    /// The store's band groups.
    pub fn groups(&self) -> &BandGroups {
        &self.groups
    }

    /// The band groups read, in order (their bands are [`meta`](SpectrumSource::meta)'s).
    pub fn selected_groups(&self) -> &[usize] {
        &self.selected
    }

    /// Bricks in the file (tiles × band groups).
    pub fn brick_count(&self) -> usize {
        self.index.len()
    }

    /// Cache counters (e.g. how many bricks were decoded).
    pub fn cache_stats(&self) -> CacheStats {
        self.cache.stats()
    }

    /// Bytes of the whole spectrum (its selected bands) once decoded (what
    /// [`load`](Self::load) allocates).
    pub fn decoded_bytes(&self) -> u64 {
        (self.meta.row_len() * self.meta.band_count() * self.meta.padded[1] * self.meta.padded[2])
            as u64
            * std::mem::size_of::<Complex32>() as u64
    }

    /// Bytes of the store file.
    pub fn file_bytes(&self) -> u64 {
        self.source.bytes().len() as u64
    }

    /// Err unless `tile` is one of the store's tiles.
    fn check_tile(&self, tile: usize) -> Result<()> {
        if tile < self.grid.count() {
            return Ok(());
        }
        Err(StoreError::Invalid(format!(
            "{}: tile {tile} requested of a store of {} tiles",
            self.name,
            self.grid.count()
        )))
    }

    fn brick_error(&self, brick: usize, what: String) -> StoreError {
        let (y, z) = self.grid.ranges(self.groups.tile_and_group(brick).0);
        StoreError::CorruptBrick {
            file: self.name.clone(),
            brick,
            ky0: y.start,
            ky1: y.end,
            kz0: z.start,
            kz1: z.end,
            what,
        }
    }

    /// Decodes brick `brick` of the file (the values of its band group) from the source,
    /// bypassing the cache. A brick number beyond [`brick_count`](Self::brick_count) is an
    /// [`StoreError::Invalid`] error naming the file.
    pub fn decode(&self, brick: usize) -> Result<Vec<Complex32>> {
        let Some(e) = self.index.get(brick) else {
            return Err(StoreError::Invalid(format!(
                "{}: brick {brick} requested of a store of {} bricks",
                self.name,
                self.index.len()
            )));
        };
        let (tile, g) = self.groups.tile_and_group(brick);
        self.source
            .prefetch(e.offset as usize, e.stored_len as usize);
        let stored =
            &self.source.bytes()[e.offset as usize..e.offset as usize + e.stored_len as usize];
        let values = self.grid.rows(tile) * self.meta.row_len() * self.groups.range(g).len();
        let decoded = decode_brick(stored, e, values, &self.groups.encoding(&self.encoding, g))
            .map_err(|what| self.brick_error(brick, what));
        // Its decoded values are what is kept (in the cache, or in a loaded spectrum): its
        // mapped pages leave the process (and the budget) now.
        self.source
            .release(e.offset as usize, e.stored_len as usize);
        decoded
    }

    /// Decodes tile `tile` of the selected bands (the bricks of each selected group,
    /// interleaved band by band), bypassing the cache. A tile beyond the grid's is an
    /// [`StoreError::Invalid`] error.
    pub fn decode_tile(&self, tile: usize) -> Result<Vec<Complex32>> {
        self.check_tile(tile)?;
        if let [g] = self.selected[..] {
            return self.decode(self.groups.brick(tile, g));
        }
        let all = self.meta.band_count();
        let mut out = vec![Complex32::new(0.0, 0.0); self.grid.values(tile)];
        let mut first = 0;
        for &g in &self.selected {
            let n = self.groups.range(g).len();
            let part = self.decode(self.groups.brick(tile, g))?;
            for (dst, src) in out.chunks_exact_mut(all).zip(part.chunks_exact(n)) {
                dst[first..first + n].copy_from_slice(src);
            }
            first += n;
        }
        Ok(out)
    }

    /// Tile `tile` through the cache, and the failed brick with the reason if it failed to
    /// decode (it is then all NaN).
    fn fetch(&self, tile: usize) -> (BrickData, Option<(usize, String)>) {
        let data = self
            .cache
            .get_or_load(tile, || match self.decode_tile(tile) {
                Ok(v) => v.into(),
                Err(e) => {
                    let failure = match e {
                        StoreError::CorruptBrick { brick, what, .. } => (brick, what),
                        other => (self.groups.brick(tile, self.selected[0]), other.to_string()),
                    };
                    self.failed
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .insert(tile, failure);
                    self.any_failed.store(true, Relaxed);
                    vec![Complex32::new(f32::NAN, f32::NAN); self.grid.values(tile)].into()
                }
            });
        if self.any_failed.load(Relaxed) {
            if let Some(failure) = self
                .failed
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .get(&tile)
            {
                return (data, Some(failure.clone()));
            }
        }
        (data, None)
    }

    /// Tile `tile` of the selected bands, through the cache.
    pub fn tile(&self, tile: usize) -> Result<BrickData> {
        self.check_tile(tile)?;
        match self.fetch(tile) {
            (d, None) => Ok(d),
            (_, Some((brick, what))) => Err(self.brick_error(brick, what)),
        }
    }

    /// Err naming the file and the first brick if any row read so far came from a corrupt
    /// brick (such rows are NaN). Call it after every render; the state is sticky.
    pub fn check(&self) -> Result<()> {
        if !self.any_failed.load(Relaxed) {
            return Ok(());
        }
        let failed = self.failed.lock().unwrap_or_else(|p| p.into_inner());
        match failed.values().next() {
            Some((brick, what)) => Err(self.brick_error(*brick, what.clone())),
            None => Ok(()),
        }
    }

    /// Decodes and checks every brick of the file, of every band group (in parallel,
    /// bypassing the cache).
    pub fn verify(&self) -> Result<()> {
        (0..self.index.len())
            .into_par_iter()
            .try_for_each(|b| self.decode(b).map(|_| ()))
    }

    /// The whole store (its selected bands) as an in-memory half spectrum (the fast path when
    /// it fits in RAM: rows are then plain slices).
    pub fn load(&self) -> Result<HalfSpectrum> {
        let row_values = self.grid.row_values;
        let [_, n1, n2] = self.meta.padded;
        let mut data = vec![Complex32::new(0.0, 0.0); row_values * n1 * n2];
        // All of it is read: let the kernel read ahead over the whole file (each brick is
        // prefetched as it is decoded when only some band groups are read).
        if self.selected.len() == self.groups.count() {
            self.source.prefetch(0, self.source.bytes().len());
        }
        // Split the output by kz planes and decode brick columns of one zb at a time.
        let plane = row_values * n1;
        let bz = self.grid.bz;
        data.par_chunks_mut(plane * bz)
            .enumerate()
            .try_for_each(|(zb, chunk)| -> Result<()> {
                for yb in 0..self.grid.nby() {
                    let b = self.grid.index(yb, zb);
                    let vals = self.decode_tile(b)?;
                    let (yr, zr) = self.grid.ranges(b);
                    for (lz, _kz) in zr.clone().enumerate() {
                        for (ly, ky) in yr.clone().enumerate() {
                            let src = (lz * yr.len() + ly) * row_values;
                            let dst = (lz * n1 + ky) * row_values;
                            chunk[dst..dst + row_values]
                                .copy_from_slice(&vals[src..src + row_values]);
                        }
                    }
                }
                Ok(())
            })?;
        Ok(HalfSpectrum::from_parts(self.meta.clone(), data))
    }
}

impl SpectrumSource for SpectrumStore {
    fn failure(&self) -> std::result::Result<(), fvr_spectrum::SourceError> {
        self.check()
            .map_err(|e| Box::new(e) as fvr_spectrum::SourceError)
    }

    type Row<'a> = RowRef;
    type Group<'a> = BrickData;

    fn meta(&self) -> &SpectrumMeta {
        &self.meta
    }

    #[inline]
    fn row(&self, ky: usize, kz: usize) -> RowRef {
        let (b, start) = self.grid.locate(ky, kz);
        let brick = LOCAL.with(|slots| {
            let mut slots = slots.borrow_mut();
            let slot = &mut slots[b % LOCAL_SLOTS];
            if let Some((id, brick, h)) = slot.as_ref() {
                if *id == self.id && *brick == b {
                    self.cache.touch(b);
                    return h.clone();
                }
            }
            // A corrupt brick comes back as NaN and is recorded for `check`.
            let (data, _) = self.fetch(b);
            let h = Arc::new(LocalBrick(data));
            *slot = Some((self.id, b, h.clone()));
            h
        });
        RowRef {
            brick,
            start,
            len: self.grid.row_values,
        }
    }

    /// The bricks: `BrickGrid::index` numbers them z-fastest, as the trait does.
    fn group_extent(&self) -> (usize, usize) {
        (self.grid.by, self.grid.bz)
    }

    /// The brick, through the cache (a corrupt one as NaN, recorded for `check`).
    fn group(&self, g: usize) -> BrickData {
        self.fetch(g).0
    }
}

/// Parses footer, index and manifest, checking everything but the brick payloads.
fn parse(bytes: &[u8], name: &str) -> Result<(Manifest, Vec<IndexEntry>)> {
    decode_header(bytes, name)?;
    let len = bytes.len() as u64;
    if len < (HEADER_LEN + FOOTER_LEN) as u64 {
        return Err(StoreError::Truncated {
            file: name.into(),
            what: format!("{len} bytes is shorter than a header and a footer"),
        });
    }
    let footer = Footer::decode(&bytes[bytes.len() - FOOTER_LEN..], name)?;
    let body_end = len - FOOTER_LEN as u64;
    let trunc = |what: String| StoreError::Truncated {
        file: name.into(),
        what,
    };
    let corrupt = |what: String| StoreError::Corrupt {
        file: name.into(),
        what,
    };
    let index_len = footer
        .brick_count
        .checked_mul(INDEX_ENTRY_LEN as u64)
        .ok_or_else(|| corrupt("brick count overflows".into()))?;
    let index_end = footer
        .index_offset
        .checked_add(index_len)
        .ok_or_else(|| corrupt("index offset overflows".into()))?;
    let manifest_end = footer
        .manifest_offset
        .checked_add(footer.manifest_len)
        .ok_or_else(|| corrupt("manifest offset overflows".into()))?;
    if index_end > body_end || manifest_end > body_end || footer.index_offset < HEADER_LEN as u64 {
        return Err(trunc(format!(
            "index ({}..{index_end}) or manifest ({}..{manifest_end}) lies outside the {len}-byte file",
            footer.index_offset, footer.manifest_offset
        )));
    }
    let index_bytes = &bytes[footer.index_offset as usize..index_end as usize];
    if crc32fast::hash(index_bytes) != footer.index_crc32 {
        return Err(corrupt("index checksum mismatch".into()));
    }
    let manifest_bytes = &bytes[footer.manifest_offset as usize..manifest_end as usize];
    if crc32fast::hash(manifest_bytes) != footer.manifest_crc32 {
        return Err(corrupt("manifest checksum mismatch".into()));
    }
    let manifest = Manifest::decode(manifest_bytes, name)?;
    if manifest.format_version != footer.version {
        return Err(corrupt(format!(
            "manifest says format version {}, footer {}",
            manifest.format_version, footer.version
        )));
    }
    let index: Vec<IndexEntry> = index_bytes
        .chunks_exact(INDEX_ENTRY_LEN)
        .map(IndexEntry::read)
        .collect();
    for (i, e) in index.iter().enumerate() {
        let end = e.offset.checked_add(e.stored_len as u64);
        if e.offset < HEADER_LEN as u64 || end.is_none_or(|end| end > footer.index_offset) {
            return Err(trunc(format!(
                "brick {i} ({} bytes at {}) lies outside the brick area",
                e.stored_len, e.offset
            )));
        }
    }
    Ok((manifest, index))
}

/// Reads only the manifest of a store file (no mapping; used by the cache lookup).
pub fn read_manifest(path: &Path) -> Result<Manifest> {
    use std::io::{Read, Seek, SeekFrom};
    let name = path.display().to_string();
    let mut f = std::fs::File::open(path).map_err(|e| StoreError::io(path, e))?;
    let len = f.metadata().map_err(|e| StoreError::io(path, e))?.len();
    let mut head = vec![0u8; HEADER_LEN.min(len as usize)];
    f.read_exact(&mut head)
        .map_err(|e| StoreError::io(path, e))?;
    decode_header(&head, &name)?;
    if len < (HEADER_LEN + FOOTER_LEN) as u64 {
        return Err(StoreError::Truncated {
            file: name,
            what: format!("{len} bytes is shorter than a header and a footer"),
        });
    }
    let mut foot = [0u8; FOOTER_LEN];
    f.seek(SeekFrom::Start(len - FOOTER_LEN as u64))
        .and_then(|_| f.read_exact(&mut foot))
        .map_err(|e| StoreError::io(path, e))?;
    let footer = Footer::decode(&foot, &name)?;
    let end = footer.manifest_offset.saturating_add(footer.manifest_len);
    if end > len - FOOTER_LEN as u64 || footer.manifest_len > 1 << 24 {
        return Err(StoreError::Truncated {
            file: name,
            what: "the manifest lies outside the file".into(),
        });
    }
    let mut m = vec![0u8; footer.manifest_len as usize];
    f.seek(SeekFrom::Start(footer.manifest_offset))
        .and_then(|_| f.read_exact(&mut m))
        .map_err(|e| StoreError::io(path, e))?;
    if crc32fast::hash(&m) != footer.manifest_crc32 {
        return Err(StoreError::Corrupt {
            file: name,
            what: "manifest checksum mismatch".into(),
        });
    }
    let manifest = Manifest::decode(&m, &name)?;
    manifest.meta(&name)?;
    Ok(manifest)
}

impl std::fmt::Debug for SpectrumStore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpectrumStore")
            .field("name", &self.name)
            .field("manifest", &self.manifest)
            .finish_non_exhaustive()
    }
}
