//! The calibrator's acceptance runs: simulated LED-board sweeps of 30 poses on 20 seeds, with
//! and without a marker LED, background noise at 1 Hz per pixel, holds of 0.2-0.3 s.
//!
//! Asserted on every seed (the calibrator's defaults: CALIB_FIX_K3, tangential terms only
//! when significant): every used view is ordered as the board is, in both cameras; focal
//! lengths within 0.5 %, principal points within 0.5 px, baseline within 1 %, relative
//! rotation within 0.2°, stereo RMS at most 0.15 px.

mod common;

use common::sweep;
use evade_calib::session::{Options, calibrate_views, detect_events};

struct Errors {
    focal: f64,
    principal_px: f64,
    baseline: f64,
    rotation_deg: f64,
    rms_px: f64,
    pairs: usize,
}

fn run(rig: &str, board: &str, seed: u64) -> Errors {
    let hold = if seed % 2 == 0 { 0.2 } else { 0.3 };
    let s = sweep(rig, board, 30, hold, 0.2, 1.0, seed);
    let o = Options::default();
    let size = (s.rig.left.width, s.rig.left.height);
    let [l, r] = [0, 1].map(|k| detect_events(&s.events[k], size, &s.board, &o.view));
    let out =
        calibrate_views(l, r, &s.board, &o).unwrap_or_else(|e| panic!("{rig} {board} {seed}: {e}"));
    // Ordering: every used view's points sit on their own LED's true projection.
    for &(i, j) in &out.calibration.pairs {
        for (k, v) in [(0, i), (1, j)] {
            let view = &out.cameras[k].views[v];
            let mid = (view.start_us + view.end_us) / 2;
            let hold = s
                .truth
                .holds
                .iter()
                .find(|h| h.start_us <= mid && mid <= h.end_us)
                .unwrap_or_else(|| {
                    panic!("{board} {seed}: view {v} of camera {k} outside every hold")
                });
            let truth = s.projected_leds(hold, k);
            for (n, (p, t)) in view.points.iter().zip(&truth).enumerate() {
                assert!(
                    (p - t).norm() < 1.0,
                    "{rig} {board} seed {seed}: camera {k} view {v} LED {n} at {p:?}, truth {t:?}"
                );
            }
        }
    }
    let c = &out.calibration;
    let mut e = Errors {
        focal: 0.0,
        principal_px: 0.0,
        baseline: (c.extrinsics.baseline_m() / s.rig.extrinsics.baseline_m() - 1.0).abs(),
        rotation_deg: (c.extrinsics.r.inverse() * s.rig.extrinsics.r)
            .angle()
            .to_degrees(),
        rms_px: c.rms_px,
        pairs: c.pairs.len(),
    };
    for (t, g) in [
        (&s.rig.left, &c.left.camera),
        (&s.rig.right, &c.right.camera),
    ] {
        let (t, g) = (t.intrinsics, g.intrinsics);
        e.focal = e
            .focal
            .max((g.fx / t.fx - 1.0).abs())
            .max((g.fy / t.fy - 1.0).abs());
        e.principal_px = e
            .principal_px
            .max((g.cx - t.cx).abs())
            .max((g.cy - t.cy).abs());
    }
    e
}

fn seeds(board: &str, range: std::ops::Range<u64>) {
    let mut worst = [0.0f64; 5];
    let mut failures = Vec::new();
    for seed in range {
        let e = run("paper", board, seed);
        eprintln!(
            "{board} seed {seed}: {} pairs, focal {:.3} %, principal {:.3} px, baseline {:.3} %, rotation {:.3} deg, RMS {:.3} px",
            e.pairs,
            e.focal * 100.0,
            e.principal_px,
            e.baseline * 100.0,
            e.rotation_deg,
            e.rms_px
        );
        for (w, v) in worst.iter_mut().zip([
            e.focal,
            e.principal_px,
            e.baseline,
            e.rotation_deg,
            e.rms_px,
        ]) {
            *w = w.max(v);
        }
        if !(e.focal <= 0.005
            && e.principal_px <= 0.5
            && e.baseline <= 0.01
            && e.rotation_deg <= 0.2
            && e.rms_px <= 0.15)
        {
            failures.push(seed);
        }
    }
    eprintln!(
        "{board}: worst focal {:.3} %, principal {:.3} px, baseline {:.3} %, rotation {:.3} deg, RMS {:.3} px",
        worst[0] * 100.0,
        worst[1],
        worst[2] * 100.0,
        worst[3],
        worst[4]
    );
    assert!(
        failures.is_empty(),
        "{board}: seeds {failures:?} miss the targets"
    );
}

#[test]
fn marker_board_seeds_1_to_10() {
    seeds("led-board-5x5-marker", 1..11);
}

#[test]
fn marker_board_seeds_11_to_20() {
    seeds("led-board-5x5-marker", 11..21);
}

#[test]
fn plain_board_seeds_1_to_10() {
    seeds("led-board-5x5", 1..11);
}

#[test]
fn plain_board_seeds_11_to_20() {
    seeds("led-board-5x5", 11..21);
}
