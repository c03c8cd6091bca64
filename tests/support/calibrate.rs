//! `evade sim board` then `evade calib` through the built binary: a calibration recovered from
//! a simulated LED-board sweep, for the tests that run the predictor with it.

use std::path::Path;
use std::process::{Command, Output};

use evade_rigs::Rig;

/// Runs the `evade` binary under test.
pub fn evade(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_evade"))
        .args(args)
        .output()
        .expect("evade runs")
}

/// `evade sim board` of `rig`, then `evade calib`: the recovered calibration.
pub fn calibrate(rig: &str, dir: &Path) -> Rig {
    let sim = dir.join(format!("sweep-{rig}"));
    let out = dir.join(format!("cal-{rig}"));
    let s = |p: &Path| p.to_str().expect("utf8").to_string();
    let o = evade(&[
        "sim",
        "board",
        "--rig",
        rig,
        "--poses",
        "20",
        "--hold",
        "0.3",
        "--move",
        "0.2",
        "--noise-hz",
        "1",
        "--seed",
        "5",
        "--out",
        &s(&sim),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = evade(&[
        "calib",
        "--board",
        "led-board-5x5-marker",
        "--rig",
        rig,
        "--left",
        &s(&sim.join("left.aedat")),
        "--right",
        &s(&sim.join("right.aedat")),
        "--out",
        &s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    evade_rigs::calibration::load(&out.join("calibration.yaml"))
        .expect("calibration")
        .0
}
