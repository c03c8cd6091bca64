//! The predictor's per-event path (and its measurement steps) allocate nothing once warm: a
//! counting global allocator watches a whole replayed throw.

// A global allocator is unsafe by nature; this one only counts and forwards to `System`.
#![allow(unsafe_code)]

// The evaluation lives in the CLI (it needs the simulator); the tests include its file.
#[path = "../../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use evade_rigs::sim::PixelParams;
use evade_rigs::sim::throw::{Aim, ThrowConfig};
use evade_rigs::{Event, catalog};
use evade_runtime::PredictorConfig;
use evade_runtime::RectifiedRig;
use evade_runtime::replay;
use evade_runtime::{Output, Predictor};
use throws::simulate_throw;

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicU64 = AtomicU64::new(0);
/// Set from `EVADE_ABORT_ON_ALLOC` to find an allocation under a debugger.
static ABORT: AtomicBool = AtomicBool::new(false);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
            if ABORT.load(Ordering::Relaxed) {
                std::process::abort();
            }
        }
        // SAFETY: forwarding the caller's layout to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc` above with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn throw_events(aim: Aim, seed: u64) -> [Vec<Event>; 2] {
    let rig = catalog::load_rig("paper").expect("rig");
    simulate_throw(
        &rig,
        aim,
        seed,
        &ThrowConfig::default(),
        &PixelParams::default(),
    )
    .expect("sim")
    .1
}

#[test]
fn a_replayed_throw_allocates_nothing() {
    let rig = catalog::load_rig("paper").expect("rig");
    let mut p = Predictor::new(
        RectifiedRig::new(&rig).expect("geom"),
        &PredictorConfig::default(),
    )
    .expect("predictor");
    // Warm up: the first throw fills every buffer to its working size.
    let warm = throw_events(Aim::Hit, 5);
    let mut outputs = 0u64;
    replay(&mut p, &warm[0], &warm[1], &mut |_| outputs += 1);
    let ev = throw_events(Aim::Hit, 6);
    let (l, r): (Vec<Event>, Vec<Event>) = {
        // Shift the second throw after the first on the clock.
        let dt = warm[0].last().map_or(0, |e| e.t_us) + 1_000_000;
        let shift = |v: &[Event]| {
            v.iter()
                .map(|e| Event {
                    t_us: e.t_us + dt,
                    ..*e
                })
                .collect()
        };
        (shift(&ev[0]), shift(&ev[1]))
    };
    let mut warnings = 0u64;
    ABORT.store(
        std::env::var_os("EVADE_ABORT_ON_ALLOC").is_some(),
        Ordering::SeqCst,
    );
    COUNTING.store(true, Ordering::SeqCst);
    replay(&mut p, &l, &r, &mut |o| {
        if let Output::Warning { .. } = o {
            warnings += 1;
        }
    });
    COUNTING.store(false, Ordering::SeqCst);
    let n = ALLOCS.load(Ordering::SeqCst);
    assert!(
        outputs > 0 && warnings > 0,
        "the throw was tracked and warned"
    );
    assert_eq!(n, 0, "{n} allocations during {} events", l.len() + r.len());
}
