//! Room for a whole recording's events, backed by huge pages where the kernel offers them.
//!
//! Decoding a recording into memory is bound by filling fresh memory: with 4 KiB pages every
//! 4 KiB of events costs a page fault and the kernel's zeroing of that page. Linux's transparent
//! huge pages, when their mode is `madvise` (Debian's default), back only the ranges a process
//! asks for with `madvise(MADV_HUGEPAGE)`, one fault per 2 MiB. numpy asks for it on every array
//! of 4 MiB or more; [`reserve`] does the same for event vectors. Measured here (80 MB of
//! events, 5 M of 16 bytes): 37 ms to fill with 4 KiB pages, 7-12 ms with huge pages. The advice
//! changes only how the memory is backed, never its contents; where it is refused (another
//! kernel, THP off) the vector is as it would be without it.

use super::{EventReader, Format, StreamInfo};
use crate::error::Result;
use crate::event::EventBatch;

/// Below this many bytes the vector stays on ordinary pages (numpy's threshold).
const HUGE_FROM_BYTES: usize = 4 << 20;

/// `v.reserve(additional)`, and when that leaves a buffer of [`HUGE_FROM_BYTES`] or more, asks
/// the kernel to back its untouched tail with huge pages.
pub(crate) fn reserve<T>(v: &mut Vec<T>, additional: usize) {
    let before = v.capacity();
    v.reserve(additional);
    let bytes = v.capacity().saturating_mul(size_of::<T>());
    if v.capacity() != before && bytes >= HUGE_FROM_BYTES {
        advise_huge(v);
    }
}

/// Marks `v`'s whole allocation, widened to whole 4 KiB pages, for huge-page backing. The
/// whole of it rather than its aligned interior: a large allocation is its own mapping, and
/// advising all of that mapping keeps it one, so that growing it stays an `mremap` without a
/// copy (advising only a part splits the mapping, and the allocator then copies on growth).
#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
fn advise_huge<T>(v: &mut Vec<T>) {
    const PAGE: usize = 4096;
    let start = v.as_mut_ptr() as usize;
    let end = start + v.capacity() * size_of::<T>();
    let first = start / PAGE * PAGE;
    let last = end.next_multiple_of(PAGE);
    // SAFETY: [first, last) is the vector's allocation widened to the pages that hold it, all
    // mapped (the allocator hands out whole pages); MADV_HUGEPAGE changes only how those pages
    // are backed, never what they hold or who may touch them. Its result is ignored: a refusal
    // (THP off, an old kernel) leaves ordinary pages.
    unsafe {
        libc::madvise(
            first as *mut libc::c_void,
            last - first,
            libc::MADV_HUGEPAGE,
        );
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge<T>(_: &mut Vec<T>) {}

/// A file's reader whose [`EventReader::read_all`] first reserves room for the rest of the
/// file's events (estimated from its size), so that the events land in one huge-page-backed
/// allocation instead of one grown by doubling. The room left over is handed back afterwards.
pub(crate) struct Presized {
    inner: Box<dyn EventReader>,
    file_len: u64,
    bytes_per_event: u64,
}

impl Presized {
    /// Wraps `inner`, the reader of a `file_len`-byte file in `format`.
    pub(crate) fn new(inner: Box<dyn EventReader>, file_len: u64, format: Format) -> Self {
        Presized {
            inner,
            file_len,
            bytes_per_event: bytes_per_event(format),
        }
    }
}

/// The fewest file bytes one pixel event takes in `format`, or for the compressed and
/// vectorised formats a typical figure: the estimate only sizes a reservation, which the
/// vector outgrows (by doubling) if the file holds more events, and hands back if fewer.
fn bytes_per_event(format: Format) -> u64 {
    match format {
        Format::Aedat2 | Format::Dat => 8,
        Format::Evt2 => 4,
        // One 2-byte word per event, more for a lone event, less for vectors of them.
        Format::Evt3 => 2,
        // `t x y p` and a newline, each one character at least.
        Format::Text => 8,
        // A 16-byte event compressed 4:1 (LZ4 or zstd on event packets), or a 13-byte
        // dvs_msgs event.
        Format::Aedat4 | Format::Bag | Format::Mcap => 4,
    }
}

impl EventReader for Presized {
    fn info(&self) -> &StreamInfo {
        self.inner.info()
    }

    fn read_batch(&mut self, batch: &mut EventBatch) -> Result<bool> {
        self.inner.read_batch(batch)
    }

    fn read_all(&mut self, out: &mut EventBatch) -> Result<()> {
        let left = self.file_len.saturating_sub(self.inner.position());
        let estimate = usize::try_from(left / self.bytes_per_event).unwrap_or(usize::MAX);
        let capacity = out.events.capacity();
        let bytes = estimate.saturating_mul(size_of::<crate::event::Event>());
        // A refused reservation (more than the machine would lend) leaves the growth to the
        // reader.
        if bytes >= HUGE_FROM_BYTES && out.events.try_reserve(estimate).is_ok() {
            advise_huge(&mut out.events);
        }
        let r = self.inner.read_all(out);
        out.events.shrink_to(capacity.max(out.events.len()));
        r
    }

    fn position(&self) -> u64 {
        self.inner.position()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reserves_what_is_asked_and_keeps_the_contents() {
        let mut v: Vec<u64> = (0..1000).collect();
        reserve(&mut v, 1 << 20);
        assert!(v.capacity() >= 1000 + (1 << 20));
        assert!(v.iter().copied().eq(0..1000));
        v.extend(1000..(1 << 20));
        assert!(v.iter().copied().eq(0..(1 << 20)));
        // A small reservation on a big buffer reallocates nothing.
        let cap = v.capacity();
        reserve(&mut v, 1);
        assert_eq!(v.capacity(), cap);
    }

    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// A reader of `n` events, `position` bytes into its file, that records the room it was
    /// given.
    struct Counted {
        info: StreamInfo,
        n: usize,
        position: u64,
        room_at_start: Arc<AtomicUsize>,
    }

    impl EventReader for Counted {
        fn info(&self) -> &StreamInfo {
            &self.info
        }
        fn read_batch(&mut self, _: &mut EventBatch) -> Result<bool> {
            Ok(false)
        }
        fn read_all(&mut self, out: &mut EventBatch) -> Result<()> {
            let room = out.events.capacity() - out.events.len();
            self.room_at_start.store(room, Ordering::Relaxed);
            out.events.extend(
                (0..self.n)
                    .map(|i| crate::event::Event::new(i as i64, 1, 2, crate::event::Polarity::On)),
            );
            Ok(())
        }
        fn position(&self) -> u64 {
            self.position
        }
    }

    /// Reads `n` events through a [`Presized`] over a `file_len`-byte DAT file read `position`
    /// bytes into, into `out`; returns the room the reader was given.
    fn read_presized(n: usize, position: u64, file_len: u64, out: &mut EventBatch) -> usize {
        let room = Arc::new(AtomicUsize::new(0));
        let inner = Box::new(Counted {
            info: StreamInfo {
                format: Format::Dat,
                source: None,
                geometry: None,
            },
            n,
            position,
            room_at_start: room.clone(),
        });
        let mut p = Presized::new(inner, file_len, Format::Dat);
        p.read_all(out).expect("read_all");
        room.load(Ordering::Relaxed)
    }

    #[test]
    fn read_all_reserves_the_rest_of_the_file_and_hands_back_what_is_left() {
        // A 40 MiB DAT file, 1 MiB of it read already: room for 39 Mi / 8 events up front.
        let mut out = EventBatch::default();
        let room = read_presized(1000, 1 << 20, 40 << 20, &mut out);
        assert_eq!(room, (39 << 20) / 8);
        assert_eq!(out.events.len(), 1000);
        assert!(out.events.iter().map(|e| e.t_us).eq(0..1000));
        assert!(out.events.capacity() < 2000, "{}", out.events.capacity());
        // The caller's own room is kept; a small file reserves nothing more.
        let mut out = EventBatch::with_capacity(5000);
        assert_eq!(read_presized(1000, 0, 4096, &mut out), 5000);
        assert!(out.events.capacity() >= 5000);
    }

    #[test]
    fn an_impossible_estimate_reserves_nothing_and_reads_on() {
        let mut out = EventBatch::default();
        assert_eq!(read_presized(3, 0, u64::MAX, &mut out), 0);
        assert_eq!(out.events.len(), 3);
    }

    /// AnonHugePages (kB) of the mapping of this process that holds `addr`.
    #[cfg(target_os = "linux")]
    fn huge_kb_at(addr: usize) -> u64 {
        let smaps = std::fs::read_to_string("/proc/self/smaps").expect("/proc/self/smaps");
        let mut inside = false;
        for line in smaps.lines() {
            let range = line
                .split_whitespace()
                .next()
                .and_then(|r| r.split_once('-'));
            if let Some((a, b)) = range {
                if let (Ok(a), Ok(b)) = (usize::from_str_radix(a, 16), usize::from_str_radix(b, 16))
                {
                    inside = (a..b).contains(&addr);
                    continue;
                }
            }
            if let Some(kb) = line.strip_prefix("AnonHugePages:").filter(|_| inside) {
                return kb
                    .trim()
                    .trim_end_matches("kB")
                    .trim()
                    .parse()
                    .expect("a kB figure");
            }
        }
        panic!("no mapping holds {addr:#x}")
    }

    /// On Linux with THP in `madvise` or `always` mode, the advised buffer is huge-page backed
    /// once filled; with THP in `madvise` mode, an unadvised one of the same size is not (so the
    /// check can fail).
    #[cfg(target_os = "linux")]
    #[test]
    fn a_big_buffer_is_huge_page_backed_where_the_kernel_offers_it() {
        let mode = std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/enabled")
            .expect("THP mode");
        let mut v: Vec<u64> = Vec::new();
        reserve(&mut v, 8 << 20); // 64 MiB
        v.extend(0..(8u64 << 20));
        let advised = huge_kb_at(v.as_ptr() as usize + (32 << 20));
        assert_eq!(v[12345], 12345);
        if mode.contains("[madvise]") || mode.contains("[always]") {
            assert!(
                advised > 0,
                "THP is {mode:?} but the buffer got no huge page"
            );
        }
        if mode.contains("[madvise]") {
            let mut plain: Vec<u64> = Vec::with_capacity(8 << 20);
            plain.extend(0..(8u64 << 20));
            assert_eq!(huge_kb_at(plain.as_ptr() as usize + (32 << 20)), 0);
        }
    }
}
