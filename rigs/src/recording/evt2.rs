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
    pub fn decode(
        &mut self,
        bytes: &[u8],
        batch: &mut EventBatch,
        max: usize,
    ) -> Result<usize, (usize, String)> {
        let room = max.saturating_sub(batch.events.len()).max(1);
        let n = (bytes.len() / 4).min(room);
        batch.events.reserve(n);
        for (i, w) in bytes[..n * 4].chunks_exact(4).enumerate() {
            let w = u32::from_le_bytes([w[0], w[1], w[2], w[3]]);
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
        Ok(n * 4)
    }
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
