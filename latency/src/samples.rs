//! Latency sample files: CSV with a header, a `latency_ms` column and an optional `direction`
//! column (`on`/`off`); other columns (the bench's host send time, detection time, board edge
//! time) are kept by the bench and ignored here; a `frame_period_ms` column gives the
//! measured frame period.
//!
//! Reading is bounded whatever the file (issue 18): a line may be at most [`MAX_LINE_BYTES`],
//! and a file at most [`Limits::max_rows`] rows ([`DEFAULT_MAX_ROWS`] unless raised), so a link
//! to `/dev/zero` or a line of gigabytes fails at once with the file and line named, and memory
//! stays proportional to the row limit.

use std::io::{self, Read};
use std::path::{Path, PathBuf};

/// Why a sample file was rejected.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SamplesError {
    /// The file could not be read.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        cause: std::io::Error,
    },
    /// A structural problem (header, column missing).
    #[error("{}: {reason}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A bad row.
    #[error("{}: line {line}: {reason}", path.display())]
    BadRow {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// What is wrong.
        reason: String,
    },
}

/// The longest line of a samples file, bytes (a bench row is under 200).
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// The default row limit: ten times the longest bench run (`--trials` is at most 1 000 000).
pub const DEFAULT_MAX_ROWS: u64 = 10_000_000;

/// What a samples file may hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Longest line, bytes (line end excluded).
    pub max_line_bytes: usize,
    /// Most rows below the header (comment and blank lines count).
    pub max_rows: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_line_bytes: MAX_LINE_BYTES,
            max_rows: DEFAULT_MAX_ROWS,
        }
    }
}

/// A limit a [`LineLimited`] reader hit, carried inside its `io::Error` (`InvalidData`).
#[derive(Debug, thiserror::Error)]
#[error("line {line}: {reason}")]
pub struct LimitExceeded {
    /// 1-based line number.
    pub line: u64,
    /// Which limit.
    pub reason: String,
}

/// A reader that fails, with a [`LimitExceeded`] naming the line, as soon as a line is longer
/// than [`Limits::max_line_bytes`] or the text has more than [`Limits::max_rows`] lines after
/// its first: no caller ever buffers more than one line of it.
#[derive(Debug)]
pub struct LineLimited<R> {
    inner: R,
    limits: Limits,
    /// The 1-based line the next byte belongs to.
    line: u64,
    /// Bytes of that line so far.
    in_line: usize,
}

impl<R: Read> LineLimited<R> {
    /// Wraps `inner`.
    pub fn new(inner: R, limits: Limits) -> Self {
        LineLimited {
            inner,
            limits,
            line: 1,
            in_line: 0,
        }
    }

    fn exceeded(&self, reason: String) -> io::Error {
        io::Error::new(
            io::ErrorKind::InvalidData,
            LimitExceeded {
                line: self.line,
                reason,
            },
        )
    }
}

impl<R: Read> Read for LineLimited<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        for &b in &buf[..n] {
            if b == b'\n' {
                self.line += 1;
                self.in_line = 0;
                continue;
            }
            if self.line > self.limits.max_rows.saturating_add(1) {
                return Err(self.exceeded(format!(
                    "more than {} rows, the limit for a samples file (--max-rows raises it)",
                    self.limits.max_rows
                )));
            }
            self.in_line += 1;
            if self.in_line > self.limits.max_line_bytes {
                return Err(self.exceeded(format!(
                    "longer than {} bytes, the limit for a samples line",
                    self.limits.max_line_bytes
                )));
            }
        }
        Ok(n)
    }
}

/// The [`LimitExceeded`] inside an I/O error, if that is what it is.
pub fn limit_exceeded(e: &io::Error) -> Option<&LimitExceeded> {
    e.get_ref()?.downcast_ref::<LimitExceeded>()
}

/// Which LED edge a sample measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Direction {
    /// LED switched on.
    On,
    /// LED switched off.
    Off,
}

/// The samples of one file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Samples {
    /// Latencies, ms.
    pub latency_ms: Vec<f64>,
    /// Their directions, when the file has the column.
    pub direction: Option<Vec<Direction>>,
    /// Rows marked missed (a `status` column other than `ok`).
    pub missed: usize,
    /// The mean of the `frame_period_ms` column over the rows that have a value, ms.
    pub frame_period_ms: Option<f64>,
}

/// Latencies above this are taken as a broken measurement, not a latency.
pub const ABSURD_MS: f64 = 60_000.0;

impl Samples {
    /// Reads a sample CSV within the default [`Limits`].
    pub fn load(path: &Path) -> Result<Self, SamplesError> {
        Self::load_with(path, Limits::default())
    }

    /// Reads a sample CSV within `limits`, streaming it (memory in proportion to the rows).
    pub fn load_with(path: &Path, limits: Limits) -> Result<Self, SamplesError> {
        let file = std::fs::File::open(path).map_err(|cause| SamplesError::Io {
            path: path.into(),
            cause,
        })?;
        Self::read(file, path, limits)
    }

    /// Parses sample CSV text within the default [`Limits`]; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, SamplesError> {
        Self::read(text.as_bytes(), path, Limits::default())
    }

    /// Parses sample CSV from `reader` within `limits`; `path` names it in errors.
    pub fn read(reader: impl Read, path: &Path, limits: Limits) -> Result<Self, SamplesError> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .comment(Some(b'#'))
            .trim(csv::Trim::All)
            .from_reader(LineLimited::new(reader, limits));
        let format = |reason: String| SamplesError::Format {
            path: path.into(),
            reason,
        };
        let csv_error = |e: csv::Error| -> SamplesError {
            let line = e.position().map_or(0, |p| p.line());
            if let csv::ErrorKind::Io(cause) = e.kind() {
                return match limit_exceeded(cause) {
                    Some(l) => SamplesError::BadRow {
                        path: path.into(),
                        line: l.line,
                        reason: l.reason.clone(),
                    },
                    None => SamplesError::Io {
                        path: path.into(),
                        cause: io::Error::new(cause.kind(), cause.to_string()),
                    },
                };
            }
            let reason = e.to_string();
            if line == 0 {
                SamplesError::Format {
                    path: path.into(),
                    reason,
                }
            } else {
                SamplesError::BadRow {
                    path: path.into(),
                    line,
                    reason,
                }
            }
        };
        let headers = rdr.headers().map_err(csv_error)?.clone();
        let col = |name: &str| headers.iter().position(|h| h == name);
        let lat = col("latency_ms").ok_or_else(|| {
            format(format!(
                "no latency_ms column (columns: {})",
                headers.iter().collect::<Vec<_>>().join(", ")
            ))
        })?;
        let dir = col("direction");
        let status = col("status");
        let period = col("frame_period_ms");
        let (mut period_sum, mut period_n) = (0.0, 0u64);
        let mut out = Samples {
            latency_ms: Vec::new(),
            direction: dir.map(|_| Vec::new()),
            missed: 0,
            frame_period_ms: None,
        };
        let mut rec = csv::StringRecord::new();
        while rdr.read_record(&mut rec).map_err(csv_error)? {
            let line = rec.position().map_or(0, |p| p.line());
            let bad = |reason: String| SamplesError::BadRow {
                path: path.into(),
                line,
                reason,
            };
            if let Some(c) = period
                && let Some(field) = rec.get(c).filter(|f| !f.is_empty())
            {
                match field.parse::<f64>() {
                    Ok(v) if v.is_finite() && (0.0..=10_000.0).contains(&v) => {
                        period_sum += v;
                        period_n += 1;
                    }
                    _ => {
                        return Err(bad(format!(
                            "frame_period_ms '{field}' is not a period of 0-10000 ms"
                        )));
                    }
                }
            }
            // Missed trials (status other than ok) carry no latency.
            if let Some(c) = status
                && rec.get(c).is_some_and(|s| s != "ok")
            {
                out.missed += 1;
                continue;
            }
            let field = rec.get(lat).unwrap_or("");
            let v: f64 = field
                .parse()
                .map_err(|_| bad(format!("latency_ms '{field}' is not a number")))?;
            if !v.is_finite() {
                return Err(bad(format!("latency_ms {v} is not finite")));
            }
            if v < 0.0 {
                return Err(bad(format!("latency_ms {v} is negative")));
            }
            if v > ABSURD_MS {
                return Err(bad(format!(
                    "latency_ms {v} is absurd (over {ABSURD_MS} ms)"
                )));
            }
            out.latency_ms.push(v);
            if let (Some(c), Some(dirs)) = (dir, out.direction.as_mut()) {
                let d = match rec.get(c).unwrap_or("").to_ascii_lowercase().as_str() {
                    "on" => Direction::On,
                    "off" => Direction::Off,
                    other => return Err(bad(format!("direction '{other}' is neither on nor off"))),
                };
                dirs.push(d);
            }
        }
        if out.latency_ms.is_empty() {
            return Err(format("no samples".into()));
        }
        out.frame_period_ms = (period_n > 0).then(|| period_sum / period_n as f64);
        Ok(out)
    }

    /// The latencies of one direction.
    pub fn of(&self, d: Direction) -> Vec<f64> {
        match &self.direction {
            Some(dirs) => self
                .latency_ms
                .iter()
                .zip(dirs)
                .filter(|(_, x)| **x == d)
                .map(|(v, _)| *v)
                .collect(),
            None => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_reports_bad_rows_by_line() {
        let p = Path::new("s.csv");
        let s =
            Samples::parse("trial,latency_ms,direction\n1,14.5,on\n2,18.0,OFF\n", p).expect("ok");
        assert_eq!(s.latency_ms, vec![14.5, 18.0]);
        assert_eq!(s.of(Direction::Off), vec![18.0]);
        let e = |t: &str| Samples::parse(t, p).expect_err("bad").to_string();
        assert!(e("latency_ms\n1\nNaN\n").contains("line 3"));
        assert!(e("latency_ms\n1\n-2\n").contains("negative"));
        assert!(e("latency_ms\n1\nx\n").contains("line 3"));
        assert!(e("latency_ms\n1e9\n").contains("absurd"));
        assert!(e("delay\n1\n").contains("no latency_ms column"));
        assert!(e("latency_ms,direction\n1,sideways\n").contains("neither on nor off"));
        assert!(e("latency_ms\n").contains("no samples"));
    }

    /// An endless reader repeating `pattern`, like /dev/zero or `yes`.
    struct Endless(&'static [u8], usize);

    impl Read for Endless {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            for b in buf.iter_mut() {
                *b = self.0[self.1 % self.0.len()];
                self.1 += 1;
            }
            Ok(buf.len())
        }
    }

    #[test]
    fn endless_line_fails_at_the_limit_naming_the_line() {
        let p = Path::new("zero.csv");
        let e = Samples::read(Endless(b"\0", 0), p, Limits::default()).expect_err("endless");
        let msg = e.to_string();
        assert!(
            msg.starts_with("zero.csv: line 1: longer than 65536 bytes"),
            "{msg}"
        );
        // A long line after good rows names its own line.
        let mut text = String::from("latency_ms\n1\n2\n");
        text.push_str(&"7".repeat(MAX_LINE_BYTES + 1));
        let msg = Samples::parse(&text, p).expect_err("long").to_string();
        assert!(msg.contains("line 4: longer than"), "{msg}");
        // A line of exactly the limit is fine.
        let mut text = String::from("latency_ms\n");
        text.push_str(&"0".repeat(MAX_LINE_BYTES - 3));
        text.push_str("1.5\n");
        assert_eq!(Samples::parse(&text, p).expect("ok").latency_ms, vec![1.5]);
    }

    #[test]
    fn rows_are_capped() {
        let p = Path::new("yes.csv");
        let limits = Limits {
            max_rows: 1000,
            ..Limits::default()
        };
        // `latency_ms` then endless rows of 1: fails on the first line past the limit.
        let header = Endless(b"latency_ms\n", 0).take(11);
        let rows = header.chain(Endless(b"1\n", 0));
        let msg = Samples::read(rows, p, limits)
            .expect_err("endless")
            .to_string();
        assert!(
            msg.starts_with("yes.csv: line 1002: more than 1000 rows"),
            "{msg}"
        );
        // Exactly at the limit, with or without a final line end.
        let text = format!("latency_ms\n{}", "1\n".repeat(1000));
        let s = Samples::read(text.as_bytes(), p, limits).expect("at the limit");
        assert_eq!(s.latency_ms.len(), 1000);
        let s = Samples::read(text.trim_end().as_bytes(), p, limits).expect("no line end");
        assert_eq!(s.latency_ms.len(), 1000);
    }

    #[test]
    fn frame_period_is_the_column_mean_and_checked() {
        let p = Path::new("s.csv");
        let s = Samples::parse(
            "latency_ms,status,frame_period_ms\n1,ok,20\n2,miss,\n3,miss,30\n",
            p,
        )
        .expect("ok");
        assert_eq!(s.frame_period_ms, Some(25.0));
        assert_eq!(s.missed, 2);
        let s = Samples::parse("latency_ms,frame_period_ms\n1,\n", p).expect("ok");
        assert_eq!(s.frame_period_ms, None);
        for v in ["NaN", "-1", "x", "1e9"] {
            let t = format!("latency_ms,frame_period_ms\n1,20\n2,{v}\n");
            let msg = Samples::parse(&t, p).expect_err(v).to_string();
            assert!(msg.contains("line 3: frame_period_ms"), "{msg}");
        }
    }
}
