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

use std::fs::File;
use std::path::PathBuf;
use std::sync::Arc;

use super::mapped::Mapping;
use super::{EventReader, Format, StreamInfo};
use crate::error::{Error, Result};
use crate::event::EventBatch;

/// Below this many bytes the vector stays on ordinary pages (numpy's threshold).
const HUGE_FROM_BYTES: usize = 4 << 20;

/// Below this many bytes left to read, [`Presized::read_all`] reads the file rather than map
/// it: the copy saved is smaller than the mapping's set-up.
const MAP_FROM_BYTES: u64 = 1 << 20;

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

/// Marks `v`'s whole allocation, widened to whole pages, for huge-page backing. The whole of it
/// rather than its aligned interior: a large allocation is a mapping of its own, and advising
/// all of that mapping keeps it one, so that growing it stays an `mremap` without a copy
/// (advising only a part splits the mapping, and glibc then copies the buffer on growth). The
/// end is widened by the allocator's bookkeeping too (glibc's mapped chunk runs up to 8 bytes
/// past the buffer, which can be one more page).
#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
fn advise_huge<T>(v: &mut Vec<T>) {
    let page = super::mapped::page_size();
    let start = v.as_mut_ptr() as usize;
    let end = start + v.capacity() * size_of::<T>() + 2 * size_of::<usize>();
    let first = start / page * page;
    let last = end.next_multiple_of(page);
    // SAFETY: madvise reads and writes no memory of this process: MADV_HUGEPAGE changes only
    // how the pages of [first, last) are backed, never what they hold or who may touch them.
    // The range is the vector's allocation widened to whole pages and the allocator's
    // bookkeeping; a page of it that is not mapped is skipped (ENOMEM), and one that belongs
    // to another heap object is only backed differently. The result is ignored: a refusal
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

/// A reader that can be switched to a [`Mapping`] of its file.
pub(crate) trait Bulk: EventReader {
    /// Whether [`Bulk::map_rest`] would take a mapping (the default: no).
    fn takes_map(&self) -> bool {
        false
    }

    /// Reads the rest of the stream from `map`, a mapping of the file this reader reads from
    /// its first byte on, holding the reader's [`EventReader::position`]. Returns whether it
    /// did; a reader that cannot keeps reading the file (the default).
    fn map_rest(&mut self, _map: Arc<Mapping>) -> bool {
        false
    }
}

/// A file's reader whose [`EventReader::read_all`] reads the rest of the file through a
/// [`Mapping`] where the reader can (no copy out of the page cache), and first reserves room for
/// the rest of the file's events (estimated from its size), so that the events land in one
/// huge-page-backed allocation instead of one grown by doubling. The room left over is handed
/// back afterwards. A file that shrinks under the mapping is an error, and what was read from
/// it is taken back out of the batch.
pub(crate) struct Presized {
    inner: Box<dyn Bulk>,
    file: File,
    path: PathBuf,
    file_len: u64,
    bytes_per_event: u64,
    map: Option<Arc<Mapping>>,
}

impl Presized {
    /// Wraps `inner`, the reader of `file` (a handle of its own on it), `file_len` bytes long
    /// and named `path`, in `format`.
    pub(crate) fn new(
        inner: Box<dyn Bulk>,
        file: File,
        path: PathBuf,
        file_len: u64,
        format: Format,
    ) -> Self {
        Presized {
            inner,
            file,
            path,
            file_len,
            bytes_per_event: bytes_per_event(format),
            map: None,
        }
    }

    /// Maps the file for the rest of `inner`'s reading if enough of it is left and the reader
    /// takes a mapping.
    fn map_rest(&mut self) {
        if self.map.is_some() || !self.inner.takes_map() {
            return;
        }
        let Ok(len) = self.file.metadata().map(|m| m.len()) else {
            return;
        };
        let from = self.inner.position();
        if len.saturating_sub(from) < MAP_FROM_BYTES {
            return;
        }
        // SAFETY: a recording being read, which nothing writes in place (Mapping::new's
        // contract); a shrink is caught by `shrank`.
        #[allow(unsafe_code)]
        let map = unsafe { Mapping::new(&self.file, from, len) };
        if let Some(map) = map
            && self.inner.map_rest(Arc::clone(&map))
        {
            self.map = Some(map);
        }
    }

    /// Whether the file shrank under the mapping (or its pages could not be read): a read of
    /// it faulted, or the file is now shorter than what was mapped (the tail of the page that
    /// holds the new end reads as zeros without a fault).
    fn shrank(&self) -> bool {
        self.map.as_ref().is_some_and(|m| {
            m.faulted() || self.file.metadata().map_or(true, |md| md.len() < m.end())
        })
    }

    /// The error for a file that shrank under its mapping: what was decoded from its zeros is
    /// not the file's.
    fn shrank_error(&self) -> Error {
        Error::io(
            &self.path,
            std::io::Error::new(
                std::io::ErrorKind::UnexpectedEof,
                "the file shrank, or could not be read, while it was mapped",
            ),
        )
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
        let r = self.inner.read_batch(batch);
        if self.shrank() {
            batch.clear();
            return Err(self.shrank_error());
        }
        r
    }

    fn read_all(&mut self, out: &mut EventBatch) -> Result<()> {
        let before = (out.events.len(), out.specials.len());
        self.map_rest();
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
        if self.shrank() {
            out.events.truncate(before.0);
            out.specials.truncate(before.1);
            out.events.shrink_to(capacity);
            return Err(self.shrank_error());
        }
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

    impl Bulk for Counted {}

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
        let file = tempfile::tempfile().expect("temp file");
        let mut p = Presized::new(inner, file, "counted.dat".into(), file_len, Format::Dat);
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

    /// A reader of a file that, once handed its mapping, cuts the file to `keep` bytes (when
    /// given): the shrink happens under the mapping, deterministically.
    struct ShrinksWhenMapped {
        inner: Box<dyn Bulk>,
        file: File,
        keep: Option<u64>,
    }

    impl EventReader for ShrinksWhenMapped {
        fn info(&self) -> &StreamInfo {
            self.inner.info()
        }
        fn read_batch(&mut self, b: &mut EventBatch) -> Result<bool> {
            self.inner.read_batch(b)
        }
        fn read_all(&mut self, out: &mut EventBatch) -> Result<()> {
            self.inner.read_all(out)
        }
        fn position(&self) -> u64 {
            self.inner.position()
        }
    }

    impl Bulk for ShrinksWhenMapped {
        fn takes_map(&self) -> bool {
            self.inner.takes_map()
        }
        fn map_rest(&mut self, map: Arc<Mapping>) -> bool {
            let mapped = self.inner.map_rest(map);
            if let Some(keep) = self.keep {
                self.file.set_len(keep).expect("truncate");
            }
            mapped
        }
    }

    /// A `format` file of 800,000 events (through evade's writer) in `dir`; returns its path
    /// and length.
    fn written(dir: &std::path::Path, format: Format) -> (PathBuf, u64) {
        use crate::event::{Event, Polarity};
        let path = dir.join(format!("shrinks.{}", format.extension()));
        let opts = super::super::WriteOptions {
            source: Some("DVS128".into()),
            geometry: Some(crate::recording::Geometry::DVS128),
        };
        let mut w = super::super::create(&path, format, &opts).expect("create");
        let mut b = EventBatch::default();
        b.events
            .extend((0..800_000).map(|i| Event::new(1000 + i, (i % 128) as u16, 5, Polarity::On)));
        w.write_batch(&b).expect("write");
        w.finish().expect("finish");
        let len = std::fs::metadata(&path).expect("stat").len();
        (path, len)
    }

    /// Reads the file at `path` (`len` bytes, in `format`) whole through [`Presized`] as
    /// `open_with` builds it, after `first` batches, the file cut to `keep` bytes once it is
    /// mapped; returns whether it was mapped, the result, the events read whole (after one
    /// that was in the batch before) and how many the first batches held.
    fn read_shrinking(
        path: &std::path::Path,
        len: u64,
        format: Format,
        first: usize,
        keep: Option<u64>,
    ) -> (bool, Result<()>, EventBatch, usize) {
        let mut input = super::super::Input::open(path).expect("open");
        let mut head = vec![0u8; super::super::PEEK];
        let n = super::super::read_up_to(&mut input, &mut head).expect("head");
        head.truncate(n);
        let file = File::open(path).expect("open");
        let inner = super::super::open_format(format, input, head, path, None, &Default::default())
            .expect("header");
        let inner = ShrinksWhenMapped {
            inner,
            file: std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .expect("open for writing"),
            keep,
        };
        let mut p = Presized::new(Box::new(inner), file, path.into(), len, format);
        let mut batch = EventBatch::default();
        let mut skipped = 0;
        for _ in 0..first {
            assert!(p.read_batch(&mut batch).expect("a first batch"));
            skipped += batch.events.len();
        }
        let mut out = EventBatch::default();
        out.events.push(crate::event::Event::new(
            -1,
            0,
            0,
            crate::event::Polarity::Off,
        ));
        let r = p.read_all(&mut out);
        (p.map.is_some(), r, out, skipped)
    }

    /// The formats whose readers take a mapping.
    const MAPPED: [Format; 6] = [
        Format::Dat,
        Format::Aedat2,
        Format::Aedat4,
        Format::Evt2,
        Format::Evt3,
        Format::Text,
    ];

    #[cfg(target_os = "linux")]
    #[test]
    fn a_big_file_is_read_whole_through_a_mapping_from_where_the_reader_is() {
        let dir = tempfile::tempdir().expect("tempdir");
        for format in MAPPED {
            let (path, len) = written(dir.path(), format);
            for first in [0, 3] {
                let (mapped, r, out, skipped) = read_shrinking(&path, len, format, first, None);
                assert!(mapped, "{format}: a {len}-byte file is mapped");
                r.expect("reads");
                assert!(first == 0 || skipped > 0);
                let times: Vec<i64> = out.events[1..].iter().map(|e| e.t_us).collect();
                let want: Vec<i64> = (1000 + skipped as i64..1000 + 800_000).collect();
                assert!(times == want, "{format}, after {first} batches");
            }
        }
    }

    #[test]
    fn bags_and_mcap_files_are_not_mapped() {
        let dir = tempfile::tempdir().expect("tempdir");
        for format in [Format::Bag, Format::Mcap] {
            let (path, len) = written(dir.path(), format);
            let (mapped, r, out, _) = read_shrinking(&path, len, format, 0, None);
            assert!(!mapped, "{format}");
            r.expect("reads");
            assert_eq!(out.events.len(), 1 + 800_000);
        }
    }

    /// Without the fault handler of `recording::mapped`, this kills the test process with
    /// SIGBUS; with it, the shrink is an error naming the file, whichever page the new end is
    /// in (the one of the old end too, where nothing faults), and the batch is as before.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_file_that_shrinks_under_the_mapping_is_an_error_not_a_crash() {
        let dir = tempfile::tempdir().expect("tempdir");
        for format in MAPPED {
            let cuts: [fn(u64) -> u64; 5] = [
                |_| 0,
                |_| 4096,
                |_| 1 << 20,
                |len| len / 2 + 5,
                |len| len - 3,
            ];
            for cut in cuts {
                // Written afresh for each cut: the last cut shrank it.
                let (path, len) = written(dir.path(), format);
                let keep = cut(len);
                let (mapped, r, out, _) = read_shrinking(&path, len, format, 1, Some(keep));
                assert!(mapped, "{format}");
                let err = r.expect_err("the file shrank").to_string();
                assert!(
                    err.contains("shrinks.") && err.contains("shrank, or could not be read"),
                    "{format} cut to {keep}: {err}"
                );
                assert_eq!(
                    out.events.len(),
                    1,
                    "{format} cut to {keep}: the batch as before"
                );
                assert!(out.specials.is_empty());
            }
        }
    }

    /// The mapping of this process that holds `addr`: its range, its `AnonHugePages` (kB) and
    /// its `VmFlags` (from `/proc/self/smaps`).
    #[cfg(target_os = "linux")]
    fn mapping_at(addr: usize) -> (std::ops::Range<usize>, u64, String) {
        let smaps = std::fs::read_to_string("/proc/self/smaps").expect("/proc/self/smaps");
        let mut found: Option<(std::ops::Range<usize>, u64)> = None;
        for line in smaps.lines() {
            let range = line
                .split_whitespace()
                .next()
                .and_then(|r| r.split_once('-'));
            if let Some((a, b)) = range {
                if let (Ok(a), Ok(b)) = (usize::from_str_radix(a, 16), usize::from_str_radix(b, 16))
                {
                    if let Some((r, kb)) = found.take() {
                        panic!("no VmFlags line for {r:x?} ({kb} kB)");
                    }
                    found = (a..b).contains(&addr).then_some((a..b, 0));
                    continue;
                }
            }
            if let Some((_, kb)) = found.as_mut() {
                if let Some(v) = line.strip_prefix("AnonHugePages:") {
                    *kb = v
                        .trim()
                        .trim_end_matches("kB")
                        .trim()
                        .parse()
                        .expect("a kB figure");
                }
            }
            if let Some(flags) = line.strip_prefix("VmFlags:") {
                if let Some((r, kb)) = found.take() {
                    return (r, kb, flags.to_string());
                }
            }
        }
        panic!("no mapping holds {addr:#x}")
    }

    /// The kernel's THP mode. A kernel without THP (no mode file) fails the tests that need it
    /// loudly rather than passing them unchecked: evade's CI machines have it.
    #[cfg(target_os = "linux")]
    fn thp_mode() -> String {
        std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/enabled")
            .expect("this kernel has no transparent huge pages, which this test needs")
    }

    /// With THP in `madvise` or `always` mode, the advised buffer is huge-page backed once
    /// filled; in `madvise` mode an unadvised one of the same size is not, unless glibc's
    /// `malloc.hugetlb` tunable advises it (so the check can fail).
    #[cfg(target_os = "linux")]
    #[test]
    fn a_big_buffer_is_huge_page_backed_where_the_kernel_offers_it() {
        let mode = thp_mode();
        let mut v: Vec<u64> = Vec::new();
        reserve(&mut v, 8 << 20); // 64 MiB
        v.extend(0..(8u64 << 20));
        let (_, advised, flags) = mapping_at(v.as_ptr() as usize + (32 << 20));
        assert!(v.iter().copied().eq(0..(8u64 << 20)));
        if mode.contains("[madvise]") || mode.contains("[always]") {
            assert!(
                flags.split_whitespace().any(|f| f == "hg"),
                "not advised: {flags}"
            );
            assert!(
                advised > 0,
                "THP is {mode:?} but the buffer got no huge page"
            );
        }
        let tunable = std::env::var("GLIBC_TUNABLES").is_ok_and(|t| t.contains("hugetlb"));
        if mode.contains("[madvise]") && !tunable {
            let mut plain: Vec<u64> = Vec::with_capacity(8 << 20);
            plain.extend(0..(8u64 << 20));
            assert_eq!(mapping_at(plain.as_ptr() as usize + (32 << 20)).1, 0);
        }
    }

    /// The whole of glibc's mapped chunk is advised, so its mapping stays one (growing it is
    /// then an `mremap`, not a copy), including when the chunk's bookkeeping spills onto one
    /// more page than the buffer needs (a buffer ending 16 bytes short of a page boundary).
    /// In a child process: glibc serves these sizes from a mapping of their own only while its
    /// mmap threshold is at its start, and other tests' frees of big buffers raise it.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    fn the_whole_mapping_is_advised_whatever_the_buffer_size() {
        use super::super::mapped::{assert_child_done, in_child};
        assert_child_done(in_child(
            "recording::bulk::tests::the_whole_mapping_is_advised_whatever_the_buffer_size",
            || {
                thp_mode();
                for cap in [524_286usize, 524_287, 524_288, 600_001] {
                    let mut v: Vec<[u64; 2]> = Vec::new();
                    reserve(&mut v, cap);
                    let start = v.as_ptr() as usize;
                    let end = start + v.capacity() * 16;
                    let (range, _, flags) = mapping_at(start);
                    assert!(
                        flags.split_whitespace().any(|f| f == "hg"),
                        "cap {cap}: {flags}"
                    );
                    // glibc's chunk: 16 bytes of header before the buffer, its size rounded up to
                    // whole pages with 8 bytes of bookkeeping.
                    let chunk_end = (end + 8).next_multiple_of(4096);
                    assert!(
                        range.start <= start - 16 && range.end >= chunk_end,
                        "cap {cap}: mapping {range:x?} split off part of the chunk ending at {chunk_end:#x}"
                    );
                }
            },
        ));
    }
}
