//! Writing stores: the sequential writer, bricks from an in-memory spectrum, and the
//! temporary-name-then-rename discipline that makes a finished file the only trusted one.

use crate::brick::{encode_tile, BandGroups, BrickGrid, EncodedBrick, Encoding};
use crate::error::{Result, StoreError};
use crate::format::{
    encode_header, version_for, Footer, IndexEntry, Manifest, BRICK_ALIGN, HEADER_LEN,
};
use fvr_spectrum::{HalfSpectrum, SpectrumSource};
use rayon::prelude::*;
use rustfft::num_complex::Complex32;
use std::io::Write;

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
