//! jAER's AEDAT 2.0 (and 1.0) files.
//!
//! A file is a block of `#` header lines (CRLF) followed by fixed-size records: a big-endian
//! signed int32 address and int32 timestamp in µs (AEDAT 1.0: an int16 address). The header
//! ends after the `#End Of ASCII Header` line, or, in files without one, at the first byte that
//! is not `#`. A header line is at most [`MAX_HEADER_LINE`] bytes and the header at most
//! [`MAX_HEADER`]. Timestamps are kept as jAER wrote them, negative values included.
//!
//! Address layouts, chosen from the header's `# AEChip:` line:
//! - DVS128 (the default): bit 15 marks an external-input (sync) event; otherwise
//!   `x = 127 - bits 7..1`, `y = bits 14..8` with jAER's origin at the bottom left (flipped here
//!   to top left), and ON when bit 0 is 0. Bits above 15 must be clear.
//! - DAVIS240/346: bit 31 marks an APS or IMU sample (skipped); bit 10 an external input;
//!   otherwise `x = W-1 - bits 21..12`, `y = bits 30..22` from the bottom, ON when bit 11 is 1.
//!
//! The writer writes the DVS128 layout, which is all the hardware evade drives produces.

use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use super::chunked::Chunked;
use super::{EventWriter, Format, Geometry, Sink, StreamInfo, WriteOptions};
use crate::error::{Error, Result};
use crate::event::{Event, EventBatch, Polarity, SpecialEvent, SpecialKind};

/// How the int32 address of a record is laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AddressLayout {
    /// DVS128 (and Tmpdiff128): 7-bit x and y, bit 15 sync.
    Dvs128,
    /// DAVIS240/346 DVS events, with APS and IMU records skipped.
    Davis {
        /// Array size.
        geometry: Geometry,
    },
}

impl AddressLayout {
    /// The layout a jAER `AEChip` class name implies, if evade knows it.
    pub fn from_chip(chip: &str) -> Option<Self> {
        let c = chip.to_ascii_lowercase();
        if c.contains("dvs128") || c.contains("tmpdiff128") {
            Some(AddressLayout::Dvs128)
        } else if c.contains("davis240") {
            Some(AddressLayout::Davis {
                geometry: Geometry {
                    width: 240,
                    height: 180,
                },
            })
        } else if c.contains("davis346") {
            Some(AddressLayout::Davis {
                geometry: Geometry {
                    width: 346,
                    height: 260,
                },
            })
        } else {
            None
        }
    }

    fn geometry(self) -> Geometry {
        match self {
            AddressLayout::Dvs128 => Geometry::DVS128,
            AddressLayout::Davis { geometry } => geometry,
        }
    }
}

/// What the header said.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Header {
    /// Format version from the first line (`2.0`, `1.0`).
    pub version: String,
    /// The `# AEChip:` class name.
    pub chip: Option<String>,
    /// The `# HardwareInterface:` value (for DVS128, model and serial).
    pub hardware_interface: Option<String>,
    /// Header length in bytes (the offset of the first record).
    pub len: u64,
    /// Whether a `#End Of ASCII Header` line was present.
    pub has_end_line: bool,
}

const CHUNK: usize = 1 << 20;
/// The longest header line accepted, in bytes (jAER's are under 200).
pub const MAX_HEADER_LINE: usize = 64 << 10;
/// The largest ASCII header accepted, in bytes (jAER's are a few KiB).
pub const MAX_HEADER: usize = 16 << 20;

/// Streaming AEDAT 2.0/1.0 reader.
pub struct Reader<R> {
    src: Chunked<R>,
    path: PathBuf,
    info: StreamInfo,
    header: Header,
    layout: AddressLayout,
    record_len: usize,
    skipped: u64,
}

impl<R: Read + Send> Reader<R> {
    /// Parses the header of `inner`; `path` names the file in errors.
    pub fn new(inner: R, path: &Path) -> Result<Self> {
        let mut src = Chunked::new(inner, CHUNK);
        let header = parse_header(&mut src, path)?;
        let layout = match header.chip.as_deref() {
            Some(chip) => AddressLayout::from_chip(chip).ok_or_else(|| Error::Unsupported {
                path: path.into(),
                what: format!("the jAER chip '{chip}'"),
            })?,
            None => AddressLayout::Dvs128,
        };
        let record_len = if header.version.starts_with('1') {
            6
        } else {
            8
        };
        let source = header
            .hardware_interface
            .clone()
            .or_else(|| header.chip.clone());
        Ok(Reader {
            src,
            path: path.to_path_buf(),
            info: StreamInfo {
                format: Format::Aedat2,
                source,
                geometry: Some(layout.geometry()),
            },
            header,
            layout,
            record_len,
            skipped: 0,
        })
    }

    /// The parsed header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Records skipped because they hold neither a pixel nor a sync event (DAVIS APS, IMU).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    fn decode_window(&mut self, batch: &mut EventBatch, max: usize) -> Result<()> {
        let rl = self.record_len;
        let window = self.src.window();
        let room = max.saturating_sub(batch.events.len() + batch.specials.len());
        let n_records = (window.len() / rl).min(room.max(1));
        let bytes = &window[..n_records * rl];
        let base = self.src.offset();
        let result = match (self.layout, rl) {
            (AddressLayout::Dvs128, 8) => decode_dvs128(bytes, batch),
            (AddressLayout::Dvs128, _) => decode_dvs128_v1(bytes, batch),
            (AddressLayout::Davis { geometry }, _) => {
                decode_davis(bytes, geometry, batch, &mut self.skipped)
            }
        };
        match result {
            Ok(()) => {
                self.src.consume(bytes.len());
                Ok(())
            }
            Err(bad) => Err(Error::corrupt(
                &self.path,
                base + (bad.record * rl) as u64,
                bad.reason,
            )),
        }
    }
}

filling_reader!(r => r.src.offset(); mapped: src);

impl<R: Read + Send> Reader<R> {
    /// Appends records to `batch` until it holds `max` events or the stream ends.
    fn fill(&mut self, batch: &mut EventBatch, max: usize) -> Result<()> {
        while batch.events.len() + batch.specials.len() < max {
            if self.src.window().len() < self.record_len {
                let more = self.src.fill().map_err(|e| Error::io(&self.path, e))?;
                if more == 0 {
                    let left = self.src.window().len();
                    if left > 0 {
                        return Err(Error::corrupt(
                            &self.path,
                            self.src.offset(),
                            format!(
                                "truncated record: {left} trailing bytes, a record is {} bytes",
                                self.record_len
                            ),
                        ));
                    }
                    break;
                }
                continue;
            }
            self.decode_window(batch, max)?;
        }
        Ok(())
    }
}

/// A record that does not decode, by index within the decoded slice.
struct BadRecord {
    record: usize,
    reason: String,
}

#[inline]
fn be_u32(b: &[u8]) -> u32 {
    u32::from_be_bytes([b[0], b[1], b[2], b[3]])
}

/// Records per block of the fast path: 8 KiB, which stays in L1 if it is decoded again.
const BLOCK: usize = 1024;

/// Decodes DVS128 records: through [`simd`]'s AVX2 kernel where the CPU has AVX2 (checked at
/// run time), else through [`decode_dvs128_blocks`].
fn decode_dvs128(bytes: &[u8], batch: &mut EventBatch) -> Result<(), BadRecord> {
    #[cfg(target_arch = "x86_64")]
    if simd::available() {
        super::bulk::reserve(&mut batch.events, bytes.len() / 8);
        let mut at = 0;
        while at < bytes.len() {
            at += simd::run(&bytes[at..], &mut batch.events);
            if at < bytes.len() {
                // The group the kernel stopped at (a sync event or a bad address in it), or
                // the last one to three records, on the plain path.
                let end = (at + 4 * 8).min(bytes.len());
                decode_dvs128_plain(&bytes[at..end], batch).map_err(|mut bad| {
                    bad.record += at / 8;
                    bad
                })?;
                at = end;
            }
        }
        return Ok(());
    }
    decode_dvs128_blocks(bytes, batch)
}

/// Decodes DVS128 records without SIMD. A block is written in one pass without per-record
/// branches, capacity checks or error paths, on the assumption that every address in it is a
/// plain pixel event (bits 15..31 clear), which the same pass checks; a block that is not (a
/// sync event or a bad address) is taken back and decoded by [`decode_dvs128_plain`].
fn decode_dvs128_blocks(bytes: &[u8], batch: &mut EventBatch) -> Result<(), BadRecord> {
    super::bulk::reserve(&mut batch.events, bytes.len() / 8);
    for (b, block) in bytes.chunks(BLOCK * 8).enumerate() {
        let start = batch.events.len();
        let mut high = 0u32;
        batch.events.extend(block.chunks_exact(8).map(|r| {
            let addr = be_u32(&r[0..4]);
            high |= addr;
            let addr = addr as u16;
            Event::new(
                be_u32(&r[4..8]) as i32 as i64,
                127 - ((addr >> 1) & 0x7F),
                127 - ((addr >> 8) & 0x7F),
                Polarity::from_on(addr & 1 == 0),
            )
        }));
        if high > 0x7FFF {
            batch.events.truncate(start);
            decode_dvs128_plain(block, batch).map_err(|mut bad| {
                bad.record += b * BLOCK;
                bad
            })?;
        }
    }
    Ok(())
}

/// The AVX2 kernel for DVS128 records (x86_64 only).
///
/// Unsafe code, allowed here alone: the AVX2 intrinsics' loads and stores take raw pointers,
/// the kernel writes whole groups of four events into the output's spare capacity and then
/// sets its length, and calling the `avx2` function needs the run-time check first.
#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod simd {
    use std::arch::x86_64::*;

    use crate::event::Event;

    // The stores below write an event as `event.rs` asserts its layout.
    use crate::recording::avx2;
    pub(super) use crate::recording::avx2::available;

    /// Decodes the longest prefix of `bytes` made of whole groups of four plain pixel records
    /// (address bits 15..31 clear) into `out`; returns the bytes consumed (a multiple of 32).
    /// The first group that is not plain, and the last one to three records, are left to the
    /// plain path.
    pub(super) fn run(bytes: &[u8], out: &mut Vec<Event>) -> usize {
        assert!(out.capacity() - out.len() >= bytes.len() / 8);
        // SAFETY: `available()` is true when the caller's cfg branch runs this (checked in
        // `decode_dvs128`), and the capacity holds a slot for every record, as asserted.
        unsafe { run_avx2(bytes, out) }
    }

    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(bytes: &[u8], out: &mut Vec<Event>) -> usize {
        // Reverses the bytes of each 32-bit word: big-endian to little.
        let bswap = _mm256_setr_epi8(
            3, 2, 1, 0, 7, 6, 5, 4, 11, 10, 9, 8, 15, 14, 13, 12, 3, 2, 1, 0, 7, 6, 5, 4, 11, 10,
            9, 8, 15, 14, 13, 12,
        );
        let not_pixel = _mm256_set1_epi64x(0xFFFF_8000);
        let m7f = _mm256_set1_epi64x(0x7F);
        let one = _mm256_set1_epi64x(1);
        let sign = _mm256_set1_epi64x(0x8000_0000);
        let mut len = out.len();
        let mut at = 0;
        let dst = out.as_mut_ptr();
        while at + 32 <= bytes.len() {
            // SAFETY: `at + 32 <= bytes.len()`: the 32 bytes lie inside `bytes`.
            let v = unsafe { _mm256_loadu_si256(bytes.as_ptr().add(at).cast()) };
            // 64-bit lane i: record i, its address in the low half and its time in the high.
            let s = _mm256_shuffle_epi8(v, bswap);
            if _mm256_testz_si256(s, not_pixel) == 0 {
                break;
            }
            // The time, a signed 32-bit count of µs, sign-extended.
            let t = _mm256_sub_epi64(_mm256_xor_si256(_mm256_srli_epi64(s, 32), sign), sign);
            // x = 127 - ((addr >> 1) & 0x7F), y = 127 - ((addr >> 8) & 0x7F) (for 0..=127,
            // 127 - v is v ^ 127), ON where bit 0 is clear.
            let x = _mm256_xor_si256(_mm256_and_si256(_mm256_srli_epi64(s, 1), m7f), m7f);
            let y = _mm256_xor_si256(_mm256_and_si256(_mm256_srli_epi64(s, 8), m7f), m7f);
            let p = _mm256_xor_si256(_mm256_and_si256(s, one), one);
            let f = avx2::fields(x, y, p);
            // SAFETY: `len + 4 <= capacity`: every record up to `at` made one event, the
            // capacity has a slot for every record, and `at + 32 <= bytes.len()`. The stores
            // fill whole slots.
            unsafe { avx2::store_four(dst.add(len), t, f) };
            len += 4;
            at += 32;
        }
        // SAFETY: the first `len` slots are initialised: the old length, then the groups
        // stored above.
        unsafe { out.set_len(len) };
        at
    }
}

/// The plain decoding of DVS128 records, one at a time: the reference [`decode_dvs128`] and
/// [`decode_dvs128_blocks`] are checked against.
fn decode_dvs128_plain(bytes: &[u8], batch: &mut EventBatch) -> Result<(), BadRecord> {
    for (i, rec) in bytes.chunks_exact(8).enumerate() {
        let addr = be_u32(&rec[0..4]);
        let t_us = be_u32(&rec[4..8]) as i32 as i64;
        if addr > 0xFFFF {
            return Err(BadRecord {
                record: i,
                reason: format!("address 0x{addr:08x} has bits above 15 set; not a DVS128 record"),
            });
        }
        push_dvs128(addr as u16, t_us, batch);
    }
    Ok(())
}

fn decode_dvs128_v1(bytes: &[u8], batch: &mut EventBatch) -> Result<(), BadRecord> {
    for rec in bytes.chunks_exact(6) {
        let addr = u16::from_be_bytes([rec[0], rec[1]]);
        let t_us = be_u32(&rec[2..6]) as i32 as i64;
        push_dvs128(addr, t_us, batch);
    }
    Ok(())
}

#[inline(always)]
fn push_dvs128(addr: u16, t_us: i64, batch: &mut EventBatch) {
    if addr & 0x8000 != 0 {
        batch.specials.push(SpecialEvent {
            t_us,
            kind: SpecialKind::ExternalInput,
        });
    } else {
        let x = 127 - ((addr >> 1) & 0x7F);
        let y = 127 - ((addr >> 8) & 0x7F);
        let polarity = Polarity::from_on(addr & 1 == 0);
        batch.events.push(Event::new(t_us, x, y, polarity));
    }
}

fn decode_davis(
    bytes: &[u8],
    g: Geometry,
    batch: &mut EventBatch,
    skipped: &mut u64,
) -> Result<(), BadRecord> {
    for (i, rec) in bytes.chunks_exact(8).enumerate() {
        let addr = be_u32(&rec[0..4]);
        let t_us = be_u32(&rec[4..8]) as i32 as i64;
        if addr & 0x8000_0000 != 0 {
            *skipped += 1;
            continue;
        }
        if addr & (1 << 10) != 0 {
            batch.specials.push(SpecialEvent {
                t_us,
                kind: SpecialKind::ExternalInput,
            });
            continue;
        }
        let raw_x = ((addr >> 12) & 0x3FF) as u16;
        let raw_y = ((addr >> 22) & 0x1FF) as u16;
        if raw_x >= g.width || raw_y >= g.height {
            return Err(BadRecord {
                record: i,
                reason: format!(
                    "address 0x{addr:08x} decodes to ({raw_x}, {raw_y}), outside {}x{}",
                    g.width, g.height
                ),
            });
        }
        let polarity = Polarity::from_on(addr & (1 << 11) != 0);
        batch.events.push(Event::new(
            t_us,
            g.width - 1 - raw_x,
            g.height - 1 - raw_y,
            polarity,
        ));
    }
    Ok(())
}

fn parse_header<R: Read>(src: &mut Chunked<R>, path: &Path) -> Result<Header> {
    let mut header = Header::default();
    let mut first = true;
    loop {
        if !src.fill_to(1).map_err(|e| Error::io(path, e))? {
            break;
        }
        if src.window()[0] != b'#' {
            break;
        }
        if src.offset() > MAX_HEADER as u64 {
            return Err(Error::corrupt(
                path,
                src.offset(),
                format!("the ASCII header runs past {MAX_HEADER} bytes without ending"),
            ));
        }
        let line_end = loop {
            if let Some(i) = src.window().iter().position(|&b| b == b'\n') {
                break Some(i + 1);
            }
            if src.window().len() > MAX_HEADER_LINE {
                return Err(Error::corrupt(
                    path,
                    src.offset(),
                    format!("header line longer than {MAX_HEADER_LINE} bytes"),
                ));
            }
            if src.fill().map_err(|e| Error::io(path, e))? == 0 {
                break None;
            }
        };
        let Some(line_end) = line_end else {
            return Err(Error::corrupt(
                path,
                src.offset(),
                "header line without an end (no records follow the header)",
            ));
        };
        let line = String::from_utf8_lossy(&src.window()[..line_end]);
        let line = line.trim_end_matches(['\r', '\n']);
        if first {
            let Some(v) = line.strip_prefix("#!AER-DAT") else {
                return Err(Error::UnknownFormat {
                    path: path.into(),
                    reason: format!("first line is '{line}', not '#!AER-DAT2.0'"),
                });
            };
            header.version = v.trim().to_string();
            if !(header.version.starts_with('2') || header.version.starts_with('1')) {
                return Err(Error::Unsupported {
                    path: path.into(),
                    what: format!("AEDAT version {}", header.version),
                });
            }
            first = false;
        } else if let Some(v) = line.strip_prefix("# AEChip:") {
            header.chip = Some(v.trim().to_string());
        } else if let Some(v) = line.strip_prefix("# HardwareInterface:") {
            header.hardware_interface = Some(v.trim().to_string());
        } else if line.starts_with("#End Of ASCII Header") {
            header.has_end_line = true;
        }
        src.consume(line_end);
        if header.has_end_line {
            // The records start here, even if the first address begins with the byte '#'.
            break;
        }
    }
    if first {
        return Err(Error::UnknownFormat {
            path: path.into(),
            reason: "no '#!AER-DAT' header line".into(),
        });
    }
    header.len = src.offset();
    Ok(header)
}

/// AEDAT 2.0 writer in the DVS128 layout.
///
/// Pixel events must lie in the 128 x 128 array and timestamps in int32. External-input
/// specials, and AEDAT 4 external-signal triggers, become sync records (address bit 15); other
/// specials cannot be represented and are counted in [`Writer::dropped_specials`].
pub struct Writer<W: Write> {
    out: BufWriter<W>,
    path: PathBuf,
    written: u64,
    dropped: u64,
    scratch: Vec<u8>,
}

impl<W: Sink> Writer<W> {
    /// Writes the header to `out`; `path` names the file in errors.
    pub fn new(out: W, path: &Path, options: &WriteOptions) -> Result<Self> {
        let mut w = Writer {
            out: BufWriter::with_capacity(1 << 16, out),
            path: path.to_path_buf(),
            written: 0,
            dropped: 0,
            scratch: Vec::with_capacity(8 * EventBatch::DEFAULT_CAPACITY),
        };
        let mut header = String::new();
        header.push_str("#!AER-DAT2.0\r\n");
        header.push_str("# This is a raw AE data file - do not edit\r\n");
        header.push_str(
            "# Data format is int32 address, int32 timestamp (8 bytes total), repeated for each event\r\n",
        );
        header.push_str("# Timestamps tick is 1 us\r\n");
        header.push_str(&format!(
            "# created by evade {}\r\n",
            env!("CARGO_PKG_VERSION")
        ));
        header.push_str("# AEChip: ch.unizh.ini.jaer.chip.retina.DVS128\r\n");
        if let Some(src) = &options.source {
            let clean: String = src.chars().filter(|c| !c.is_control()).collect();
            header.push_str(&format!("# HardwareInterface: {clean}\r\n"));
        }
        header.push_str("#End Of ASCII Header\r\n");
        w.out
            .write_all(header.as_bytes())
            .map_err(|e| Error::io(path, e))?;
        Ok(w)
    }

    /// Specials that AEDAT 2.0 cannot hold and were left out.
    pub fn dropped_specials(&self) -> u64 {
        self.dropped
    }

    fn encode_event(&self, index: u64, e: &Event) -> Result<[u8; 8]> {
        if e.x > 127 || e.y > 127 {
            return Err(Error::Unwritable {
                path: self.path.clone(),
                index,
                reason: format!(
                    "pixel ({}, {}) is outside the DVS128's 128x128 array",
                    e.x, e.y
                ),
            });
        }
        let t = self.encode_time(index, e.t_us)?;
        let addr: u32 = ((127 - e.y as u32) << 8)
            | ((127 - e.x as u32) << 1)
            | if e.polarity.is_on() { 0 } else { 1 };
        Ok(record(addr, t))
    }

    fn encode_time(&self, index: u64, t_us: i64) -> Result<i32> {
        i32::try_from(t_us).map_err(|_| Error::Unwritable {
            path: self.path.clone(),
            index,
            reason: format!(
                "timestamp {t_us} us does not fit AEDAT 2.0's int32 \
                 (absolute Unix times do not; `evade convert --rebase` starts them at 0)"
            ),
        })
    }
}

fn record(addr: u32, t: i32) -> [u8; 8] {
    let a = addr.to_be_bytes();
    let t = t.to_be_bytes();
    [a[0], a[1], a[2], a[3], t[0], t[1], t[2], t[3]]
}

impl<W: Sink> EventWriter for Writer<W> {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.clear();
        let mut specials = batch.specials.iter().peekable();
        for e in &batch.events {
            while let Some(s) = specials.next_if(|s| s.t_us <= e.t_us) {
                self.push_special(&mut scratch, s)?;
            }
            let rec = self.encode_event(self.written, e)?;
            scratch.extend_from_slice(&rec);
            self.written += 1;
        }
        for s in specials {
            self.push_special(&mut scratch, s)?;
        }
        let r = self.out.write_all(&scratch);
        self.scratch = scratch;
        r.map_err(|e| Error::io(&self.path, e))
    }

    fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|e| Error::io(&self.path, e))
    }

    fn finish(self: Box<Self>) -> Result<()> {
        let path = self.path.clone();
        if self.dropped > 0 {
            tracing::warn!(
                "{}: {} special events have no AEDAT 2.0 form and were left out",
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

impl<W: Sink> Writer<W> {
    fn push_special(&mut self, scratch: &mut Vec<u8>, s: &SpecialEvent) -> Result<()> {
        let sync = match s.kind {
            SpecialKind::ExternalInput => true,
            SpecialKind::Trigger { source } => (1..=3).contains(&source),
            SpecialKind::TimestampReset => false,
        };
        if sync {
            let t = self.encode_time(self.written, s.t_us)?;
            scratch.extend_from_slice(&record(0x8000, t));
            self.written += 1;
        } else {
            self.dropped += 1;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::EventReader;
    use proptest::prelude::*;

    proptest! {
        /// The AVX2 kernel's path (`decode_dvs128` here), the blocked path and the plain loop
        /// agree: pixel records, sync events and bad addresses anywhere, across groups and
        /// block boundaries.
        #[test]
        fn fast_dvs128_decoder_agrees_with_the_plain_one(
            rs in proptest::collection::vec(
                (prop_oneof![200 => 0u32..0x8000, 2 => 0x8000u32..0x10000, 1 => any::<u32>()],
                 any::<u32>()),
                0..2500,
            ),
        ) {
            let b: Vec<u8> = rs.iter().flat_map(|&(a, t)| record(a, t as i32)).collect();
            let mut plain = EventBatch::default();
            let want = decode_dvs128_plain(&b, &mut plain).map_err(|e| (e.record, e.reason));
            for decode in [decode_dvs128, decode_dvs128_blocks] {
                let mut fast = EventBatch::default();
                let got = decode(&b, &mut fast).map_err(|e| (e.record, e.reason));
                prop_assert_eq!(&got, &want);
                prop_assert_eq!(&fast, &plain);
            }
        }
    }

    fn read_all(bytes: &[u8]) -> Result<EventBatch> {
        let mut r = Reader::new(bytes, Path::new("<mem>"))?;
        let mut all = EventBatch::default();
        let mut b = EventBatch::default();
        while r.read_batch(&mut b)? {
            all.events.extend_from_slice(&b.events);
            all.specials.extend_from_slice(&b.specials);
        }
        Ok(all)
    }

    fn file(records: &[(u32, i32)]) -> Vec<u8> {
        let mut v = b"#!AER-DAT2.0\r\n# AEChip: ch.unizh.ini.jaer.chip.retina.DVS128\r\n".to_vec();
        for &(a, t) in records {
            v.extend_from_slice(&record(a, t));
        }
        v
    }

    #[test]
    fn decodes_hand_built_dvs128_records() {
        // raw x = 5, raw y = 10, bit 0 = 0 (ON); then OFF at raw (0, 0); then a sync event.
        let on = (10u32 << 8) | (5 << 1);
        let bytes = file(&[(on, -7), (1, 3), (0x8000, 4)]);
        let b = read_all(&bytes).expect("decodes");
        assert_eq!(
            b.events,
            vec![
                Event::new(-7, 122, 117, Polarity::On),
                Event::new(3, 127, 127, Polarity::Off)
            ]
        );
        assert_eq!(
            b.specials,
            vec![SpecialEvent {
                t_us: 4,
                kind: SpecialKind::ExternalInput
            }]
        );
    }

    #[test]
    fn header_without_end_line_and_without_chip() {
        let mut bytes = b"#!AER-DAT2.0\r\n# no chip line\r\n".to_vec();
        bytes.extend_from_slice(&record(0, 1));
        let r = Reader::new(&bytes[..], Path::new("x")).expect("header");
        assert!(!r.header().has_end_line);
        assert_eq!(r.header().len, 30);
    }

    #[test]
    fn truncated_record_names_offset() {
        let mut bytes = file(&[(0, 1), (2, 3)]);
        let header_len = bytes.len() - 16;
        bytes.truncate(bytes.len() - 3);
        let err = read_all(&bytes).expect_err("truncated");
        let msg = err.to_string();
        assert!(
            msg.contains(&format!("at byte {}", header_len + 8)),
            "{msg}"
        );
    }

    #[test]
    fn garbage_after_header_names_offset() {
        let mut bytes = file(&[(0, 1)]);
        let at = bytes.len();
        bytes.extend_from_slice(b"garbage!");
        let msg = read_all(&bytes).expect_err("garbage").to_string();
        assert!(msg.contains(&format!("at byte {at}")), "{msg}");
    }

    #[test]
    fn davis_layout() {
        let mut v =
            b"#!AER-DAT2.0\r\n# AEChip: eu.seebetter.ini.chips.davis.DAVIS240C\r\n".to_vec();
        let dvs = (7u32 << 22) | (9 << 12) | (1 << 11);
        v.extend_from_slice(&record(dvs, 10));
        v.extend_from_slice(&record(0x8000_0000 | 5, 11));
        v.extend_from_slice(&record(1 << 10, 12));
        let mut r = Reader::new(&v[..], Path::new("d")).expect("header");
        let mut b = EventBatch::default();
        assert!(r.read_batch(&mut b).expect("reads"));
        assert_eq!(b.events, vec![Event::new(10, 230, 172, Polarity::On)]);
        assert_eq!(b.specials.len(), 1);
        assert_eq!(r.skipped(), 1);
        assert_eq!(r.info().geometry.map(|g| g.width), Some(240));
    }
}
