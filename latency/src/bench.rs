//! The trial loop of the paper's section IV: wait a random, continuous time much longer than
//! the frame period, switch the LED, wait for the sensor to see the change, alternate on and
//! off. Every trial, missed or not, is appended and flushed to `samples.csv` as it happens, so
//! an interrupt or crash loses nothing and a run can be resumed.

use std::fs::OpenOptions;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::sensor::ChangeSensor;
use crate::trigger::Trigger;
use evade_rigs::clock::Clock;

/// Why the bench stopped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BenchError {
    /// The board or the serial line failed.
    #[error("board: {0}")]
    Board(String),
    /// The sensor failed.
    #[error("sensor: {0}")]
    Sensor(String),
    /// Too many consecutive misses.
    #[error("the sensor missed {0} trials in a row: is it looking at the LED?")]
    TooManyMisses(usize),
    /// The samples file could not be written.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        cause: std::io::Error,
    },
}

/// How to run the trials.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchConfig {
    /// Trials in total (on and off alternate).
    pub trials: usize,
    /// Random wait before each commanded edge, ms (uniform).
    pub wait_ms: (f64, f64),
    /// A trial without a detection this long after its edge is a miss, ms.
    pub timeout_ms: f64,
    /// Stop after this many consecutive misses.
    pub max_consecutive_misses: usize,
    /// Seed of the waits.
    pub seed: u64,
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig {
            trials: 2000,
            wait_ms: (200.0, 600.0),
            timeout_ms: 1000.0,
            max_consecutive_misses: 20,
            seed: 1,
        }
    }
}

/// One trial as written to `samples.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trial {
    /// Index.
    pub trial: usize,
    /// Switched on (else off).
    pub on: bool,
    /// Detected (else missed).
    pub detected: bool,
    /// Detection time minus the edge (board edge if known, else the send time), ms.
    pub latency_ms: Option<f64>,
    /// Host send time, µs.
    pub host_send_us: f64,
    /// Board edge on the host clock, µs.
    pub board_edge_us: Option<f64>,
    /// Detection time, µs.
    pub detect_us: Option<f64>,
}

/// The CSV header of `samples.csv`.
pub const HEADER: &str =
    "trial,direction,status,latency_ms,host_send_us,board_edge_us,detect_us,frame_period_ms";

/// What a run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BenchSummary {
    /// Trials written in this run.
    pub trials: usize,
    /// Of which missed.
    pub misses: usize,
    /// The sensor's measured frame period, ms.
    pub frame_period_ms: Option<f64>,
}

/// Reads an existing samples file to resume it: the number of trials in it. The file must be
/// one this bench wrote: the [`HEADER`], then rows of its eight columns numbered 0, 1, 2, ...;
/// anything else (another header, a short or garbled row, a gap) is an error naming the line,
/// so new trials never go into a file that cannot be read back.
pub fn existing_trials(path: &Path) -> Result<usize, BenchError> {
    let bad = |line: usize, what: String| BenchError::Io {
        path: path.into(),
        cause: std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("line {line}: {what}; cannot resume (move the file away or drop --resume)"),
        ),
    };
    let io = |cause| BenchError::Io {
        path: path.into(),
        cause,
    };
    let file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(cause) => return Err(io(cause)),
    };
    // Bounded lines and rows: a link to /dev/zero or a line of gigabytes fails at once.
    let mut reader = std::io::BufReader::new(crate::samples::LineLimited::new(
        file,
        crate::samples::Limits::default(),
    ));
    let mut line = String::new();
    let mut read = |line: &mut String, number: usize| -> Result<bool, BenchError> {
        line.clear();
        match reader.read_line(line) {
            Ok(n) => Ok(n > 0),
            Err(e) => Err(match crate::samples::limit_exceeded(&e) {
                Some(l) => bad(l.line as usize, l.reason.clone()),
                None if e.kind() == std::io::ErrorKind::InvalidData => {
                    bad(number, "not UTF-8 text".into())
                }
                None => io(e),
            }),
        }
    };
    if !read(&mut line, 1)? {
        return Ok(0);
    }
    let header = line.trim_end_matches(['\n', '\r']);
    if header.trim() != HEADER {
        return Err(bad(1, format!("header '{header}' is not '{HEADER}'")));
    }
    let columns = HEADER.split(',').count();
    let mut n = 0;
    let mut number = 1;
    loop {
        let ended = line.ends_with('\n');
        number += 1;
        if !read(&mut line, number)? {
            if !ended {
                return Err(bad(
                    number - 1,
                    "the last row has no line end (a partial write)".into(),
                ));
            }
            break;
        }
        if !line.ends_with('\n') {
            // The last line, cut short: say so before judging its columns.
            return Err(bad(
                number,
                "the last row has no line end (a partial write)".into(),
            ));
        }
        let row = line.trim_end_matches(['\n', '\r']);
        if row.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = row.split(',').collect();
        if fields.len() != columns {
            return Err(bad(
                number,
                format!("{} columns where the header has {columns}", fields.len()),
            ));
        }
        if fields[0].trim().parse::<usize>().ok() != Some(n) {
            return Err(bad(
                number,
                format!("trial '{}' where trial {n} was expected", fields[0]),
            ));
        }
        n += 1;
    }
    Ok(n)
}

/// Runs the trials, appending to `samples` (created with a header if new; with `resume`,
/// continued from its last trial). `on_trial` sees each trial as it is written.
pub fn run(
    trigger: &mut dyn Trigger,
    sensor: &mut dyn ChangeSensor,
    clock: &Clock,
    config: &BenchConfig,
    samples: &Path,
    resume: bool,
    on_trial: &mut dyn FnMut(&Trial),
) -> Result<BenchSummary, BenchError> {
    let io = |cause| BenchError::Io {
        path: samples.into(),
        cause,
    };
    let start = if resume { existing_trials(samples)? } else { 0 };
    let fresh = start == 0;
    let mut file = OpenOptions::new()
        .create(true)
        .write(true)
        .append(!fresh)
        .truncate(fresh)
        .open(samples)
        .map_err(io)?;
    if fresh {
        writeln!(file, "{HEADER}").map_err(io)?;
        file.flush().map_err(io)?;
    }
    sensor.calibrate(trigger)?;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed.wrapping_add(start as u64));
    let mut summary = BenchSummary::default();
    let mut consecutive = 0;
    for trial in start..config.trials {
        let on = trial % 2 == 0;
        // A camera-trigger pulse ends by itself: no wait before its off edge.
        if on || !trigger.off_is_automatic() {
            clock.sleep_us(rng.random_range(config.wait_ms.0..=config.wait_ms.1) * 1000.0);
        }
        let edge = trigger.switch(on)?;
        let reference = edge.board_edge_us.unwrap_or(edge.sent_us);
        let deadline = reference + config.timeout_ms * 1000.0;
        let detect = sensor.detect(on, reference, deadline)?;
        let t = Trial {
            trial,
            on,
            detected: detect.is_some(),
            latency_ms: detect.map(|d| (d - reference) / 1000.0),
            host_send_us: edge.sent_us,
            board_edge_us: edge.board_edge_us,
            detect_us: detect,
        };
        let opt = |v: Option<f64>, p: usize| v.map_or(String::new(), |v| format!("{v:.p$}"));
        writeln!(
            file,
            "{},{},{},{},{:.1},{},{},{}",
            t.trial,
            if on { "on" } else { "off" },
            if t.detected { "ok" } else { "miss" },
            opt(t.latency_ms, 4),
            t.host_send_us,
            opt(t.board_edge_us, 1),
            opt(t.detect_us, 1),
            opt(sensor.measured_frame_period_ms(), 4)
        )
        .map_err(io)?;
        file.flush().map_err(io)?;
        summary.trials += 1;
        on_trial(&t);
        if t.detected {
            consecutive = 0;
        } else {
            summary.misses += 1;
            consecutive += 1;
            if consecutive >= config.max_consecutive_misses {
                return Err(BenchError::TooManyMisses(consecutive));
            }
        }
    }
    summary.frame_period_ms = sensor.measured_frame_period_ms();
    Ok(summary)
}
