//! What the CLI shows of the libraries' progress reports ([`fvr_core::Progress`]): a bar per
//! step on a terminal; elsewhere (a log, a pipe, a batch job) plain lines — one every
//! [`DEFAULT_INTERVAL_SECS`] s while a step runs and one when a step that printed ends — so a
//! short step says nothing and a long one is never silent. Nothing with `--quiet`.
//!
//! `FVR_PROGRESS_INTERVAL=S` sets the plain lines' interval in seconds (0: a line at every
//! report, what the tests use); a value that is not a number of seconds from 0 to a day is
//! refused with an error naming it.

use fvr_core::Progress;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Seconds between two plain lines of one step.
pub const DEFAULT_INTERVAL_SECS: f64 = 10.0;

/// Progress on stderr: bars on a terminal, plain periodic lines otherwise.
pub struct Bars {
    quiet: bool,
    plain: Option<Duration>,
    state: Mutex<State>,
}

#[derive(Default)]
struct State {
    bar: Option<ProgressBar>,
    step: Option<PlainStep>,
}

struct PlainStep {
    what: String,
    total: u64,
    done: u64,
    start: Instant,
    last: Instant,
    printed: bool,
}

impl PlainStep {
    /// "fvr: WHAT: 45 % (12 s, eta 15 s)", or the units done when the total is unknown.
    fn line(&self, now: Instant) -> String {
        let t = now.duration_since(self.start).as_secs_f64();
        if self.total == 0 {
            return format!("fvr: {}: {} done ({})", self.what, self.done, secs(t));
        }
        let f = (self.done as f64 / self.total as f64).min(1.0);
        let eta = if f > 0.0 {
            format!(", eta {}", secs(t / f - t))
        } else {
            String::new()
        };
        format!("fvr: {}: {:.0} % ({}{eta})", self.what, 100.0 * f, secs(t))
    }
}

fn secs(s: f64) -> String {
    if s < 60.0 {
        format!("{s:.1} s")
    } else {
        format!("{}:{:02} min", (s / 60.0) as u64, (s % 60.0) as u64)
    }
}

/// The plain lines' interval: `FVR_PROGRESS_INTERVAL` seconds, else the default; a value
/// that is not a finite number of seconds ≥ 0 (or not Unicode) is refused, not ignored.
fn interval() -> anyhow::Result<Duration> {
    let value = match std::env::var("FVR_PROGRESS_INTERVAL") {
        Err(std::env::VarError::NotPresent) => {
            return Ok(Duration::from_secs_f64(DEFAULT_INTERVAL_SECS))
        }
        Err(std::env::VarError::NotUnicode(v)) => {
            anyhow::bail!("FVR_PROGRESS_INTERVAL={v:?} is not a number of seconds")
        }
        Ok(v) => v,
    };
    match value.trim().parse::<f64>() {
        Ok(s) if s.is_finite() && (0.0..=MAX_INTERVAL_SECS).contains(&s) => Ok(Duration::from_secs_f64(s)),
        _ => anyhow::bail!(
            "FVR_PROGRESS_INTERVAL={value:?} is not a number of seconds from 0 to {MAX_INTERVAL_SECS}"
        ),
    }
}

/// The longest interval accepted (a day): beyond it the plain lines would never come.
const MAX_INTERVAL_SECS: f64 = 86_400.0;

impl Bars {
    /// Fails on a bad `FVR_PROGRESS_INTERVAL` (see [`interval`]), on a terminal too.
    pub fn new(quiet: bool) -> anyhow::Result<Arc<Bars>> {
        let every = interval()?;
        let plain = (!std::io::stderr().is_terminal()).then_some(every);
        Ok(Arc::new(Bars {
            quiet,
            plain,
            state: Mutex::new(State::default()),
        }))
    }

    fn finish(state: &mut State) {
        if let Some(old) = state.bar.take() {
            old.finish_and_clear();
        }
        if let Some(s) = state.step.take() {
            if s.printed {
                eprintln!(
                    "fvr: {}: done in {}",
                    s.what,
                    secs(s.start.elapsed().as_secs_f64())
                );
            }
        }
    }
}

impl Progress for Bars {
    fn begin(&self, what: &str, total: u64) {
        if self.quiet {
            return;
        }
        let Ok(mut st) = self.state.lock() else {
            return;
        };
        Bars::finish(&mut st);
        if self.plain.is_some() {
            let now = Instant::now();
            st.step = Some(PlainStep {
                what: what.to_string(),
                total,
                done: 0,
                start: now,
                last: now,
                printed: false,
            });
            return;
        }
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
        if let Ok(style) = ProgressStyle::with_template(
            "fvr: {msg:40} [{bar:32}] {percent:>3}% {elapsed_precise} eta {eta}",
        ) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_message(what.to_string());
        st.bar = Some(bar);
    }

    fn advance(&self, n: u64) {
        let Ok(mut st) = self.state.lock() else {
            return;
        };
        if let Some(bar) = st.bar.as_ref() {
            bar.inc(n);
        }
        if let (Some(s), Some(every)) = (st.step.as_mut(), self.plain) {
            s.done += n;
            let now = Instant::now();
            if now.duration_since(s.last) >= every {
                s.last = now;
                s.printed = true;
                eprintln!("{}", s.line(now));
            }
        }
    }

    fn end(&self) {
        if let Ok(mut st) = self.state.lock() {
            Bars::finish(&mut st);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_lines_give_the_share_done_and_the_time_left() {
        let t0 = Instant::now();
        let s = PlainStep {
            what: "x".into(),
            total: 8,
            done: 2,
            start: t0,
            last: t0,
            printed: false,
        };
        assert_eq!(
            s.line(t0 + Duration::from_secs(3)),
            "fvr: x: 25 % (3.0 s, eta 9.0 s)"
        );
        let u = PlainStep { total: 0, ..s };
        assert_eq!(
            u.line(t0 + Duration::from_secs(90)),
            "fvr: x: 2 done (1:30 min)"
        );
    }
}
