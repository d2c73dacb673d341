//! The frame log (`--log`): one line per displayed frame, `key=value` words, and the
//! paste-back `fvr render` command line of a view.

use crate::schedule::Tier;
use fvr::ModeKind;
use fvr_core::Vec3;
use std::fmt;

/// One displayed frame, as logged.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameLog {
    /// Frames displayed before this one.
    pub index: u64,
    /// Milliseconds since the window opened.
    pub t_ms: f64,
    pub tier: Tier,
    /// The named setting of the store (draft, balanced, exact).
    pub quality: fvr::Quality,
    /// The store's kernel, pad and sample precision.
    pub kernel: String,
    pub pad: f64,
    pub precision: String,
    /// The error model's prediction for that kernel, pad and precision (None: not measured).
    pub predicted_error: Option<f64>,
    pub mode: ModeKind,
    /// k and L (contour; L also shading), the fixed light (shading; None: a headlight).
    pub k: Option<u32>,
    pub lmax: Option<usize>,
    pub light: Option<Vec3>,
    pub dir: Vec3,
    pub up: Vec3,
    pub width: usize,
    pub height: usize,
    pub pixel: f64,
    /// Pixel scale against the framebuffer (draft frames may be coarser).
    pub scale: usize,
    /// Slice and inverse FFT of this frame.
    pub render_ms: f64,
    /// From the last change of the view to this frame on screen.
    pub since_input_ms: Option<f64>,
}

fn vec3(v: &Vec3) -> String {
    format!("{},{},{}", v[0], v[1], v[2])
}

impl fmt::Display for FrameLog {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "frame={} t_ms={:.1} tier={} quality={} kernel={} pad={} precision={} mode={}",
            self.index,
            self.t_ms,
            self.tier.name(),
            self.quality,
            self.kernel,
            self.pad,
            self.precision,
            self.mode.name()
        )?;
        if let Some(k) = self.k {
            write!(f, " k={k}")?;
        }
        if let Some(l) = self.lmax {
            write!(f, " lmax={l}")?;
        }
        if let Some(l) = &self.light {
            write!(f, " light={}", vec3(l))?;
        }
        write!(
            f,
            " dir={} up={} size={}x{} pixel={} scale={} render_ms={:.2}",
            vec3(&self.dir),
            vec3(&self.up),
            self.width,
            self.height,
            self.pixel,
            self.scale,
            self.render_ms
        )?;
        if let Some(s) = self.since_input_ms {
            write!(f, " since_input_ms={s:.1}")?;
        }
        match self.predicted_error {
            Some(e) => write!(f, " predicted_error={e:.1e}"),
            None => write!(f, " predicted_error=unmodelled"),
        }
    }
}

/// The value of `key` in a logged line (`key=value` words), if present.
pub fn field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
}

/// Quotes `s` for a POSIX shell when it holds anything but plain characters.
pub fn shell_quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_./,:=+-@%".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// The `fvr render` command line that renders the logged view at its setting into `output`:
/// the same pixels as the frame when its tier is still (the draft tier's coarser pixel is
/// stated too). `input` is the viewer's input as given.
pub fn render_command(input: &str, output: &str, f: &FrameLog) -> String {
    let mut words: Vec<String> = vec![
        "fvr".into(),
        "render".into(),
        shell_quote(input),
        "-o".into(),
        shell_quote(output),
        "--mode".into(),
        f.mode.name().into(),
    ];
    if let Some(k) = f.k {
        words.extend(["--k".into(), k.to_string()]);
    }
    if let Some(l) = f.lmax {
        words.extend(["--lmax".into(), l.to_string()]);
    }
    if let Some(l) = &f.light {
        words.extend(["--light".into(), vec3(l)]);
    }
    words.extend([
        "--dir".into(),
        vec3(&f.dir),
        "--up".into(),
        vec3(&f.up),
        "--size".into(),
        format!("{}x{}", f.width, f.height),
        "--pixel".into(),
        f.pixel.to_string(),
        "--quality".into(),
        f.quality.name().into(),
    ]);
    words.join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> FrameLog {
        FrameLog {
            index: 3,
            t_ms: 1234.56,
            tier: Tier::Still,
            quality: fvr::Quality::Exact,
            kernel: "es:8".into(),
            pad: 1.5,
            precision: "f32".into(),
            predicted_error: Some(6.1e-6),
            mode: ModeKind::Contour,
            k: Some(8),
            lmax: Some(4),
            light: None,
            dir: [0.1, -0.7, 0.7071067811865477],
            up: [0.0, 0.7071067811865474, 0.7071067811865477],
            width: 223,
            height: 223,
            pixel: 0.9090909090909091,
            scale: 1,
            render_ms: 28.123,
            since_input_ms: Some(95.04),
        }
    }

    #[test]
    fn a_logged_line_states_the_view_exactly() {
        let f = frame();
        let line = f.to_string();
        assert!(
            line.starts_with("frame=3 t_ms=1234.6 tier=still quality=exact kernel=es:8"),
            "{line}"
        );
        assert_eq!(field(&line, "dir"), Some("0.1,-0.7,0.7071067811865477"));
        assert_eq!(field(&line, "pixel"), Some("0.9090909090909091"));
        assert_eq!(field(&line, "size"), Some("223x223"));
        assert_eq!(field(&line, "since_input_ms"), Some("95.0"));
        assert_eq!(field(&line, "predicted_error"), Some("6.1e-6"));
        assert_eq!(field(&line, "light"), None);
        assert_eq!(field(&line, "nothing"), None);
    }

    #[test]
    fn the_paste_back_line_is_a_render_of_the_same_view() {
        let c = render_command("my scan.nrrd", "out.exr", &frame());
        assert_eq!(
            c,
            "fvr render 'my scan.nrrd' -o out.exr --mode contour --k 8 --lmax 4 \
             --dir 0.1,-0.7,0.7071067811865477 --up 0,0.7071067811865474,0.7071067811865477 \
             --size 223x223 --pixel 0.9090909090909091 --quality exact"
        );
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
    }
}
