//! Progress for long jobs: a bar on a terminal, plain periodic lines otherwise (CI logs, a
//! redirected stderr: one line when the job starts, then one every [`PLAIN_EVERY`]); nothing
//! for short jobs.

use std::io::{self, IsTerminal, Write};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle, TermLike};

/// How often a non-terminal gets a progress line.
pub const PLAIN_EVERY: Duration = Duration::from_secs(10);

/// A "terminal" that turns indicatif's redraws into a plain stderr line every
/// [`PLAIN_EVERY`].
#[derive(Debug, Default)]
struct PlainLines {
    state: Mutex<(String, Option<Instant>)>,
}

impl PlainLines {
    fn state(&self) -> std::sync::MutexGuard<'_, (String, Option<Instant>)> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl TermLike for PlainLines {
    fn width(&self) -> u16 {
        100
    }
    fn move_cursor_up(&self, _: usize) -> io::Result<()> {
        Ok(())
    }
    fn move_cursor_down(&self, _: usize) -> io::Result<()> {
        Ok(())
    }
    fn move_cursor_right(&self, _: usize) -> io::Result<()> {
        Ok(())
    }
    fn move_cursor_left(&self, _: usize) -> io::Result<()> {
        Ok(())
    }
    fn write_line(&self, s: &str) -> io::Result<()> {
        self.write_str(s)
    }
    fn write_str(&self, s: &str) -> io::Result<()> {
        self.state().0.push_str(s);
        Ok(())
    }
    fn clear_line(&self) -> io::Result<()> {
        self.state().0.clear();
        Ok(())
    }
    fn flush(&self) -> io::Result<()> {
        let mut st = self.state();
        let due = st.1.is_none_or(|t| t.elapsed() >= PLAIN_EVERY);
        let line = std::mem::take(&mut st.0);
        if due && !line.trim().is_empty() {
            st.1 = Some(Instant::now());
            let mut err = io::stderr().lock();
            writeln!(err, "{}", line.trim_end())?;
        }
        Ok(())
    }
}

/// A bar of `len` (`None`: a spinner) drawn on the terminal, or as plain lines otherwise.
fn new_bar(len: Option<u64>) -> ProgressBar {
    let target = if io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::term_like_with_hz(Box::new(PlainLines::default()), 1)
    };
    match len {
        Some(n) => ProgressBar::with_draw_target(Some(n), target),
        None => ProgressBar::with_draw_target(None, target),
    }
}

/// Files smaller than this get no bar: they finish in well under a second.
const MIN_BYTES: u64 = 64 << 20;

/// A byte-progress bar for reading a file of `len` bytes.
pub fn bytes(len: u64, what: &str) -> ProgressBar {
    if len < MIN_BYTES {
        return ProgressBar::hidden();
    }
    let bar = new_bar(Some(len));
    bar.set_style(
        ProgressStyle::with_template(
            "{msg} [{bar:40}] {bytes}/{total_bytes} ({bytes_per_sec}, {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

/// A spinner for a step of unknown length (plain lines when stderr is not a terminal).
#[cfg(feature = "opencv")]
pub fn spinner(what: &str) -> ProgressBar {
    let bar = new_bar(None);
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.set_message(what.to_string());
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    bar
}

/// A counting bar for `n` items (plain lines when stderr is not a terminal).
pub fn items(n: u64, what: &str) -> ProgressBar {
    let bar = new_bar(Some(n));
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}
