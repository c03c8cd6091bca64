//! Prophesee EVT 2.0: 32-bit little-endian words, the type in bits 31..28.
//!
//! | type | word | meaning |
//! |---|---|---|
//! | `0000`, `0001` | CD_OFF, CD_ON | bits 27..22 = time bits 5..0, bits 21..11 = x, bits 10..0 = y |
//! | `1000` | EVT_TIME_HIGH | bits 27..0 = time bits 33..6 |
//! | `1010` | EXT_TRIGGER | bits 27..22 = time bits 5..0, bits 12..8 = id, bit 0 = edge (1 rising) |
//! | `1110`, `1111` | OTHERS, CONTINUED | skipped |
//!
//! The 34-bit time wraps every 4.8 h: a TIME_HIGH more than half its range below the previous
//! one starts the next epoch. Events before the first TIME_HIGH have no time and are skipped
//! (OpenEB's rule).

use super::Geometry;
use super::evt3::{RawEncoder, RawWriter};
use crate::error::Result;
use crate::event::{Event, EventBatch, Polarity, SpecialEvent, SpecialKind};

const HIGH_HALF_RANGE: u32 = 1 << 27;

/// The EVT 2.0 decoder's state, carried across buffers and packets.
#[derive(Clone, Debug, Default)]
pub struct Decoder {
    high: u32,
    epoch_us: i64,
    have_high: bool,
    limit: Option<Geometry>,
    dropped: u64,
}

impl Decoder {
    /// A decoder that drops events outside `geometry` (when given).
    pub fn new(geometry: Option<Geometry>) -> Self {
        Decoder {
            limit: geometry,
            ..Decoder::default()
        }
    }

    /// CD events dropped: before the first TIME_HIGH, or outside the geometry.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    #[inline(always)]
    fn t_us(&self, w: u32) -> i64 {
        self.epoch_us + (((self.high as i64) << 6) | ((w >> 22) & 0x3F) as i64)
    }

    /// Decodes the whole words of `bytes` into `batch`, stopping once it holds `max` pixel
    /// events. Returns the bytes consumed, or the byte index of a word of unknown type.
    ///
    /// The fast path: after a TIME_HIGH, a run of CD words inside the geometry (some 64 words
    /// between TIME_HIGHs on a busy sensor) is measured in one pass and written in a second
    /// without per-word branches or capacity checks; every other word takes
    /// [`Decoder::decode_plain`]'s path.
    pub fn decode(
        &mut self,
        bytes: &[u8],
        batch: &mut EventBatch,
        max: usize,
    ) -> Result<usize, (usize, String)> {
        let room = max.saturating_sub(batch.events.len()).max(1);
        let n = (bytes.len() / 4).min(room);
        let words = &bytes[..n * 4];
        batch.events.reserve(n);
        // x and y have 11 bits: without a geometry every CD word is inside.
        let (w, h) = self
            .limit
            .map_or((0x800, 0x800), |g| (g.width as u32, g.height as u32));
        let mut i = 0;
        while i < n {
            if self.have_high {
                let rest = &words[i * 4..];
                let run = rest
                    .chunks_exact(4)
                    .map(le32)
                    .take_while(|&w_| w_ >> 29 == 0 && (w_ >> 11) & 0x7FF < w && w_ & 0x7FF < h)
                    .count();
                if run > 0 {
                    let base = self.epoch_us + ((self.high as i64) << 6);
                    batch
                        .events
                        .extend(rest[..run * 4].chunks_exact(4).map(|c| {
                            let w_ = le32(c);
                            Event::new(
                                base + ((w_ >> 22) & 0x3F) as i64,
                                ((w_ >> 11) & 0x7FF) as u16,
                                (w_ & 0x7FF) as u16,
                                Polarity::from_on(w_ >> 28 != 0),
                            )
                        }));
                    i += run;
                    if i == n {
                        break;
                    }
                }
            }
            self.decode_plain(&words[i * 4..i * 4 + 4], batch)
                .map_err(|(at, r)| (i * 4 + at, r))?;
            i += 1;
        }
        Ok(n * 4)
    }

    /// The plain decoding, one word at a time with a `match` on its type: the reference the
    /// fast path of [`Decoder::decode`] is checked against. Decodes every whole word of `bytes`
    /// into `batch` (no limit); returns the byte index of a word of unknown type.
    pub fn decode_plain(
        &mut self,
        bytes: &[u8],
        batch: &mut EventBatch,
    ) -> Result<(), (usize, String)> {
        for (i, w) in bytes.chunks_exact(4).enumerate() {
            let w = le32(w);
            match w >> 28 {
                0x0 | 0x1 => {
                    let x = ((w >> 11) & 0x7FF) as u16;
                    let y = (w & 0x7FF) as u16;
                    let inside = self.limit.is_none_or(|g| x < g.width && y < g.height);
                    if self.have_high && inside {
                        batch.events.push(Event::new(
                            self.t_us(w),
                            x,
                            y,
                            Polarity::from_on(w >> 28 == 1),
                        ));
                    } else {
                        self.dropped += 1;
                    }
                }
                0x8 => {
                    let high = w & 0x0FFF_FFFF;
                    if self.have_high && high < self.high && self.high - high > HIGH_HALF_RANGE {
                        self.epoch_us += 1 << 34;
                    }
                    self.high = high;
                    self.have_high = true;
                }
                0xA => {
                    if self.have_high {
                        batch.specials.push(SpecialEvent {
                            t_us: self.t_us(w),
                            kind: SpecialKind::Trigger {
                                source: if w & 1 == 1 { 1 } else { 2 },
                            },
                        });
                    }
                }
                0xE | 0xF => {}
                t => {
                    return Err((
                        i * 4,
                        format!("EVT 2.0 word 0x{w:08x} has unknown type {t}"),
                    ));
                }
            }
        }
        Ok(())
    }
}

#[inline(always)]
fn le32(c: &[u8]) -> u32 {
    u32::from_le_bytes([c[0], c[1], c[2], c[3]])
}

/// Encodes events as EVT 2.0 words.
#[derive(Clone, Debug, Default)]
pub struct Encoder {
    high: Option<i64>,
}

impl Encoder {
    fn time(&mut self, t_us: i64, out: &mut Vec<u8>) -> Result<u32, String> {
        if t_us < 0 {
            return Err(format!(
                "timestamp {t_us} us is negative; EVT has no negative times (use --rebase)"
            ));
        }
        let h = t_us >> 6;
        match self.high {
            Some(prev) if prev == h => {}
            Some(prev) if h < prev && prev - h >= HIGH_HALF_RANGE as i64 => {
                return Err(format!(
                    "timestamp {t_us} us steps back more than EVT 2.0 can express"
                ));
            }
            prev => {
                if prev.is_none() && t_us >= 1 << 44 {
                    return Err(format!(
                        "the first timestamp, {t_us} us, is beyond what an EVT 2.0 stream \
                         starts at (use --rebase)"
                    ));
                }
                let mut cur = prev.unwrap_or(0);
                while h - cur > (HIGH_HALF_RANGE / 2) as i64 {
                    cur += (HIGH_HALF_RANGE / 2) as i64;
                    push32(out, 0x8000_0000 | (cur & 0x0FFF_FFFF) as u32);
                }
                push32(out, 0x8000_0000 | (h & 0x0FFF_FFFF) as u32);
                self.high = Some(h);
            }
        }
        Ok(((t_us & 0x3F) as u32) << 22)
    }

    /// Appends one CD event.
    pub fn event(&mut self, e: &Event, out: &mut Vec<u8>) -> Result<(), String> {
        if e.x > 0x7FF || e.y > 0x7FF {
            return Err(format!(
                "pixel ({}, {}) does not fit EVT's 11 bits",
                e.x, e.y
            ));
        }
        let lsb = self.time(e.t_us, out)?;
        let kind = if e.polarity.is_on() { 1u32 } else { 0 };
        push32(out, kind << 28 | lsb | (e.x as u32) << 11 | e.y as u32);
        Ok(())
    }

    /// Appends an external trigger edge.
    pub fn trigger(&mut self, t_us: i64, rising: bool, out: &mut Vec<u8>) -> Result<(), String> {
        let lsb = self.time(t_us, out)?;
        push32(out, 0xA000_0000 | lsb | rising as u32);
        Ok(())
    }
}

#[inline]
fn push32(out: &mut Vec<u8>, w: u32) {
    out.extend_from_slice(&w.to_le_bytes());
}

impl RawEncoder for Encoder {
    const VERSION: &'static str = "2.0";
    fn event(&mut self, e: &Event, out: &mut Vec<u8>) -> Result<(), String> {
        Encoder::event(self, e, out)
    }
    fn trigger(&mut self, t_us: i64, rising: bool, out: &mut Vec<u8>) -> Result<(), String> {
        Encoder::trigger(self, t_us, rising, out)
    }
}

/// EVT 2.0 `.raw` writer (same rules as the EVT 3.0 one).
pub type Writer<W> = RawWriter<W, Encoder>;

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn decodes_cd_time_and_triggers() {
        let ws: [u32; 4] = [
            0x8000_0002,                         // time high 2 -> 128 us
            0x1000_0000 | 5 << 22 | 7 << 11 | 9, // ON at 133 us, (7, 9)
            1 << 22 | 600 << 11 | 470,           // OFF at 129 us
            0xA000_0000 | 3 << 22 | 1,
        ];
        let b: Vec<u8> = ws.iter().flat_map(|w| w.to_le_bytes()).collect();
        let mut batch = EventBatch::default();
        Decoder::new(None)
            .decode(&b, &mut batch, 100)
            .expect("decodes");
        assert_eq!(
            batch.events,
            vec![
                Event::new(133, 7, 9, Polarity::On),
                Event::new(129, 600, 470, Polarity::Off)
            ]
        );
        assert_eq!(batch.specials[0].t_us, 131);
    }

    proptest! {
        /// The run-based fast path and the plain per-word decoder agree on random word streams:
        /// CD words in and out of the geometry, TIME_HIGHs stepping forward, back and wrapping
        /// around, triggers, skipped and unknown types, and small and split buffers.
        #[test]
        fn fast_decoder_agrees_with_the_plain_one(
            ws in proptest::collection::vec(
                prop_oneof![
                    30 => (0u32..2, 0u32..64, 0u32..700, 0u32..500)
                        .prop_map(|(k, t, x, y)| k << 28 | t << 22 | x << 11 | y),
                    3 => prop_oneof![0u32..1 << 28, (1u32 << 28) - 8..1 << 28, 0u32..16]
                        .prop_map(|h| 0x8000_0000 | h),
                    1 => any::<u32>().prop_map(|v| 0xA000_0000 | (v & 0x0FFF_FFFF)),
                    1 => any::<u32>(),
                ],
                0..600,
            ),
            geometry in proptest::option::of((1u16..700, 1u16..500)),
            max in 1usize..400,
            split in 0usize..600,
        ) {
            let b: Vec<u8> = ws.iter().flat_map(|w| w.to_le_bytes()).collect();
            let g = geometry.map(|(width, height)| Geometry { width, height });
            let mut plain = Decoder::new(g);
            let mut want = EventBatch::default();
            let want_err = plain.decode_plain(&b, &mut want).err();
            // The fast decoder, fed in pieces of at most `max` events and split at a word.
            let mut fast = Decoder::new(g);
            let mut got = EventBatch::default();
            let mut got_err = None;
            let mut pos = 0;
            let cut = (split.min(ws.len())) * 4;
            while pos < b.len() {
                let end = if pos < cut { cut } else { b.len() };
                let mut part = EventBatch::default();
                match fast.decode(&b[pos..end], &mut part, max) {
                    Ok(k) => pos += k,
                    Err((at, r)) => {
                        got_err = Some((pos + at, r));
                        got.events.extend_from_slice(&part.events);
                        got.specials.extend_from_slice(&part.specials);
                        break;
                    }
                }
                got.events.extend_from_slice(&part.events);
                got.specials.extend_from_slice(&part.specials);
            }
            prop_assert_eq!(got_err, want_err);
            prop_assert_eq!(got, want);
            prop_assert_eq!(fast.dropped(), plain.dropped());
        }

        #[test]
        fn encoder_round_trips(
            mut ts in proptest::collection::vec(0i64..20_000_000_000, 1..300),
            xs in proptest::collection::vec((0u16..640, 0u16..480, any::<bool>()), 300),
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
