//! Prophesee EVT 3.0: 16-bit little-endian words, the type in bits 15..12.
//!
//! | type | word | meaning |
//! |---|---|---|
//! | `0000` | ADDR_Y | bits 10..0 = y (bit 11 = master/slave) |
//! | `0010` | ADDR_X | bit 11 = polarity, bits 10..0 = x: one CD event at the current y and time |
//! | `0011` | VECT_BASE_X | bit 11 = polarity, bits 10..0 = base x of the following vectors |
//! | `0100` | VECT_12 | each set bit i of bits 11..0 is an event at base x + i; base x += 12 |
//! | `0101` | VECT_8 | the same with bits 7..0; base x += 8 |
//! | `0110` | TIME_LOW | bits 11..0 = time bits 11..0 (µs) |
//! | `1000` | TIME_HIGH | bits 11..0 = time bits 23..12 |
//! | `1010` | EXT_TRIGGER | bit 0 = edge (1 rising), bits 11..8 = trigger id |
//! | `0111`, `1110`, `1111` | CONTINUED_4, OTHERS, CONTINUED_12 | skipped |
//!
//! The 24-bit time wraps every 16.8 s: a TIME_HIGH more than half the range below the previous
//! one starts the next epoch (a small step back, as real sensors sometimes emit, does not).
//! A stream's clock starts at 0 (the writer steps TIME_HIGH up to its first event's time).
//! Events before the first TIME_HIGH and TIME_LOW have no time and are skipped, as the ROS
//! event-camera codecs and OpenEB do. Time is `(high << 12) | low` as sent (OpenEB's rule; a
//! TIME_LOW smaller than the previous one under the same TIME_HIGH is kept as it is).

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::{EventWriter, Geometry, Sink, WriteOptions};
use crate::error::{Error, Result};
use crate::event::{Event, EventBatch, Polarity, SpecialEvent, SpecialKind};

/// Half the range of TIME_HIGH: a drop by more than this is a wrap-around.
const HIGH_HALF_RANGE: u32 = 1 << 11;

/// The latest first timestamp the writer reaches by stepping TIME_HIGH up from 0 (71 min).
const FIRST_TIME_LIMIT_US: i64 = 1 << 32;

/// The EVT 3.0 decoder's state, carried across buffers (and across the packets of a ROS
/// `event_camera_msgs/EventPacket` stream).
#[derive(Clone, Debug, Default)]
pub struct Decoder {
    y: u16,
    base_x: u16,
    on: bool,
    low: u32,
    high: u32,
    epoch_us: i64,
    have_high: bool,
    have_time: bool,
    limit: Option<Geometry>,
    /// Events are kept when `x < bound.0 && y < bound.1`.
    bound: (u16, u16),
    dropped: u64,
}

impl Decoder {
    /// A decoder that drops events outside `geometry` (when given), as the ROS codecs do.
    pub fn new(geometry: Option<Geometry>) -> Self {
        Decoder {
            limit: geometry,
            ..Decoder::default()
        }
    }

    /// CD events dropped: before the first full time, or outside the geometry.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    #[cfg(test)]
    #[inline(always)]
    fn t_us(&self) -> i64 {
        self.epoch_us + ((self.high << 12) | self.low) as i64
    }

    #[cfg(test)]
    #[inline(always)]
    fn push(&mut self, x: u16, batch: &mut EventBatch) {
        // One compare for both bounds and the time: `bound` is (0, 0) until the time is known.
        if x < self.bound.0 && self.y < self.bound.1 {
            batch.events.push(Event::new(
                self.t_us(),
                x,
                self.y,
                Polarity::from_on(self.on),
            ));
        } else {
            self.dropped += 1;
        }
    }

    #[cfg(test)]
    fn update_bound(&mut self) {
        self.bound = match (self.have_time, self.limit) {
            (false, _) => (0, 0),
            (true, Some(g)) => (g.width, g.height),
            (true, None) => (u16::MAX, u16::MAX),
        };
    }

    /// Decodes the whole words of `bytes` into `batch`, stopping once the batch holds `max`
    /// pixel events (or up to 11 more: a vector word is decoded whole). Returns the bytes
    /// consumed, or the byte index of a word of unknown type.
    pub fn decode(
        &mut self,
        bytes: &[u8],
        batch: &mut EventBatch,
        max: usize,
    ) -> Result<usize, (usize, String)> {
        let words = bytes.len() / 2;
        let mut done = 0;
        while done < words && batch.events.len() < max {
            // A word adds at most 12 events: this many words cannot overshoot `max` by more
            // than one word's worth, so the loop below needs no per-word check.
            let n = ((max - batch.events.len()) / 12).clamp(1, words - done);
            super::bulk::reserve(&mut batch.events, n.min(1 << 16));
            self.decode_words_fast(&bytes[done * 2..(done + n) * 2], batch)
                .map_err(|(i, r)| ((done + i) * 2, r))?;
            done += n;
        }
        Ok(done * 2)
    }

    /// [`Decoder::decode_words`] with the state in locals (registers) for the whole slice and a
    /// fast path for the words of one event in a stream without vectors, `[TIME_LOW] ADDR_Y
    /// ADDR_X`: they are recognised together and decoded in one step, a TIME_LOW taken or not
    /// by a flag, so the type of each word needs no jump of its own. Every other word takes the
    /// `match` of the plain version.
    fn decode_words_fast(
        &mut self,
        bytes: &[u8],
        batch: &mut EventBatch,
    ) -> Result<(), (usize, String)> {
        let (mut y, mut base_x, mut on) = (self.y, self.base_x, self.on);
        let (mut low, mut high, mut epoch) = (self.low, self.high, self.epoch_us);
        let (mut have_high, mut have_time) = (self.have_high, self.have_time);
        let (mut bx, mut by) = self.bound;
        let mut dropped = 0u64;
        // epoch + TIME_HIGH's part of the time, updated by TIME_HIGH words only.
        let mut t_high = epoch + ((high as i64) << 12);
        let events = &mut batch.events;
        let n = bytes.len() / 2;
        let mut result = Ok(());
        let mut i = 0;
        while i < n {
            if have_time && let Some(c) = bytes.get(i * 2..i * 2 + 6) {
                let w0 = u16::from_le_bytes([c[0], c[1]]);
                let is_low = w0 >> 12 == 0x6;
                let j = is_low as usize * 2;
                let wy = u16::from_le_bytes([c[j], c[j + 1]]);
                let wx = u16::from_le_bytes([c[j + 2], c[j + 3]]);
                if wy >> 12 == 0x0 && wx >> 12 == 0x2 {
                    low = if is_low { (w0 & 0xFFF) as u32 } else { low };
                    y = wy & 0x7FF;
                    on = wx & 0x800 != 0;
                    let x = wx & 0x7FF;
                    if x < bx && y < by {
                        events.push(Event::new(t_high + low as i64, x, y, Polarity::from_on(on)));
                    } else {
                        dropped += 1;
                    }
                    i += 2 + is_low as usize;
                    continue;
                }
            }
            let w = u16::from_le_bytes([bytes[i * 2], bytes[i * 2 + 1]]);
            let t = t_high + low as i64;
            match w >> 12 {
                0x0 => y = w & 0x7FF,
                0x2 => {
                    on = w & 0x800 != 0;
                    let x = w & 0x7FF;
                    if x < bx && y < by {
                        events.push(Event::new(t, x, y, Polarity::from_on(on)));
                    } else {
                        dropped += 1;
                    }
                }
                0x3 => {
                    on = w & 0x800 != 0;
                    base_x = w & 0x7FF;
                }
                ty @ (0x4 | 0x5) => {
                    let (mut bits, n) = if ty == 0x4 {
                        (w & 0xFFF, 12)
                    } else {
                        (w & 0xFF, 8)
                    };
                    let pol = Polarity::from_on(on);
                    while bits != 0 {
                        let x = base_x.wrapping_add(bits.trailing_zeros() as u16);
                        if x < bx && y < by {
                            events.push(Event::new(t, x, y, pol));
                        } else {
                            dropped += 1;
                        }
                        bits &= bits - 1;
                    }
                    base_x = base_x.wrapping_add(n);
                }
                0x6 => {
                    low = (w & 0xFFF) as u32;
                    if !have_time && have_high {
                        have_time = true;
                        (bx, by) = match self.limit {
                            Some(g) => (g.width, g.height),
                            None => (u16::MAX, u16::MAX),
                        };
                    }
                }
                0x8 => {
                    let h = (w & 0xFFF) as u32;
                    if have_high && h < high && high - h > HIGH_HALF_RANGE {
                        epoch += 1 << 24;
                    }
                    high = h;
                    have_high = true;
                    t_high = epoch + ((high as i64) << 12);
                }
                0xA => {
                    if have_time {
                        batch.specials.push(SpecialEvent {
                            t_us: t,
                            kind: SpecialKind::Trigger {
                                source: if w & 1 == 1 { 1 } else { 2 },
                            },
                        });
                    }
                }
                0x7 | 0xE | 0xF => {}
                ty => {
                    result = Err((i, format!("EVT 3.0 word 0x{w:04x} has unknown type {ty}")));
                    break;
                }
            }
            i += 1;
        }
        (self.y, self.base_x, self.on) = (y, base_x, on);
        (self.low, self.high, self.epoch_us) = (low, high, epoch);
        (self.have_high, self.have_time) = (have_high, have_time);
        self.bound = (bx, by);
        self.dropped += dropped;
        result
    }

    /// The plain per-word decoding, the state kept in `self`: the reference
    /// [`Decoder::decode_words_fast`] is checked against (triggers, drops and errors included).
    #[cfg(test)]
    fn decode_words(
        &mut self,
        bytes: &[u8],
        batch: &mut EventBatch,
    ) -> Result<(), (usize, String)> {
        for (i, w) in bytes.chunks_exact(2).enumerate() {
            let w = u16::from_le_bytes([w[0], w[1]]);
            match w >> 12 {
                0x0 => self.y = w & 0x7FF,
                0x2 => {
                    self.on = w & 0x800 != 0;
                    self.push(w & 0x7FF, batch);
                }
                0x3 => {
                    self.on = w & 0x800 != 0;
                    self.base_x = w & 0x7FF;
                }
                0x4 | 0x5 => {
                    let (mut bits, n) = if w >> 12 == 0x4 {
                        (w & 0xFFF, 12)
                    } else {
                        (w & 0xFF, 8)
                    };
                    while bits != 0 {
                        let k = bits.trailing_zeros() as u16;
                        self.push(self.base_x.wrapping_add(k), batch);
                        bits &= bits - 1;
                    }
                    self.base_x = self.base_x.wrapping_add(n);
                }
                0x6 => {
                    self.low = (w & 0xFFF) as u32;
                    if !self.have_time && self.have_high {
                        self.have_time = true;
                        self.update_bound();
                    }
                }
                0x8 => {
                    let high = (w & 0xFFF) as u32;
                    if self.have_high && high < self.high && self.high - high > HIGH_HALF_RANGE {
                        self.epoch_us += 1 << 24;
                    }
                    self.high = high;
                    self.have_high = true;
                }
                0xA => {
                    if self.have_time {
                        let rising = w & 1 == 1;
                        batch.specials.push(SpecialEvent {
                            t_us: self.t_us(),
                            kind: SpecialKind::Trigger {
                                source: if rising { 1 } else { 2 },
                            },
                        });
                    }
                }
                0x7 | 0xE | 0xF => {}
                t => return Err((i, format!("EVT 3.0 word 0x{w:04x} has unknown type {t}"))),
            }
        }
        Ok(())
    }
}

/// The paper-literal decoding of one word stream into `(t, x, y, on)` tuples, written for
/// clarity (no state struct, no batching): the reference the property tests compare
/// [`Decoder`] with.
pub fn decode_reference(bytes: &[u8]) -> Vec<(i64, u16, u16, bool)> {
    let mut out = Vec::new();
    let (mut y, mut base_x, mut on) = (0u16, 0u16, false);
    let (mut low, mut high, mut epoch) = (0i64, None::<i64>, 0i64);
    let mut timed = false;
    for w in bytes
        .chunks_exact(2)
        .map(|b| u16::from_le_bytes([b[0], b[1]]))
    {
        let kind = w >> 12;
        if kind == 0x8 {
            let h = (w & 0xFFF) as i64;
            if let Some(prev) = high
                && prev - h > HIGH_HALF_RANGE as i64
            {
                epoch += 1 << 24;
            }
            high = Some(h);
        } else if kind == 0x6 {
            low = (w & 0xFFF) as i64;
            timed = high.is_some();
        } else if kind == 0x0 {
            y = w & 0x7FF;
        } else if kind == 0x3 {
            on = w & 0x800 != 0;
            base_x = w & 0x7FF;
        } else if kind == 0x2 || kind == 0x4 || kind == 0x5 {
            let t = epoch + (high.unwrap_or(0) << 12) + low;
            if kind == 0x2 {
                on = w & 0x800 != 0;
                if timed {
                    out.push((t, w & 0x7FF, y, on));
                }
            } else {
                let n = if kind == 0x4 { 12 } else { 8 };
                for k in 0..n {
                    if w & (1 << k) != 0 && timed {
                        out.push((t, base_x.wrapping_add(k), y, on));
                    }
                }
                base_x = base_x.wrapping_add(n);
            }
        }
    }
    out
}

/// Encodes events as EVT 3.0 words, appending to `out`.
#[derive(Clone, Debug, Default)]
pub struct Encoder {
    high: Option<i64>,
    low: i64,
    y: Option<u16>,
}

impl Encoder {
    fn time(&mut self, t_us: i64, out: &mut Vec<u8>) -> Result<(), String> {
        if t_us < 0 {
            return Err(format!(
                "timestamp {t_us} us is negative; EVT has no negative times (use --rebase)"
            ));
        }
        let h = t_us >> 12;
        match self.high {
            Some(prev) if prev == h => {}
            Some(prev) if h < prev && prev - h >= HIGH_HALF_RANGE as i64 => {
                return Err(format!(
                    "timestamp {t_us} us is {} s before the previous event; EVT 3.0 can step \
                     back at most 8 s",
                    (prev - h) * 4096 / 1_000_000
                ));
            }
            prev => {
                // A decoder's clock starts at 0: the first time is reached from there, and
                // steps of a quarter of the range keep a long gap from looking like a wrap.
                if prev.is_none() && t_us >= FIRST_TIME_LIMIT_US {
                    return Err(format!(
                        "the first timestamp, {t_us} us, is beyond the {} s an EVT 3.0 \
                         stream can start at (use --rebase)",
                        FIRST_TIME_LIMIT_US / 1_000_000
                    ));
                }
                let mut cur = prev.unwrap_or(0);
                while h - cur > (HIGH_HALF_RANGE / 2) as i64 {
                    cur += (HIGH_HALF_RANGE / 2) as i64;
                    push16(out, 0x8000 | (cur & 0xFFF) as u16);
                }
                push16(out, 0x8000 | (h & 0xFFF) as u16);
                self.high = Some(h);
                self.low = -1;
            }
        }
        let l = t_us & 0xFFF;
        if l != self.low {
            push16(out, 0x6000 | l as u16);
            self.low = l;
        }
        Ok(())
    }

    /// Appends one CD event.
    pub fn event(&mut self, e: &Event, out: &mut Vec<u8>) -> Result<(), String> {
        if e.x > 0x7FF || e.y > 0x7FF {
            return Err(format!(
                "pixel ({}, {}) does not fit EVT's 11 bits",
                e.x, e.y
            ));
        }
        self.time(e.t_us, out)?;
        if self.y != Some(e.y) {
            push16(out, e.y);
            self.y = Some(e.y);
        }
        push16(out, 0x2000 | (e.polarity as u16) << 11 | e.x);
        Ok(())
    }

    /// Appends an external trigger edge.
    pub fn trigger(&mut self, t_us: i64, rising: bool, out: &mut Vec<u8>) -> Result<(), String> {
        self.time(t_us, out)?;
        push16(out, 0xA000 | rising as u16);
        Ok(())
    }
}

#[inline]
fn push16(out: &mut Vec<u8>, w: u16) {
    out.extend_from_slice(&w.to_le_bytes());
}

/// Whether a special event is an external-trigger edge and which (`Some(true)` rising).
pub(crate) fn trigger_edge(s: &SpecialEvent) -> Option<bool> {
    match s.kind {
        SpecialKind::Trigger { source: 1 } => Some(true),
        SpecialKind::Trigger { source: 2 } => Some(false),
        SpecialKind::ExternalInput => Some(true),
        _ => None,
    }
}

/// The `.raw` header a writer puts first.
pub(crate) fn raw_header(evt: &str, options: &WriteOptions) -> String {
    let mut h = format!("% evt {evt}\n");
    if let Some(g) = options.geometry {
        let name = if evt == "3.0" { "EVT3" } else { "EVT2" };
        h.push_str(&format!(
            "% format {name};height={};width={}\n% geometry {}x{}\n",
            g.height, g.width, g.width, g.height
        ));
    }
    if let Some(s) = &options.source {
        h.push_str(&format!("% source {}\n", s.replace('\n', " ")));
    }
    h.push_str("% integrator_name evade\n% end\n");
    h
}

/// A Prophesee word encoder: EVT 2.0's or EVT 3.0's, behind one [`RawWriter`].
pub(crate) trait RawEncoder: Default {
    /// The `% evt` version written into the header.
    const VERSION: &'static str;
    /// Appends one CD event's words.
    fn event(&mut self, e: &Event, out: &mut Vec<u8>) -> Result<(), String>;
    /// Appends one external-trigger edge's words.
    fn trigger(&mut self, t_us: i64, rising: bool, out: &mut Vec<u8>) -> Result<(), String>;
}

impl RawEncoder for Encoder {
    const VERSION: &'static str = "3.0";
    fn event(&mut self, e: &Event, out: &mut Vec<u8>) -> Result<(), String> {
        Encoder::event(self, e, out)
    }
    fn trigger(&mut self, t_us: i64, rising: bool, out: &mut Vec<u8>) -> Result<(), String> {
        Encoder::trigger(self, t_us, rising, out)
    }
}

/// EVT 3.0 `.raw` writer. Events must not step back in time by 8 s or more; special events
/// other than external-trigger edges have no EVT form and are counted, not written.
pub type Writer<W> = RawWriter<W, Encoder>;

/// A `.raw` writer over the encoder `E` (see [`Writer`] and `evt2::Writer`).
pub struct RawWriter<W: Write, E> {
    out: BufWriter<W>,
    path: PathBuf,
    enc: E,
    scratch: Vec<u8>,
    written: u64,
    dropped: u64,
}

#[allow(private_bounds)]
impl<W: Sink, E: RawEncoder> RawWriter<W, E> {
    /// A writer into `out`; `path` names the file in errors.
    pub fn new(out: W, path: &Path, options: &WriteOptions) -> Result<Self> {
        let mut out = BufWriter::with_capacity(1 << 16, out);
        out.write_all(raw_header(E::VERSION, options).as_bytes())
            .map_err(|e| Error::io(path, e))?;
        Ok(RawWriter {
            out,
            path: path.into(),
            enc: E::default(),
            scratch: Vec::new(),
            written: 0,
            dropped: 0,
        })
    }
}

#[allow(private_bounds)]
impl<W: Sink, E: RawEncoder> EventWriter for RawWriter<W, E> {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        let mut s = std::mem::take(&mut self.scratch);
        s.clear();
        let r = merge(batch, &mut self.dropped, |item| match item {
            Item::Event(e) => self.enc.event(e, &mut s),
            Item::Trigger(t, rising) => self.enc.trigger(t, rising, &mut s),
        })
        .map_err(|(i, reason)| Error::Unwritable {
            path: self.path.clone(),
            index: self.written + i,
            reason,
        });
        self.written += batch.events.len() as u64;
        let w = self.out.write_all(&s).map_err(|e| Error::io(&self.path, e));
        self.scratch = s;
        r.and(w)
    }

    fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|e| Error::io(&self.path, e))
    }

    fn finish(self: Box<Self>) -> Result<()> {
        finish_writer(self.out, &self.path, self.dropped, "EVT")
    }
}

/// One item of a batch in time order.
pub(crate) enum Item<'a> {
    Event(&'a Event),
    Trigger(i64, bool),
}

/// Calls `f` on the batch's events and trigger edges merged by timestamp; counts the other
/// special events in `dropped`. An error carries the index of the pixel event it came at.
pub(crate) fn merge(
    batch: &EventBatch,
    dropped: &mut u64,
    mut f: impl FnMut(Item<'_>) -> Result<(), String>,
) -> Result<(), (u64, String)> {
    let mut specials = batch.specials.iter().peekable();
    let mut special =
        |s: &SpecialEvent, i: u64, f: &mut dyn FnMut(Item<'_>) -> Result<(), String>| {
            match trigger_edge(s) {
                Some(rising) => f(Item::Trigger(s.t_us, rising)).map_err(|r| (i, r)),
                None => {
                    *dropped += 1;
                    Ok(())
                }
            }
        };
    for (i, e) in batch.events.iter().enumerate() {
        while let Some(s) = specials.next_if(|s| s.t_us <= e.t_us) {
            special(s, i as u64, &mut f)?;
        }
        f(Item::Event(e)).map_err(|r| (i as u64, r))?;
    }
    for s in specials {
        special(s, batch.events.len() as u64, &mut f)?;
    }
    Ok(())
}

/// Flushes, warns about dropped special events and commits.
pub(crate) fn finish_writer<W: Sink>(
    out: BufWriter<W>,
    path: &Path,
    dropped: u64,
    what: &str,
) -> Result<()> {
    if dropped > 0 {
        tracing::warn!(
            "{}: {dropped} special events have no {what} form and were left out",
            path.display()
        );
    }
    let inner = out
        .into_inner()
        .map_err(|e| Error::io(path, e.into_error()))?;
    inner.commit().map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn words(ws: &[u16]) -> Vec<u8> {
        ws.iter().flat_map(|w| w.to_le_bytes()).collect()
    }

    #[test]
    fn decodes_addresses_vectors_and_time() {
        // TIME_HIGH 1, TIME_LOW 5, y 7, ON event at x 3, VECT_BASE_X OFF 10, VECT_12 bits 0
        // and 11, VECT_8 bit 1, trigger rising.
        let b = words(&[
            0x8001, 0x6005, 0x0007, 0x2803, 0x300A, 0x4801, 0x5002, 0xA001,
        ]);
        let mut d = Decoder::new(None);
        let mut batch = EventBatch::default();
        assert_eq!(d.decode(&b, &mut batch, 1000), Ok(b.len()));
        let t = 4096 + 5;
        assert_eq!(
            batch.events,
            vec![
                Event::new(t, 3, 7, Polarity::On),
                Event::new(t, 10, 7, Polarity::Off),
                Event::new(t, 21, 7, Polarity::Off),
                Event::new(t, 23, 7, Polarity::Off),
            ]
        );
        assert_eq!(
            batch.specials,
            vec![SpecialEvent {
                t_us: t,
                kind: SpecialKind::Trigger { source: 1 }
            }]
        );
    }

    #[test]
    fn time_high_wraps_but_small_steps_back_do_not() {
        let b = words(&[
            0x8FFF, 0x6000, 0x2001, 0x8FFE, 0x2001, 0x8000, 0x6001, 0x2001,
        ]);
        let mut d = Decoder::new(None);
        let mut batch = EventBatch::default();
        d.decode(&b, &mut batch, 100).expect("decodes");
        let ts: Vec<i64> = batch.events.iter().map(|e| e.t_us).collect();
        assert_eq!(ts, vec![0xFFF000, 0xFFE000, (1 << 24) + 1]);
    }

    #[test]
    fn events_before_the_first_time_are_dropped() {
        let b = words(&[0x2001, 0x8001, 0x2002, 0x6000, 0x2003]);
        let mut d = Decoder::new(None);
        let mut batch = EventBatch::default();
        d.decode(&b, &mut batch, 100).expect("decodes");
        assert_eq!(batch.events.len(), 1);
        assert_eq!(d.dropped(), 2);
    }

    #[test]
    fn unknown_type_names_its_byte() {
        let b = words(&[0x8001, 0x9000]);
        let mut batch = EventBatch::default();
        let e = Decoder::new(None)
            .decode(&b, &mut batch, 100)
            .expect_err("type 9");
        assert_eq!(e.0, 2);
    }

    proptest! {
        #[test]
        fn decoder_agrees_with_the_reference(
            ws in proptest::collection::vec(
                prop_oneof![
                    (0u16..0x800).prop_map(|v| v),
                    (0u16..0x1000).prop_map(|v| 0x2000 | v),
                    (0u16..0x1000).prop_map(|v| 0x3000 | v),
                    (0u16..0x1000).prop_map(|v| 0x4000 | v),
                    (0u16..0x100).prop_map(|v| 0x5000 | v),
                    (0u16..0x1000).prop_map(|v| 0x6000 | v),
                    (0u16..0x1000).prop_map(|v| 0x8000 | v),
                ],
                0..400,
            ),
            max in 1usize..50,
        ) {
            let b = words(&ws);
            let mut d = Decoder::new(None);
            let mut all = Vec::new();
            let mut batch = EventBatch::default();
            let mut at = 0;
            while at < b.len() {
                batch.clear();
                at += d.decode(&b[at..], &mut batch, max).expect("known types");
                all.extend(batch.events.iter().map(|e| (e.t_us, e.x, e.y, e.polarity.is_on())));
            }
            prop_assert_eq!(all, decode_reference(&b));
        }

        /// The fast decoder and the plain per-word one agree on everything they report:
        /// events, triggers, drops, the state carried to the next buffer and the index of an
        /// unknown word. The streams mix `[TIME_LOW] ADDR_Y ADDR_X` runs (the fast path) with
        /// vector groups, TIME_HIGH steps back and wrap-arounds, triggers, skipped and unknown
        /// types, with and without a geometry.
        #[test]
        fn fast_decoder_agrees_with_the_plain_one(
            ws in proptest::collection::vec(
                prop_oneof![
                    8 => (0u16..0x1000).prop_map(|v| v),
                    12 => (0u16..0x1000).prop_map(|v| 0x2000 | v),
                    3 => (0u16..0x1000).prop_map(|v| 0x3000 | v),
                    3 => (0u16..0x1000).prop_map(|v| 0x4000 | v),
                    2 => (0u16..0x100).prop_map(|v| 0x5000 | v),
                    6 => (0u16..0x1000).prop_map(|v| 0x6000 | v),
                    2 => prop_oneof![0u16..0x1000, 0xFF0u16..0x1000, 0u16..8]
                        .prop_map(|v| 0x8000 | v),
                    1 => (0u16..0x1000).prop_map(|v| 0xA000 | v),
                    1 => prop_oneof![Just(0x7000u16), Just(0xE000), Just(0xF123)],
                    1 => any::<u16>(),
                ],
                0..1500,
            ),
            geometry in proptest::option::of((1u16..1400, 1u16..800)),
        ) {
            let b = words(&ws);
            let g = geometry.map(|(width, height)| Geometry { width, height });
            let (mut fast, mut plain) = (Decoder::new(g), Decoder::new(g));
            let (mut got, mut want) = (EventBatch::default(), EventBatch::default());
            let r1 = fast.decode_words_fast(&b, &mut got);
            let r2 = plain.decode_words(&b, &mut want);
            prop_assert_eq!(r1, r2);
            prop_assert_eq!(got, want);
            prop_assert_eq!(fast.dropped(), plain.dropped());
            prop_assert_eq!(
                (fast.y, fast.base_x, fast.on, fast.low, fast.high, fast.epoch_us),
                (plain.y, plain.base_x, plain.on, plain.low, plain.high, plain.epoch_us)
            );
            prop_assert_eq!(
                (fast.have_high, fast.have_time, fast.bound),
                (plain.have_high, plain.have_time, plain.bound)
            );
        }

        #[test]
        fn encoder_round_trips(
            mut ts in proptest::collection::vec(0i64..40_000_000, 1..300),
            xs in proptest::collection::vec((0u16..1280, 0u16..720, any::<bool>()), 300),
        ) {
            ts.sort_unstable();
            let events: Vec<Event> = ts.iter().zip(&xs)
                .map(|(&t, &(x, y, on))| Event::new(t, x, y, Polarity::from_on(on)))
                .collect();
            let mut enc = Encoder::default();
            let mut b = Vec::new();
            for e in &events {
                enc.event(e, &mut b).expect("fits");
            }
            let mut batch = EventBatch::default();
            Decoder::new(None).decode(&b, &mut batch, usize::MAX).expect("decodes");
            prop_assert_eq!(batch.events, events);
        }
    }
}
