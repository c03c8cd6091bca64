//! The Event Camera Dataset's text format: one event per line, `t x y p`, with t in seconds
//! (`0.000123000`), x and y integers with the origin top left, and p `1` for ON, `0` (or `-1`)
//! for OFF. Blank lines and lines starting with `#` are skipped. A line is at most
//! [`MAX_LINE`] bytes.
//!
//! The parser is hand-written over bytes (no float parsing on the common path) because text is
//! the slowest format to decode; timestamps are rounded to the nearest microsecond.

use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use super::chunked::Chunked;
use super::{EventWriter, Format, Sink, StreamInfo};
use crate::error::{Error, Result};
use crate::event::{Event, EventBatch, Polarity};

const CHUNK: usize = 1 << 20;
/// The longest line accepted, in bytes, comments included (an event line is about 30); a
/// stream without line ends (`/dev/zero`) is rejected at this length instead of held whole.
pub const MAX_LINE: usize = 64 << 10;

/// Whether `head` looks like the start of a text recording: its first non-comment line holds
/// four numbers.
pub fn looks_like_text(head: &[u8]) -> bool {
    let text = match std::str::from_utf8(head) {
        Ok(t) => t,
        Err(e) => match std::str::from_utf8(&head[..e.valid_up_to()]) {
            Ok(t) => t,
            Err(_) => return false,
        },
    };
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        return parse_line(line.as_bytes()).is_ok();
    }
    false
}

/// Streaming text reader.
pub struct Reader<R> {
    src: Chunked<R>,
    path: PathBuf,
    info: StreamInfo,
    line: u64,
}

impl<R: Read + Send> Reader<R> {
    /// A reader over `inner`; `path` names the file in errors.
    pub fn new(inner: R, path: &Path) -> Result<Self> {
        Ok(Reader {
            src: Chunked::new(inner, CHUNK),
            path: path.to_path_buf(),
            info: StreamInfo {
                format: Format::Text,
                source: None,
                geometry: None,
            },
            line: 0,
        })
    }
}

filling_reader!(r => r.src.offset(); mapped: src);

impl<R: Read + Send> Reader<R> {
    /// Appends the events of the next lines to `batch` until it holds `max` events or the
    /// stream ends.
    fn fill(&mut self, batch: &mut EventBatch, max: usize) -> Result<()> {
        while batch.events.len() < max {
            let window = self.src.window();
            let mut pos = 0;
            let mut failed = None;
            while batch.events.len() < max {
                if let Some((e, len)) = parse_fast_terminated(&window[pos..]) {
                    batch.events.push(e);
                    self.line += 1;
                    pos += len;
                    continue;
                }
                let Some(nl) = memchr::memchr(b'\n', &window[pos..]) else {
                    break;
                };
                self.line += 1;
                if let Err(reason) = parse_into(&window[pos..pos + nl], batch) {
                    failed = Some((pos, reason));
                    break;
                }
                pos += nl + 1;
            }
            if let Some((at, reason)) = failed {
                return Err(Error::BadLine {
                    path: self.path.clone(),
                    line: self.line,
                    offset: self.src.offset() + at as u64,
                    reason,
                });
            }
            self.src.consume(pos);
            if pos > 0 {
                continue;
            }
            // No complete line in the window: read more, or take the unterminated last line.
            if self.src.window().len() > MAX_LINE {
                return Err(Error::BadLine {
                    path: self.path.clone(),
                    line: self.line + 1,
                    offset: self.src.offset(),
                    reason: format!("line longer than {MAX_LINE} bytes without a line end"),
                });
            }
            if self.src.fill().map_err(|e| Error::io(&self.path, e))? == 0 {
                let rest = self.src.window();
                if rest.is_empty() {
                    break;
                }
                self.line += 1;
                if let Err(reason) = parse_into(rest, batch) {
                    return Err(Error::BadLine {
                        path: self.path.clone(),
                        line: self.line,
                        offset: self.src.offset(),
                        reason,
                    });
                }
                let n = rest.len();
                self.src.consume(n);
            }
        }
        Ok(())
    }
}

/// Parses one line (without its `\n`) into `batch`; blank and `#` lines add nothing.
#[inline]
fn parse_into(line: &[u8], batch: &mut EventBatch) -> Result<(), String> {
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    if let Some(e) = parse_fast(line) {
        batch.events.push(e);
        return Ok(());
    }
    match line.iter().find(|b| !b.is_ascii_whitespace()) {
        None | Some(b'#') => Ok(()),
        Some(_) => {
            batch.events.push(parse_line(line)?);
            Ok(())
        }
    }
}

/// The common spelling, `S.FFFFFFFFF X Y P` with single spaces and P 0 or 1, in one pass;
/// `None` sends the line to the general parser.
#[inline]
fn parse_fast(b: &[u8]) -> Option<Event> {
    match parse_fast_prefix(b)? {
        (e, i) if i == b.len() => Some(e),
        _ => None,
    }
}

/// [`parse_fast`] on the line that starts `b` and ends with `\n` or `\r\n` inside `b`: the
/// event and the line's length with its end, found in the one pass that parses it (no search
/// for the line end first). `None` sends the line to the general path.
#[inline]
fn parse_fast_terminated(b: &[u8]) -> Option<(Event, usize)> {
    let (e, i) = parse_fast_prefix(b)?;
    match (b.get(i), b.get(i + 1)) {
        (Some(b'\n'), _) => Some((e, i + 1)),
        (Some(b'\r'), Some(b'\n')) => Some((e, i + 2)),
        _ => None,
    }
}

/// The common spelling at the start of `b`: the event and the index after its polarity.
#[inline(always)]
fn parse_fast_prefix(b: &[u8]) -> Option<(Event, usize)> {
    let mut i = 0;
    let mut secs: i64 = 0;
    // At most 13 digits are read (more is refused below), so `secs` cannot overflow.
    while i < b.len() && i <= 12 && b[i].is_ascii_digit() {
        secs = secs * 10 + (b[i] - b'0') as i64;
        i += 1;
    }
    if i == 0 || i > 12 || b.get(i) != Some(&b'.') {
        return None;
    }
    i += 1;
    let mut us: i64 = 0;
    let frac_start = i;
    while i < b.len() && b[i].is_ascii_digit() {
        let k = i - frac_start;
        if k < 6 {
            us = us * 10 + (b[i] - b'0') as i64;
        } else if k == 6 && b[i] >= b'5' {
            us += 1;
        }
        i += 1;
    }
    let frac_len = i - frac_start;
    if frac_len == 0 {
        return None;
    }
    for _ in frac_len..6 {
        us *= 10;
    }
    let field = |i: &mut usize| -> Option<u32> {
        if b.get(*i) != Some(&b' ') {
            return None;
        }
        *i += 1;
        let s = *i;
        let mut v: u32 = 0;
        while *i < b.len() && b[*i].is_ascii_digit() && *i - s < 5 {
            v = v * 10 + (b[*i] - b'0') as u32;
            *i += 1;
        }
        (*i > s).then_some(v)
    };
    let x = u16::try_from(field(&mut i)?).ok()?;
    let y = u16::try_from(field(&mut i)?).ok()?;
    let p = field(&mut i)?;
    if p > 1 {
        return None;
    }
    Some((
        Event::new(secs * 1_000_000 + us, x, y, Polarity::from_on(p == 1)),
        i,
    ))
}

/// Parses `t x y p`.
fn parse_line(line: &[u8]) -> Result<Event, String> {
    let mut fields = line
        .split(|b| *b == b' ' || *b == b'\t' || *b == b',')
        .filter(|f| !f.is_empty());
    let t = fields.next().ok_or("empty line")?;
    let x = fields.next().ok_or("missing x")?;
    let y = fields.next().ok_or("missing y")?;
    let p = fields.next().ok_or("missing polarity")?;
    if fields.next().is_some() {
        return Err("more than four fields".into());
    }
    let t_us = parse_seconds_to_us(t)?;
    let x = parse_coord(x).ok_or_else(|| format!("bad x '{}'", String::from_utf8_lossy(x)))?;
    let y = parse_coord(y).ok_or_else(|| format!("bad y '{}'", String::from_utf8_lossy(y)))?;
    let polarity = match p {
        b"1" | b"+1" => Polarity::On,
        b"0" | b"-1" => Polarity::Off,
        _ => {
            return Err(format!(
                "bad polarity '{}' (want 1, 0 or -1)",
                String::from_utf8_lossy(p)
            ));
        }
    };
    Ok(Event::new(t_us, x, y, polarity))
}

#[inline]
fn parse_coord(b: &[u8]) -> Option<u16> {
    if b.is_empty() || b.len() > 5 {
        return None;
    }
    let mut v: u32 = 0;
    for &c in b {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        v = v * 10 + d as u32;
    }
    u16::try_from(v).ok()
}

/// `[-]S[.F]` seconds to microseconds, rounded half away from zero; falls back to a float parse
/// for other spellings (exponents).
fn parse_seconds_to_us(b: &[u8]) -> Result<i64, String> {
    let bad = || format!("bad timestamp '{}'", String::from_utf8_lossy(b));
    let (neg, digits) = match b.first() {
        Some(b'-') => (true, &b[1..]),
        Some(b'+') => (false, &b[1..]),
        _ => (false, b),
    };
    let (int_part, frac_part) = match digits.iter().position(|&c| c == b'.') {
        Some(i) => (&digits[..i], &digits[i + 1..]),
        None => (digits, &digits[digits.len()..]),
    };
    let all_digits = |s: &[u8]| s.iter().all(u8::is_ascii_digit);
    if (int_part.is_empty() && frac_part.is_empty())
        || !all_digits(int_part)
        || !all_digits(frac_part)
        || int_part.len() > 12
    {
        let v: f64 = std::str::from_utf8(b)
            .ok()
            .and_then(|s| s.parse().ok())
            .ok_or_else(bad)?;
        if !v.is_finite() || v.abs() > 9.0e12 {
            return Err(bad());
        }
        return Ok((v * 1e6).round() as i64);
    }
    let mut secs: i64 = 0;
    for &c in int_part {
        secs = secs * 10 + (c - b'0') as i64;
    }
    let mut us: i64 = 0;
    for i in 0..6 {
        us = us * 10 + frac_part.get(i).map_or(0, |&c| (c - b'0') as i64);
    }
    if frac_part.get(6).is_some_and(|&c| c >= b'5') {
        us += 1;
    }
    let v = secs * 1_000_000 + us;
    Ok(if neg { -v } else { v })
}

/// Text writer: `t x y p` lines with t in seconds to nine decimals, as the Event Camera
/// Dataset writes them. Special events have no text form and are counted, not written.
pub struct Writer<W: Write> {
    out: BufWriter<W>,
    path: PathBuf,
    dropped: u64,
    line: Vec<u8>,
}

impl<W: Sink> Writer<W> {
    /// A writer into `out`; `path` names the file in errors.
    pub fn new(out: W, path: &Path) -> Self {
        Writer {
            out: BufWriter::with_capacity(1 << 16, out),
            path: path.to_path_buf(),
            dropped: 0,
            line: Vec::with_capacity(1 << 16),
        }
    }
}

fn push_uint(buf: &mut Vec<u8>, mut v: u64, min_digits: usize) {
    let mut tmp = [0u8; 20];
    let mut i = tmp.len();
    loop {
        i -= 1;
        tmp[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 && tmp.len() - i >= min_digits {
            break;
        }
    }
    buf.extend_from_slice(&tmp[i..]);
}

/// Appends `t_us` as seconds with nine decimals.
fn push_seconds(buf: &mut Vec<u8>, t_us: i64) {
    if t_us < 0 {
        buf.push(b'-');
    }
    let a = t_us.unsigned_abs();
    push_uint(buf, a / 1_000_000, 1);
    buf.push(b'.');
    push_uint(buf, a % 1_000_000, 6);
    buf.extend_from_slice(b"000");
}

impl<W: Sink> EventWriter for Writer<W> {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        self.line.clear();
        for e in &batch.events {
            push_seconds(&mut self.line, e.t_us);
            self.line.push(b' ');
            push_uint(&mut self.line, e.x as u64, 1);
            self.line.push(b' ');
            push_uint(&mut self.line, e.y as u64, 1);
            self.line.push(b' ');
            self.line.push(if e.polarity.is_on() { b'1' } else { b'0' });
            self.line.push(b'\n');
        }
        self.dropped += batch.specials.len() as u64;
        self.out
            .write_all(&self.line)
            .map_err(|e| Error::io(&self.path, e))
    }

    fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|e| Error::io(&self.path, e))
    }

    fn finish(self: Box<Self>) -> Result<()> {
        let path = self.path.clone();
        if self.dropped > 0 {
            tracing::warn!(
                "{}: {} special events have no text form and were left out",
                path.display(),
                self.dropped
            );
        }
        let inner = self
            .out
            .into_inner()
            .map_err(|e| Error::io(&path, e.into_error()))?;
        inner.commit().map_err(|e| Error::io(&path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::EventReader;

    #[test]
    fn seconds_parse_and_round() {
        assert_eq!(parse_seconds_to_us(b"0.000000000"), Ok(0));
        assert_eq!(parse_seconds_to_us(b"1.5"), Ok(1_500_000));
        assert_eq!(parse_seconds_to_us(b"12.000001499"), Ok(12_000_001));
        assert_eq!(parse_seconds_to_us(b"12.000001500"), Ok(12_000_002));
        assert_eq!(parse_seconds_to_us(b"-0.000002000"), Ok(-2));
        assert_eq!(parse_seconds_to_us(b"3"), Ok(3_000_000));
        assert_eq!(parse_seconds_to_us(b"1e-3"), Ok(1000));
        assert!(parse_seconds_to_us(b"abc").is_err());
        assert!(parse_seconds_to_us(b"nan").is_err());
        assert!(parse_seconds_to_us(b".").is_err());
    }

    #[test]
    fn seconds_format() {
        let mut v = Vec::new();
        push_seconds(&mut v, -1_000_002);
        assert_eq!(v, b"-1.000002000");
        v.clear();
        push_seconds(&mut v, 5);
        assert_eq!(v, b"0.000005000");
    }

    #[test]
    fn fast_path_agrees_with_general_parser() {
        for line in [
            &b"0.000100000 12 34 1"[..],
            b"12.000001500 0 0 0",
            b"3.5 7 8 1",
            b"999999.999999499 65535 65535 0",
        ] {
            assert_eq!(
                parse_fast(line),
                parse_line(line).ok(),
                "{:?}",
                String::from_utf8_lossy(line)
            );
        }
        for line in [
            &b"1 2 3 1"[..],
            b"1.0  2 3 1",
            b"-1.0 2 3 1",
            b"1.0 2 3 -1",
            b"1.0 70000 3 1",
            // More than 12 digits of seconds: refused, not overflowed (found by limits.rs).
            b"99999999999999999999.5 1 2 1",
        ] {
            assert_eq!(
                parse_fast(line),
                None,
                "{:?}",
                String::from_utf8_lossy(line)
            );
        }
    }

    proptest::proptest! {
        /// The reader (fast line path, general fallback, refills of a small window) gives the
        /// events the plain per-line parser gives, on texts that mix the common spelling with
        /// CRLF ends, comments, blank lines, tabs, signs and other spellings, with or without a
        /// last line end; and a bad line is reported by the same line number either way.
        #[test]
        fn reader_agrees_with_the_line_parser(
            lines in proptest::collection::vec(
                (0u64..2_000_000_000, 0u16..2000, 0u16..2000, 0u8..2, 0usize..12),
                0..300,
            ),
            last_end in proptest::bool::ANY,
        ) {
            let mut text = String::new();
            for (i, &(t, x, y, p, style)) in lines.iter().enumerate() {
                let (s, f) = (t / 1_000_000_000, t % 1_000_000_000);
                let line = match style {
                    0 => format!("{s}.{f:09} {x} {y} {p}\r"),
                    1 => format!("# comment {x}"),
                    2 => String::new(),
                    3 => format!("{s}.{f:06}\t{x}\t{y}\t{}", if p == 1 { "1" } else { "-1" }),
                    4 => format!("{s}.{:03} {x} {y} {p}", f / 1_000_000),
                    5 => format!("{s}.{f:09} {x} {y} {p} "),
                    6 => format!("{s}.{f:09} {x} {y} 2"),
                    _ => format!("{s}.{f:09} {x} {y} {p}"),
                };
                text.push_str(&line);
                if i + 1 < lines.len() || last_end {
                    text.push('\n');
                }
            }
            // The plain reading: split into lines, parse each with the general parser.
            let mut want = EventBatch::default();
            let mut want_err = None;
            for (i, line) in text.split_terminator('\n').enumerate() {
                if let Err(e) = parse_into(line.as_bytes(), &mut want) {
                    want_err = Some((i as u64 + 1, e));
                    break;
                }
            }
            let mut r = Reader::new(text.as_bytes(), Path::new("p.txt")).expect("reader");
            r.src = Chunked::new(text.as_bytes(), 64);
            let mut got = EventBatch::default();
            let got_err = r.read_all(&mut got).err().map(|e| match e {
                Error::BadLine { line, reason, .. } => (line, reason),
                e => (0, e.to_string()),
            });
            proptest::prop_assert_eq!(got_err, want_err);
            proptest::prop_assert_eq!(got.events, want.events);
        }
    }

    #[test]
    fn lines() {
        assert_eq!(
            parse_line(b"0.000100000 12 34 1"),
            Ok(Event::new(100, 12, 34, Polarity::On))
        );
        assert_eq!(
            parse_line(b"1\t2\t3\t-1"),
            Ok(Event::new(1_000_000, 2, 3, Polarity::Off))
        );
        assert!(parse_line(b"1 2 3").is_err());
        assert!(parse_line(b"1 2 3 2").is_err());
        assert!(parse_line(b"1 70000 3 1").is_err());
    }

    #[test]
    fn bad_line_reports_line_number() {
        let data = b"0.1 1 2 1\n# comment\n\n0.2 1 x 0\n";
        let mut r = Reader::new(&data[..], Path::new("e.txt")).expect("reader");
        let mut b = EventBatch::default();
        let msg = r.read_batch(&mut b).expect_err("bad y").to_string();
        assert!(msg.contains("line 4") && msg.contains("byte 21"), "{msg}");
    }

    #[test]
    fn detects_text() {
        assert!(looks_like_text(b"# hdr\n0.000000000 1 2 1\n"));
        assert!(!looks_like_text(b"\x00\x01\x02"));
        assert!(!looks_like_text(b"hello world\n"));
    }
}
