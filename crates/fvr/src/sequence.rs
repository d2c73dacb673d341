//! Output file names of image sequences, as compositing tools expect them.
//!
//! An output path is a [`FramePattern`]: a file name holding a frame-number placeholder, a
//! run of `#` (`turn.####.exr`, padded to the run's length) or a printf-style `%d` / `%0Nd`
//! (`turn.%04d.exr`), or a plain name (`turn.exr`), which a sequence numbers as
//! `turn.0000.exr`, `turn.0001.exr`, … (four digits, the convention of Nuke, Natron and
//! oiiotool). Frames are numbered from a start frame (`--start-frame`, default 0).
//!
//! A sequence written into a folder that already holds frames of the same name outside the
//! new frame range would leave two renders mixed, which a compositor then reads as one
//! sequence: [`FramePattern::stale`] finds them, and the caller refuses or removes them
//! ([`Sequence::clear_stale`]) before any frame is written.

use crate::error::{invalid, Result};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Digits of a plain name's frame numbers.
pub const DEFAULT_FRAME_DIGITS: usize = 4;

/// The largest frame number a sequence may reach (OpenEXR's and the compositors' frame
/// numbers are 32-bit signed).
pub const MAX_FRAME: u64 = i32::MAX as u64;

/// A file name with a frame-number placeholder (see the module docs).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FramePattern {
    /// The folder of the files ("" for the working directory).
    dir: PathBuf,
    /// The file name before and after the frame number.
    prefix: String,
    suffix: String,
    /// Minimum digits (zero-padded); 1 for `%d`.
    digits: usize,
    /// Whether the name held the placeholder (else it was plain and the number is inserted
    /// before the extension).
    placeholder: bool,
}

impl FramePattern {
    /// Parses `path`'s file name. Refuses a name with two placeholders, a `%` that is not
    /// `%d`, `%0Nd` or `%%`, or (with a placeholder) a file name that is not UTF-8.
    pub fn parse(path: &Path) -> Result<FramePattern> {
        let what = || path.display().to_string();
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let Some(name) = path.file_name() else {
            return Err(invalid(format!("{}: not a file name", what())));
        };
        let Some(name) = name.to_str() else {
            // No placeholder can be read from a non-UTF-8 name: a plain name, numbered as such.
            return Ok(Self::plain(path));
        };
        let mut found: Option<(usize, usize, usize)> = None; // (start, end, digits)
        let bytes = name.as_bytes();
        let mut i = 0;
        let mut prefix = String::new();
        let mut literal_end = 0;
        while i < bytes.len() {
            let placeholder = match bytes[i] {
                b'#' => {
                    let n = bytes[i..].iter().take_while(|&&b| b == b'#').count();
                    Some((i, i + n, n))
                }
                b'%' => match parse_printf(&name[i..]) {
                    Some(Printf::Percent) => {
                        i += 2;
                        continue;
                    }
                    Some(Printf::Frame { len, digits }) => Some((i, i + len, digits)),
                    None => {
                        return Err(invalid(format!(
                            "{}: '%' in an output name must be a frame number (%d, %04d) or \
                             %% for a literal '%'",
                            what()
                        )))
                    }
                },
                _ => None,
            };
            match placeholder {
                Some(_) if found.is_some() => {
                    return Err(invalid(format!(
                        "{}: two frame-number placeholders in one name",
                        what()
                    )));
                }
                Some((start, end, digits)) => {
                    prefix = unescape(&name[..start]);
                    literal_end = end;
                    found = Some((start, end, digits));
                    i = end;
                }
                None => i += 1,
            }
        }
        match found {
            Some((_, _, digits)) => Ok(FramePattern {
                dir,
                prefix,
                suffix: unescape(&name[literal_end..]),
                digits,
                placeholder: true,
            }),
            None => Ok(Self::plain(path)),
        }
    }

    /// `name.ext` → prefix `name.`, suffix `.ext`, four digits.
    pub(crate) fn plain(path: &Path) -> FramePattern {
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        let (stem, ext) = match path.extension() {
            Some(e) => (
                name[..name.len() - e.len() - 1].to_string(),
                format!(".{}", e.to_string_lossy()),
            ),
            None => (name.to_string(), String::new()),
        };
        FramePattern {
            dir: path.parent().map(Path::to_path_buf).unwrap_or_default(),
            prefix: format!("{stem}."),
            suffix: ext,
            digits: DEFAULT_FRAME_DIGITS,
            placeholder: false,
        }
    }

    /// Whether the name held a placeholder.
    pub fn has_placeholder(&self) -> bool {
        self.placeholder
    }

    /// The file of frame `frame`.
    pub fn path(&self, frame: u64) -> PathBuf {
        self.dir.join(format!(
            "{}{frame:0width$}{}",
            self.prefix,
            self.suffix,
            width = self.digits
        ))
    }

    /// The file name's extension after the frame number (`exr` for `t.####.exr`), if any.
    pub fn extension(&self) -> Option<&str> {
        let ext = self.suffix.rsplit_once('.')?.1;
        (!ext.is_empty() && !ext.contains('/')).then_some(ext)
    }

    /// The frame number of a file name of this pattern (any number of digits), if it is one.
    fn frame_of(&self, name: &str) -> Option<u64> {
        let digits = name
            .strip_prefix(&self.prefix)?
            .strip_suffix(&self.suffix)?;
        (!digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()))
            .then(|| digits.parse().ok())
            .flatten()
    }

    /// The files of this pattern in its folder whose frame numbers lie outside `frames`,
    /// sorted (a later sequence would read them as part of the new one).
    pub fn stale(&self, frames: &Range<u64>) -> Result<Vec<PathBuf>> {
        let dir = if self.dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            &self.dir
        };
        let entries = std::fs::read_dir(dir).map_err(|e| {
            invalid(format!(
                "{}: cannot list the output folder: {e}",
                dir.display()
            ))
        })?;
        let mut out = Vec::new();
        for entry in entries.flatten() {
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            if let Some(f) = self.frame_of(name) {
                if !frames.contains(&f) && entry.file_type().is_ok_and(|t| t.is_file()) {
                    out.push(self.dir.join(name));
                }
            }
        }
        out.sort();
        Ok(out)
    }
}

enum Printf {
    /// `%%`.
    Percent,
    /// `%d` or `%0Nd` of `len` bytes, padded to `digits`.
    Frame { len: usize, digits: usize },
}

/// A printf directive at the start of `s` (which starts with '%').
fn parse_printf(s: &str) -> Option<Printf> {
    let rest = &s[1..];
    if rest.starts_with('%') {
        return Some(Printf::Percent);
    }
    let width: String = rest.chars().take_while(char::is_ascii_digit).collect();
    if !rest[width.len()..].starts_with('d') {
        return None;
    }
    let digits = if width.is_empty() {
        1
    } else {
        width
            .parse::<usize>()
            .ok()
            .filter(|&d| (1..=10).contains(&d))?
    };
    Some(Printf::Frame {
        len: 1 + width.len() + 1,
        digits,
    })
}

/// `%%` → `%`.
fn unescape(s: &str) -> String {
    s.replace("%%", "%")
}

/// Where the frames of one render go: the EXR (and PNG preview) pattern and the frame range.
#[derive(Clone, Debug)]
pub struct Sequence {
    pub exr: FramePattern,
    pub png: Option<FramePattern>,
    /// Frame number of the first view.
    pub start: u64,
    /// Number of views.
    pub count: usize,
    /// Whether the views are a sequence (numbered files) rather than one view to one file.
    pub numbered: bool,
}

impl Sequence {
    /// The sequence of `count` views written to `exr` (and `png`) from frame `start`.
    /// `sequence` says whether the views came as a sequence (turntable, view list); one view
    /// given a name with a placeholder is numbered too.
    ///
    /// Refuses an EXR name not ending in `.exr`, a PNG name not ending in `.png`, and frame
    /// numbers beyond [`MAX_FRAME`].
    pub fn new(
        exr: &Path,
        png: Option<&Path>,
        start: u64,
        count: usize,
        sequence: bool,
    ) -> Result<Sequence> {
        let exr_pattern = FramePattern::parse(exr)?;
        let png_pattern = png.map(FramePattern::parse).transpose()?;
        check_extension(
            exr,
            &exr_pattern,
            "exr",
            "an OpenEXR image (--png writes a PNG preview beside it)",
        )?;
        if let (Some(p), Some(pat)) = (png, &png_pattern) {
            check_extension(p, pat, "png", "a PNG preview")?;
        }
        let last = start
            .checked_add(count.saturating_sub(1) as u64)
            .filter(|&l| l <= MAX_FRAME);
        if last.is_none() {
            return Err(invalid(format!(
                "frames {start} to {start} + {count} − 1 exceed the largest frame number {MAX_FRAME}"
            )));
        }
        let numbered = sequence
            || exr_pattern.has_placeholder()
            || png_pattern
                .as_ref()
                .is_some_and(FramePattern::has_placeholder);
        Ok(Sequence {
            exr: exr_pattern,
            png: png_pattern,
            start,
            count,
            numbered,
        })
    }

    /// The frame range written.
    pub fn frames(&self) -> Range<u64> {
        self.start..self.start + self.count as u64
    }

    /// The EXR and PNG paths of view `index` (0-based), or the plain paths given for a single
    /// unnumbered view.
    pub fn paths(
        &self,
        index: usize,
        exr: &Path,
        png: Option<&Path>,
    ) -> (PathBuf, Option<PathBuf>) {
        if !self.numbered {
            return (exr.to_path_buf(), png.map(Path::to_path_buf));
        }
        let f = self.start + index as u64;
        (self.exr.path(f), self.png.as_ref().map(|p| p.path(f)))
    }

    /// The files of the same patterns outside this render's frame range (none for a single
    /// unnumbered view).
    pub fn stale(&self) -> Result<Vec<PathBuf>> {
        if !self.numbered {
            return Ok(Vec::new());
        }
        let mut out = self.exr.stale(&self.frames())?;
        if let Some(p) = &self.png {
            out.extend(p.stale(&self.frames())?);
        }
        Ok(out)
    }

    /// Refuses stale frames ([`stale`](Self::stale)), or with `overwrite` removes them;
    /// returns the files removed. Called before any frame is written, so a folder never holds
    /// two renders under one name.
    pub fn clear_stale(&self, overwrite: bool) -> Result<Vec<PathBuf>> {
        let stale = self.stale()?;
        if stale.is_empty() {
            return Ok(stale);
        }
        if !overwrite {
            let shown: Vec<String> = stale
                .iter()
                .take(3)
                .map(|p| p.display().to_string())
                .collect();
            return Err(invalid(format!(
                "{}: the output folder holds {} frame(s) of the same name outside frames {}..={} \
                 ({}{}), which would be read as part of this sequence; remove them, choose \
                 another name, or pass --overwrite to delete them",
                self.exr.path(self.start).display(),
                stale.len(),
                self.start,
                self.start + self.count.max(1) as u64 - 1,
                shown.join(", "),
                if stale.len() > 3 { ", …" } else { "" }
            )));
        }
        for p in &stale {
            std::fs::remove_file(p).map_err(|e| {
                invalid(format!("{}: cannot remove a stale frame: {e}", p.display()))
            })?;
        }
        Ok(stale)
    }
}

/// Refuses an output whose extension (after the frame number) is not `want`.
fn check_extension(path: &Path, pattern: &FramePattern, want: &str, what: &str) -> Result<()> {
    let ext = if pattern.has_placeholder() {
        pattern.extension().map(str::to_owned)
    } else {
        path.extension().map(|e| e.to_string_lossy().into_owned())
    };
    match ext {
        Some(e) if e.eq_ignore_ascii_case(want) => Ok(()),
        Some(e) => Err(invalid(format!(
            "{}: the name ends in .{e}, but this output is {what}: name it .{want}",
            path.display()
        ))),
        None => Err(invalid(format!(
            "{}: no extension; this output is {what}: name it .{want}",
            path.display()
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(p: &FramePattern, frames: &[u64]) -> Vec<String> {
        frames
            .iter()
            .map(|&f| p.path(f).display().to_string())
            .collect()
    }

    #[test]
    fn placeholders_and_plain_names() {
        let p = FramePattern::parse(Path::new("out/turn.####.exr")).unwrap();
        assert!(p.has_placeholder());
        assert_eq!(
            names(&p, &[0, 1001, 123456]),
            [
                "out/turn.0000.exr",
                "out/turn.1001.exr",
                "out/turn.123456.exr"
            ]
        );
        let p = FramePattern::parse(Path::new("t_%06d.exr")).unwrap();
        assert_eq!(names(&p, &[7]), ["t_000007.exr"]);
        let p = FramePattern::parse(Path::new("t.%d.exr")).unwrap();
        assert_eq!(names(&p, &[7, 12]), ["t.7.exr", "t.12.exr"]);
        let p = FramePattern::parse(Path::new("100%%.#.exr")).unwrap();
        assert_eq!(names(&p, &[3]), ["100%.3.exr"]);
        let p = FramePattern::parse(Path::new("dir/t.exr")).unwrap();
        assert!(!p.has_placeholder());
        assert_eq!(names(&p, &[3]), ["dir/t.0003.exr"]);
        let p = FramePattern::parse(Path::new("noext")).unwrap();
        assert_eq!(names(&p, &[3]), ["noext.0003"]);
        for bad in [
            "a.##.#.exr",
            "a.%s.exr",
            "a.%d.%d.exr",
            "a.%0d.exr",
            "a.%099d.exr",
        ] {
            assert!(FramePattern::parse(Path::new(bad)).is_err(), "{bad}");
        }
    }

    #[test]
    fn extensions_are_checked() {
        let ok = |exr: &str, png: Option<&str>| {
            Sequence::new(Path::new(exr), png.map(Path::new), 0, 3, true).map(|_| ())
        };
        assert!(ok("t.exr", None).is_ok());
        assert!(ok("t.EXR", Some("t.png")).is_ok());
        assert!(ok("t.####.exr", Some("t.####.png")).is_ok());
        for (exr, png) in [
            ("e.png", None),
            ("t.exr", Some("t.exr")),
            ("t", None),
            ("t.####", None),
        ] {
            let e = ok(exr, png).unwrap_err().to_string();
            assert!(e.contains("name it ."), "{exr} {png:?}: {e}");
        }
        let e = Sequence::new(Path::new("t.exr"), None, MAX_FRAME, 2, true).unwrap_err();
        assert!(e.to_string().contains("largest frame number"), "{e}");
    }

    #[test]
    fn stale_frames_are_found_refused_and_removed() {
        let dir = std::env::temp_dir().join(format!("fvr-seq-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for f in [
            "t.0000.exr",
            "t.0003.exr",
            "t.00007.exr",
            "t.0004.png",
            "t.x.exr",
            "u.0009.exr",
            "t.exr",
        ] {
            std::fs::write(dir.join(f), b"x").unwrap();
        }
        let seq = Sequence::new(&dir.join("t.exr"), Some(&dir.join("t.png")), 1, 3, true).unwrap();
        let stale: Vec<String> = seq
            .stale()
            .unwrap()
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        // Frames 1..=3 are the new range: 0, 7 (five digits) and the PNG 4 are stale; the
        // plain t.exr, t.x.exr and u.* are not frames of the pattern.
        assert_eq!(stale, ["t.0000.exr", "t.00007.exr", "t.0004.png"]);
        let e = seq.clear_stale(false).unwrap_err().to_string();
        assert!(e.contains("3 frame(s)") && e.contains("--overwrite"), "{e}");
        assert!(dir.join("t.0000.exr").exists(), "refusing removes nothing");
        assert_eq!(seq.clear_stale(true).unwrap().len(), 3);
        assert!(seq.stale().unwrap().is_empty());
        assert!(dir.join("t.0003.exr").exists() && dir.join("t.exr").exists());
        // A single view to a plain name is not numbered and has no stale frames.
        let single = Sequence::new(&dir.join("u.exr"), None, 0, 1, false).unwrap();
        assert!(single.stale().unwrap().is_empty());
        assert_eq!(
            single.paths(0, &dir.join("u.exr"), None).0,
            dir.join("u.exr")
        );
        // One view to a pattern is numbered from the start frame.
        let one = Sequence::new(&dir.join("u.####.exr"), None, 1001, 1, false).unwrap();
        assert_eq!(
            one.paths(0, &dir.join("u.####.exr"), None).0,
            dir.join("u.1001.exr")
        );
        assert_eq!(one.stale().unwrap(), [dir.join("u.0009.exr")]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
