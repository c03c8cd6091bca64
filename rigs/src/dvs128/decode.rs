//! The DVS128 event-word decoder: a pure state machine over the bytes of bulk transfers.
//!
//! Each 4-byte little-endian word is `addr16 | ts16 << 16`:
//! - `ts16` bit 15: timestamp wrap, add 0x4000 µs to the time base;
//! - `ts16` bit 14: timestamp reset, the time base restarts at 0 (emits
//!   [`SpecialKind::TimestampReset`]);
//! - otherwise an event at `base + ts16`: `addr16` bit 15 is a sync (IN pin) event, else a
//!   pixel with `x = 127 - bits 7..1`, `y = 127 - bits 14..8` (top-left origin) and ON when
//!   bit 0 is 0.
//!
//! The time base is a u64, so timestamps never overflow; words split across transfers are
//! carried in the state.

use crate::event::{Event, EventBatch, Polarity, SpecialEvent, SpecialKind};

/// Where a timestamp reset fell in a batch: the events and specials from these indices on
/// came after it (the reset's own special event is at index `specials`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ResetAt {
    /// Index into [`EventBatch::events`].
    pub events: usize,
    /// Index into [`EventBatch::specials`].
    pub specials: usize,
}

/// µs added by one wrap marker.
pub const WRAP_US: u64 = 0x4000;

/// Decoder state; `Copy`, so a stream can be checkpointed and resumed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Decoder {
    base_us: u64,
    pending: [u8; 4],
    pending_len: u8,
}

impl Decoder {
    /// A decoder at time base 0.
    pub fn new() -> Self {
        Self::default()
    }

    /// The current time base in µs (sum of wraps since the last reset).
    pub fn base_us(&self) -> u64 {
        self.base_us
    }

    /// Bytes of an incomplete word held over from the last call.
    pub fn pending(&self) -> usize {
        self.pending_len as usize
    }

    /// Decodes `bytes`, appending to `batch` (not cleared). A trailing partial word is kept
    /// for the next call. Returns where the last timestamp-reset marker in `bytes` fell, if
    /// there was one.
    pub fn decode(&mut self, mut bytes: &[u8], batch: &mut EventBatch) -> Option<ResetAt> {
        let mut reset = None;
        if self.pending_len > 0 {
            let need = 4 - self.pending_len as usize;
            let take = need.min(bytes.len());
            let at = self.pending_len as usize;
            self.pending[at..at + take].copy_from_slice(&bytes[..take]);
            self.pending_len += take as u8;
            bytes = &bytes[take..];
            if self.pending_len < 4 {
                return None;
            }
            let word = self.pending;
            self.pending_len = 0;
            self.word(word, batch, &mut reset);
        }
        let mut words = bytes.chunks_exact(4);
        batch.events.reserve(bytes.len() / 4);
        for w in &mut words {
            self.word([w[0], w[1], w[2], w[3]], batch, &mut reset);
        }
        let rest = words.remainder();
        self.pending[..rest.len()].copy_from_slice(rest);
        self.pending_len = rest.len() as u8;
        reset
    }

    #[inline(always)]
    fn word(&mut self, w: [u8; 4], batch: &mut EventBatch, reset: &mut Option<ResetAt>) {
        let addr = u16::from_le_bytes([w[0], w[1]]);
        let ts = u16::from_le_bytes([w[2], w[3]]);
        if ts & 0x8000 != 0 {
            self.base_us += WRAP_US;
        } else if ts & 0x4000 != 0 {
            self.base_us = 0;
            *reset = Some(ResetAt {
                events: batch.events.len(),
                specials: batch.specials.len(),
            });
            batch.specials.push(SpecialEvent {
                t_us: 0,
                kind: SpecialKind::TimestampReset,
            });
        } else {
            let t_us = (self.base_us + ts as u64) as i64;
            if addr & 0x8000 != 0 {
                batch.specials.push(SpecialEvent {
                    t_us,
                    kind: SpecialKind::ExternalInput,
                });
            } else {
                batch.events.push(Event::new(
                    t_us,
                    127 - ((addr >> 1) & 0x7F),
                    127 - ((addr >> 8) & 0x7F),
                    Polarity::from_on(addr & 1 == 0),
                ));
            }
        }
    }
}

/// Encodes one pixel event word as the camera sends it (for tests and the simulator):
/// `ts16` must be below 0x4000.
pub fn encode_event_word(x: u16, y: u16, polarity: Polarity, ts16: u16) -> [u8; 4] {
    debug_assert!(x < 128 && y < 128 && ts16 < 0x4000);
    let addr = ((127 - y) << 8) | ((127 - x) << 1) | u16::from(!polarity.is_on());
    let [a0, a1] = addr.to_le_bytes();
    let [t0, t1] = ts16.to_le_bytes();
    [a0, a1, t0, t1]
}

/// The wrap marker word.
pub const WRAP_WORD: [u8; 4] = [0, 0, 0, 0x80];
/// The timestamp-reset marker word.
pub const RESET_WORD: [u8; 4] = [0, 0, 0, 0x40];

#[cfg(test)]
mod tests {
    use super::*;

    fn decode_all(chunks: &[&[u8]]) -> EventBatch {
        let mut d = Decoder::new();
        let mut b = EventBatch::default();
        for c in chunks {
            d.decode(c, &mut b);
        }
        b
    }

    #[test]
    fn pixel_word_by_hand() {
        // addr = raw y 3 << 8 | raw x 2 << 1 | 1 (OFF) = 0x0305; ts = 100.
        let b = decode_all(&[&[0x05, 0x03, 100, 0]]);
        assert_eq!(b.events, vec![Event::new(100, 125, 124, Polarity::Off)]);
    }

    #[test]
    fn wraps_accumulate_without_overflow() {
        let mut bytes = Vec::new();
        for _ in 0..3 {
            bytes.extend_from_slice(&WRAP_WORD);
        }
        bytes.extend_from_slice(&encode_event_word(0, 0, Polarity::On, 7));
        let b = decode_all(&[&bytes]);
        assert_eq!(b.events[0].t_us, 3 * 0x4000 + 7);

        // Far past 2^31 µs: 200,000 wraps = 3.28e9 µs.
        let mut d = Decoder::new();
        let mut batch = EventBatch::default();
        for _ in 0..200_000 {
            d.decode(&WRAP_WORD, &mut batch);
        }
        d.decode(&encode_event_word(1, 1, Polarity::On, 1), &mut batch);
        assert_eq!(batch.events[0].t_us, 200_000 * 0x4000 + 1);
    }

    #[test]
    fn reset_restarts_time_and_is_reported() {
        let mut bytes = Vec::new();
        bytes.extend_from_slice(&WRAP_WORD);
        bytes.extend_from_slice(&encode_event_word(5, 6, Polarity::On, 10));
        bytes.extend_from_slice(&RESET_WORD);
        bytes.extend_from_slice(&encode_event_word(5, 6, Polarity::Off, 3));
        let mut d = Decoder::new();
        let mut b = EventBatch::default();
        let at = d.decode(&bytes, &mut b);
        assert_eq!(
            at,
            Some(ResetAt {
                events: 1,
                specials: 0
            })
        );
        assert_eq!(b.events[0].t_us, 0x4000 + 10);
        assert_eq!(b.events[1].t_us, 3);
        assert_eq!(b.specials[0].kind, SpecialKind::TimestampReset);
    }

    #[test]
    fn sync_event_is_special() {
        let b = decode_all(&[&[0x00, 0x80, 0x22, 0x00]]);
        assert!(b.events.is_empty());
        assert_eq!(
            b.specials,
            vec![SpecialEvent {
                t_us: 0x22,
                kind: SpecialKind::ExternalInput
            }]
        );
    }

    #[test]
    fn words_split_across_transfers() {
        let mut bytes = Vec::new();
        for i in 0..10u16 {
            bytes.extend_from_slice(&encode_event_word(i, 127 - i, Polarity::On, i * 3));
        }
        let whole = decode_all(&[&bytes]);
        for cut in 0..bytes.len() {
            for cut2 in cut..bytes.len() {
                let split = decode_all(&[&bytes[..cut], &bytes[cut..cut2], &bytes[cut2..]]);
                assert_eq!(split, whole, "cuts at {cut}, {cut2}");
            }
        }
        assert_eq!(whole.events[3], Event::new(9, 3, 124, Polarity::On));
    }

    #[test]
    fn encode_round_trips_all_pixels() {
        let mut d = Decoder::new();
        let mut b = EventBatch::default();
        for x in 0..128 {
            for y in 0..128 {
                d.decode(
                    &encode_event_word(x, y, Polarity::from_on(x % 2 == 0), 5),
                    &mut b,
                );
                let e = b.events.pop().expect("one event");
                assert_eq!((e.x, e.y, e.polarity.is_on()), (x, y, x % 2 == 0));
            }
        }
    }
}
