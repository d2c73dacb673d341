//! Bricks: which rows each holds, and how their samples become stored bytes and back.
//!
//! A brick holds the full stored rows (all `row_len` columns, all bands interleaved) of a
//! `by × bz` block of (ky, kz), so every row lies in exactly one brick. Bricks are numbered
//! `yb · nbz + zb`; inside a brick the rows are ordered kz-major: row (ky, kz) is row
//! `(kz − zb·bz) · rows_y + (ky − yb·by)`, `rows_y` the brick's extent in ky (the last brick
//! along an axis may be shorter).

use crate::error::{Result, StoreError};
use crate::format::{Codec, IndexEntry, Precision};
use half::f16;
use half::slice::HalfFloatSliceExt;
use rustfft::num_complex::Complex32;

/// The brick tiling of the (ky, kz) rows.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BrickGrid {
    /// Padded sizes along y and z (rows per axis).
    pub n1: usize,
    pub n2: usize,
    /// Brick extent in ky and kz.
    pub by: usize,
    pub bz: usize,
    /// Values per row: row_len · bands.
    pub row_values: usize,
}

impl BrickGrid {
    pub fn new(n1: usize, n2: usize, by: usize, bz: usize, row_values: usize) -> Self {
        assert!(by > 0 && bz > 0, "brick extents must be positive");
        BrickGrid {
            n1,
            n2,
            by: by.min(n1),
            bz: bz.min(n2),
            row_values,
        }
    }

    /// Bricks along ky.
    pub fn nby(&self) -> usize {
        self.n1.div_ceil(self.by)
    }

    /// Bricks along kz.
    pub fn nbz(&self) -> usize {
        self.n2.div_ceil(self.bz)
    }

    /// Number of bricks.
    pub fn count(&self) -> usize {
        self.nby() * self.nbz()
    }

    /// The brick index of (yb, zb).
    pub fn index(&self, yb: usize, zb: usize) -> usize {
        yb * self.nbz() + zb
    }

    /// (yb, zb) of a brick index.
    pub fn coords(&self, brick: usize) -> (usize, usize) {
        (brick / self.nbz(), brick % self.nbz())
    }

    /// The ky and kz ranges of a brick.
    pub fn ranges(&self, brick: usize) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let (yb, zb) = self.coords(brick);
        let y0 = yb * self.by;
        let z0 = zb * self.bz;
        (
            y0..(y0 + self.by).min(self.n1),
            z0..(z0 + self.bz).min(self.n2),
        )
    }

    /// Rows in a brick.
    pub fn rows(&self, brick: usize) -> usize {
        let (y, z) = self.ranges(brick);
        y.len() * z.len()
    }

    /// Complex values in a brick.
    pub fn values(&self, brick: usize) -> usize {
        self.rows(brick) * self.row_values
    }

    /// The largest brick's value count.
    pub fn max_values(&self) -> usize {
        self.by * self.bz * self.row_values
    }

    /// (brick, first value of the row inside the brick) of row (ky, kz).
    #[inline]
    pub fn locate(&self, ky: usize, kz: usize) -> (usize, usize) {
        let (yb, zb) = (ky / self.by, kz / self.bz);
        let rows_y = self.by.min(self.n1 - yb * self.by);
        let r = (kz - zb * self.bz) * rows_y + (ky - yb * self.by);
        (yb * self.nbz() + zb, r * self.row_values)
    }
}

/// The brick sets of a store: its band groups (`formats/spectrum.md`, "Band groups"). The
/// rows are tiled by a [`BrickGrid`]; tile t of group g, holding that group's bands of the
/// tile's rows, is brick `t · G + g` of the index (G groups). A store without groups has one
/// group of every band, and its brick t is tile t.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BandGroups {
    ranges: Vec<std::ops::Range<usize>>,
}

impl BandGroups {
    /// The groups a manifest records.
    pub fn of(m: &crate::format::Manifest) -> Self {
        BandGroups {
            ranges: m.group_ranges(),
        }
    }

    /// Number of groups (brick sets).
    pub fn count(&self) -> usize {
        self.ranges.len()
    }

    /// The bands of group `g` (indices in storage order).
    pub fn range(&self, g: usize) -> std::ops::Range<usize> {
        self.ranges[g].clone()
    }

    /// Index of the brick of tile `tile` in group `g`.
    #[inline]
    pub fn brick(&self, tile: usize, g: usize) -> usize {
        tile * self.ranges.len() + g
    }

    /// (tile, group) of brick `brick`.
    #[inline]
    pub fn tile_and_group(&self, brick: usize) -> (usize, usize) {
        (brick / self.ranges.len(), brick % self.ranges.len())
    }

    /// The groups holding any of `bands` (indices), in order.
    pub fn holding(&self, bands: &[usize]) -> Vec<usize> {
        (0..self.count())
            .filter(|&g| bands.iter().any(|b| self.ranges[g].contains(b)))
            .collect()
    }

    /// How group `g`'s bricks are encoded, `enc` being the store's (of every band).
    pub fn encoding(&self, enc: &Encoding, g: usize) -> Encoding {
        Encoding {
            bands: self.ranges[g].len(),
            ..*enc
        }
    }
}

/// The values of the bands `bands` (a range of the `all` interleaved bands) of interleaved
/// values, interleaved in turn.
pub fn band_values(
    values: &[Complex32],
    all: usize,
    bands: std::ops::Range<usize>,
) -> Vec<Complex32> {
    if bands == (0..all) {
        return values.to_vec();
    }
    let mut out = Vec::with_capacity(values.len() / all * bands.len());
    for column in values.chunks_exact(all) {
        out.extend_from_slice(&column[bands.clone()]);
    }
    out
}

/// Encodes one tile's values (its rows in brick order, every band of the store interleaved,
/// `enc` the store's encoding) as one brick per band group, in group order.
pub fn encode_tile(
    values: &[Complex32],
    groups: &BandGroups,
    enc: &Encoding,
) -> Result<Vec<EncodedBrick>> {
    if groups.count() == 1 {
        return Ok(vec![encode_brick(values, enc)?]);
    }
    (0..groups.count())
        .map(|g| {
            encode_brick(
                &band_values(values, enc.bands, groups.range(g)),
                &groups.encoding(enc, g),
            )
        })
        .collect()
}

/// How brick samples are turned into stored bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Encoding {
    pub precision: Precision,
    pub shuffle: bool,
    pub codec: Codec,
    /// Interleaved bands per column (the f16 scales are per band).
    pub bands: usize,
}

/// One brick ready to be appended to a store.
#[derive(Clone, Debug)]
pub struct EncodedBrick {
    pub bytes: Vec<u8>,
    pub raw_len: u32,
    pub crc32: u32,
}

/// The power-of-two scale of f16 values: maps the largest magnitude `max` to at most 2^15
/// (binary16 reaches 65504), so the relative precision is that of f16 near the brick's peak
/// and values down to ~2^-24·2^15 of it stay normal or gradually subnormal.
fn f16_scale(max: f32) -> f32 {
    if !(max.is_finite() && max > 0.0) {
        return 1.0;
    }
    let e = (max.log2().ceil() as i32 - 15).clamp(-126, 110);
    let s = 2f32.powi(e);
    // log2 rounding may leave max/s a hair above 2^15: still far below 65504.
    debug_assert!(max / s <= 65504.0);
    s
}

/// Encodes the complex values of one brick (rows in brick order, bands interleaved).
pub fn encode_brick(values: &[Complex32], enc: &Encoding) -> Result<EncodedBrick> {
    let mut raw = Vec::new();
    let values_start;
    match enc.precision {
        Precision::F32 => {
            values_start = 0;
            let le = crate::bytes::complex_le(values);
            if !enc.shuffle {
                // Straight from the values: no intermediate copy.
                let raw_len = u32::try_from(le.len()).map_err(|_| {
                    StoreError::Invalid(format!("brick of {} bytes is too large", le.len()))
                })?;
                let bytes = match enc.codec {
                    Codec::None => le.into_owned(),
                    Codec::Zstd { level } => zstd::bulk::compress(&le, level).map_err(|e| {
                        StoreError::Invalid(format!("zstd compression failed: {e}"))
                    })?,
                };
                let crc32 = crc32fast::hash(&bytes);
                return Ok(EncodedBrick {
                    bytes,
                    raw_len,
                    crc32,
                });
            }
            raw.extend_from_slice(&le);
        }
        Precision::F16 => {
            let b = enc.bands;
            let mut max = vec![0.0f32; b];
            for (i, v) in values.iter().enumerate() {
                let m = &mut max[i % b];
                *m = m.max(v.re.abs()).max(v.im.abs());
            }
            let scales: Vec<f32> = max.iter().map(|&m| f16_scale(m)).collect();
            for s in &scales {
                raw.extend_from_slice(&s.to_le_bytes());
            }
            values_start = raw.len();
            let inv: Vec<f32> = scales.iter().map(|s| 1.0 / s).collect();
            let mut scaled = Vec::with_capacity(values.len() * 2);
            for (i, v) in values.iter().enumerate() {
                let k = inv[i % b];
                scaled.push(v.re * k);
                scaled.push(v.im * k);
            }
            let mut halfs = vec![f16::ZERO; scaled.len()];
            halfs.convert_from_f32_slice(&scaled);
            raw.reserve(halfs.len() * 2);
            for h in &halfs {
                raw.extend_from_slice(&h.to_bits().to_le_bytes());
            }
        }
    }
    if enc.shuffle {
        let shuffled = shuffle(&raw[values_start..], enc.precision.bytes());
        raw.truncate(values_start);
        raw.extend_from_slice(&shuffled);
    }
    let raw_len = u32::try_from(raw.len())
        .map_err(|_| StoreError::Invalid(format!("brick of {} bytes is too large", raw.len())))?;
    let bytes = match enc.codec {
        Codec::None => raw,
        Codec::Zstd { level } => zstd::bulk::compress(&raw, level)
            .map_err(|e| StoreError::Invalid(format!("zstd compression failed: {e}")))?,
    };
    let crc32 = crc32fast::hash(&bytes);
    Ok(EncodedBrick {
        bytes,
        raw_len,
        crc32,
    })
}

/// Decodes the stored bytes of a brick of `n` complex values, checking its checksum first.
/// Errors are plain messages; the caller names the file and the brick.
pub fn decode_brick(
    stored: &[u8],
    entry: &IndexEntry,
    n: usize,
    enc: &Encoding,
) -> Result<Vec<Complex32>, String> {
    let crc = crc32fast::hash(stored);
    if crc != entry.crc32 {
        return Err(format!(
            "checksum mismatch (stored CRC-32 {:08x}, computed {crc:08x})",
            entry.crc32
        ));
    }
    let expect = match enc.precision {
        Precision::F32 => n * 8,
        Precision::F16 => enc.bands * 4 + n * 4,
    };
    if entry.raw_len as usize != expect {
        return Err(format!(
            "raw length {} but {n} values need {expect} bytes",
            entry.raw_len
        ));
    }
    let mut out = vec![Complex32::new(0.0, 0.0); n];
    if enc.precision == Precision::F32 && !enc.shuffle {
        // Straight into the values: no intermediate copy.
        crate::bytes::read_complex_le(&mut out, |dst| match enc.codec {
            Codec::None if stored.len() != dst.len() => {
                Err(format!("{} stored bytes, expected {expect}", stored.len()))
            }
            Codec::None => {
                dst.copy_from_slice(stored);
                Ok(())
            }
            Codec::Zstd { .. } => {
                let got = zstd::bulk::decompress_to_buffer(stored, dst)
                    .map_err(|e| format!("zstd: {e}"))?;
                if got != expect {
                    return Err(format!("decompressed to {got} bytes, expected {expect}"));
                }
                Ok(())
            }
        })?;
        return Ok(out);
    }
    let decompressed;
    let raw: &[u8] = match enc.codec {
        Codec::None => stored,
        Codec::Zstd { .. } => {
            decompressed =
                zstd::bulk::decompress(stored, expect).map_err(|e| format!("zstd: {e}"))?;
            &decompressed
        }
    };
    if raw.len() != expect {
        return Err(format!(
            "decompressed to {} bytes, expected {expect}",
            raw.len()
        ));
    }
    match enc.precision {
        Precision::F32 => {
            let unshuffled;
            let vals: &[u8] = if enc.shuffle {
                unshuffled = unshuffle(raw, 4);
                &unshuffled
            } else {
                raw
            };
            for (o, c) in out.iter_mut().zip(vals.chunks_exact(8)) {
                *o = Complex32::new(
                    f32::from_le_bytes(c[0..4].try_into().expect("4 bytes")),
                    f32::from_le_bytes(c[4..8].try_into().expect("4 bytes")),
                );
            }
        }
        Precision::F16 => {
            let b = enc.bands;
            let scales: Vec<f32> = raw[..b * 4]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
                .collect();
            let unshuffled;
            let vals: &[u8] = if enc.shuffle {
                unshuffled = unshuffle(&raw[b * 4..], 2);
                &unshuffled
            } else {
                &raw[b * 4..]
            };
            let halfs: Vec<f16> = vals
                .chunks_exact(2)
                .map(|c| f16::from_bits(u16::from_le_bytes([c[0], c[1]])))
                .collect();
            let mut floats = vec![0.0f32; halfs.len()];
            halfs.convert_to_f32_slice(&mut floats);
            for (i, (o, c)) in out.iter_mut().zip(floats.chunks_exact(2)).enumerate() {
                let s = scales[i % b];
                *o = Complex32::new(c[0] * s, c[1] * s);
            }
        }
    }
    Ok(out)
}

/// Byte shuffle: the j-th byte of every `size`-byte element, for j = 0, 1, …, in turn
/// (`bytes.len()` must be a multiple of `size`).
pub fn shuffle(bytes: &[u8], size: usize) -> Vec<u8> {
    let n = bytes.len() / size;
    let mut out = vec![0u8; bytes.len()];
    for (j, plane) in out.chunks_exact_mut(n.max(1)).enumerate().take(size) {
        for (i, o) in plane.iter_mut().enumerate() {
            *o = bytes[i * size + j];
        }
    }
    out
}

/// The inverse of [`shuffle`].
pub fn unshuffle(bytes: &[u8], size: usize) -> Vec<u8> {
    let n = bytes.len() / size;
    let mut out = vec![0u8; bytes.len()];
    if n == 0 {
        return out;
    }
    for (j, plane) in bytes.chunks_exact(n).enumerate().take(size) {
        for (i, &b) in plane.iter().enumerate() {
            out[i * size + j] = b;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shuffle_round_trips() {
        let b: Vec<u8> = (0..48u8).collect();
        for size in [2, 4] {
            let s = shuffle(&b, size);
            assert_ne!(s, b);
            assert_eq!(unshuffle(&s, size), b);
        }
        assert_eq!(shuffle(&[1, 2, 3, 4], 4), vec![1, 2, 3, 4]);
        assert!(shuffle(&[], 4).is_empty());
    }

    #[test]
    fn grid_locates_every_row_once() {
        let g = BrickGrid::new(7, 5, 3, 2, 4);
        let mut seen = vec![vec![false; g.values(0) / 4 + 8]; g.count()];
        for kz in 0..5 {
            for ky in 0..7 {
                let (b, off) = g.locate(ky, kz);
                let (yr, zr) = g.ranges(b);
                assert!(yr.contains(&ky) && zr.contains(&kz));
                assert_eq!(off % 4, 0);
                assert!(off < g.values(b));
                assert!(!seen[b][off / 4]);
                seen[b][off / 4] = true;
            }
        }
        let total: usize = (0..g.count()).map(|b| g.rows(b)).sum();
        assert_eq!(total, 35);
    }

    #[test]
    fn encodings_round_trip() {
        let vals: Vec<Complex32> = (0..60)
            .map(|i| Complex32::new((i as f32 * 0.37).sin() * 1e5, (i as f32).cos() * 1e-3))
            .collect();
        for precision in [Precision::F32, Precision::F16] {
            for shuffle in [false, true] {
                for codec in [Codec::None, Codec::Zstd { level: 3 }] {
                    let enc = Encoding {
                        precision,
                        shuffle,
                        codec,
                        bands: 3,
                    };
                    let e = encode_brick(&vals, &enc).unwrap();
                    let entry = IndexEntry {
                        offset: 0,
                        stored_len: e.bytes.len() as u32,
                        raw_len: e.raw_len,
                        crc32: e.crc32,
                    };
                    let d = decode_brick(&e.bytes, &entry, vals.len(), &enc).unwrap();
                    for (i, (a, b)) in vals.iter().zip(&d).enumerate() {
                        if precision == Precision::F32 {
                            assert_eq!(a, b);
                        } else {
                            // Relative to the band's peak in this brick.
                            let peak = vals
                                .iter()
                                .skip(i % 3)
                                .step_by(3)
                                .map(|v| v.re.abs().max(v.im.abs()))
                                .fold(0.0, f32::max);
                            assert!((a - b).norm() <= 1e-3 * peak, "{a} vs {b}");
                        }
                    }
                    let mut bad = e.bytes.clone();
                    bad[0] ^= 1;
                    assert!(decode_brick(&bad, &entry, vals.len(), &enc)
                        .unwrap_err()
                        .contains("checksum"));
                }
            }
        }
    }
}
