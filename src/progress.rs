//! Progress bars for long jobs, hidden when stderr is not a terminal or the job is short.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

/// Files smaller than this get no bar: they finish in well under a second.
const MIN_BYTES: u64 = 64 << 20;

/// A byte-progress bar for reading a file of `len` bytes.
pub fn bytes(len: u64, what: &str) -> ProgressBar {
    if len < MIN_BYTES || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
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
