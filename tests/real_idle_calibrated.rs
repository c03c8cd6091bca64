//! Real scenes where nothing approaches, run with calibrations that `evade calib` wrote: the
//! idle sweep of `runtime/tests/real_idle.rs` (every shared DVS-sized real recording paired
//! with its copy shifted 1-8 px, integer and fractional, vertical offsets of 0 and ±1 px,
//! replays 2x and 4x faster) with the paper's and the 4 mm rig's calibrations as recovered
//! from simulated LED-board sweeps. The predictor must never warn. Needs `../shared/realdata`
//! and fails loudly without it.

// The evaluation lives in the CLI (it needs the simulator); the tests include its file.
#[path = "support/calibrate.rs"]
mod calibrate;
#[path = "../src/eval/idle.rs"]
#[allow(dead_code)]
mod idle;
#[path = "../runtime/tests/realdata/idle_sweep.rs"]
mod idle_sweep;
#[path = "../runtime/tests/realdata/mod.rs"]
#[allow(dead_code)]
mod realdata;
#[path = "../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

use calibrate::calibrate;
use idle_sweep::run_and_report;

#[test]
fn shifted_real_recordings_never_warn_with_calibrations_from_evade_calib() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rigs = [
        ("paper, calibrated", calibrate("paper", dir.path())),
        (
            "dvs128-4mm, calibrated",
            calibrate("dvs128-4mm", dir.path()),
        ),
    ];
    let (warnings, warned) = run_and_report("evade calib's calibrations", &rigs, true);
    assert_eq!(warnings, 0, "false warnings:\n{}", warned.join("\n"));
}
