//! Bounded reading of sample payloads, and atomic file writing.
//!
//! Every reader describes where its samples live as a list of [`Piece`]s (one per data file) and
//! hands them to [`read_pieces`], which checks that each file can deliver the bytes before
//! anything of that size is allocated, decompresses with a hard limit of exactly the expected
//! byte count, and reports short or corrupt data as [`VolumeError::Format`].

use std::fs::File;
use std::io::{self, BufRead, BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use fvr_core::SampleStats;

use crate::sample::{decode_into, Endian, ScalarType, Scale};
use crate::{VolumeError, MAX_VOXELS};

/// Largest text header any reader accepts.
pub(crate) const MAX_HEADER: usize = 1 << 20;

/// Upper bound of the DEFLATE expansion ratio (the format cannot exceed ~1032:1), used to refuse
/// a compressed payload that cannot possibly hold what its header claims without decompressing.
const MAX_DEFLATE_RATIO: u64 = 1032;

/// How the sample bytes are stored in a data file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Encoding {
    /// Samples as bytes.
    Raw,
    /// A gzip or zlib stream (detected from its first bytes) of the sample bytes.
    Compressed,
    /// Whitespace- or comma-separated decimal numbers.
    Ascii,
    /// Two hexadecimal digits per byte, whitespace ignored.
    Hex,
}

impl Encoding {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Encoding::Raw => "raw",
            Encoding::Compressed => "compressed",
            Encoding::Ascii => "ascii",
            Encoding::Hex => "hex",
        }
    }
}

/// One data file's share of the samples.
#[derive(Clone, Debug)]
pub(crate) struct Piece {
    /// The file holding the data.
    pub path: PathBuf,
    /// Byte offset in the file where the data section starts (after an attached header).
    pub offset: u64,
    /// Lines to skip (on the stored bytes, before any decompression).
    pub line_skip: u64,
    /// Bytes to skip after the line skip (for compressed data: of the decompressed stream);
    /// `-1` (raw encoding only) means the samples are the last bytes of the file.
    pub byte_skip: i64,
    /// Number of samples in this piece.
    pub elements: u64,
}

/// Checked product of sizes, refusing anything above [`MAX_VOXELS`].
pub(crate) fn checked_voxels(path: &Path, sizes: &[u64]) -> Result<u64, VolumeError> {
    let mut n: u64 = 1;
    for &s in sizes {
        if s == 0 {
            return Err(VolumeError::format(path, "an axis has size 0"));
        }
        n = n.checked_mul(s).ok_or_else(|| {
            VolumeError::format(
                path,
                format!("sizes {sizes:?} overflow: more than {MAX_VOXELS} voxels"),
            )
        })?;
    }
    if n > MAX_VOXELS {
        return Err(VolumeError::format(
            path,
            format!("sizes {sizes:?} give {n} voxels, more than the limit of {MAX_VOXELS}"),
        ));
    }
    Ok(n)
}

/// Reads at most `limit` bytes from the start of `path`, returning them and the file's length.
pub(crate) fn read_prefix(path: &Path, limit: usize) -> Result<(Vec<u8>, u64), VolumeError> {
    let file = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let len = file.metadata().map_err(|e| VolumeError::io(path, e))?.len();
    let mut buf = Vec::with_capacity((len.min(limit as u64)) as usize);
    file.take(limit as u64)
        .read_to_end(&mut buf)
        .map_err(|e| VolumeError::io(path, e))?;
    Ok((buf, len))
}

/// Where decoded samples go: kept in a buffer, or folded into [`SampleStats`] and dropped.
enum Dest {
    Keep(Vec<f32>),
    Summarize {
        summary: SampleStats,
        /// Reused scratch of at most one chunk of decoded samples.
        scratch: Vec<f32>,
    },
}

/// Collects decoded samples, growing its buffer only as data actually arrives (never beyond the
/// expected total), so a lying header cannot trigger a huge allocation; in summary mode it
/// holds no more than one chunk.
struct Sink {
    /// The header file, named in an allocation error.
    owner: PathBuf,
    into: Dest,
    total: u64,
    step: crate::progress::Step,
}

impl Sink {
    fn new(owner: &Path, total: u64, reserve_all: bool) -> Result<Sink, VolumeError> {
        let cap = if reserve_all {
            total
        } else {
            total.min(1 << 20)
        };
        Ok(Sink {
            owner: owner.to_path_buf(),
            into: Dest::Keep(try_samples(owner, cap)?),
            total,
            step: crate::progress::Step::begin("reading samples", total),
        })
    }

    fn summarizing(owner: &Path, total: u64) -> Sink {
        Sink {
            owner: owner.to_path_buf(),
            into: Dest::Summarize {
                summary: SampleStats::default(),
                scratch: Vec::new(),
            },
            total,
            step: crate::progress::Step::begin("reading samples", total),
        }
    }

    fn len(&self) -> u64 {
        match &self.into {
            Dest::Keep(out) => out.len() as u64,
            Dest::Summarize { summary, .. } => summary.count,
        }
    }

    /// Room for `m` more samples in the kept buffer (grown by at most what the header claims,
    /// fallibly).
    fn grow(owner: &Path, out: &mut Vec<f32>, total: u64, m: usize) -> Result<(), VolumeError> {
        let free = out.capacity() - out.len();
        if free < m {
            let len = out.len() as u64;
            let extra = len
                .max(1 << 20)
                .min(total.saturating_sub(len))
                .max(m as u64);
            fvr_core::try_grow(out, extra, "the samples")
                .map_err(|e| VolumeError::format(owner, e.to_string()))?;
        }
        Ok(())
    }

    fn push_bytes(
        &mut self,
        bytes: &[u8],
        ty: ScalarType,
        endian: Endian,
        scale: Scale,
    ) -> Result<(), VolumeError> {
        let n = bytes.len() / ty.size();
        match &mut self.into {
            Dest::Keep(out) => {
                Self::grow(&self.owner, out, self.total, n)?;
                decode_into(bytes, ty, endian, scale, out);
            }
            Dest::Summarize { summary, scratch } => {
                scratch.clear();
                decode_into(bytes, ty, endian, scale, scratch);
                summary.add(scratch);
            }
        }
        self.step.advance(n as u64);
        Ok(())
    }

    fn push_value(&mut self, v: f64, scale: Scale) -> Result<(), VolumeError> {
        let v = match scale {
            None => v,
            Some((m, b)) => v * m + b,
        } as f32;
        match &mut self.into {
            Dest::Keep(out) => {
                Self::grow(&self.owner, out, self.total, 1)?;
                out.push(v);
            }
            Dest::Summarize { summary, .. } => summary.add(&[v]),
        }
        if self.len() % 4096 == 0 {
            self.step.advance(4096);
        }
        Ok(())
    }
}

/// An empty sample buffer with room for `n` samples, or an error naming the file and the size
/// (never an abort): see [`fvr_core::try_buffer`].
pub(crate) fn try_samples(owner: &Path, n: u64) -> Result<Vec<f32>, VolumeError> {
    fvr_core::try_buffer::<f32>(n, "the samples")
        .map_err(|e| VolumeError::format(owner, e.to_string()))
}

/// Where and how a file's samples are stored: its pieces and their encoding, type, byte
/// order and scaling.
pub(crate) struct Layout<'a> {
    pub pieces: &'a [Piece],
    pub encoding: Encoding,
    pub ty: ScalarType,
    pub endian: Endian,
    pub scale: Scale,
}

/// Reads all pieces in order and returns the samples as `f32`.
///
/// `owner` is the header file named in messages about the layout as a whole.
pub(crate) fn read_pieces(owner: &Path, layout: &Layout) -> Result<Vec<f32>, VolumeError> {
    // Raw data: the file sizes are checked first, so the full buffer is only reserved when
    // the files can really fill it.
    let sink = |total| Sink::new(owner, total, layout.encoding == Encoding::Raw);
    match read_all(owner, layout, sink)?.into {
        Dest::Keep(out) => Ok(out),
        Dest::Summarize { .. } => unreachable!("a keeping sink"),
    }
}

/// Like [`read_pieces`], but streams the samples through [`SampleStats`], holding no more
/// than one chunk of them at a time (what `fvr info` needs, at any volume size).
pub(crate) fn summarize_pieces(owner: &Path, layout: &Layout) -> Result<SampleStats, VolumeError> {
    let sink = |total| Ok(Sink::summarizing(owner, total));
    match read_all(owner, layout, sink)?.into {
        Dest::Summarize { summary, .. } => Ok(summary),
        Dest::Keep(_) => unreachable!("a summarizing sink"),
    }
}

fn total_samples(owner: &Path, pieces: &[Piece]) -> Result<u64, VolumeError> {
    pieces
        .iter()
        .try_fold(0u64, |acc, p| acc.checked_add(p.elements))
        .filter(|&t| t <= MAX_VOXELS)
        .ok_or_else(|| VolumeError::format(owner, "too many samples"))
}

fn check_raw_sizes(owner: &Path, pieces: &[Piece], ty: ScalarType) -> Result<(), VolumeError> {
    for p in pieces {
        let need = p.elements.saturating_mul(ty.size() as u64);
        let len = file_len(owner, p)?;
        let avail = if p.byte_skip < 0 {
            len.saturating_sub(p.offset)
        } else {
            len.saturating_sub(p.offset)
                .saturating_sub(p.byte_skip as u64)
        };
        if avail < need {
            return Err(short_raw(p, need, avail));
        }
    }
    Ok(())
}

/// Checks the pieces (their count, and for raw data each file's size), then reads them in
/// order into the sink `make(total)` gives.
fn read_all(
    owner: &Path,
    layout: &Layout,
    make: impl FnOnce(u64) -> Result<Sink, VolumeError>,
) -> Result<Sink, VolumeError> {
    let &Layout {
        pieces,
        encoding,
        ty,
        endian,
        scale,
    } = layout;
    let total = total_samples(owner, pieces)?;
    if encoding == Encoding::Raw {
        check_raw_sizes(owner, pieces, ty)?;
    }
    let mut sink = make(total)?;
    for p in pieces {
        read_piece(owner, p, encoding, ty, endian, scale, &mut sink)?;
    }
    if sink.len() != sink.total {
        return Err(VolumeError::format(
            owner,
            format!("read {} samples, expected {}", sink.len(), sink.total),
        ));
    }
    Ok(sink)
}

fn open_data(owner: &Path, p: &Piece) -> Result<File, VolumeError> {
    File::open(&p.path).map_err(|e| {
        let named = if owner == p.path {
            String::new()
        } else {
            format!(" named in {}", owner.display())
        };
        VolumeError::format(&p.path, format!("cannot open data file{named}: {e}"))
    })
}

fn file_len(owner: &Path, p: &Piece) -> Result<u64, VolumeError> {
    let f = open_data(owner, p)?;
    Ok(f.metadata().map_err(|e| VolumeError::io(&p.path, e))?.len())
}

fn short_raw(p: &Piece, need: u64, avail: u64) -> VolumeError {
    VolumeError::format(
        &p.path,
        format!(
            "header claims {} samples ({need} bytes) but the file holds only {avail} bytes of data \
             (truncated file or wrong sizes/type)",
            p.elements
        ),
    )
}

/// Maps an I/O error met while reading data: corrupt or truncated streams are format errors.
fn data_error(path: &Path, what: &str, e: io::Error) -> VolumeError {
    match e.kind() {
        io::ErrorKind::InvalidData | io::ErrorKind::InvalidInput | io::ErrorKind::UnexpectedEof => {
            VolumeError::format(path, format!("{what} data is corrupt or truncated: {e}"))
        }
        _ => VolumeError::io(path, e),
    }
}

/// Skips `n` lines (through `n` newline bytes) without buffering them; returns bytes consumed.
fn skip_lines(r: &mut impl BufRead, n: u64, path: &Path) -> Result<u64, VolumeError> {
    let mut left = n;
    let mut consumed = 0u64;
    while left > 0 {
        let buf = r.fill_buf().map_err(|e| VolumeError::io(path, e))?;
        if buf.is_empty() {
            return Err(VolumeError::format(
                path,
                format!("file ends before the {n} lines of 'line skip' are skipped"),
            ));
        }
        let mut used = 0;
        for &b in buf {
            used += 1;
            if b == b'\n' {
                left -= 1;
                if left == 0 {
                    break;
                }
            }
        }
        r.consume(used);
        consumed += used as u64;
    }
    Ok(consumed)
}

/// Reads until `buf` is full or the stream ends; returns the bytes read.
fn fill(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// Streams exactly `need` bytes of samples from `r` into the sink.
#[allow(clippy::too_many_arguments)]
fn pump(
    r: &mut impl Read,
    need: u64,
    ty: ScalarType,
    endian: Endian,
    scale: Scale,
    sink: &mut Sink,
    path: &Path,
    what: &str,
) -> Result<(), VolumeError> {
    const CHUNK: u64 = 1 << 20; // a multiple of every sample size
    let mut buf = vec![0u8; need.min(CHUNK) as usize];
    let mut done = 0u64;
    while done < need {
        let want = (need - done).min(CHUNK) as usize;
        let got = fill(r, &mut buf[..want]).map_err(|e| data_error(path, what, e))?;
        if got < want {
            return Err(VolumeError::format(
                path,
                format!(
                    "{what} data ends after {} of the {need} bytes the header claims \
                     (truncated file or wrong sizes/type)",
                    done + got as u64
                ),
            ));
        }
        sink.push_bytes(&buf[..want], ty, endian, scale)?;
        done += want as u64;
    }
    Ok(())
}

fn read_piece(
    owner: &Path,
    p: &Piece,
    encoding: Encoding,
    ty: ScalarType,
    endian: Endian,
    scale: Scale,
    sink: &mut Sink,
) -> Result<(), VolumeError> {
    let path = p.path.as_path();
    let file = open_data(owner, p)?;
    let len = file.metadata().map_err(|e| VolumeError::io(path, e))?.len();
    if p.offset > len {
        return Err(VolumeError::format(
            path,
            format!(
                "data offset {} is past the end of the file ({len} bytes)",
                p.offset
            ),
        ));
    }
    let mut r = BufReader::with_capacity(1 << 16, file);
    r.seek(SeekFrom::Start(p.offset))
        .map_err(|e| VolumeError::io(path, e))?;
    let mut pos = p.offset;
    pos += skip_lines(&mut r, p.line_skip, path)?;
    let need = p
        .elements
        .checked_mul(ty.size() as u64)
        .ok_or_else(|| VolumeError::format(path, "sample byte count overflows"))?;
    if p.byte_skip < -1 {
        return Err(VolumeError::format(
            path,
            format!("byte skip {} is invalid (must be >= -1)", p.byte_skip),
        ));
    }
    if p.byte_skip == -1 && encoding != Encoding::Raw {
        return Err(VolumeError::format(
            path,
            format!(
                "byte skip -1 is only allowed with raw encoding, not {}",
                encoding.name()
            ),
        ));
    }
    match encoding {
        Encoding::Raw => {
            if p.byte_skip == -1 {
                if len < need || len - need < pos {
                    return Err(short_raw(p, need, len - pos));
                }
                r.seek(SeekFrom::Start(len - need))
                    .map_err(|e| VolumeError::io(path, e))?;
            } else {
                let skip = p.byte_skip as u64;
                let avail = len.saturating_sub(pos).saturating_sub(skip);
                if avail < need {
                    return Err(short_raw(p, need, avail));
                }
                r.seek_relative(skip as i64)
                    .map_err(|e| VolumeError::io(path, e))?;
            }
            pump(&mut r, need, ty, endian, scale, sink, path, "raw")
        }
        Encoding::Compressed => {
            let skip = p.byte_skip as u64;
            let stored = len - pos;
            let wanted = need.saturating_add(skip);
            if wanted
                > stored
                    .saturating_mul(MAX_DEFLATE_RATIO)
                    .saturating_add(1 << 16)
            {
                return Err(VolumeError::format(
                    path,
                    format!(
                        "{stored} bytes of compressed data cannot hold the {wanted} bytes the \
                         header claims"
                    ),
                ));
            }
            let head = r.fill_buf().map_err(|e| VolumeError::io(path, e))?;
            let gzip = head.len() >= 2 && head[0] == 0x1f && head[1] == 0x8b;
            if gzip {
                let mut d = flate2::bufread::MultiGzDecoder::new(r);
                skip_decoded(&mut d, skip, path, "gzip")?;
                pump(&mut d, need, ty, endian, scale, sink, path, "gzip")?;
                check_stream_end(&mut d, path, "gzip")
            } else {
                if head.is_empty() {
                    return Err(VolumeError::format(
                        path,
                        "compressed data section is empty",
                    ));
                }
                let mut d = flate2::bufread::ZlibDecoder::new(r);
                skip_decoded(&mut d, skip, path, "zlib")?;
                pump(&mut d, need, ty, endian, scale, sink, path, "zlib")?;
                check_stream_end(&mut d, path, "zlib")
            }
        }
        Encoding::Ascii => {
            skip_stored(&mut r, p.byte_skip as u64, len - pos, path)?;
            let stored = len - pos - p.byte_skip as u64;
            // n numbers need at least 2n-1 characters.
            if p.elements > 0 && p.elements.saturating_mul(2) - 1 > stored {
                return Err(VolumeError::format(
                    path,
                    format!(
                        "{stored} bytes of text cannot hold the {} numbers the header claims",
                        p.elements
                    ),
                ));
            }
            read_ascii(&mut r, p.elements, scale, sink, path)
        }
        Encoding::Hex => {
            skip_stored(&mut r, p.byte_skip as u64, len - pos, path)?;
            let stored = len - pos - p.byte_skip as u64;
            if need.saturating_mul(2) > stored {
                return Err(VolumeError::format(
                    path,
                    format!(
                        "{stored} bytes of hex text cannot hold the {need} bytes the header claims"
                    ),
                ));
            }
            read_hex(&mut r, need, ty, endian, scale, sink, path)
        }
    }
}

fn skip_stored(
    r: &mut BufReader<File>,
    skip: u64,
    avail: u64,
    path: &Path,
) -> Result<(), VolumeError> {
    if skip > avail {
        return Err(VolumeError::format(
            path,
            format!("byte skip {skip} is past the end of the file"),
        ));
    }
    r.seek_relative(skip as i64)
        .map_err(|e| VolumeError::io(path, e))
}

/// After the samples, reads (at most 1 MiB of) what is left of a compressed stream so that a
/// stream cut short before its end (and checksum) is reported rather than silently accepted.
fn check_stream_end(r: &mut impl Read, path: &Path, what: &str) -> Result<(), VolumeError> {
    io::copy(&mut r.take(1 << 20), &mut io::sink())
        .map(|_| ())
        .map_err(|e| {
            VolumeError::format(
                path,
                format!("{what} data is corrupt or truncated after the samples: {e}"),
            )
        })
}

fn skip_decoded(r: &mut impl Read, skip: u64, path: &Path, what: &str) -> Result<(), VolumeError> {
    if skip == 0 {
        return Ok(());
    }
    let n = io::copy(&mut r.take(skip), &mut io::sink()).map_err(|e| data_error(path, what, e))?;
    if n < skip {
        return Err(VolumeError::format(
            path,
            format!("{what} data ends after {n} bytes, before the byte skip of {skip}"),
        ));
    }
    Ok(())
}

fn read_ascii(
    r: &mut impl BufRead,
    count: u64,
    scale: Scale,
    sink: &mut Sink,
    path: &Path,
) -> Result<(), VolumeError> {
    const MAX_TOKEN: usize = 256;
    let mut token = Vec::with_capacity(64);
    let mut done = 0u64;
    let finish =
        |token: &mut Vec<u8>, done: &mut u64, sink: &mut Sink| -> Result<(), VolumeError> {
            if token.is_empty() {
                return Ok(());
            }
            let s = std::str::from_utf8(token).unwrap_or("");
            let v: f64 = s.parse().map_err(|_| {
                VolumeError::format(
                    path,
                    format!(
                        "sample {} is not a number: '{}'",
                        *done,
                        String::from_utf8_lossy(token)
                    ),
                )
            })?;
            sink.push_value(v, scale)?;
            *done += 1;
            token.clear();
            Ok(())
        };
    'outer: while done < count {
        let buf = r.fill_buf().map_err(|e| VolumeError::io(path, e))?;
        if buf.is_empty() {
            finish(&mut token, &mut done, sink)?;
            break;
        }
        let mut used = 0;
        for &b in buf {
            used += 1;
            if b.is_ascii_whitespace() || b == b',' {
                finish(&mut token, &mut done, sink)?;
                if done == count {
                    r.consume(used);
                    break 'outer;
                }
            } else {
                if token.len() >= MAX_TOKEN {
                    return Err(VolumeError::format(
                        path,
                        format!("sample {done} is not a number (token too long)"),
                    ));
                }
                token.push(b);
            }
        }
        r.consume(used);
    }
    if done < count {
        return Err(VolumeError::format(
            path,
            format!("text data ends after {done} of the {count} samples the header claims"),
        ));
    }
    Ok(())
}

fn hex_value(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

fn read_hex(
    r: &mut impl BufRead,
    need: u64,
    ty: ScalarType,
    endian: Endian,
    scale: Scale,
    sink: &mut Sink,
    path: &Path,
) -> Result<(), VolumeError> {
    const CHUNK: usize = 1 << 16;
    let mut bytes = Vec::with_capacity(CHUNK.min(need as usize));
    let mut done = 0u64;
    let mut high: Option<u8> = None;
    while done < need {
        let buf = r.fill_buf().map_err(|e| VolumeError::io(path, e))?;
        if buf.is_empty() {
            return Err(VolumeError::format(
                path,
                format!(
                    "hex data ends after {} of the {need} bytes the header claims",
                    done + bytes.len() as u64
                ),
            ));
        }
        let mut used = 0;
        for &b in buf {
            used += 1;
            if b.is_ascii_whitespace() {
                continue;
            }
            let v = hex_value(b).ok_or_else(|| {
                VolumeError::format(path, format!("invalid hex digit '{}'", b as char))
            })?;
            match high.take() {
                None => high = Some(v),
                Some(h) => {
                    bytes.push(h << 4 | v);
                    if bytes.len() == CHUNK || done + bytes.len() as u64 == need {
                        sink.push_bytes(&bytes, ty, endian, scale)?;
                        done += bytes.len() as u64;
                        bytes.clear();
                        if done == need {
                            break;
                        }
                    }
                }
            }
        }
        r.consume(used);
    }
    Ok(())
}

/// Writes `path` through the one atomic writer ([`fvr_core::write_atomically`]: a hidden
/// temporary beside it, fsynced and renamed; on any error the temporary file is removed and
/// `path` is left untouched).
pub(crate) fn write_file(
    path: &Path,
    body: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<(), VolumeError> {
    fvr_core::write_atomically(path, |w| body(w).map_err(|e| VolumeError::io(path, e)))
}

thread_local! {
    /// Whether data files named by a header may lie outside the header's folder (see
    /// [`crate::OpenOptions::allow_external_data`]); off unless a read opts in.
    static EXTERNAL_DATA: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f` with data files outside the header's folder allowed or not (restored after).
pub(crate) fn with_external_data<T>(allow: bool, f: impl FnOnce() -> T) -> T {
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            EXTERNAL_DATA.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(EXTERNAL_DATA.with(|c| c.replace(allow)));
    f()
}

/// Resolves a data file name given in a header relative to the header's folder, and refuses
/// one that resolves (symbolic links followed) outside that folder or its subfolders, unless
/// the read allows external data: a header must not make fvr read `/etc/passwd` or
/// `../../secret` on the strength of its text alone. A name that does not exist is returned
/// as joined, for the read to report.
pub(crate) fn relative_to(header: &Path, name: &str) -> Result<PathBuf, String> {
    let p = Path::new(name);
    let dir = header
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let joined = if p.is_absolute() {
        p.to_path_buf()
    } else {
        dir.join(p)
    };
    if EXTERNAL_DATA.with(|c| c.get()) {
        return Ok(joined);
    }
    let (Ok(home), Ok(target)) = (dir.canonicalize(), joined.canonicalize()) else {
        return Ok(joined);
    };
    if target.starts_with(&home) {
        Ok(joined)
    } else {
        Err(format!(
            "data file {name:?} resolves to {} outside the header's folder {}: refused \
             (`--allow-external-data` reads data files anywhere)",
            target.display(),
            home.display()
        ))
    }
}

/// Expands a printf-style file name pattern with one integer conversion (`%d`, `%i` or `%u`,
/// with optional flags `0 - + space`, width and precision; `%%` is a literal percent).
pub(crate) fn format_index(pattern: &str, value: i64) -> Result<String, String> {
    let chars: Vec<char> = pattern.chars().collect();
    let mut out = String::new();
    let mut seen = false;
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c != '%' {
            out.push(c);
            i += 1;
            continue;
        }
        i += 1;
        if i < chars.len() && chars[i] == '%' {
            out.push('%');
            i += 1;
            continue;
        }
        let (mut zero, mut left, mut plus, mut space) = (false, false, false, false);
        while i < chars.len() && "0-+ ".contains(chars[i]) {
            match chars[i] {
                '0' => zero = true,
                '-' => left = true,
                '+' => plus = true,
                _ => space = true,
            }
            i += 1;
        }
        let mut width = 0usize;
        while i < chars.len() && chars[i].is_ascii_digit() {
            width = width * 10 + chars[i].to_digit(10).unwrap_or(0) as usize;
            i += 1;
            if width > 64 {
                return Err(format!("width in '{pattern}' is too large"));
            }
        }
        let mut precision: Option<usize> = None;
        if i < chars.len() && chars[i] == '.' {
            i += 1;
            let mut p = 0usize;
            while i < chars.len() && chars[i].is_ascii_digit() {
                p = p * 10 + chars[i].to_digit(10).unwrap_or(0) as usize;
                i += 1;
                if p > 64 {
                    return Err(format!("precision in '{pattern}' is too large"));
                }
            }
            precision = Some(p);
        }
        // Length modifiers are harmless.
        while i < chars.len() && "hlqjzt".contains(chars[i]) {
            i += 1;
        }
        if i >= chars.len() || !"diu".contains(chars[i]) {
            return Err(format!(
                "file name pattern '{pattern}' needs one integer conversion (%d, %i or %u)"
            ));
        }
        i += 1;
        if seen {
            return Err(format!(
                "file name pattern '{pattern}' has more than one conversion"
            ));
        }
        seen = true;
        let mut digits = value.unsigned_abs().to_string();
        if let Some(p) = precision {
            while digits.len() < p {
                digits.insert(0, '0');
            }
        }
        let sign = if value < 0 {
            "-"
        } else if plus {
            "+"
        } else if space {
            " "
        } else {
            ""
        };
        let len = sign.len() + digits.len();
        let pad = width.saturating_sub(len);
        if left {
            out.push_str(sign);
            out.push_str(&digits);
            out.extend(std::iter::repeat_n(' ', pad));
        } else if zero && precision.is_none() {
            out.push_str(sign);
            out.extend(std::iter::repeat_n('0', pad));
            out.push_str(&digits);
        } else {
            out.extend(std::iter::repeat_n(' ', pad));
            out.push_str(sign);
            out.push_str(&digits);
        }
    }
    if !seen {
        return Err(format!(
            "file name pattern '{pattern}' has no integer conversion (%d)"
        ));
    }
    Ok(out)
}

/// Samples per data file when `n` files share the samples of an array of `sizes` (fastest
/// first). With a subdimension `d`, each file holds the first `d` axes; without one, the files
/// share the samples evenly and each must hold whole slices (or a whole number of leading axes).
pub(crate) fn per_file(sizes: &[u64], n: u64, subdim: Option<usize>) -> Result<u64, String> {
    let total: u64 = sizes.iter().product();
    match subdim {
        Some(d) => {
            let per: u64 = sizes[..d].iter().product();
            if per.checked_mul(n) != Some(total) {
                return Err(format!(
                    "{n} data files of {per} samples each (subdimension {d}) do not make the \
                     {total} samples of sizes {sizes:?}"
                ));
            }
            Ok(per)
        }
        None => {
            let slice: u64 = sizes[..sizes.len().saturating_sub(1)].iter().product();
            let ok = n > 0
                && total % n == 0
                && ((total / n) % slice == 0
                    || (0..=sizes.len()).any(|d| sizes[..d].iter().product::<u64>() == total / n));
            if !ok {
                return Err(format!(
                    "{total} samples of sizes {sizes:?} cannot be split into {n} data files of \
                     whole slices"
                ));
            }
            Ok(total / n)
        }
    }
}

/// The file list of a `pattern min max step` data-file specification.
pub(crate) fn expand_pattern(
    pattern: &str,
    min: i64,
    max: i64,
    step: i64,
    limit: u64,
) -> Result<Vec<String>, String> {
    if step == 0 {
        return Err("file name pattern step is 0".into());
    }
    if (step > 0 && min > max) || (step < 0 && min < max) {
        return Err(format!(
            "file name pattern range {min}..{max} step {step} is empty"
        ));
    }
    let count = (max as i128 - min as i128) / step as i128 + 1;
    if count as u128 > limit as u128 {
        return Err(format!(
            "file name pattern gives {count} files, more than the {limit} possible"
        ));
    }
    (0..count as i64)
        .map(|n| format_index(pattern, min + n * step))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn printf_like() {
        assert_eq!(format_index("s%03d.raw", 7).unwrap(), "s007.raw");
        assert_eq!(format_index("s%d.raw", 12).unwrap(), "s12.raw");
        assert_eq!(format_index("%5d|", -3).unwrap(), "   -3|");
        assert_eq!(format_index("%-4d|", 3).unwrap(), "3   |");
        assert_eq!(format_index("%.3u%%", 5).unwrap(), "005%");
        assert!(format_index("s%s", 1).is_err());
        assert!(format_index("none", 1).is_err());
        assert!(format_index("%d%d", 1).is_err());
        assert_eq!(
            expand_pattern("f%d", 3, 1, -1, 10).unwrap(),
            vec!["f3", "f2", "f1"]
        );
        assert!(expand_pattern("f%d", 0, 100, 1, 10).is_err());
    }
}
