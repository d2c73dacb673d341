//! The viewer's input events, what each does to the [`ViewState`], and the text format in
//! which they are recorded and replayed (`formats/replay.md`).

use crate::view::ViewState;
use fvr::{ModeKind, NamedView};
use std::fmt;
use std::str::FromStr;

/// A key the viewer acts on (the README lists them).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Key {
    /// `1`, `2`, `3`: X-ray, contour, shaded.
    Mode(ModeKind),
    /// `k` / `K`: k down / up.
    KDown,
    KUp,
    /// `l` / `L`: L down / up.
    LDown,
    LUp,
    /// Arrow keys: the light (shaded mode), or the pan otherwise.
    Left,
    Right,
    Up,
    Down,
    /// `a`, `p`, `e` (lat-left), `r` (lat-right), `x` (axial), `z` (axial-superior).
    View(NamedView),
    /// `[` / `]`: level down / up; `{` / `}`: narrower / wider window.
    LevelDown,
    LevelUp,
    WindowNarrower,
    WindowWider,
    /// `g` / `G`: gamma down / up.
    GammaDown,
    GammaUp,
    /// `w`: the automatic window again.
    AutoWindow,
    /// `0`: pan back to the centre.
    Centre,
    /// `s`: save the view as an EXR and print the paste-back `fvr render` line.
    Save,
    /// `q` or Escape: quit.
    Quit,
}

impl Key {
    /// The name of the key in a replay file.
    pub fn name(self) -> &'static str {
        match self {
            Key::Mode(ModeKind::Xray) => "1",
            Key::Mode(ModeKind::Contour) => "2",
            Key::Mode(ModeKind::Shaded) => "3",
            Key::KDown => "k",
            Key::KUp => "K",
            Key::LDown => "l",
            Key::LUp => "L",
            Key::Left => "left",
            Key::Right => "right",
            Key::Up => "up",
            Key::Down => "down",
            Key::View(NamedView::Ap) => "a",
            Key::View(NamedView::Pa) => "p",
            Key::View(NamedView::LatLeft) => "e",
            Key::View(NamedView::LatRight) => "r",
            Key::View(NamedView::Axial) => "x",
            Key::View(NamedView::AxialSuperior) => "z",
            Key::LevelDown => "[",
            Key::LevelUp => "]",
            Key::WindowNarrower => "{",
            Key::WindowWider => "}",
            Key::GammaDown => "g",
            Key::GammaUp => "G",
            Key::AutoWindow => "w",
            Key::Centre => "0",
            Key::Save => "s",
            Key::Quit => "q",
        }
    }

    /// Every key, in the order the README lists them.
    pub const ALL: [Key; 27] = [
        Key::Mode(ModeKind::Xray),
        Key::Mode(ModeKind::Contour),
        Key::Mode(ModeKind::Shaded),
        Key::KDown,
        Key::KUp,
        Key::LDown,
        Key::LUp,
        Key::Left,
        Key::Right,
        Key::Up,
        Key::Down,
        Key::View(NamedView::Ap),
        Key::View(NamedView::Pa),
        Key::View(NamedView::LatLeft),
        Key::View(NamedView::LatRight),
        Key::View(NamedView::Axial),
        Key::View(NamedView::AxialSuperior),
        Key::LevelDown,
        Key::LevelUp,
        Key::WindowNarrower,
        Key::WindowWider,
        Key::GammaDown,
        Key::GammaUp,
        Key::AutoWindow,
        Key::Centre,
        Key::Save,
        Key::Quit,
    ];
}

impl FromStr for Key {
    type Err = String;
    fn from_str(s: &str) -> Result<Key, String> {
        Key::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown key {s:?}"))
    }
}

/// One input event, positions in framebuffer pixels (y down).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    /// The left button went down at (x, y); `shift`: a pan drag instead of a rotation.
    Press {
        x: f64,
        y: f64,
        shift: bool,
    },
    /// The pointer moved to (x, y).
    Move {
        x: f64,
        y: f64,
    },
    /// The left button went up.
    Release,
    /// The wheel turned by `notches` (positive: away from the user, zoom in).
    Wheel {
        notches: f64,
    },
    Key(Key),
    /// The window was closed.
    Close,
}

impl fmt::Display for Event {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Event::Press { x, y, shift: false } => write!(f, "press {x} {y}"),
            Event::Press { x, y, shift: true } => write!(f, "press {x} {y} shift"),
            Event::Move { x, y } => write!(f, "move {x} {y}"),
            Event::Release => f.write_str("release"),
            Event::Wheel { notches } => write!(f, "wheel {notches}"),
            Event::Key(k) => write!(f, "key {}", k.name()),
            Event::Close => f.write_str("close"),
        }
    }
}

impl FromStr for Event {
    type Err = String;
    fn from_str(s: &str) -> Result<Event, String> {
        let words: Vec<&str> = s.split_whitespace().collect();
        let num = |w: &str| {
            w.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("{w:?} is not a finite number"))
        };
        Ok(match words[..] {
            ["press", x, y] => Event::Press {
                x: num(x)?,
                y: num(y)?,
                shift: false,
            },
            ["press", x, y, "shift"] => Event::Press {
                x: num(x)?,
                y: num(y)?,
                shift: true,
            },
            ["move", x, y] => Event::Move {
                x: num(x)?,
                y: num(y)?,
            },
            ["release"] => Event::Release,
            ["wheel", n] => Event::Wheel { notches: num(n)? },
            ["key", k] => Event::Key(k.parse()?),
            ["close"] => Event::Close,
            _ => {
                return Err(format!(
                    "expected press X Y [shift], move X Y, release, wheel N, key NAME or close, \
                     got {s:?}"
                ))
            }
        })
    }
}

/// What applying an event asks of the viewer besides the new state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Effect {
    /// The pixels change: render again.
    pub render: bool,
    /// Only the display changes (pan, tone mapping): show the last image again.
    pub redisplay: bool,
    pub save: bool,
    pub quit: bool,
}

/// The pointer's drag, between a press and a release.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pointer {
    drag: Option<(f64, f64, bool)>,
}

impl Pointer {
    /// Applies `event` to `state`: drags rotate (or, with shift, pan), the wheel zooms, keys
    /// do what [`Key`] says. Returns what else the viewer must do.
    pub fn apply(&mut self, state: &mut ViewState, event: &Event) -> Effect {
        let mut e = Effect::default();
        match *event {
            Event::Press { x, y, shift } => self.drag = Some((x, y, shift)),
            Event::Move { x, y } => {
                if let Some((x0, y0, shift)) = self.drag {
                    if shift {
                        state.pan_by(x - x0, y - y0);
                        e.redisplay = true;
                    } else {
                        e.render = state.drag_rotate((x0, y0), (x, y));
                    }
                    self.drag = Some((x, y, shift));
                }
            }
            Event::Release => self.drag = None,
            Event::Wheel { notches } => e.render = state.zoom(notches),
            Event::Close => e.quit = true,
            Event::Key(k) => match k {
                Key::Mode(m) => {
                    e.render = state.mode != m;
                    state.mode = m;
                    state.display.reset();
                }
                Key::KDown => e.render = state.step_k(-1),
                Key::KUp => e.render = state.step_k(1),
                Key::LDown => e.render = state.step_lmax(-1),
                Key::LUp => e.render = state.step_lmax(1),
                Key::Left | Key::Right | Key::Up | Key::Down => {
                    let (dx, dy) = match k {
                        Key::Left => (-1, 0),
                        Key::Right => (1, 0),
                        Key::Up => (0, 1),
                        _ => (0, -1),
                    };
                    if state.mode == ModeKind::Shaded {
                        e.render = state.turn_light(dx, dy);
                    } else {
                        state.pan_by(10.0 * dx as f64, -10.0 * dy as f64);
                        e.redisplay = true;
                    }
                }
                Key::View(v) => {
                    let before = (state.dir, state.up);
                    state.named(v);
                    e.render = before != (state.dir, state.up);
                }
                Key::LevelDown => state.display.shift_level(-1.0),
                Key::LevelUp => state.display.shift_level(1.0),
                Key::WindowNarrower => state.display.scale_window(1.0 / 1.25),
                Key::WindowWider => state.display.scale_window(1.25),
                Key::GammaDown => state.display.scale_gamma(1.0 / 1.25),
                Key::GammaUp => state.display.scale_gamma(1.25),
                Key::AutoWindow => state.display.reset(),
                Key::Centre => state.pan = [0.0; 2],
                Key::Save => e.save = true,
                Key::Quit => e.quit = true,
            },
        }
        if matches!(event, Event::Key(_)) && !e.render && !e.save && !e.quit {
            e.redisplay = true;
        }
        e
    }
}

/// A replay file's parse error: the line (from 1) and what is wrong.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("{file}: line {line}: {message}")]
pub struct ReplayError {
    pub file: String,
    pub line: usize,
    pub message: String,
}

/// A recorded input sequence (`formats/replay.md`): events at times in milliseconds, counted
/// from the window's opening, or, after a `ready` line, from the first frame shown (so a drag
/// is replayed on the image, however long the store takes to prepare).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Replay {
    /// Whether the times count from the first frame.
    pub after_ready: bool,
    /// (milliseconds, event), in time order.
    pub events: Vec<(f64, Event)>,
}

impl Replay {
    /// Parses the text of `file` (named in errors).
    pub fn parse(text: &str, file: &str) -> Result<Replay, ReplayError> {
        let mut r = Replay::default();
        let err = |line: usize, message: String| ReplayError {
            file: file.to_string(),
            line,
            message,
        };
        for (i, raw) in text.lines().enumerate() {
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            if line == "ready" {
                if !r.events.is_empty() || r.after_ready {
                    return Err(err(i + 1, "`ready` must come before every event".into()));
                }
                r.after_ready = true;
                continue;
            }
            let (t, rest) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
            let t: f64 = t
                .parse()
                .ok()
                .filter(|t: &f64| t.is_finite() && *t >= 0.0)
                .ok_or_else(|| err(i + 1, format!("{t:?} is not a time in milliseconds ≥ 0")))?;
            if r.events.last().is_some_and(|(last, _)| t < *last) {
                return Err(err(i + 1, format!("time {t} ms is before the line above")));
            }
            let e: Event = rest.trim().parse().map_err(|m| err(i + 1, m))?;
            r.events.push((t, e));
        }
        Ok(r)
    }

    /// The text [`Replay::parse`] reads back.
    pub fn to_text(&self) -> String {
        let mut s = String::from("# fvr view replay (formats/replay.md): milliseconds, event\n");
        if self.after_ready {
            s.push_str("ready\n");
        }
        for (t, e) in &self.events {
            s.push_str(&format!("{t} {e}\n"));
        }
        s
    }

    /// A drag from `from` to `to` over `ms` milliseconds starting at `start`, one move every
    /// `step` milliseconds (the recording a test or benchmark replays).
    pub fn drag(
        start: f64,
        from: (f64, f64),
        to: (f64, f64),
        ms: f64,
        step: f64,
    ) -> Vec<(f64, Event)> {
        let mut v = vec![(
            start,
            Event::Press {
                x: from.0,
                y: from.1,
                shift: false,
            },
        )];
        let n = (ms / step).ceil().max(1.0) as usize;
        for i in 1..=n {
            let f = i as f64 / n as f64;
            v.push((
                start + f * ms,
                Event::Move {
                    x: from.0 + f * (to.0 - from.0),
                    y: from.1 + f * (to.1 - from.1),
                },
            ));
        }
        v.push((start + ms, Event::Release));
        v
    }

    /// The events due at `elapsed_ms` from `cursor` on (the index of the next event to
    /// feed), advancing it past them.
    pub fn due(&mut self, cursor: &mut usize, elapsed_ms: f64) -> Vec<Event> {
        let mut out = Vec::new();
        while let Some((t, e)) = self.events.get(*cursor) {
            if *t > elapsed_ms {
                break;
            }
            out.push(*e);
            *cursor += 1;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::view::{Degree, Display};

    fn state() -> ViewState {
        let mut s = ViewState {
            dir: [0.0; 3],
            up: [0.0; 3],
            pixel: 1.0,
            width: 100,
            height: 100,
            pan: [0.0; 2],
            mode: ModeKind::Contour,
            k: 8,
            contour: Degree { store: 4, shown: 4 },
            shaded: Degree { store: 2, shown: 2 },
            light: None,
            display: Display::default(),
        };
        s.named(NamedView::Ap);
        s
    }

    #[test]
    fn a_replay_reads_back_what_it_wrote() {
        let mut r = Replay {
            after_ready: true,
            events: Replay::drag(0.0, (10.0, 20.0), (90.5, 20.0), 100.0, 8.0),
        };
        r.events.push((150.0, Event::Wheel { notches: -1.5 }));
        r.events.push((
            160.0,
            Event::Press {
                x: 1.0,
                y: 2.0,
                shift: true,
            },
        ));
        for k in Key::ALL {
            r.events.push((200.0, Event::Key(k)));
        }
        r.events.push((300.0, Event::Close));
        assert_eq!(Replay::parse(&r.to_text(), "r.txt"), Ok(r));
    }

    #[test]
    fn bad_replay_lines_name_the_file_and_line() {
        let e = Replay::parse("0 press 1 2\n5 jump 3\n", "drag.txt").unwrap_err();
        assert_eq!((e.file.as_str(), e.line), ("drag.txt", 2));
        assert!(
            e.to_string()
                .starts_with("drag.txt: line 2: expected press"),
            "{e}"
        );
        let e = Replay::parse("10 release\n5 release\n", "d").unwrap_err();
        assert!(e.message.contains("before the line above"), "{e}");
        let e = Replay::parse("0 release\nready\n", "d").unwrap_err();
        assert_eq!(e.line, 2);
        assert!(Replay::parse("-1 close", "d").is_err());
        assert!(Replay::parse("0 key F13", "d")
            .unwrap_err()
            .message
            .contains("unknown key"));
        assert!(Replay::parse("0 move 1 NaN", "d").is_err());
    }

    #[test]
    fn events_come_due_in_order() {
        let mut r = Replay::parse(
            "ready\n0 press 1 1\n10 move 2 2 # a comment\n20 release\n",
            "d",
        )
        .unwrap();
        assert!(r.after_ready);
        let mut c = 0;
        assert_eq!(r.due(&mut c, 5.0).len(), 1);
        assert_eq!(r.due(&mut c, 5.0).len(), 0);
        assert_eq!(
            r.due(&mut c, 25.0),
            vec![Event::Move { x: 2.0, y: 2.0 }, Event::Release]
        );
    }

    #[test]
    fn drags_rotate_shift_drags_pan_and_keys_act() {
        let mut s = state();
        let mut p = Pointer::default();
        let dir = s.dir;
        assert!(
            !p.apply(&mut s, &Event::Move { x: 60.0, y: 50.0 }).render,
            "no button down"
        );
        p.apply(
            &mut s,
            &Event::Press {
                x: 50.0,
                y: 50.0,
                shift: false,
            },
        );
        assert!(p.apply(&mut s, &Event::Move { x: 60.0, y: 50.0 }).render);
        assert_ne!(s.dir, dir);
        p.apply(&mut s, &Event::Release);
        let dir = s.dir;
        p.apply(
            &mut s,
            &Event::Press {
                x: 50.0,
                y: 50.0,
                shift: true,
            },
        );
        let e = p.apply(&mut s, &Event::Move { x: 53.0, y: 46.0 });
        assert!(e.redisplay && !e.render);
        assert_eq!((s.dir, s.pan), (dir, [3.0, -4.0]));
        p.apply(&mut s, &Event::Release);
        assert!(
            p.apply(&mut s, &Event::Key(Key::View(NamedView::LatLeft)))
                .render
        );
        assert_eq!(s.dir, [1.0, 0.0, 0.0]);
        assert!(
            p.apply(&mut s, &Event::Key(Key::Mode(ModeKind::Xray)))
                .render
        );
        assert!(
            !p.apply(&mut s, &Event::Key(Key::Mode(ModeKind::Xray)))
                .render
        );
        assert!(p.apply(&mut s, &Event::Wheel { notches: 1.0 }).render);
        assert!(p.apply(&mut s, &Event::Key(Key::Save)).save);
        assert!(p.apply(&mut s, &Event::Key(Key::Quit)).quit);
        assert!(p.apply(&mut s, &Event::Close).quit);
        assert!(p.apply(&mut s, &Event::Key(Key::GammaUp)).redisplay);
    }
}
