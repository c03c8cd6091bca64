//! Real scenes where nothing approaches: every shared real recording of a DVS-sized
//! (128 x 128) array, paired with its own copy shifted by 1-8 px (integer and fractional
//! shifts, the fractional ones rounded at random per event), with vertical offsets of 0 and
//! ±1 px and replays 2x and 4x faster, run with the catalog rigs. Every object then sits at a
//! constant depth and moves only sideways: the predictor must never warn.
//!
//! Reports the replayed time as "idle minutes" and the false warnings per idle minute. Needs
//! `../shared/realdata` (relative to the repository root) and fails loudly without it.

// The evaluation lives in the CLI (it needs the simulator); the tests include its file.
#[path = "../../src/eval/idle.rs"]
#[allow(dead_code)]
mod idle;
#[path = "../../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

#[allow(dead_code)]
mod realdata;

#[path = "realdata/idle_sweep.rs"]
mod idle_sweep;

use evade_rigs::catalog;
use idle_sweep::run_and_report;

/// The paper's rig, rows aligned (as rectification promises), every shift at every speed.
#[test]
fn shifted_real_recordings_never_warn_on_the_papers_rig() {
    let rigs = [("paper", catalog::load_rig("paper").expect("rig"))];
    let (warnings, warned) = run_and_report("paper rig, rows aligned", &rigs, false);
    assert_eq!(warnings, 0, "false warnings:\n{}", warned.join("\n"));
}

/// Both catalog rigs, with vertical offsets of ±1 px and replays 2x and 4x faster (with a
/// vertical offset an oblique edge's correlation is ambiguous along the row, the aperture
/// problem, which the refinement's row check refuses; on the distorted 4 mm rig a raw-pixel
/// shift is not even a constant rectified disparity).
#[test]
fn shifted_real_recordings_never_warn_on_any_catalog_rig() {
    let rigs = [
        ("paper", catalog::load_rig("paper").expect("rig")),
        ("dvs128-4mm", catalog::load_rig("dvs128-4mm").expect("rig")),
    ];
    let (warnings, warned) = run_and_report("catalog rigs, offsets and speeds", &rigs, true);
    assert_eq!(warnings, 0, "false warnings:\n{}", warned.join("\n"));
}
