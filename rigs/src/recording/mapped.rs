//! A recording file mapped into memory, read without a copy, and safe against the file
//! shrinking under the map.
//!
//! Reading a file with `read()` copies it from the page cache into the reader's buffer: for a
//! 40 MB DAT file that copy (3.6-4.3 ms here) is half of decoding it into memory. A mapping
//! lets the decoder read the page cache itself. Its one hazard is a file truncated while it is
//! mapped: touching a page past the new end raises `SIGBUS`, which kills the process.
//! [`Mapping`] guards against that. A process-wide `SIGBUS` handler, installed the first time a
//! file is mapped, looks the faulting address up among the live mappings. When a kernel fault
//! lies in one, the handler puts zero-filled anonymous memory over the rest of that mapping
//! (one `mmap(MAP_FIXED)`, so the faulting read resumes and reads zeros), and marks the mapping
//! [faulted](Mapping::faulted). Bytes of the page that holds the new end, past it, read as
//! zeros without a fault; [`Mapping::end`] against the file's length then tells. The reader
//! reports either as an error naming the file instead of trusting the zeros. Any other `SIGBUS`
//! goes to the action that was installed before (Rust's own stack-overflow handler, or the
//! default action, which kills the process as it would have without this module). A mapping is
//! made only while the handler is still the process's `SIGBUS` action: after anything replaced
//! it, files are read with `read()`.
//!
//! Where a mapping cannot be made (another OS, all 64 slots of the handler's table in use, a
//! refused `mmap`), the readers fall back to `read()`.

use std::fs::File;
use std::sync::Arc;

#[cfg(target_os = "linux")]
pub(crate) use imp::page_size;

/// How many files may be mapped at once; a further one is read with `read()`.
#[cfg(target_os = "linux")]
const SLOTS: usize = 64;

/// A read-only, private mapping of a file from byte [`Mapping::base`] to [`Mapping::end`],
/// unmapped on drop.
pub(crate) struct Mapping {
    ptr: *const u8,
    len: usize,
    base: u64,
    #[cfg(target_os = "linux")]
    slot: usize,
}

// SAFETY: the mapping is read-only memory owned by this value; reading it from any thread is
// as safe as reading a `&[u8]` (under `Mapping::new`'s contract), and the fault bookkeeping is
// atomic.
#[allow(unsafe_code)]
unsafe impl Send for Mapping {}
// SAFETY: as for Send: shared access only reads.
#[allow(unsafe_code)]
unsafe impl Sync for Mapping {}

impl Mapping {
    /// Maps `file` from byte `from` (rounded down to a page) to byte `end` (its length now), or
    /// `None` where that cannot be done (the caller then reads the file).
    ///
    /// # Safety
    ///
    /// [`Mapping::bytes`] hands out a `&[u8]` of the file's pages, which Rust takes to be
    /// immutable for as long as it is borrowed. A private mapping is no snapshot: a write to the
    /// file while it is mapped (by this process or another) shows through, and that breaks the
    /// borrow's promise. The caller must only map files that nothing writes in place while they
    /// are read, which is what a recording being read is (the same contract as memmap2's
    /// `Mmap::map`). A file that shrinks is no breach: the handler replaces the pages it loses
    /// with zeros before any read of them completes, and [`Mapping::faulted`] says so.
    #[allow(unsafe_code)]
    pub(crate) unsafe fn new(file: &File, from: u64, end: u64) -> Option<Arc<Mapping>> {
        imp::map(file, from, end).map(Arc::new)
    }

    /// The mapped bytes, the file's from [`Mapping::base`] on. Pages that a shrink took away read
    /// as zeros; check [`Mapping::faulted`] and [`Mapping::end`] before trusting what was
    /// decoded from them.
    pub(crate) fn bytes(&self) -> &[u8] {
        // SAFETY: ptr..ptr+len is mapped readable for as long as self lives (imp::map), and
        // under `Mapping::new`'s contract nothing writes the file in place; the fault handler
        // only puts zeros where the kernel can no longer provide the file's pages.
        #[allow(unsafe_code)]
        unsafe {
            std::slice::from_raw_parts(self.ptr, self.len)
        }
    }

    /// The file offset of `bytes()[0]`.
    pub(crate) fn base(&self) -> u64 {
        self.base
    }

    /// The file offset just past the mapped bytes: the file's length when it was mapped.
    pub(crate) fn end(&self) -> u64 {
        self.base + self.len as u64
    }

    /// Whether a read of the mapping faulted (the file shrank, or its pages could not be read),
    /// so that some of [`Mapping::bytes`] read as zeros instead of the file's contents.
    pub(crate) fn faulted(&self) -> bool {
        imp::faulted(self)
    }
}

impl Drop for Mapping {
    fn drop(&mut self) {
        imp::unmap(self);
    }
}

#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
mod imp {
    use std::fs::File;
    use std::os::fd::AsRawFd;
    use std::sync::OnceLock;
    use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

    use super::{Mapping, SLOTS};

    /// One live mapping's address range, for the fault handler.
    struct Slot {
        /// The slot's state (FREE, CLAIMED: being set up or torn down, the handler ignores it;
        /// or LIVE) in the low two bits, and above them a generation counted up at every claim,
        /// so that the handler can tell a range it read from a slot reused meanwhile.
        state: AtomicU64,
        start: AtomicUsize,
        end: AtomicUsize,
        faulted: AtomicBool,
    }

    const FREE: u64 = 0;
    const CLAIMED: u64 = 1;
    const LIVE: u64 = 2;
    const STATE: u64 = 3;

    #[allow(clippy::declare_interior_mutable_const)]
    const EMPTY: Slot = Slot {
        state: AtomicU64::new(FREE),
        start: AtomicUsize::new(0),
        end: AtomicUsize::new(0),
        faulted: AtomicBool::new(false),
    };

    static TABLE: [Slot; SLOTS] = [EMPTY; SLOTS];

    /// The SIGBUS action that was installed before ours, for signals that are not ours.
    static PREVIOUS: OnceLock<libc::sigaction> = OnceLock::new();
    /// Whether our handler was installed.
    static INSTALLED: OnceLock<bool> = OnceLock::new();
    /// The page size once [`page_size`] has read it (0 before), which it does before the
    /// handler is installed (the handler calls nothing that is not async-signal-safe).
    static PAGE: AtomicUsize = AtomicUsize::new(0);

    /// The page size (`sysconf`; 4096 if it gives nothing usable), read once.
    pub(crate) fn page_size() -> usize {
        match PAGE.load(Ordering::Relaxed) {
            0 => {
                // SAFETY: sysconf only reads a system constant.
                let page = usize::try_from(unsafe { libc::sysconf(libc::_SC_PAGESIZE) })
                    .ok()
                    .filter(|p| p.is_power_of_two())
                    .unwrap_or(4096);
                PAGE.store(page, Ordering::Relaxed);
                page
            }
            page => page,
        }
    }

    pub(super) fn map(file: &File, from: u64, end: u64) -> Option<Mapping> {
        if !*INSTALLED.get_or_init(install) || !still_ours() {
            return None;
        }
        let page = page_size() as u64;
        let base = from.min(end) / page * page;
        let len = usize::try_from(end - base).ok().filter(|&l| l > 0)?;
        let offset = libc::off_t::try_from(base).ok()?;
        let slot = claim()?;
        let s = &TABLE[slot];
        // SAFETY: a fresh private read-only mapping of a file descriptor we hold; the kernel
        // picks the address, so no memory of the process is touched. MAP_POPULATE maps every
        // page at once (0.3-0.4 ms less than a fault per 16 pages on a 40 MB file here).
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ,
                libc::MAP_PRIVATE | libc::MAP_POPULATE,
                file.as_raw_fd(),
                offset,
            )
        };
        let generation = s.state.load(Ordering::Relaxed) & !STATE;
        if ptr == libc::MAP_FAILED {
            s.state.store(generation | FREE, Ordering::Release);
            return None;
        }
        s.start.store(ptr as usize, Ordering::Relaxed);
        s.end.store(ptr as usize + len, Ordering::Relaxed);
        s.faulted.store(false, Ordering::Relaxed);
        s.state.store(generation | LIVE, Ordering::Release);
        Some(Mapping {
            ptr: ptr as *const u8,
            len,
            base,
            slot,
        })
    }

    pub(super) fn faulted(m: &Mapping) -> bool {
        TABLE[m.slot].faulted.load(Ordering::Acquire)
    }

    pub(super) fn unmap(m: &Mapping) {
        let s = &TABLE[m.slot];
        let generation = s.state.load(Ordering::Relaxed) & !STATE;
        s.state.store(generation | CLAIMED, Ordering::Release);
        // SAFETY: the range is this value's own mapping (with whatever zero pages the handler
        // put over part of it), and the value is being dropped, so nothing borrows it.
        unsafe {
            libc::munmap(m.ptr as *mut libc::c_void, m.len);
        }
        s.state.store(generation | FREE, Ordering::Release);
    }

    /// Claims a free slot (CLAIMED, the next generation).
    fn claim() -> Option<usize> {
        TABLE.iter().position(|s| {
            let now = s.state.load(Ordering::Relaxed);
            now & STATE == FREE
                && s.state
                    .compare_exchange(
                        now,
                        (now & !STATE).wrapping_add(STATE + 1) | CLAIMED,
                        Ordering::Acquire,
                        Ordering::Relaxed,
                    )
                    .is_ok()
        })
    }

    /// Installs [`on_sigbus`], keeping the action it replaces; false if that fails.
    fn install() -> bool {
        page_size();
        // SAFETY: zeroed sigactions are valid values to fill in; sigemptyset initialises the
        // mask; sigaction with valid pointers reads the current action, then replaces it.
        unsafe {
            let mut old: libc::sigaction = std::mem::zeroed();
            if libc::sigaction(libc::SIGBUS, std::ptr::null(), &mut old) != 0 {
                return false;
            }
            let _ = PREVIOUS.set(old);
            let mut ours: libc::sigaction = std::mem::zeroed();
            ours.sa_sigaction = on_sigbus as *const () as usize;
            ours.sa_flags = libc::SA_SIGINFO | libc::SA_ONSTACK;
            libc::sigemptyset(&mut ours.sa_mask);
            libc::sigaction(libc::SIGBUS, &ours, std::ptr::null_mut()) == 0
        }
    }

    /// Whether [`on_sigbus`] is still the process's SIGBUS action: anything may have replaced
    /// it since (another library, or Rust's stack-overflow handler restoring the default after
    /// a SIGBUS sent to the process, which we forward to it).
    fn still_ours() -> bool {
        // SAFETY: reads the current action into a zeroed value.
        unsafe {
            let mut now: libc::sigaction = std::mem::zeroed();
            libc::sigaction(libc::SIGBUS, std::ptr::null(), &mut now) == 0
                && now.sa_sigaction == on_sigbus as *const () as usize
        }
    }

    /// The SIGBUS handler: a kernel fault in a live mapping gets zeros over the rest of it and
    /// marks it; any other signal goes to the previous action. Calls only atomics, `mmap` and
    /// `sigaction` (system calls), and keeps `errno`.
    extern "C" fn on_sigbus(sig: libc::c_int, info: *mut libc::siginfo_t, ctx: *mut libc::c_void) {
        // SAFETY: errno is this thread's; the kernel passes a valid siginfo to a SA_SIGINFO
        // handler.
        let (errno, code, addr) = unsafe {
            (
                *libc::__errno_location(),
                (*info).si_code,
                (*info).si_addr() as usize,
            )
        };
        // A signal sent by a process (kill, raise) has a code of 0 or less and no address.
        if code > 0 && mend(addr) {
            // SAFETY: as above.
            unsafe { *libc::__errno_location() = errno };
            return;
        }
        forward(sig, info, ctx);
        // SAFETY: as above.
        unsafe { *libc::__errno_location() = errno };
    }

    /// Puts zeros over the rest of the live mapping that holds `addr` and marks it; false if
    /// no live mapping holds it (or the zeros could not be mapped).
    fn mend(addr: usize) -> bool {
        for s in &TABLE {
            let before = s.state.load(Ordering::Acquire);
            if before & STATE != LIVE {
                continue;
            }
            let (start, end) = (
                s.start.load(Ordering::Relaxed),
                s.end.load(Ordering::Relaxed),
            );
            if s.state.load(Ordering::Acquire) != before || !(start..end).contains(&addr) {
                continue;
            }
            let page = addr & !(PAGE.load(Ordering::Relaxed) - 1);
            // SAFETY: replaces [page, end), the rest of one of our own read-only mappings (the
            // slot's generation unchanged around reading its range), with zero-filled
            // anonymous memory, read-only as before. Nothing else lives in that range.
            let r = unsafe {
                libc::mmap(
                    page as *mut libc::c_void,
                    end - page,
                    libc::PROT_READ,
                    libc::MAP_PRIVATE | libc::MAP_ANONYMOUS | libc::MAP_FIXED,
                    -1,
                    0,
                )
            };
            if r == libc::MAP_FAILED {
                return false;
            }
            s.faulted.store(true, Ordering::Release);
            return true;
        }
        false
    }

    /// Hands a signal that is not ours (or a fault we could not mend) to the previous action:
    /// its handler if it had one, else that action is restored and, for a fault, the faulting
    /// instruction runs again under it (the default kills the process).
    fn forward(sig: libc::c_int, info: *mut libc::siginfo_t, ctx: *mut libc::c_void) {
        let Some(old) = PREVIOUS.get() else {
            // SAFETY: installs the default action for `sig`.
            unsafe {
                libc::signal(sig, libc::SIG_DFL);
            }
            return;
        };
        let h = old.sa_sigaction;
        if h == libc::SIG_DFL || h == libc::SIG_IGN {
            // SAFETY: reinstalls the action that was there before ours.
            unsafe {
                libc::sigaction(sig, old, std::ptr::null_mut());
            }
        } else if old.sa_flags & libc::SA_SIGINFO != 0 {
            // SAFETY: a SA_SIGINFO handler takes exactly these three arguments.
            let f: extern "C" fn(libc::c_int, *mut libc::siginfo_t, *mut libc::c_void) =
                unsafe { std::mem::transmute(h) };
            f(sig, info, ctx);
        } else {
            // SAFETY: a plain handler takes the signal number.
            let f: extern "C" fn(libc::c_int) = unsafe { std::mem::transmute(h) };
            f(sig);
        }
    }
}

#[cfg(not(target_os = "linux"))]
mod imp {
    use std::fs::File;

    use super::Mapping;

    pub(super) fn map(_: &File, _: u64, _: u64) -> Option<Mapping> {
        None
    }

    pub(super) fn faulted(_: &Mapping) -> bool {
        false
    }

    pub(super) fn unmap(_: &Mapping) {}
}

/// For tests of process-wide state (signal actions, the slot table, glibc's mmap threshold,
/// which other tests' frees move): runs `body` in a child process of this test binary that runs
/// only the test `name`, the caller. In the child, `body` runs and the child exits 0 after
/// printing [`CHILD_DONE`]; in the parent, returns the child's status and standard output.
#[cfg(test)]
pub(crate) fn in_child(name: &str, body: impl FnOnce()) -> (std::process::ExitStatus, String) {
    const CHILD: &str = "EVADE_TEST_CHILD";
    if std::env::var_os(CHILD).is_some_and(|v| v == name) {
        body();
        println!("{CHILD_DONE}");
        std::process::exit(0);
    }
    let out = std::process::Command::new(std::env::current_exe().expect("test binary"))
        .args(["--exact", name, "--nocapture", "--test-threads=1"])
        .env(CHILD, name)
        .output()
        .expect("runs the child");
    (
        out.status,
        String::from_utf8_lossy(&out.stdout).into_owned(),
    )
}

/// What a child of [`in_child`] prints once its body has run to the end.
#[cfg(test)]
pub(crate) const CHILD_DONE: &str = "child done";

/// Asserts that a child of [`in_child`] ran its body to the end and exited 0.
#[cfg(test)]
pub(crate) fn assert_child_done((status, out): (std::process::ExitStatus, String)) {
    assert!(
        status.success() && out.contains(CHILD_DONE),
        "{status:?}\n{out}"
    );
}

#[cfg(all(test, target_os = "linux"))]
#[allow(unsafe_code)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::os::unix::process::ExitStatusExt;

    fn file_of(pages: usize) -> (tempfile::NamedTempFile, Vec<u8>) {
        let bytes: Vec<u8> = (0..pages * 4096).map(|i| (i % 251 + 1) as u8).collect();
        let mut f = tempfile::NamedTempFile::new().expect("temp file");
        f.write_all(&bytes).expect("write");
        f.flush().expect("flush");
        (f, bytes)
    }

    fn map_all(f: &tempfile::NamedTempFile, len: usize) -> Option<Arc<Mapping>> {
        // SAFETY: the tests' own temp files, which nothing writes in place while mapped.
        unsafe { Mapping::new(f.as_file(), 0, len as u64) }
    }

    #[test]
    fn a_mapping_reads_the_file_from_a_page_at_or_before_the_offset_asked() {
        let (f, bytes) = file_of(5);
        let m = map_all(&f, bytes.len()).expect("maps");
        assert_eq!(m.bytes(), &bytes[..]);
        assert_eq!((m.base(), m.end()), (0, bytes.len() as u64));
        assert!(!m.faulted());
        // SAFETY: as in map_all.
        let m =
            unsafe { Mapping::new(f.as_file(), 2 * 4096 + 77, bytes.len() as u64) }.expect("maps");
        assert_eq!(m.base(), 2 * 4096);
        assert_eq!(m.bytes(), &bytes[2 * 4096..]);
    }

    #[test]
    fn a_file_truncated_under_the_map_reads_zeros_and_is_reported() {
        let (f, bytes) = file_of(64);
        let m = map_all(&f, bytes.len()).expect("maps");
        let keep = 10 * 4096 + 100;
        f.as_file().set_len(keep as u64).expect("truncate");
        // Without the handler this read would kill the test process with SIGBUS.
        let got = m.bytes().to_vec();
        assert!(m.faulted(), "the shrink is reported");
        assert_eq!(
            &got[..keep],
            &bytes[..keep],
            "what is left of the file is read"
        );
        assert!(got[keep..].iter().all(|&b| b == 0), "past the end: zeros");
        // The other mappings are untouched by it.
        let (g, other) = file_of(3);
        let n = map_all(&g, other.len()).expect("maps");
        assert_eq!(n.bytes(), &other[..]);
        assert!(!n.faulted());
    }

    /// Every slot taken, a further file is not mapped; dropped, they are free again. In a
    /// child process, so as not to take the slots from the tests running beside it.
    #[test]
    fn many_mappings_at_once_fall_back_when_the_slots_run_out() {
        assert_child_done(in_child(
            "recording::mapped::tests::many_mappings_at_once_fall_back_when_the_slots_run_out",
            || {
                let (f, bytes) = file_of(1);
                let maps: Vec<_> = (0..SLOTS + 4).map(|_| map_all(&f, bytes.len())).collect();
                let made = maps.iter().filter(|m| m.is_some()).count();
                assert_eq!(made, SLOTS, "{made} mappings for {SLOTS} slots");
                assert!(maps.iter().flatten().all(|m| m.bytes() == &bytes[..]));
                drop(maps);
                assert!(map_all(&f, bytes.len()).is_some(), "slots are freed");
            },
        ));
    }

    /// A SIGBUS outside every mapping still kills the process, as it would without the
    /// handler: run in a child process (this test binary, filtered to this test).
    #[test]
    fn a_foreign_fault_still_kills() {
        let (status, out) = in_child(
            "recording::mapped::tests::a_foreign_fault_still_kills",
            || {
                let (f, bytes) = file_of(1);
                let _ours = map_all(&f, bytes.len()).expect("maps");
                let (g, _) = file_of(4);
                // SAFETY: a raw mapping of our own temp file, read after the file is truncated:
                // the point of the test is the SIGBUS this raises.
                unsafe {
                    use std::os::fd::AsRawFd;
                    let p = libc::mmap(
                        std::ptr::null_mut(),
                        4 * 4096,
                        libc::PROT_READ,
                        libc::MAP_PRIVATE,
                        g.as_file().as_raw_fd(),
                        0,
                    );
                    assert_ne!(p, libc::MAP_FAILED);
                    g.as_file().set_len(0).expect("truncate");
                    let v = std::ptr::read_volatile((p as *const u8).add(3 * 4096));
                    println!("read {v} without a fault");
                }
            },
        );
        assert_eq!(
            status.signal(),
            Some(libc::SIGBUS),
            "child: {status:?}\n{out}"
        );
    }

    /// A SIGBUS sent to the process goes on to the action before ours (Rust's, which restores
    /// the default and returns); with the handler no longer installed, files are read, not
    /// mapped, so a later shrink cannot kill the process.
    #[test]
    fn after_a_sent_sigbus_removes_the_handler_nothing_is_mapped() {
        assert_child_done(in_child(
            "recording::mapped::tests::after_a_sent_sigbus_removes_the_handler_nothing_is_mapped",
            || {
                let (f, bytes) = file_of(1);
                assert!(map_all(&f, bytes.len()).is_some(), "maps at first");
                // SAFETY: raising a signal in our own process.
                unsafe {
                    libc::raise(libc::SIGBUS);
                }
                let (g, more) = file_of(8);
                assert!(
                    map_all(&g, more.len()).is_none(),
                    "mapped without a handler"
                );
            },
        ));
    }
}
