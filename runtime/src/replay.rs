//! Replaying two cameras through a [`Predictor`] in time order: two event lists
//! ([`replay`]), or two recordings read batch by batch ([`replay_files`]), each behind its
//! robust clock, with what was seen of them ([`Inputs`]) and hints about inputs that explain a
//! poor run ([`input_hints`]).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use evade_rigs::recording::{self, EventReader};
use evade_rigs::{Event, EventBatch};

use crate::clock::{ClockGuard, ClockStats};
use crate::geometry::Side;
use crate::predictor::{Output, Predictor};

/// Feeds `left` and `right` (each time-ordered) to `p`, merged by timestamp (left first on
/// ties); see [`Predictor::push_streams`].
pub fn replay(p: &mut Predictor, left: &[Event], right: &[Event], out: &mut dyn FnMut(Output)) {
    p.push_streams(left, right, out);
}

/// Why [`replay_files`] stopped.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A recording could not be opened or read.
    #[error(transparent)]
    Recording(#[from] evade_rigs::Error),
    /// A recording's array differs from the calibration's.
    #[error(
        "{}: the recording is {}x{}{} but the calibration is {}x{}",
        path.display(), recording.0, recording.1,
        if *declared { " (--sensor-size)" } else { "" }, calibration.0, calibration.1
    )]
    SizeMismatch {
        /// The recording.
        path: PathBuf,
        /// Its stated (or declared) size.
        recording: (u16, u16),
        /// Whether the size was declared (`--sensor-size`) rather than stated by the file.
        declared: bool,
        /// The calibration's size.
        calibration: (u16, u16),
    },
    /// An event lies outside the calibration's array.
    #[error(
        "{}: event {index} (t = {t_us} µs, pixel x = {x}, y = {y}) is outside the calibration's \
         {}x{} array: the recording is from another sensor or the calibration is for another \
         camera (for text files, --sensor-size declares the recording's size)",
        path.display(), size.0, size.1
    )]
    OutsideArray {
        /// The recording.
        path: PathBuf,
        /// 0-based index of the event in the recording.
        index: u64,
        /// Its timestamp.
        t_us: i64,
        /// Its column.
        x: u16,
        /// Its row.
        y: u16,
        /// The calibration's size.
        size: (u16, u16),
    },
}

/// One camera's stream: its reader, the events its clock guard passed and the position in
/// them.
struct Stream {
    name: &'static str,
    path: std::path::PathBuf,
    /// The calibration's array: every event must lie on it.
    size: (u16, u16),
    /// Events read so far (for naming a bad one).
    read: u64,
    reader: Box<dyn EventReader>,
    /// The reader's last batch.
    raw: EventBatch,
    /// The events of `raw` that the clock guard passed.
    batch: EventBatch,
    pos: usize,
    done: bool,
    last_us: Option<i64>,
    guard: ClockGuard,
    fingerprint: Fingerprint,
}

impl Stream {
    /// Opens `path`; `declared` is `--sensor-size`, for recordings that do not state theirs.
    fn open(
        path: &Path,
        name: &'static str,
        size: (u16, u16),
        declared: Option<(u16, u16)>,
    ) -> Result<Self, ReplayError> {
        let reader = recording::open(path)?;
        let stated = reader.info().geometry.map(|g| (g.width, g.height));
        if let Some((w, h)) = stated.or(declared)
            && (w, h) != size
        {
            return Err(ReplayError::SizeMismatch {
                path: path.to_path_buf(),
                recording: (w, h),
                declared: stated.is_none(),
                calibration: size,
            });
        }
        Ok(Stream {
            name,
            path: path.to_path_buf(),
            size,
            read: 0,
            reader,
            raw: EventBatch::default(),
            batch: EventBatch::default(),
            pos: 0,
            done: false,
            last_us: None,
            guard: ClockGuard::default(),
            fingerprint: Fingerprint::default(),
        })
    }

    /// The next event that the clock guard passed, reading batches when needed.
    fn peek(&mut self) -> Result<Option<Event>, ReplayError> {
        while !self.done && self.pos >= self.batch.events.len() {
            self.pos = 0;
            self.batch.events.clear();
            let Stream {
                reader,
                raw,
                batch,
                guard,
                fingerprint,
                ..
            } = self;
            let mut keep = |e: Event| batch.events.push(e);
            if reader.read_batch(raw)? {
                for e in &raw.events {
                    fingerprint.add(e);
                    guard.push(*e, &mut keep);
                }
            } else {
                guard.finish(&mut keep);
                self.done = true;
            }
            let (w, h) = self.size;
            if let Some((i, e)) = self
                .batch
                .events
                .iter()
                .enumerate()
                .find(|(_, e)| e.x >= w || e.y >= h)
            {
                return Err(ReplayError::OutsideArray {
                    path: self.path.clone(),
                    index: self.read + i as u64,
                    t_us: e.t_us,
                    x: e.x,
                    y: e.y,
                    size: (w, h),
                });
            }
            self.read += self.batch.events.len() as u64;
        }
        Ok(self.batch.events.get(self.pos).copied())
    }
}

/// A hash of a stream's first [`Fingerprint::EVENTS`] events and their count, to recognise
/// the same recording given twice.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Fingerprint {
    hash: u64,
    events: u64,
}

impl Fingerprint {
    const EVENTS: u64 = 100_000;

    fn add(&mut self, e: &Event) {
        if self.events < Self::EVENTS {
            // FNV-1a over the event's fields.
            for v in [
                e.t_us as u64,
                u64::from(e.x),
                u64::from(e.y),
                u64::from(e.polarity.is_on()),
            ] {
                self.hash = (self.hash ^ v).wrapping_mul(0x0100_0000_01b3);
            }
        }
        self.events += 1;
    }
}

/// What a replay saw of its two inputs: each camera's clock statistics and a fingerprint of
/// its first events (to recognise the same recording given twice).
#[derive(Clone, Copy, Debug)]
pub struct Inputs {
    clocks: [ClockStats; 2],
    fingerprints: [Fingerprint; 2],
}

impl Inputs {
    /// Both streams have events, are not the same and their clocks overlap: a swap could
    /// explain a run without measurements.
    pub fn worth_swapping(&self) -> bool {
        let [l, r] = self.clocks;
        match (l.first_us, l.last_us, r.first_us, r.last_us) {
            (Some(a), Some(b), Some(c), Some(d)) => {
                a <= d && c <= b && self.fingerprints[0] != self.fingerprints[1]
            }
            _ => false,
        }
    }

    /// The clock statistics of `side`'s stream.
    pub fn clock(&self, side: Side) -> &ClockStats {
        &self.clocks[side.index()]
    }

    /// The events `side`'s recording held (before its clock guard).
    pub fn events(&self, side: Side) -> u64 {
        self.fingerprints[side.index()].events
    }
}

/// Explicit hints about inputs that explain a poor run: an empty camera, the same recording
/// twice, clocks that do not overlap or start or stop apart, timestamps out of line, and
/// swapped cameras (`swapped`: the measurements with the inputs exchanged, when tried).
pub fn input_hints(
    inputs: &Inputs,
    same_file: bool,
    measurements: u64,
    swapped: Option<u64>,
) -> Vec<String> {
    const NAMES: [&str; 2] = ["left", "right"];
    let secs = |t: i64| t as f64 * 1e-6;
    let mut hints = Vec::new();
    let [l, r] = inputs.clocks;
    for (k, c) in inputs.clocks.iter().enumerate() {
        if c.passed == 0 {
            hints.push(format!("the {} recording has no events", NAMES[k]));
        }
        if c.outliers > 0 {
            hints.push(format!(
                "{} timestamp(s) of the {} camera far out of line with their neighbours were dropped",
                c.outliers, NAMES[k]
            ));
        }
        if c.jumps_forward + c.jumps_backward > 0 {
            hints.push(format!(
                "the {} camera's clock jumps: {} time(s) forward by more than 1 s, {} time(s) back",
                NAMES[k], c.jumps_forward, c.jumps_backward
            ));
        }
    }
    let identical =
        inputs.fingerprints[0] == inputs.fingerprints[1] && inputs.fingerprints[0].events > 0;
    if same_file || identical {
        hints.push(
            "--left and --right are the same recording: a stereo pair needs both cameras".into(),
        );
    }
    if let (Some(a), Some(b), Some(c), Some(d)) = (l.first_us, l.last_us, r.first_us, r.last_us)
        && !identical
    {
        if b < c || d < a {
            hints.push(format!(
                "the cameras' clocks do not overlap (left {:.3}-{:.3} s, right {:.3}-{:.3} s): \
                 recordings of different takes, or clocks offset by {:.3} s",
                secs(a),
                secs(b),
                secs(c),
                secs(d),
                secs(c - a)
            ));
        } else {
            const APART_US: i64 = 250_000;
            if (c - a).abs() > APART_US {
                let (late, early) = if c > a { (1, 0) } else { (0, 1) };
                hints.push(format!(
                    "the {} camera starts {:.3} s after the {} one",
                    NAMES[late],
                    secs((c - a).abs()),
                    NAMES[early]
                ));
            }
            if (d - b).abs() > APART_US {
                let (stops, goes) = if d < b { (1, 0) } else { (0, 1) };
                hints.push(format!(
                    "the {} camera stops {:.3} s before the {} one",
                    NAMES[stops],
                    secs((d - b).abs()),
                    NAMES[goes]
                ));
            }
        }
    }
    if let Some(n) = swapped
        && n > measurements
    {
        hints.push(format!(
            "with --left and --right exchanged the predictor makes {n} measurements instead of \
             {measurements}: the inputs look swapped"
        ));
    }
    if measurements == 0 && hints.is_empty() {
        hints.push(
            "no stereo measurement: check that --left and --right are the calibration's left \
             and right cameras of the same take"
                .into(),
        );
    }
    hints
}

/// How [`replay_files`] reads its recordings.
#[derive(Clone, Copy, Debug, Default)]
pub struct ReplayOptions {
    /// The array size of recordings that do not state theirs (text files).
    pub declared_size: Option<(u16, u16)>,
    /// Pace the events at the speed they were recorded at, one at a time.
    pub realtime: bool,
}

/// Replays the recordings `paths` (left, right) of a `size` array through `predictor`, each
/// behind its robust clock ([`ClockGuard`]), merged in time order (left first on ties);
/// `notice` hears of a stream that ends before the other. Returns what it saw of them.
pub fn replay_files(
    paths: [&Path; 2],
    size: (u16, u16),
    options: &ReplayOptions,
    predictor: &mut Predictor,
    out: &mut dyn FnMut(Output),
    notice: &mut dyn FnMut(String),
) -> Result<Inputs, ReplayError> {
    let declared = options.declared_size;
    let mut streams = [
        Stream::open(paths[0], "left", size, declared)?,
        Stream::open(paths[1], "right", size, declared)?,
    ];
    let wall0 = Instant::now();
    let mut t0: Option<i64> = None;
    let mut reported = false;
    loop {
        let (a, b) = (streams[0].peek()?, streams[1].peek()?);
        let k = match (a, b) {
            (Some(l), Some(r)) => usize::from(r.t_us < l.t_us),
            (Some(_), None) => 0,
            (None, Some(_)) => 1,
            (None, None) => break,
        };
        let Some(e) = (if k == 0 { a } else { b }) else {
            break;
        };
        let other = if k == 0 { b } else { a };
        // The run of this stream's buffered events that the merge takes before the other
        // stream's head (left first on ties), fed in one call; one event when paced. At least
        // the head, which the merge chose: progress whatever the times.
        let buffered = &streams[k].batch.events[streams[k].pos..];
        let n = if options.realtime {
            1
        } else {
            merge_run(buffered, k, other.map(|o| o.t_us)).max(1)
        }
        .min(buffered.len());
        let last_us = buffered[..n].last().map_or(e.t_us, |l| l.t_us);
        if other.is_none() && !reported {
            // The other camera stopped: say so once this one goes on for more than 50 ms.
            reported = report_stop(&streams[1 - k], last_us, notice);
        }
        if options.realtime {
            let start = *t0.get_or_insert(e.t_us);
            let due = Duration::from_micros((e.t_us - start).max(0) as u64);
            let now = wall0.elapsed();
            if due > now + Duration::from_micros(200) {
                std::thread::sleep(due - now);
            }
        }
        let s = &mut streams[k];
        let run = &s.batch.events[s.pos..s.pos + n];
        s.pos += n;
        s.last_us = Some(last_us);
        predictor.push_all(Side::BOTH[k], run, out);
    }
    Ok(Inputs {
        clocks: streams.each_ref().map(|s| *s.guard.stats()),
        fingerprints: streams.each_ref().map(|s| s.fingerprint),
    })
}

/// Says that `stopped`'s stream ended if the other has gone on to `going_us`, more than 50 ms
/// past its last event; `true` when it said so.
fn report_stop(stopped: &Stream, going_us: i64, notice: &mut dyn FnMut(String)) -> bool {
    match stopped.last_us {
        Some(end) if going_us > end + 50_000 => {
            notice(format!(
                "{} stream ended at {:.3} s; carrying on with the other camera",
                stopped.name,
                end as f64 * 1e-6
            ));
            true
        }
        _ => false,
    }
}

/// How many leading events of camera `k`'s `events` a time merge takes before the other
/// camera's next event at `other_us` (the left camera, 0, first on ties): all of them when the
/// other camera has ended.
fn merge_run(events: &[Event], k: usize, other_us: Option<i64>) -> usize {
    let Some(other) = other_us else {
        return events.len();
    };
    events
        .iter()
        .position(|e| {
            if k == 0 {
                e.t_us > other
            } else {
                e.t_us >= other
            }
        })
        .unwrap_or(events.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use evade_rigs::Polarity;

    #[test]
    fn merge_runs_stop_where_the_other_stream_comes_first() {
        let ev = |t: i64| Event::new(t, 1, 1, Polarity::On);
        let times = [ev(10), ev(20), ev(20), ev(30)];
        // Left wins ties: it takes 10, 20, 20 before a right event at 20.
        assert_eq!(merge_run(&times, 0, Some(20)), 3);
        // Right yields on ties: before a left event at 20 it takes only 10.
        assert_eq!(merge_run(&times, 1, Some(20)), 1);
        assert_eq!(merge_run(&times, 1, Some(5)), 0);
        assert_eq!(merge_run(&times, 0, Some(99)), 4);
        assert_eq!(merge_run(&times, 1, None), 4);
    }
}
