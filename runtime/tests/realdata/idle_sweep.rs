//! The idle sweep over the shared real recordings (see `real_idle.rs`): every DVS-sized
//! recording paired with its copy shifted 1-8 px, with vertical offsets and replays faster,
//! run with the given rigs. Shared by the runtime's test and the CLI test that uses
//! calibrations written by `evade calib`. The including crate declares `mod idle` (the CLI's
//! `src/eval/idle.rs`) and `mod realdata` at its root.

use crate::idle::{IdleRun, Shift, run_pair, shifted_pair};
use crate::realdata::recordings;
use evade_rigs::{Event, Rig};
use evade_runtime::PredictorConfig;

/// The shifts of the sweep: every integer 1-8 and eight fractional ones; with `cycle`, each
/// with a vertical offset of 0, +1 or -1 px and a speed-up of 1, 2 or 4 (cycled so that every
/// combination occurs), else every shift at every speed with the rows aligned.
pub fn shifts(first_seed: u64, cycle: bool) -> Vec<Shift> {
    let px = [
        1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 1.5, 2.3, 2.7, 3.4, 4.6, 5.5, 6.8, 7.3,
    ];
    let mut out = Vec::new();
    for (i, &shift_px) in px.iter().enumerate() {
        let seed = first_seed + i as u64;
        if cycle {
            out.push(Shift {
                shift_px,
                dy_px: [0, 1, -1][i % 3],
                speed: [1, 2, 4][(i / 3) % 3],
                seed,
            });
        } else {
            for speed in [1, 2, 4] {
                out.push(Shift {
                    shift_px,
                    dy_px: 0,
                    speed,
                    seed,
                });
            }
        }
    }
    out
}

/// One pair's run.
pub struct Case {
    /// Rig, recording, shift, offset and speed.
    pub what: String,
    /// What the predictor did.
    pub run: IdleRun,
}

pub fn sweep(rigs: &[(&str, Rig)], recs: &[(String, Vec<Event>)], cycle: bool) -> Vec<Case> {
    let config = PredictorConfig::default();
    let mut jobs = Vec::new();
    for (ri, (rig_name, rig)) in rigs.iter().enumerate() {
        for (name, ev) in recs {
            for s in shifts(100 * ri as u64 + 1, cycle) {
                jobs.push((*rig_name, rig, name.as_str(), ev.as_slice(), s));
            }
        }
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some((rig_name, rig, name, ev, s)) = jobs.get(i) else {
                        return;
                    };
                    let [l, r] = shifted_pair(ev, 128, 128, s);
                    let run = run_pair(rig, &config, &l, &r).expect("runs");
                    let what = format!(
                        "{rig_name} {name} shift {} px dy {} x{}",
                        s.shift_px, s.dy_px, s.speed
                    );
                    results.lock().expect("lock").push(Case { what, run });
                }
            });
        }
    });
    results.into_inner().expect("lock")
}

/// Runs the sweep, reports it and checks that it exercised the predictor; returns the
/// false warnings and the descriptions of the pairs that warned.
pub fn run_and_report(what: &str, rigs: &[(&str, Rig)], cycle: bool) -> (u64, Vec<String>) {
    let recs = recordings();
    let cases = sweep(rigs, &recs, cycle);
    let minutes: f64 = cases.iter().map(|c| c.run.duration_us as f64 / 60e6).sum();
    let warnings: u64 = cases.iter().map(|c| c.run.warnings).sum();
    let measured = cases.iter().filter(|c| c.run.measurements > 0).count();
    let warned: Vec<String> = cases
        .iter()
        .filter(|c| c.run.warnings > 0)
        .map(|c| format!("{}: {} warnings", c.what, c.run.warnings))
        .collect();
    eprintln!(
        "{what}: {} pairs, {minutes:.2} idle minutes, {warnings} false warnings ({:.3} per idle \
         minute); {measured} pairs gave stereo measurements",
        cases.len(),
        warnings as f64 / minutes
    );
    for w in &warned {
        eprintln!("  {w}");
    }
    // The sweep must exercise the predictor: most pairs are measured and tracked.
    assert!(
        measured * 2 >= cases.len(),
        "only {measured} of {} pairs gave measurements",
        cases.len()
    );
    assert!(minutes > 10.0, "{minutes} idle minutes");
    (warnings, warned)
}
