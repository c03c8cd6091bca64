//! Latency sample files: CSV with a header, a `latency_ms` column and an optional `direction`
//! column (`on`/`off`); other columns (the bench's host send time, detection time, board edge
//! time) are kept by the bench and ignored here.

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
}

/// Latencies above this are taken as a broken measurement, not a latency.
pub const ABSURD_MS: f64 = 60_000.0;

impl Samples {
    /// Reads a sample CSV.
    pub fn load(path: &Path) -> Result<Self, SamplesError> {
        let text = std::fs::read_to_string(path).map_err(|cause| SamplesError::Io {
            path: path.into(),
            cause,
        })?;
        Self::parse(&text, path)
    }

    /// Parses sample CSV text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, SamplesError> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .comment(Some(b'#'))
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let format = |reason: String| SamplesError::Format {
            path: path.into(),
            reason,
        };
        let headers = rdr.headers().map_err(|e| format(e.to_string()))?.clone();
        let col = |name: &str| headers.iter().position(|h| h == name);
        let lat = col("latency_ms").ok_or_else(|| {
            format(format!(
                "no latency_ms column (columns: {})",
                headers.iter().collect::<Vec<_>>().join(", ")
            ))
        })?;
        let dir = col("direction");
        let status = col("status");
        let mut out = Samples {
            latency_ms: Vec::new(),
            direction: dir.map(|_| Vec::new()),
            missed: 0,
        };
        for rec in rdr.records() {
            let rec = rec.map_err(|e| {
                let line = e.position().map_or(0, |p| p.line());
                SamplesError::BadRow {
                    path: path.into(),
                    line,
                    reason: e.to_string(),
                }
            })?;
            let line = rec.position().map_or(0, |p| p.line());
            let bad = |reason: String| SamplesError::BadRow {
                path: path.into(),
                line,
                reason,
            };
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
}
