//! Prophesee DAT v2 (`.dat`): a `%` header (see [`super::prophesee`]), then one byte of event
//! type (0 = Event2d, 0x0C = EventCD) and one of event size (8), then 8-byte little-endian
//! records: a u32 timestamp in µs and a u32 with x in bits 13..0, y in bits 27..14 and the
//! polarity (0 OFF, 1 ON) in bits 31..28.
//!
//! The 32-bit timestamp wraps every 71.6 min: one more than half the range below its
//! predecessor starts the next epoch.

use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use super::chunked::Chunked;
use super::evt3::finish_writer;
use super::prophesee::{self, Header};
use super::{EventWriter, Format, Sink, StreamInfo, WriteOptions};
use crate::error::{Error, Result};
use crate::event::{Event, EventBatch, Polarity};

const CHUNK: usize = 1 << 20;
const RECORD: usize = 8;

/// Streaming DAT reader.
pub struct Reader<R> {
    src: Chunked<R>,
    path: PathBuf,
    info: StreamInfo,
    header: Header,
    last_ts: Option<u32>,
    epoch_us: i64,
}

impl<R: Read + Send> Reader<R> {
    /// Parses the header and the type and size bytes of `inner`; `path` names the file in
    /// errors.
    pub fn new(inner: R, path: &Path) -> Result<Self> {
        let mut src = Chunked::new(inner, CHUNK);
        let header = prophesee::read_header(&mut src, path)?;
        if !src.fill_to(2).map_err(|e| Error::io(path, e))? {
            return Err(Error::corrupt(
                path,
                src.offset(),
                "the header is not followed by the event type and size bytes",
            ));
        }
        let (kind, size) = (src.window()[0], src.window()[1]);
        if kind != 0 && kind != 0x0C {
            return Err(Error::Unsupported {
                path: path.into(),
                what: format!(
                    "DAT event type {kind} at byte {} (only 0 Event2d and 12 EventCD are read)",
                    src.offset()
                ),
            });
        }
        if size as usize != RECORD {
            return Err(Error::corrupt(
                path,
                src.offset() + 1,
                format!("DAT event size {size}, expected 8"),
            ));
        }
        src.consume(2);
        Ok(Reader {
            src,
            path: path.into(),
            info: StreamInfo {
                format: Format::Dat,
                source: header.get("Data").map(|_| "Prophesee DAT".to_string()),
                geometry: header.geometry(),
            },
            header,
            last_ts: None,
            epoch_us: 0,
        })
    }

    /// The parsed header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Appends records to `batch` until it holds `max` events or the stream ends.
    fn fill(&mut self, batch: &mut EventBatch, max: usize) -> Result<()> {
        while batch.events.len() < max {
            if self.src.window().len() < RECORD {
                if self.src.fill().map_err(|e| Error::io(&self.path, e))? == 0 {
                    let left = self.src.window().len();
                    if left > 0 {
                        return Err(Error::corrupt(
                            &self.path,
                            self.src.offset(),
                            format!("truncated record: {left} trailing bytes, a record is 8"),
                        ));
                    }
                    break;
                }
                continue;
            }
            let window = self.src.window();
            let n = (window.len() / RECORD).min(max - batch.events.len());
            let mut clock = Clock {
                last_ts: self.last_ts,
                epoch_us: self.epoch_us,
            };
            let r = decode(&window[..n * RECORD], &mut clock, &mut batch.events);
            self.last_ts = clock.last_ts;
            self.epoch_us = clock.epoch_us;
            if let Err((i, p)) = r {
                let at = self.src.offset() + (i * RECORD) as u64 + 4;
                return Err(Error::corrupt(
                    &self.path,
                    at,
                    format!("polarity {p} in a CD record (0 or 1 expected)"),
                ));
            }
            self.src.consume(n * RECORD);
        }
        Ok(())
    }
}

/// The DAT timestamp's unwrapping state.
#[derive(Clone, Copy, Debug)]
struct Clock {
    last_ts: Option<u32>,
    epoch_us: i64,
}

/// Records per block of the fast path: 8 KiB, which stays in L1 if it is decoded again.
const BLOCK: usize = 1024;

/// Decodes the 8-byte records of `bytes` into `out`: through [`simd`]'s AVX2 kernel where the
/// CPU has AVX2 (checked at run time), else through [`decode_blocks`]. Returns the index of a
/// record with a bad polarity, and the polarity.
fn decode(bytes: &[u8], clock: &mut Clock, out: &mut Vec<Event>) -> Result<(), (usize, u32)> {
    super::bulk::reserve(out, bytes.len() / RECORD);
    #[cfg(target_arch = "x86_64")]
    if simd::available() {
        let mut at = 0;
        while at + RECORD <= bytes.len() {
            at += simd::run(&bytes[at..], clock, out);
            if at + RECORD <= bytes.len() {
                // The record the kernel stopped at (the first, one whose time steps back, a
                // bad polarity, or one of the last three), on the plain path.
                decode_plain(&bytes[at..at + RECORD], clock, out)
                    .map_err(|(i, p)| (at / RECORD + i, p))?;
                at += RECORD;
            }
        }
        return Ok(());
    }
    decode_blocks(bytes, clock, out)
}

/// Decodes the 8-byte records of `bytes` into `out` without SIMD. A block of records is written in one pass
/// without per-record branches, capacity checks or error paths, on the assumption that it is
/// clean (every polarity 0 or 1, no wrap-around, a time already known), which the same pass
/// checks; a block that is not (nearly none) is taken back and decoded by [`decode_plain`].
/// Returns the index of a record with a bad polarity, and the polarity.
fn decode_blocks(
    bytes: &[u8],
    clock: &mut Clock,
    out: &mut Vec<Event>,
) -> Result<(), (usize, u32)> {
    super::bulk::reserve(out, bytes.len() / RECORD);
    for (b, block) in bytes.chunks(BLOCK * RECORD).enumerate() {
        let start = out.len();
        let clean = match clock.last_ts {
            Some(first) => {
                let (epoch, mut prev, mut bad) = (clock.epoch_us, first, false);
                out.extend(block.chunks_exact(RECORD).map(|r| {
                    let ts = u32::from_le_bytes([r[0], r[1], r[2], r[3]]);
                    let a = u32::from_le_bytes([r[4], r[5], r[6], r[7]]);
                    bad |= ((ts < prev) & (prev.wrapping_sub(ts) > 1 << 31)) | (a >> 28 > 1);
                    prev = ts;
                    Event::new(
                        epoch + ts as i64,
                        (a & 0x3FFF) as u16,
                        ((a >> 14) & 0x3FFF) as u16,
                        Polarity::from_on(a >> 28 != 0),
                    )
                }));
                if !bad {
                    clock.last_ts = Some(prev);
                }
                !bad
            }
            None => false,
        };
        if !clean {
            out.truncate(start);
            decode_plain(block, clock, out).map_err(|(i, p)| (b * BLOCK + i, p))?;
        }
    }
    Ok(())
}

/// The AVX2 kernel for DAT records (x86_64 only).
///
/// Unsafe code, allowed here alone: the AVX2 intrinsics' loads and stores take raw pointers,
/// the kernel writes whole groups of four events into the output's spare capacity and then
/// sets its length, and calling the `avx2` function needs the run-time check first.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod simd {
    use std::arch::x86_64::*;

    use super::{Clock, RECORD};
    use crate::event::Event;

    // The stores below write an event as `event.rs` asserts its layout.
    use crate::recording::avx2;
    pub(super) use crate::recording::avx2::available;

    /// Decodes the longest prefix of `bytes` whose records are clean (polarity 0 or 1, each
    /// time at or after the one before, so no wrap-around), four records at a time, into
    /// `out`; returns the bytes consumed (a multiple of 32). It needs a time already known and
    /// leaves the rest (the first unclean group, fewer than four records) to the plain path.
    pub(super) fn run(bytes: &[u8], clock: &mut Clock, out: &mut Vec<Event>) -> usize {
        if clock.last_ts.is_none() || bytes.len() < 4 * RECORD {
            return 0;
        }
        assert!(out.capacity() - out.len() >= bytes.len() / RECORD);
        // SAFETY: `available()` is true when the caller's cfg branch runs this (checked in
        // `decode`), and the capacity holds a slot for every record, as asserted.
        unsafe { run_avx2(bytes, clock, out) }
    }

    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(bytes: &[u8], clock: &mut Clock, out: &mut Vec<Event>) -> usize {
        let Some(last) = clock.last_ts else {
            return 0;
        };
        let epoch = _mm256_set1_epi64x(clock.epoch_us);
        let low32 = _mm256_set1_epi64x(0xFFFF_FFFF);
        let m14 = _mm256_set1_epi64x(0x3FFF);
        let one = _mm256_set1_epi64x(1);
        let zero = _mm256_setzero_si256();
        // Its 32-bit lane 0 holds the time of the record before the group.
        let mut prev = _mm256_set1_epi64x(i64::from(last));
        let mut len = out.len();
        let mut at = 0;
        let dst = out.as_mut_ptr();
        while at + 4 * RECORD <= bytes.len() {
            // 64-bit lane i: record i, its time in the low half and its address in the high.
            // SAFETY: `at + 32 <= bytes.len()`: the 32 bytes lie inside `bytes`.
            let v = unsafe { _mm256_loadu_si256(bytes.as_ptr().add(at).cast()) };
            // [r3, r0, r1, r2], then r3 replaced by the record before the group: each record's
            // predecessor, whose time must not be later (unsigned) than its own.
            let rotated = _mm256_permute4x64_epi64(v, 0b10_01_00_11);
            let before = _mm256_blend_epi32(rotated, prev, 0b0000_0011);
            let on_time = _mm256_cmpeq_epi32(_mm256_max_epu32(v, before), v);
            let polarity_ok = _mm256_cmpeq_epi32(_mm256_srli_epi32(v, 29), zero);
            let clean = _mm256_movemask_epi8(_mm256_blend_epi32(on_time, polarity_ok, 0b1010_1010));
            let t = _mm256_add_epi64(_mm256_and_si256(v, low32), epoch);
            let a = _mm256_srli_epi64(v, 32);
            let x = _mm256_and_si256(a, m14);
            let y = _mm256_and_si256(_mm256_srli_epi64(a, 14), m14);
            let p = _mm256_and_si256(_mm256_srli_epi64(a, 28), one);
            let f = avx2::fields(x, y, p);
            // SAFETY: `len + 4 <= capacity`: every record up to `at` made one event, the
            // capacity has a slot for every record, and `at + 32 <= bytes.len()`. The stores
            // fill whole slots; a group that is not clean is not counted in the length and is
            // overwritten later.
            unsafe { avx2::store_four(dst.add(len), t, f) };
            if clean != -1 {
                break;
            }
            len += 4;
            at += 4 * RECORD;
            prev = rotated;
        }
        // SAFETY: the first `len` slots are initialised: the old length, then the clean groups
        // stored above, counted only once stored.
        unsafe { out.set_len(len) };
        if at > 0 {
            let r = &bytes[at - RECORD..at - RECORD + 4];
            clock.last_ts = Some(u32::from_le_bytes([r[0], r[1], r[2], r[3]]));
        }
        at
    }
}

/// The plain decoding of DAT records, one record at a time: the reference [`decode`] is
/// checked against.
fn decode_plain(bytes: &[u8], clock: &mut Clock, out: &mut Vec<Event>) -> Result<(), (usize, u32)> {
    for (i, r) in bytes.chunks_exact(RECORD).enumerate() {
        let ts = u32::from_le_bytes([r[0], r[1], r[2], r[3]]);
        let a = u32::from_le_bytes([r[4], r[5], r[6], r[7]]);
        let p = a >> 28;
        if p > 1 {
            return Err((i, p));
        }
        if let Some(prev) = clock.last_ts
            && ts < prev
            && prev - ts > 1 << 31
        {
            clock.epoch_us += 1 << 32;
        }
        clock.last_ts = Some(ts);
        out.push(Event::new(
            clock.epoch_us + ts as i64,
            (a & 0x3FFF) as u16,
            ((a >> 14) & 0x3FFF) as u16,
            Polarity::from_on(p == 1),
        ));
    }
    Ok(())
}

filling_reader!(r => r.src.offset(); mapped: src);

/// DAT v2 writer (EventCD records). Timestamps must lie in `0..2^32` µs (71 min; shift them
/// with `--rebase`); special events have no DAT form and are counted, not written.
pub struct Writer<W: Write> {
    out: BufWriter<W>,
    path: PathBuf,
    scratch: Vec<u8>,
    written: u64,
    dropped: u64,
}

impl<W: Sink> Writer<W> {
    /// A writer into `out`; `path` names the file in errors.
    pub fn new(out: W, path: &Path, options: &WriteOptions) -> Result<Self> {
        let mut h = String::from("% Data file containing CD events.\n% Version 2\n");
        if let Some(g) = options.geometry {
            h.push_str(&format!("% Width {}\n% Height {}\n", g.width, g.height));
        }
        h.push_str("% end\n");
        let mut out = BufWriter::with_capacity(1 << 16, out);
        out.write_all(h.as_bytes())
            .and_then(|()| out.write_all(&[0x0C, RECORD as u8]))
            .map_err(|e| Error::io(path, e))?;
        Ok(Writer {
            out,
            path: path.into(),
            scratch: Vec::new(),
            written: 0,
            dropped: 0,
        })
    }
}

impl<W: Sink> EventWriter for Writer<W> {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        let mut s = std::mem::take(&mut self.scratch);
        s.clear();
        for (i, e) in batch.events.iter().enumerate() {
            let bad = |reason: String| Error::Unwritable {
                path: self.path.clone(),
                index: self.written + i as u64,
                reason,
            };
            let ts = u32::try_from(e.t_us).map_err(|_| {
                bad(format!(
                    "timestamp {} us is outside DAT's 0..2^32 us (use --rebase)",
                    e.t_us
                ))
            })?;
            if e.x > 0x3FFF || e.y > 0x3FFF {
                return Err(bad(format!(
                    "pixel ({}, {}) does not fit DAT's 14 bits",
                    e.x, e.y
                )));
            }
            let a = e.x as u32 | (e.y as u32) << 14 | (e.polarity as u32) << 28;
            s.extend_from_slice(&ts.to_le_bytes());
            s.extend_from_slice(&a.to_le_bytes());
        }
        self.written += batch.events.len() as u64;
        self.dropped += batch.specials.len() as u64;
        let r = self.out.write_all(&s).map_err(|e| Error::io(&self.path, e));
        self.scratch = s;
        r
    }

    fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|e| Error::io(&self.path, e))
    }

    fn finish(self: Box<Self>) -> Result<()> {
        finish_writer(self.out, &self.path, self.dropped, "DAT")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn records(rs: &[(u32, u32)]) -> Vec<u8> {
        rs.iter()
            .flat_map(|&(t, a)| t.to_le_bytes().into_iter().chain(a.to_le_bytes()))
            .collect()
    }

    #[test]
    fn wraps_and_bad_polarity() {
        let b = records(&[(u32::MAX - 1, 1 << 28 | 3 << 14 | 5), (2, 7)]);
        let mut clock = Clock {
            last_ts: None,
            epoch_us: 0,
        };
        let mut out = Vec::new();
        decode(&b, &mut clock, &mut out).expect("decodes");
        assert_eq!(
            out,
            vec![
                Event::new(u32::MAX as i64 - 1, 5, 3, Polarity::On),
                Event::new((1 << 32) + 2, 7, 0, Polarity::Off)
            ]
        );
        let b = records(&[(1, 0), (2, 2 << 28)]);
        assert_eq!(decode(&b, &mut clock, &mut out), Err((1, 2)));
    }

    proptest! {
        /// The AVX2 and blocked fast paths and the plain loop agree on every stream, wrap-arounds, bad
        /// polarities, block boundaries and the split points of the reader's calls included.
        #[test]
        fn fast_decoder_agrees_with_the_plain_one(
            start in proptest::option::of(any::<u32>()),
            jumps in prop_oneof![Just(8u32), Just(400)],
            bad in prop_oneof![Just(50u32), Just(3000)],
            steps in proptest::collection::vec(
                (0u32..1000, 0u32..5, any::<u32>(), any::<u32>(), 0u32..1000, 2u32..16),
                0..3000,
            ),
            cuts in proptest::collection::vec(1usize..700, 1..5),
        ) {
            let mut t = start.unwrap_or(0);
            let rs: Vec<(u32, u32)> = steps.iter().map(|&(j, dt, far, a, b, p)| {
                // A small step forward, or (1 in `jumps`) any: back, forward, or a wrap.
                t = t.wrapping_add(if j * jumps < 1000 { far } else { dt });
                let p = if b * bad < 1000 { p } else { a >> 31 };
                (t, (a & 0x0FFF_FFFF) | p << 28)
            }).collect();
            let b = records(&rs);
            let init = Clock { last_ts: start, epoch_us: 7 };
            let (mut c1, mut c2) = (init, init);
            let (mut o1, mut o2) = (Vec::new(), Vec::new());
            let r1 = decode(&b, &mut c1, &mut o1);
            let r2 = decode_plain(&b, &mut c2, &mut o2);
            prop_assert_eq!(r1, r2);
            prop_assert_eq!(&o1, &o2);
            if r2.is_ok() {
                prop_assert_eq!(c1.last_ts, c2.last_ts);
                prop_assert_eq!(c1.epoch_us, c2.epoch_us);
            }
            // The scalar blocked path too (what a CPU without AVX2 runs).
            let mut c3 = init;
            let mut o3 = Vec::new();
            prop_assert_eq!(decode_blocks(&b, &mut c3, &mut o3), r2);
            prop_assert_eq!(&o3, &o2);
            if r2.is_ok() {
                prop_assert_eq!((c3.last_ts, c3.epoch_us), (c2.last_ts, c2.epoch_us));
            }
            // In pieces, the clock carried between calls, as the reader feeds it.
            let (mut c4, mut o4, mut at) = (init, Vec::new(), 0);
            for &n in cuts.iter().cycle() {
                if at >= rs.len() {
                    break;
                }
                let end = (at + n).min(rs.len());
                if let Err((i, p)) = decode(&b[at * RECORD..end * RECORD], &mut c4, &mut o4) {
                    prop_assert_eq!(Err((at + i, p)), r2);
                    break;
                }
                at = end;
            }
            prop_assert_eq!(&o4, &o2);
            if r2.is_ok() {
                prop_assert_eq!((c4.last_ts, c4.epoch_us), (c2.last_ts, c2.epoch_us));
            }
        }
    }
}
