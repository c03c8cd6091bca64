//! Honest uncertainty: on random rigs (issue 15's ranges) the joint stereo fit's standard
//! deviations cover the true errors. Printed: the fraction of parameters (both cameras'
//! fx, fy, cx, cy, k1, k2, the rotation vector and T) whose true error lies within 3σ.
//! Asserted: at least 90 % over the runs here (the target, 95 % over its 40-rig
//! sweep, is asserted by `random_rigs.rs`).

mod common;

use common::{random_rig, sweep_rig};
use evade_calib::session::{Options, calibrate_views, detect_events};
use evade_rigs::sim::PixelParams;
use evade_rigs::sim::board_sweep::BoardSweepConfig;

#[test]
fn joint_fit_sigmas_cover_the_true_errors() {
    let (mut inside, mut total) = (0usize, 0usize);
    for seed in [101u64, 102, 103, 104] {
        let config = BoardSweepConfig {
            poses: 16,
            hold_s: 0.25,
            move_s: 0.2,
            ..BoardSweepConfig::default()
        };
        let params = PixelParams {
            noise_hz: 0.5,
            ..PixelParams::default()
        };
        let s = sweep_rig(
            random_rig(seed),
            "led-board-5x5-marker",
            &config,
            &params,
            seed,
        );
        let o = Options::default();
        let [l, r] = [0, 1].map(|k| detect_events(&s.events[k], (128, 128), &s.board, &o.view));
        let out = calibrate_views(l, r, &s.board, &o).expect("calibrates");
        let c = &out.calibration;
        let sg = c.sigma.expect("joint fit sigma");
        let mut z = Vec::new();
        for (t, g, sd) in [
            (&s.rig.left, &c.left.camera, &c.left.sigma),
            (&s.rig.right, &c.right.camera, &c.right.sigma),
        ] {
            let (ti, gi, td, gd) = (t.intrinsics, g.intrinsics, t.distortion, g.distortion);
            z.push((gi.fx - ti.fx) / sd.fx);
            z.push((gi.fy - ti.fy) / sd.fy);
            z.push((gi.cx - ti.cx) / sd.cx);
            z.push((gi.cy - ti.cy) / sd.cy);
            z.push((gd.k1 - td.k1) / sd.distortion[0]);
            z.push((gd.k2 - td.k2) / sd.distortion[1]);
        }
        let dr = c.extrinsics.r.scaled_axis() - s.rig.extrinsics.r.scaled_axis();
        let dt = c.extrinsics.t - s.rig.extrinsics.t;
        for k in 0..3 {
            z.push(dr[k] / sg.rotation_rad[k]);
            z.push(dt[k] / sg.translation_m[k]);
        }
        let ok = z.iter().filter(|v| v.abs() <= 3.0).count();
        eprintln!(
            "seed {seed}: {ok} of {} within 3σ; |z| {:?}",
            z.len(),
            z.iter()
                .map(|v| format!("{:.1}", v.abs()))
                .collect::<Vec<_>>()
        );
        inside += ok;
        total += z.len();
    }
    let frac = inside as f64 / total as f64;
    eprintln!("within 3σ: {inside} of {total} ({:.1} %)", 100.0 * frac);
    assert!(frac >= 0.9, "only {:.1} % within 3σ", 100.0 * frac);
}
