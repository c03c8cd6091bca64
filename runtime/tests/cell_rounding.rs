//! The disparity on a rig whose pixels do not map onto the SAE's cells exactly.
//!
//! Eq. 5 rounds each event's rectified position to the nearest cell. The paper's rig maps
//! every raw pixel onto a cell; here the two cameras' principal points sit a quarter pixel
//! either side of the rectified one (`cx` 63.75 and 63.25 around 63.5, and the same for `cy`),
//! so every left event is recorded 0.25 px right of where it lies and every right event 0.25
//! px left: eq. 6 on the cells alone measures each disparity 0.5 px too large, 10 % of a ball's
//! disparity at 3 m. The predictor corrects the cells' offsets (`cells` in the runtime), so the
//! disparity's bias must be the paper rig's on the same throws (its own, about −0.16 px on these
//! throws, comes from the SAE's time ramps), within a fifth of the rounding's 0.5 px.
//!
//! Measured: the bias on the offset rig minus the paper rig's, +0.48 px without the
//! correction and −0.02 px with it.

// The evaluation lives in the CLI (it needs the simulator); the tests include its file.
#[path = "../../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

use evade_rigs::sim::PixelParams;
use evade_rigs::sim::throw::{Aim, ThrowConfig};
use evade_rigs::{Rig, catalog};
use evade_runtime::{Output, Predictor, PredictorConfig, RectifiedRig, replay};
use nalgebra::Vector3;
use throws::simulate_throw;

/// The mean disparity error of the predictor's measurements against the truth, over the
/// eight throws `seeds`, and the number of measurements.
fn disparity_bias(rig: &Rig, seeds: std::ops::Range<u64>) -> (f64, usize) {
    let mut errors = Vec::new();
    for seed in seeds {
        let aim = if seed % 2 == 0 { Aim::Hit } else { Aim::Miss };
        let (truth, ev) = simulate_throw(
            rig,
            aim,
            seed,
            &ThrowConfig::default(),
            &PixelParams::default(),
        )
        .expect("sim");
        let geom = RectifiedRig::new(rig).expect("geometry");
        let (r, t0) = (
            geom.rect_to_body_rotation(),
            geom.rect_to_body(&Vector3::zeros()),
        );
        let mut p = Predictor::new(geom.clone(), &PredictorConfig::default()).expect("ok");
        replay(&mut p, &ev[0], &ev[1], &mut |o| {
            if let Output::Measurement { t_us, d_px, .. } = o
                && let Some(s) = truth.trajectory.iter().find(|s| s.t_us >= t_us)
            {
                let rect = r.transpose() * (Vector3::from(s.p_m) - t0);
                let q = geom.project(&rect).expect("in front");
                errors.push(d_px - q.z);
            }
        });
    }
    let n = errors.len();
    (errors.iter().sum::<f64>() / n.max(1) as f64, n)
}

#[test]
fn the_cells_rounding_does_not_bias_the_disparity() {
    let paper = catalog::load_rig("paper").expect("rig");
    let mut offset = paper.clone();
    offset.left.intrinsics.cx = 63.75;
    offset.left.intrinsics.cy = 63.75;
    offset.right.intrinsics.cx = 63.25;
    offset.right.intrinsics.cy = 63.25;
    // The rectified principal point stays where the paper's is, so only the rounding differs.
    let geom = RectifiedRig::new(&offset).expect("geometry");
    assert!((geom.centre().x - 63.5).abs() < 1e-9, "{:?}", geom.centre());
    let (b_paper, n_paper) = disparity_bias(&paper, 1..9);
    let (b_offset, n_offset) = disparity_bias(&offset, 1..9);
    eprintln!(
        "disparity bias: paper {b_paper:+.3} px ({n_paper}), offset {b_offset:+.3} px ({n_offset})"
    );
    assert!(n_paper > 300 && n_offset > 300, "{n_paper} {n_offset}");
    assert!(
        (b_offset - b_paper).abs() < 0.1,
        "the offset rig's bias {b_offset:+.3} px differs from the paper rig's {b_paper:+.3} px"
    );
}
