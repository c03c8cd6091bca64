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
        self.time_base() + ((w >> 22) & 0x3F) as i64
    }

    /// The time of the current TIME_HIGH word, µs: a CD word's 6 low bits are added to it.
    #[inline(always)]
    fn time_base(&self) -> i64 {
        self.epoch_us + ((self.high as i64) << 6)
    }

    /// Decodes the whole words of `bytes` into `batch`, stopping once it holds `max` pixel
    /// events. Returns the bytes consumed, or the byte index of a word of unknown type.
    ///
    /// Runs of CD words go through [`simd`]'s AVX2 kernel where the CPU has AVX2 (checked at
    /// run time), every other word through [`Decoder::decode_plain`], the reference the kernel
    /// is tested against; without AVX2 everything is plain.
    pub fn decode(
        &mut self,
        bytes: &[u8],
        batch: &mut EventBatch,
        max: usize,
    ) -> Result<usize, (usize, String)> {
        let n = words_to_decode(bytes, batch, max);
        // One slot a word: the kernel writes whole groups into this spare room, and the n
        // words make at most n events.
        super::bulk::reserve(&mut batch.events, n);
        let words = &bytes[..n * 4];
        #[cfg(target_arch = "x86_64")]
        if simd::available() {
            let mut at = 0;
            while at < words.len() {
                at += simd::cd_run(self, &words[at..], &mut batch.events);
                if at < words.len() {
                    // The word the kernel stopped at (a trigger, an event it drops, an unknown
                    // type, or one of the last few words), on the plain path.
                    self.decode_plain(&words[at..at + 4], batch)
                        .map_err(|(i, e)| (at + i, e))?;
                    at += 4;
                }
            }
            return Ok(n * 4);
        }
        self.decode_plain(words, batch)?;
        Ok(n * 4)
    }

    /// The plain decoding of EVT 2.0 words, one word at a time: the reference
    /// [`Decoder::decode`]'s kernel is checked against. `words` is whole words; the caller has
    /// bounded their number.
    fn decode_plain(
        &mut self,
        words: &[u8],
        batch: &mut EventBatch,
    ) -> Result<(), (usize, String)> {
        for (i, w) in words.chunks_exact(4).enumerate() {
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
                0x8 => self.time_high(w),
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

    /// An EVT_TIME_HIGH word: the new high bits, a new epoch if they wrapped.
    #[inline(always)]
    fn time_high(&mut self, w: u32) {
        let high = w & 0x0FFF_FFFF;
        if self.have_high && high < self.high && self.high - high > HIGH_HALF_RANGE {
            self.epoch_us += 1 << 34;
        }
        self.high = high;
        self.have_high = true;
    }
}

/// How many whole words of `bytes` one [`Decoder::decode`] call takes: all of them, or as
/// many as `batch` has room for below `max` pixel events (a word makes at most one), and at
/// least one so that a full batch still moves on.
fn words_to_decode(bytes: &[u8], batch: &EventBatch, max: usize) -> usize {
    let room = max.saturating_sub(batch.events.len()).max(1);
    (bytes.len() / 4).min(room)
}

/// The AVX2 kernel for runs of CD words (x86_64 only).
///
/// Unsafe code, allowed here alone: the AVX2 intrinsics' loads and stores take raw pointers,
/// the kernel writes whole groups of eight events into the output's spare capacity and then
/// sets its length, and calling the `avx2` function needs the run-time check first.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod simd {
    use std::arch::x86_64::*;

    use super::Decoder;
    use crate::event::Event;

    // The stores below write an event as `avx2` lays it out.
    pub(super) use crate::recording::avx2::available;

    /// Decodes the longest prefix of `words` made of CD words inside the geometry and
    /// EVT_TIME_HIGH and OTHERS/CONTINUED words, in groups of eight, into `out`; returns the
    /// bytes consumed (a multiple of 4). It stops at any other word, at a CD word it would drop,
    /// before the first time word, and when fewer than eight words remain: those are left to
    /// the plain path. `out` must have room for one event a word of `words` (the caller
    /// reserves it).
    pub(super) fn cd_run(d: &mut Decoder, words: &[u8], out: &mut Vec<Event>) -> usize {
        if !d.have_high || words.len() < 32 {
            return 0;
        }
        assert!(out.capacity() - out.len() >= words.len() / 4);
        // SAFETY: `available()` is true when the caller's cfg branch runs this (checked in
        // `decode`), and the capacity holds a slot for every word, as asserted.
        unsafe { cd_run_avx2(d, words, out) }
    }

    #[target_feature(enable = "avx2")]
    unsafe fn cd_run_avx2(d: &mut Decoder, words: &[u8], out: &mut Vec<Event>) -> usize {
        let (wl, hl) = d.limit.map_or((0x800, 0x800), |g| {
            (i32::from(g.width), i32::from(g.height))
        });
        let wl_v = _mm256_set1_epi32(wl.min(0x800));
        let hl_v = _mm256_set1_epi32(hl.min(0x800));
        let m7ff = _mm256_set1_epi32(0x7FF);
        let m3f = _mm256_set1_epi32(0x3F);
        let one = _mm256_set1_epi32(1);
        let zero = _mm256_setzero_si256();
        let mut base_v = _mm256_set1_epi64x(d.time_base());
        let mut len = out.len();
        let mut at = 0;
        let dst = out.as_mut_ptr();
        while at + 32 <= words.len() {
            // SAFETY: `at + 32 <= words.len()`: the 32 bytes lie inside `words`.
            let w = unsafe { _mm256_loadu_si256(words.as_ptr().add(at).cast()) };
            let x = _mm256_and_si256(_mm256_srli_epi32(w, 11), m7ff);
            let y = _mm256_and_si256(w, m7ff);
            let cd = _mm256_cmpeq_epi32(_mm256_srli_epi32(w, 29), zero);
            let inside = _mm256_and_si256(_mm256_cmpgt_epi32(wl_v, x), _mm256_cmpgt_epi32(hl_v, y));
            let ok = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_and_si256(cd, inside))) as u32;
            // Event i is [t_us: i64][x | y << 16: u32][polarity: u32, its low byte the field,
            // the rest padding]; the 32-bit unpacks pair lanes 0, 1, 4, 5 (lo) and 2, 3, 6, 7.
            let lsb = _mm256_and_si256(_mm256_srli_epi32(w, 22), m3f);
            let xy = _mm256_or_si256(x, _mm256_slli_epi32(y, 16));
            let p = _mm256_and_si256(_mm256_srli_epi32(w, 28), one);
            let t_lo = _mm256_add_epi64(_mm256_unpacklo_epi32(lsb, zero), base_v);
            let t_hi = _mm256_add_epi64(_mm256_unpackhi_epi32(lsb, zero), base_v);
            let f_lo = _mm256_unpacklo_epi32(xy, p);
            let f_hi = _mm256_unpackhi_epi32(xy, p);
            let e04 = _mm256_unpacklo_epi64(t_lo, f_lo);
            let e15 = _mm256_unpackhi_epi64(t_lo, f_lo);
            let e26 = _mm256_unpacklo_epi64(t_hi, f_hi);
            let e37 = _mm256_unpackhi_epi64(t_hi, f_hi);
            // SAFETY: `len + 8 <= capacity`: every word up to `at` made at most one event, the
            // capacity has a slot for every word, and `at + 32 <= words.len()`. The stores fill
            // whole `Event`s (valid: the polarity byte is 0 or 1); those past the run's end are
            // not counted in the length and are overwritten later.
            unsafe {
                let o = dst.add(len).cast::<__m256i>();
                _mm256_storeu_si256(o, _mm256_permute2x128_si256(e04, e15, 0x20));
                _mm256_storeu_si256(o.add(1), _mm256_permute2x128_si256(e26, e37, 0x20));
                _mm256_storeu_si256(o.add(2), _mm256_permute2x128_si256(e04, e15, 0x31));
                _mm256_storeu_si256(o.add(3), _mm256_permute2x128_si256(e26, e37, 0x31));
            }
            if ok == 0xFF {
                len += 8;
                at += 32;
                continue;
            }
            // The CD words before the first other one are decoded; that one is handled here if
            // it is a time word or OTHERS/CONTINUED, else left to the plain path.
            let j = (!ok).trailing_zeros() as usize;
            len += j;
            at += 4 * j;
            let b = &words[at..at + 4];
            let word = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            match word >> 28 {
                0x8 => {
                    d.time_high(word);
                    base_v = _mm256_set1_epi64x(d.time_base());
                }
                0xE | 0xF => {}
                _ => break,
            }
            at += 4;
        }
        // SAFETY: the first `len` slots are initialised: the old length, then events stored by
        // the loop above and counted only once stored.
        unsafe { out.set_len(len) };
        at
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

    /// `decode` on the plain path alone: the reference the kernel must agree with.
    fn decode_reference(
        d: &mut Decoder,
        bytes: &[u8],
        batch: &mut EventBatch,
        max: usize,
    ) -> Result<usize, (usize, String)> {
        let n = words_to_decode(bytes, batch, max);
        d.decode_plain(&bytes[..n * 4], batch)?;
        Ok(n * 4)
    }

    /// A random EVT 2.0 word: mostly CD, time words that step on, stay, jump back (some by
    /// more than half the range: a wrap), triggers, OTHERS/CONTINUED and unknown types.
    fn word() -> impl Strategy<Value = u32> {
        prop_oneof![
            12 => (0u32..2, 0u32..64, 0u32..0x800, 0u32..0x800)
                .prop_map(|(p, l, x, y)| p << 28 | l << 22 | x << 11 | y),
            4 => (0u32..0x1000_0000).prop_map(|h| 0x8000_0000 | h),
            2 => (0u32..3).prop_map(|h| 0x8000_0000 | h),
            1 => (0x0FFF_FFF0u32..0x1000_0000).prop_map(|h| 0x8000_0000 | h),
            1 => any::<u32>().prop_map(|w| 0xA000_0000 | (w & 0x0FFF_FFFF)),
            1 => (0xEu32..0x10, any::<u32>()).prop_map(|(t, w)| t << 28 | (w & 0x0FFF_FFFF)),
            1 => prop_oneof![Just(2u32), Just(5), Just(9), Just(0xB), Just(0xD)]
                .prop_map(|t| t << 28 | 7),
        ]
    }

    /// A stream with long runs of CD words under a slowly stepping time (as a camera writes
    /// them), salted with `word()`s.
    fn stream() -> impl Strategy<Value = Vec<u32>> {
        proptest::collection::vec(
            (
                0u32..100,
                proptest::collection::vec((0u32..2, 0u32..64, 0u32..700, 0u32..500), 0..70),
                word(),
            ),
            0..40,
        )
        .prop_map(|parts| {
            let mut ws = Vec::new();
            for (high, run, w) in parts {
                ws.push(0x8000_0000 | high);
                ws.extend(
                    run.iter()
                        .map(|&(p, l, x, y)| p << 28 | l << 22 | x << 11 | y),
                );
                ws.push(w);
            }
            ws
        })
    }

    proptest! {
        /// The AVX2 kernel (through `decode`) and the plain loop agree on random word streams:
        /// time words, wraps, triggers, events outside the geometry or before the first time,
        /// unknown types, and arbitrary split points and event limits between calls.
        #[test]
        fn kernel_agrees_with_plain(
            mut ws in stream(),
            salt in proptest::collection::vec((any::<prop::sample::Index>(), word()), 0..20),
            lead in proptest::collection::vec(word(), 0..12),
            geometry in prop_oneof![
                Just(None),
                Just(Some(Geometry { width: 640, height: 480 })),
                Just(Some(Geometry { width: 304, height: 240 })),
            ],
            cuts in proptest::collection::vec((1usize..400, 1usize..300), 1..6),
        ) {
            for (at, w) in salt {
                if !ws.is_empty() {
                    let i = at.index(ws.len());
                    ws[i] = w;
                }
            }
            let mut all = lead;
            all.extend(ws);
            let b: Vec<u8> = all.iter().flat_map(|w| w.to_le_bytes()).collect();
            let (mut fast, mut plain) = (Decoder::new(geometry), Decoder::new(geometry));
            let (mut fb, mut pb) = (EventBatch::default(), EventBatch::default());
            let (mut fat, mut pat) = (0, 0);
            // Decoded in pieces (and stopped at `max` events), as the readers feed it.
            for &(piece, room) in cuts.iter().cycle().take(400) {
                if fat >= b.len() {
                    break;
                }
                let end = (fat + piece * 4).min(b.len());
                let max = fb.events.len() + room;
                let f = fast.decode(&b[fat..end], &mut fb, max);
                let p = decode_reference(&mut plain, &b[pat..end], &mut pb, max);
                prop_assert_eq!(&f, &p);
                prop_assert_eq!(&fb.events, &pb.events);
                prop_assert_eq!(&fb.specials, &pb.specials);
                prop_assert_eq!(fast.dropped, plain.dropped);
                prop_assert_eq!((fast.high, fast.epoch_us), (plain.high, plain.epoch_us));
                match f {
                    Ok(n) => {
                        fat += n;
                        pat += n;
                    }
                    Err(_) => break,
                }
            }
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
