//! Stereo calibration from simulated LED-board sweeps against the simulator's true rig.

mod common;

use common::sweep;
use evade_calib::calibrate::calibrate_stereo;
use evade_calib::views::{ViewConfig, pair, still_views, windows};

fn run(rig_name: &str, board_name: &str, seed: u64) -> (f64, f64, f64, f64, f64, f64) {
    let s = sweep(rig_name, board_name, 14, 0.3, 0.2, 1.0, seed);
    let (rig, board, ev) = (&s.rig, &s.board, &s.events);
    let vc = ViewConfig::default();
    let vs: Vec<_> = ev
        .iter()
        .map(|e| still_views(&windows(e, 128, 128, board, &vc), &vc))
        .collect();
    let pairs = pair(&vs[0], &vs[1]);
    let lv: Vec<_> = vs[0].iter().map(|v| v.points.clone()).collect();
    let rv: Vec<_> = vs[1].iter().map(|v| v.points.clone()).collect();
    let cal = calibrate_stereo(
        &lv,
        &rv,
        &pairs,
        board,
        [(128, 128), (128, 128)],
        evade_calib::calibrate::LensModel::default(),
        true,
    )
    .expect("calibrates");
    let (tl, el) = (rig.left.intrinsics, cal.left.camera.intrinsics);
    let (tr, er) = (rig.right.intrinsics, cal.right.camera.intrinsics);
    let f_err = [
        (el.fx / tl.fx - 1.0),
        (el.fy / tl.fy - 1.0),
        (er.fx / tr.fx - 1.0),
        (er.fy / tr.fy - 1.0),
    ]
    .iter()
    .fold(0.0f64, |a, b| a.max(b.abs()));
    let c_err = [
        (el.cx - tl.cx),
        (el.cy - tl.cy),
        (er.cx - tr.cx),
        (er.cy - tr.cy),
    ]
    .iter()
    .fold(0.0f64, |a, b| a.max(b.abs()));
    let b_err = (cal.extrinsics.baseline_m() / rig.extrinsics.baseline_m() - 1.0).abs();
    let r_err = (cal.extrinsics.r.inverse() * rig.extrinsics.r)
        .angle()
        .to_degrees();
    (f_err, c_err, b_err, r_err, cal.rms_px, pairs.len() as f64)
}

#[test]
fn stereo_calibration_recovers_the_true_rig() {
    for (rig, board, seed) in [
        ("paper", "led-board-5x5-marker", 1),
        ("dvs128-4mm", "led-board-5x5-marker", 2),
    ] {
        let (f, c, b, r, rms, n) = run(rig, board, seed);
        eprintln!(
            "{rig} seed {seed}: {n} pairs, focal {:.3} %, principal {c:.3} px, baseline {:.3} %, rotation {r:.3} deg, stereo RMS {rms:.3} px",
            f * 100.0,
            b * 100.0
        );
        // Loose bounds for these short sweeps (14 poses; a broken pipeline fails them): the
        // issue's targets are asserted on 30-pose sweeps in acceptance.rs.
        assert!(
            f < 0.01 && c < 2.0 && b < 0.02 && r < 2.0 && rms < 0.2,
            "{rig} seed {seed}"
        );
        assert!(n >= 10.0);
    }
}
