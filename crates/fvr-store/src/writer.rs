//! Writing stores: the sequential writer, bricks from an in-memory spectrum, and the
//! temporary-name-then-rename discipline that makes a finished file the only trusted one.

use crate::brick::{encode_brick, BrickGrid, EncodedBrick, Encoding};
use crate::error::{Result, StoreError};
use crate::format::{
    encode_header, Footer, IndexEntry, Manifest, BRICK_ALIGN, FORMAT_VERSION, HEADER_LEN,
};
use fvr_spectrum::{HalfSpectrum, SpectrumSource};
use rayon::prelude::*;
use rustfft::num_complex::Complex32;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Appends bricks to a store, then the index, manifest and footer.
pub struct StoreWriter<W: Write> {
    out: W,
    pos: u64,
    manifest: Manifest,
    grid: BrickGrid,
    index: Vec<Option<IndexEntry>>,
}

impl<W: Write> StoreWriter<W> {
    /// Writes the header. `manifest` must describe the bricks that follow.
    pub fn new(mut out: W, manifest: Manifest) -> Result<Self> {
        let meta = manifest.meta("(new store)")?;
        let grid = BrickGrid::new(
            meta.padded[1],
            meta.padded[2],
            manifest.brick[0] as usize,
            manifest.brick[1] as usize,
            meta.row_len() * meta.band_count(),
        );
        if grid.by != manifest.brick[0] as usize || grid.bz != manifest.brick[1] as usize {
            return Err(StoreError::Invalid(format!(
                "brick {:?} exceeds the padded grid {}x{}",
                manifest.brick, meta.padded[1], meta.padded[2]
            )));
        }
        out.write_all(&encode_header())
            .map_err(|e| StoreError::io("(store)", e))?;
        Ok(StoreWriter {
            out,
            pos: HEADER_LEN as u64,
            index: vec![None; grid.count()],
            manifest,
            grid,
        })
    }

    /// The brick tiling.
    pub fn grid(&self) -> &BrickGrid {
        &self.grid
    }

    /// How bricks must be encoded for this store.
    pub fn encoding(&self) -> Encoding {
        encoding_of(&self.manifest)
    }

    fn write(&mut self, b: &[u8]) -> Result<()> {
        self.out
            .write_all(b)
            .map_err(|e| StoreError::io("(store)", e))?;
        self.pos += b.len() as u64;
        Ok(())
    }

    /// Appends brick `brick` (any order; each exactly once).
    pub fn write_brick(&mut self, brick: usize, enc: &EncodedBrick) -> Result<()> {
        if self.index.get(brick).is_none_or(|e| e.is_some()) {
            return Err(StoreError::Invalid(format!(
                "brick {brick} written twice or out of range"
            )));
        }
        let pad = self.pos.next_multiple_of(BRICK_ALIGN) - self.pos;
        self.write(&[0u8; BRICK_ALIGN as usize][..pad as usize])?;
        let stored_len = u32::try_from(enc.bytes.len())
            .map_err(|_| StoreError::Invalid("brick larger than 4 GiB".into()))?;
        self.index[brick] = Some(IndexEntry {
            offset: self.pos,
            stored_len,
            raw_len: enc.raw_len,
            crc32: enc.crc32,
        });
        self.write(&enc.bytes)
    }

    /// Writes index, manifest and footer; returns the writer.
    pub fn finish(mut self) -> Result<W> {
        let mut index = Vec::with_capacity(self.index.len() * crate::format::INDEX_ENTRY_LEN);
        for (i, e) in self.index.iter().enumerate() {
            e.ok_or_else(|| StoreError::Invalid(format!("brick {i} was never written")))?
                .write(&mut index);
        }
        let pad = self.pos.next_multiple_of(BRICK_ALIGN) - self.pos;
        self.write(&[0u8; BRICK_ALIGN as usize][..pad as usize])?;
        let index_offset = self.pos;
        self.write(&index)?;
        let manifest = self.manifest.encode();
        let manifest_offset = self.pos;
        self.write(&manifest)?;
        let footer = Footer {
            index_offset,
            brick_count: self.index.len() as u64,
            manifest_offset,
            manifest_len: manifest.len() as u64,
            index_crc32: crc32fast::hash(&index),
            manifest_crc32: crc32fast::hash(&manifest),
            version: FORMAT_VERSION,
        };
        self.write(&footer.encode())?;
        self.out.flush().map_err(|e| StoreError::io("(store)", e))?;
        Ok(self.out)
    }
}

/// The brick encoding a manifest prescribes.
pub fn encoding_of(m: &Manifest) -> Encoding {
    Encoding {
        precision: m.precision,
        shuffle: m.shuffle,
        codec: m.codec,
        bands: m.bands.len(),
    }
}

/// Gathers the rows of brick `brick` of an in-memory spectrum.
pub fn brick_values(spec: &HalfSpectrum, grid: &BrickGrid, brick: usize) -> Vec<Complex32> {
    let (yr, zr) = grid.ranges(brick);
    let mut v = Vec::with_capacity(grid.values(brick));
    for kz in zr {
        for ky in yr.clone() {
            v.extend_from_slice(spec.row(ky, kz));
        }
    }
    v
}

/// Writes all bricks of an in-memory spectrum (encoded in parallel, written in index order).
pub fn write_spectrum<W: Write>(w: &mut StoreWriter<W>, spec: &HalfSpectrum) -> Result<()> {
    let enc = w.encoding();
    let grid = w.grid().clone();
    let chunk = 4 * rayon::current_num_threads().max(1);
    let all: Vec<usize> = (0..grid.count()).collect();
    for ids in all.chunks(chunk) {
        let encoded: Vec<EncodedBrick> = ids
            .par_iter()
            .map(|&b| encode_brick(&brick_values(spec, &grid, b), &enc))
            .collect::<Result<_>>()?;
        for (&b, e) in ids.iter().zip(&encoded) {
            w.write_brick(b, e)?;
        }
    }
    Ok(())
}

/// The temporary name a store is written under before it is renamed to `path`: hidden (a
/// leading dot), in the same directory (so the rename is atomic), unique per process, time
/// and call, and never ending in `.fvrs` (so no lookup ever matches it).
pub fn temp_name(path: &Path) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let file = path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_else(|| "store".into());
    let name = format!(
        ".{file}.tmp-{}-{nanos}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    );
    path.with_file_name(name)
}

/// Marker in every temporary name (what `fvr cache gc` looks for).
pub const TEMP_MARKER: &str = ".tmp-";

/// Creates `path` atomically: `write` fills a buffered temporary file in the same directory,
/// which is flushed, fsynced and renamed over `path` only if `write` succeeded (then the
/// directory is fsynced too). On error, or if the process dies, `path` is untouched; a
/// leftover temporary file is never mistaken for a store (see [`temp_name`]).
pub fn write_atomically<T>(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<T>,
) -> Result<T> {
    let tmp = temp_name(path);
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(|e| StoreError::io(&tmp, e))?;
    let mut buf = std::io::BufWriter::with_capacity(1 << 20, file);
    let result = (|| {
        let v = write(&mut buf)?;
        let file = buf
            .into_inner()
            .map_err(|e| StoreError::io(&tmp, e.into_error()))?;
        file.sync_all().map_err(|e| StoreError::io(&tmp, e))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(|e| StoreError::io(path, e))?;
        if let Some(dir) = path.parent() {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            // Makes the rename itself durable; not all platforms can open directories.
            if let Ok(d) = std::fs::File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(v)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
