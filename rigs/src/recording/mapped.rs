//! A recording file mapped into memory, read without a copy, and safe against the file
//! shrinking under the map.
//!
//! Reading a file with `read()` copies it from the page cache into the reader's buffer: for a
//! 40 MB DAT file that copy (3.6-4.3 ms here) is half of decoding it into memory. A mapping
//! lets the decoder read the page cache itself. Its one hazard is a file truncated while it is
//! mapped: touching a page past the new end raises `SIGBUS`, which kills the process.
//! [`Mapping`] guards against that. A process-wide `SIGBUS` handler, installed the first time a
//! file is mapped, looks the faulting address up among the live mappings. When it lies in
//! one, the handler puts zero-filled anonymous memory over the rest of that mapping (one
//! `mmap(MAP_FIXED)`, so the faulting read resumes and reads zeros), and marks the mapping
//! [shrunk](Mapping::shrank). The reader reports that as an error naming the file instead of
//! decoding the zeros. A fault anywhere else goes to the handler that was installed before
//! (Rust's own stack-overflow handler, or the default action, which kills the process as it
//! would have without this module).
//!
//! Where a mapping cannot be made (another OS, all [`SLOTS`] in use, a refused `mmap`), the
//! readers fall back to `read()`.

use std::fs::File;
use std::sync::Arc;

/// How many files may be mapped at once; a further one is read with `read()`.
#[cfg(target_os = "linux")]
const SLOTS: usize = 64;

/// A read-only, private mapping of the first `len` bytes of a file, unmapped on drop.
pub(crate) struct Mapping {
    ptr: *const u8,
    len: usize,
    #[cfg(target_os = "linux")]
    slot: usize,
}

// SAFETY: the mapping is read-only memory owned by this value; reading it from any thread is
// as safe as reading a `&[u8]`, and the fault bookkeeping is atomic.
#[allow(unsafe_code)]
unsafe impl Send for Mapping {}
// SAFETY: as for Send: shared access only reads.
#[allow(unsafe_code)]
unsafe impl Sync for Mapping {}

impl Mapping {
    /// Maps `file`, `len` bytes long (its length when it was opened), or `None` where that
    /// cannot be done (the caller then reads the file).
    pub(crate) fn new(file: &File, len: u64) -> Option<Arc<Mapping>> {
        imp::map(file, len).map(Arc::new)
    }

    /// The mapped bytes. Pages past a new end of a file that shrank read as zeros; check
    /// [`Mapping::shrank`] before trusting what was decoded from them.
    pub(crate) fn bytes(&self) -> &[u8] {
        // SAFETY: ptr..ptr+len is mapped readable for as long as self lives (imp::map), and
        // nothing writes it: the file's pages are mapped private and read-only, and the fault
        // handler only replaces pages the kernel could not provide with zeros.
        #[allow(unsafe_code)]
        unsafe {
            std::slice::from_raw_parts(self.ptr, self.len)
        }
    }

    /// Whether the file shrank under the mapping, so that some of [`Mapping::bytes`] read as
    /// zeros instead of the file's contents.
    pub(crate) fn shrank(&self) -> bool {
        imp::shrank(self)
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
    use std::sync::atomic::{AtomicBool, AtomicU8, AtomicUsize, Ordering};

    use super::{Mapping, SLOTS};

    /// One live mapping's address range, for the fault handler.
    struct Slot {
        /// FREE, CLAIMED (being set up or torn down: the handler ignores it) or LIVE.
        state: AtomicU8,
        start: AtomicUsize,
        end: AtomicUsize,
        shrank: AtomicBool,
    }

    const FREE: u8 = 0;
    const CLAIMED: u8 = 1;
    const LIVE: u8 = 2;

    #[allow(clippy::declare_interior_mutable_const)]
    const EMPTY: Slot = Slot {
        state: AtomicU8::new(FREE),
        start: AtomicUsize::new(0),
        end: AtomicUsize::new(0),
        shrank: AtomicBool::new(false),
    };

    static TABLE: [Slot; SLOTS] = [EMPTY; SLOTS];

    /// The SIGBUS action that was installed before ours, for faults that are not ours.
    static PREVIOUS: OnceLock<libc::sigaction> = OnceLock::new();
    /// Whether our handler is installed.
    static INSTALLED: OnceLock<bool> = OnceLock::new();
    /// The page size, read once before the handler is installed (the handler calls nothing
    /// that is not async-signal-safe).
    static PAGE: AtomicUsize = AtomicUsize::new(4096);

    pub(super) fn map(file: &File, len: u64) -> Option<Mapping> {
        let len = usize::try_from(len).ok().filter(|&l| l > 0)?;
        if !*INSTALLED.get_or_init(install) {
            return None;
        }
        let slot = claim()?;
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
                0,
            )
        };
        if ptr == libc::MAP_FAILED {
            TABLE[slot].state.store(FREE, Ordering::Release);
            return None;
        }
        let s = &TABLE[slot];
        s.start.store(ptr as usize, Ordering::Relaxed);
        s.end.store(ptr as usize + len, Ordering::Relaxed);
        s.shrank.store(false, Ordering::Relaxed);
        s.state.store(LIVE, Ordering::Release);
        Some(Mapping {
            ptr: ptr as *const u8,
            len,
            slot,
        })
    }

    pub(super) fn shrank(m: &Mapping) -> bool {
        TABLE[m.slot].shrank.load(Ordering::Acquire)
    }

    pub(super) fn unmap(m: &Mapping) {
        let s = &TABLE[m.slot];
        s.state.store(CLAIMED, Ordering::Release);
        // SAFETY: the range is this value's own mapping (with whatever zero pages the handler
        // put over part of it), and the value is being dropped, so nothing borrows it.
        unsafe {
            libc::munmap(m.ptr as *mut libc::c_void, m.len);
        }
        s.state.store(FREE, Ordering::Release);
    }

    fn claim() -> Option<usize> {
        TABLE.iter().position(|s| {
            s.state
                .compare_exchange(FREE, CLAIMED, Ordering::Acquire, Ordering::Relaxed)
                .is_ok()
        })
    }

    /// Installs [`on_sigbus`], keeping the action it replaces; false if that fails.
    fn install() -> bool {
        // SAFETY: sysconf only reads a system constant.
        let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
        if let Ok(p) = usize::try_from(page) {
            if p.is_power_of_two() {
                PAGE.store(p, Ordering::Relaxed);
            }
        }
        // SAFETY: a zeroed sigaction is a valid value to fill in; sigemptyset initialises its
        // mask; sigaction with valid pointers replaces the SIGBUS action and returns the old one.
        unsafe {
            let mut ours: libc::sigaction = std::mem::zeroed();
            ours.sa_sigaction = on_sigbus as *const () as usize;
            ours.sa_flags = libc::SA_SIGINFO | libc::SA_ONSTACK;
            libc::sigemptyset(&mut ours.sa_mask);
            let mut old: libc::sigaction = std::mem::zeroed();
            if libc::sigaction(libc::SIGBUS, &ours, &mut old) != 0 {
                return false;
            }
            let _ = PREVIOUS.set(old);
        }
        true
    }

    /// The SIGBUS handler: a fault in a live mapping gets zeros over the rest of it and marks
    /// it shrunk; any other goes to the previous action. Calls only atomics, `mmap` and
    /// `sigaction` (system calls).
    extern "C" fn on_sigbus(sig: libc::c_int, info: *mut libc::siginfo_t, ctx: *mut libc::c_void) {
        // SAFETY: the kernel passes a valid siginfo for a SA_SIGINFO handler.
        let addr = unsafe { (*info).si_addr() } as usize;
        for s in &TABLE {
            if s.state.load(Ordering::Acquire) != LIVE {
                continue;
            }
            let (start, end) = (
                s.start.load(Ordering::Relaxed),
                s.end.load(Ordering::Relaxed),
            );
            if !(start..end).contains(&addr) {
                continue;
            }
            let page = addr & !(PAGE.load(Ordering::Relaxed) - 1);
            // SAFETY: replaces [page, end), the rest of one of our own read-only mappings,
            // with zero-filled anonymous memory, read-only as before. Nothing else lives in
            // that range.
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
            if r != libc::MAP_FAILED {
                s.shrank.store(true, Ordering::Release);
                return;
            }
            break;
        }
        forward(sig, info, ctx);
    }

    /// Hands a fault that is not ours (or one we could not mend) to the previous action: its
    /// handler if it had one, else that action is restored and the faulting instruction runs
    /// again under it (the default kills the process).
    fn forward(sig: libc::c_int, info: *mut libc::siginfo_t, ctx: *mut libc::c_void) {
        let Some(old) = PREVIOUS.get() else {
            restore_default(sig);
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

    fn restore_default(sig: libc::c_int) {
        // SAFETY: installs the default action for `sig`.
        unsafe {
            libc::signal(sig, libc::SIG_DFL);
        }
    }
}

#[cfg(not(target_os = "linux"))]
mod imp {
    use std::fs::File;

    use super::Mapping;

    pub(super) fn map(_: &File, _: u64) -> Option<Mapping> {
        None
    }

    pub(super) fn shrank(_: &Mapping) -> bool {
        false
    }

    pub(super) fn unmap(_: &Mapping) {}
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;
    use std::io::Write;

    fn file_of(pages: usize) -> (tempfile::NamedTempFile, Vec<u8>) {
        let bytes: Vec<u8> = (0..pages * 4096).map(|i| (i % 251 + 1) as u8).collect();
        let mut f = tempfile::NamedTempFile::new().expect("temp file");
        f.write_all(&bytes).expect("write");
        f.flush().expect("flush");
        (f, bytes)
    }

    #[test]
    fn a_mapping_reads_the_file() {
        let (f, bytes) = file_of(5);
        let m = Mapping::new(f.as_file(), bytes.len() as u64).expect("maps");
        assert_eq!(m.bytes(), &bytes[..]);
        assert!(!m.shrank());
    }

    #[test]
    fn a_file_truncated_under_the_map_reads_zeros_and_is_reported() {
        let (f, bytes) = file_of(64);
        let m = Mapping::new(f.as_file(), bytes.len() as u64).expect("maps");
        let keep = 10 * 4096 + 100;
        f.as_file().set_len(keep as u64).expect("truncate");
        // Without the handler this read would kill the test process with SIGBUS.
        let got = m.bytes().to_vec();
        assert!(m.shrank(), "the shrink is reported");
        assert_eq!(
            &got[..keep],
            &bytes[..keep],
            "what is left of the file is read"
        );
        assert!(
            got[11 * 4096..].iter().all(|&b| b == 0),
            "past the end: zeros"
        );
        // The other mappings are untouched by it.
        let (g, other) = file_of(3);
        let n = Mapping::new(g.as_file(), other.len() as u64).expect("maps");
        assert_eq!(n.bytes(), &other[..]);
        assert!(!n.shrank());
    }

    #[test]
    fn many_mappings_at_once_fall_back_when_the_slots_run_out() {
        let (f, bytes) = file_of(1);
        let maps: Vec<_> = (0..SLOTS + 4)
            .map(|_| Mapping::new(f.as_file(), bytes.len() as u64))
            .collect();
        let made = maps.iter().filter(|m| m.is_some()).count();
        assert!(made <= SLOTS, "{made} mappings for {SLOTS} slots");
        assert!(maps.iter().flatten().all(|m| m.bytes() == &bytes[..]));
        drop(maps);
        assert!(
            Mapping::new(f.as_file(), bytes.len() as u64).is_some(),
            "slots are freed"
        );
    }

    /// A SIGBUS outside every mapping still kills the process, as it would without the
    /// handler: run in a child process (this test binary, filtered to this test).
    #[test]
    fn a_foreign_fault_still_kills() {
        use std::os::unix::process::ExitStatusExt;
        const CHILD: &str = "EVADE_MAPPED_FOREIGN_FAULT_CHILD";
        if std::env::var_os(CHILD).is_some() {
            let (f, bytes) = file_of(1);
            let _ours = Mapping::new(f.as_file(), bytes.len() as u64).expect("maps");
            let (g, _) = file_of(4);
            // SAFETY: a raw mapping of our own temp file, read after the file is truncated:
            // the point of the test is the SIGBUS this raises.
            #[allow(unsafe_code)]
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
            std::process::exit(0);
        }
        let out = std::process::Command::new(std::env::current_exe().expect("test binary"))
            .args([
                "--exact",
                "recording::mapped::tests::a_foreign_fault_still_kills",
                "--nocapture",
            ])
            .env(CHILD, "1")
            .output()
            .expect("runs the child");
        assert_eq!(
            out.status.signal(),
            Some(libc::SIGBUS),
            "child: {:?}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stdout)
        );
    }
}
