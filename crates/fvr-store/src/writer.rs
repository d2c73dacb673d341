//! Writing stores: the sequential writer, bricks from an in-memory spectrum, and the
//! temporary-name-then-rename discipline that makes a finished file the only trusted one.

use crate::brick::{encode_tile, BandGroups, BrickGrid, EncodedBrick, Encoding};
use crate::error::{Result, StoreError};
use crate::format::{
    encode_header, version_for, Footer, IndexEntry, Manifest, BRICK_ALIGN, HEADER_LEN,
};
use fvr_core::atomic::Writeback;
use fvr_spectrum::{HalfSpectrum, RowOrder, SpectrumSource};
use rayon::prelude::*;
use rustfft::num_complex::Complex32;
use std::io::{BufWriter, Write};

/// Appends bricks to a store, then the index, manifest and footer.
pub struct StoreWriter<W: Write> {
    out: W,
    pos: u64,
    manifest: Manifest,
    grid: BrickGrid,
    groups: BandGroups,
    index: Vec<Option<IndexEntry>>,
}

impl<W: Write> StoreWriter<W> {
    /// Writes the header. `manifest` must describe the bricks that follow.
    pub fn new(mut out: W, manifest: Manifest) -> Result<Self> {
        let meta = manifest.meta("(new store)")?;
        let version = version_for(
            manifest.value_exponent,
            manifest.has_provenance(),
            !manifest.groups.is_empty(),
        );
        if manifest.format_version != version {
            return Err(StoreError::Invalid(format!(
                "a store of value exponent {} and {} band group(s) is written in version \
                 {version}, not {}",
                manifest.value_exponent,
                manifest.groups.len().max(1),
                manifest.format_version
            )));
        }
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
        out.write_all(&encode_header(manifest.format_version))
            .map_err(StoreError::unnamed_io)?;
        let groups = BandGroups::of(&manifest);
        Ok(StoreWriter {
            out,
            pos: HEADER_LEN as u64,
            index: vec![None; grid.count() * groups.count()],
            manifest,
            grid,
            groups,
        })
    }

    /// The tiling of the rows (every band's values per tile; see [`groups`](Self::groups)).
    pub fn grid(&self) -> &BrickGrid {
        &self.grid
    }

    /// The band groups: tile t of group g is brick [`BandGroups::brick`]`(t, g)`.
    pub fn groups(&self) -> &BandGroups {
        &self.groups
    }

    /// Appends the bricks of tile `tile`, one per band group ([`encode_tile`]).
    pub fn write_tile(&mut self, tile: usize, bricks: &[EncodedBrick]) -> Result<()> {
        if bricks.len() != self.groups.count() {
            return Err(StoreError::Invalid(format!(
                "{} bricks for a tile of {} band groups",
                bricks.len(),
                self.groups.count()
            )));
        }
        for (g, e) in bricks.iter().enumerate() {
            self.write_brick(self.groups.brick(tile, g), e)?;
        }
        Ok(())
    }

    /// How bricks must be encoded for this store.
    pub fn encoding(&self) -> Encoding {
        encoding_of(&self.manifest)
    }

    fn write(&mut self, b: &[u8]) -> Result<()> {
        self.out.write_all(b).map_err(StoreError::unnamed_io)?;
        self.pos += b.len() as u64;
        Ok(())
    }

    /// Appends brick `brick` of the index (any order; each exactly once).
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
            version: self.manifest.format_version,
        };
        self.write(&footer.encode())?;
        self.out.flush().map_err(StoreError::unnamed_io)?;
        Ok(self.out)
    }
}

/// A store's destination: any writer ([`Plain`]), or the atomic file writer, which can also
/// take the brick section through a mapping of the file ([`Writeback::append_mapped`]).
pub trait Sink: Write {
    /// The file's writer behind any buffer (flushed), if the next bytes can be mapped.
    fn mapped(&mut self) -> std::io::Result<Option<&mut Writeback>>;
}

/// Any writer as a [`Sink`] that writes every byte.
pub struct Plain<W>(pub W);

impl<W: Write> Write for Plain<W> {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.write(b)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()
    }
}

impl<W: Write> Sink for Plain<W> {
    fn mapped(&mut self) -> std::io::Result<Option<&mut Writeback>> {
        Ok(None)
    }
}

impl Sink for &mut BufWriter<Writeback> {
    fn mapped(&mut self) -> std::io::Result<Option<&mut Writeback>> {
        if !fvr_core::atomic::APPEND_MAPPED {
            return Ok(None);
        }
        self.flush()?;
        Ok(Some(self.get_mut()))
    }
}

/// What [`StoreWriter::write_spectrum_mapped`]'s mapping can fail with.
enum MapError {
    Io(std::io::Error),
    Store(StoreError),
}

impl From<std::io::Error> for MapError {
    fn from(e: std::io::Error) -> Self {
        MapError::Io(e)
    }
}

impl<W: Sink> StoreWriter<W> {
    /// Writes the whole brick section by `transform`, which fills a spectrum in place: its
    /// values in rows ordered by the given [`RowOrder`] (blocks of the bricks' `by` rows in
    /// y), so that they are the bricks' bytes as they stand, mapped from the file. Only for
    /// bricks stored as their values are (f32, not shuffled, not compressed, one band group,
    /// a little-endian machine) before any brick is written, and a file sink that can map
    /// them ([`Writeback::append_mapped`]); otherwise `Ok(false)` without calling
    /// `transform`. The bricks' checksums are computed from the mapping. The file's bytes are
    /// those of [`write_spectrum`] of the same spectrum.
    pub(crate) fn write_spectrum_mapped(
        &mut self,
        transform: impl FnOnce(&mut [Complex32], RowOrder) -> Result<()>,
    ) -> Result<bool> {
        let enc = self.encoding();
        let plain = enc.precision == crate::format::Precision::F32
            && !enc.shuffle
            && enc.codec == crate::format::Codec::None
            && self.groups.count() == 1
            && cfg!(target_endian = "little")
            && self.index.iter().all(Option::is_none);
        if !plain {
            return Ok(false);
        }
        let grid = self.grid.clone();
        let Some(file) = self.out.mapped().map_err(StoreError::unnamed_io)? else {
            return Ok(false);
        };
        // Each brick's bytes, checked before any work: the index holds 32-bit lengths.
        let sizes = (0..grid.count())
            .map(|b| u32::try_from(grid.values(b) * std::mem::size_of::<Complex32>()))
            .collect::<std::result::Result<Vec<u32>, _>>()
            .map_err(|_| StoreError::Invalid("brick larger than 4 GiB".into()))?;
        let len = grid.n1 * grid.n2 * grid.row_values * std::mem::size_of::<Complex32>();
        let step_count = grid.count() as u64;
        let crcs = file
            .append_mapped(len, |bytes| -> std::result::Result<Vec<u32>, MapError> {
                let values: &mut [Complex32] = bytemuck::try_cast_slice_mut(bytes)
                    .map_err(|e| MapError::Store(StoreError::Invalid(format!("mapping: {e}"))))?;
                transform(values, RowOrder::new(grid.n1, grid.n2, grid.by))
                    .map_err(MapError::Store)?;
                let step = fvr_volume::progress::Step::begin("checksumming bricks", step_count);
                let bytes: &[u8] = bytemuck::cast_slice(values);
                let starts: Vec<usize> = std::iter::once(0)
                    .chain(sizes.iter().scan(0, |at, &n| {
                        *at += n as usize;
                        Some(*at)
                    }))
                    .collect();
                let crcs = (0..grid.count())
                    .into_par_iter()
                    .map(|b| {
                        let c = crc32fast::hash(&bytes[starts[b]..starts[b + 1]]);
                        step.advance(1);
                        c
                    })
                    .collect();
                Ok(crcs)
            })
            .map_err(|e| match e {
                MapError::Io(e) => StoreError::unnamed_io(e),
                MapError::Store(e) => e,
            })?;
        let Some(crcs) = crcs else {
            return Ok(false);
        };
        for (b, (crc32, n)) in crcs.into_iter().zip(sizes).enumerate() {
            self.index[b] = Some(IndexEntry {
                offset: self.pos,
                stored_len: n,
                raw_len: n,
                crc32,
            });
            self.pos += n as u64;
        }
        Ok(true)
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

/// Writes all bricks of an in-memory spectrum: encoded in parallel, written in index order
/// (tile by tile, each tile's band groups in turn).
///
/// Encoding the next chunk of bricks overlaps writing this one: a producer thread encodes
/// chunks on the rayon pool and hands them over in order through a channel two chunks deep,
/// while this thread writes (the file's bytes are those of encoding and writing in turn).
pub fn write_spectrum<W: Write>(w: &mut StoreWriter<W>, spec: &HalfSpectrum) -> Result<()> {
    let enc = w.encoding();
    let grid = w.grid().clone();
    let groups = w.groups().clone();
    let count = grid.count();
    let chunk = 4 * rayon::current_num_threads().max(1);
    let step = fvr_volume::progress::Step::begin("encoding and writing bricks", count as u64);
    std::thread::scope(|s| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Result<Vec<Vec<EncodedBrick>>>>(2);
        let (grid, groups) = (&grid, &groups);
        s.spawn(move || {
            for start in (0..count).step_by(chunk) {
                let encoded: Result<Vec<Vec<EncodedBrick>>> = (start..(start + chunk).min(count))
                    .into_par_iter()
                    .map(|t| encode_tile(&brick_values(spec, grid, t), groups, &enc))
                    .collect();
                let failed = encoded.is_err();
                // A closed channel: the writer failed and returned; stop encoding.
                if tx.send(encoded).is_err() || failed {
                    return;
                }
            }
        });
        let mut next = 0;
        for encoded in rx {
            let encoded = encoded?;
            for e in &encoded {
                w.write_tile(next, e)?;
                next += 1;
            }
            step.advance(encoded.len() as u64);
        }
        if next != count {
            return Err(StoreError::Invalid(format!(
                "{next} of {count} bricks were encoded"
            )));
        }
        Ok(())
    })
}

pub use fvr_core::atomic::{temp_name, write_atomically, TEMP_MARKER};
