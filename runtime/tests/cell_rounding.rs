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
//! correction and −0.02 px with it; +0.05 px with the surfaces resampled from the raw pixels
//! (`disparity.resample`, the default), which needs no correction.
//!
//! Beyond the mean offset, the cells sample each camera's image at places that differ between
//! the cameras: rows up to half a pixel apart where the intrinsics differ, and empty cells
//! (holes) where rectification stretches the image. The second test measures the disparity's
//! scatter on the dvs128-4mm rig against a distortion-free rig of the same focal length and
//! baseline whose pixels map onto the cells exactly, with and without the SAE matching's row
//! interpolation and hole filling (`disparity.interpolate_rows`, `disparity.fill_holes`).
//! Measured on the test's 16 throws (errors within 2 px, against the truth 3.5 ms earlier,
//! the disparity's lag): 0.278 px on dvs128-4mm against 0.264 px on the exact rig, and 0.331 px
//! on whole rows without hole filling (also 14 % fewer measurements: the row check refuses
//! more). By depth on 30 other throws: 0.24-0.26 px beyond 3 m against 0.17-0.18 (exact rig)
//! and 0.33 (before). Resampling each camera's raw surface onto the cells instead
//! (`disparity.resample`, the `resample` module) takes dvs128-4mm to 0.261 px, the exact
//! rig's 0.264 px, and the share of disparities more than 0.4 px low from 10.8 % (cells) to
//! 7.4 % (exact rig: 5.4 %).

// The evaluation lives in the CLI (it needs the simulator); the tests include its file.
#[allow(dead_code)]
mod measured;
#[path = "../../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

use evade_rigs::{Rig, catalog};
use evade_runtime::{PredictorConfig, RectifiedRig};
use nalgebra::Vector3;

/// The mean disparity error of the predictor's measurements against the truth, over the
/// eight throws `seeds`, and the number of measurements.
fn disparity_bias(rig: &Rig, seeds: std::ops::Range<u64>) -> (f64, usize) {
    let errors = disparity_errors(rig, seeds, &PredictorConfig::default(), 0);
    let n = errors.len();
    (errors.iter().sum::<f64>() / n.max(1) as f64, n)
}

/// The disparity errors of the predictor's measurements (under `config`) against the truth
/// `lag_us` before each, over the throws `seeds`.
fn disparity_errors(
    rig: &Rig,
    seeds: std::ops::Range<u64>,
    config: &PredictorConfig,
    lag_us: i64,
) -> Vec<f64> {
    let mut errors = Vec::new();
    for seed in seeds {
        let (truth, geom, measured) = measured::measured_throw(rig, seed, config);
        let (r, t0) = (
            geom.rect_to_body_rotation(),
            geom.rect_to_body(&Vector3::zeros()),
        );
        for (t_us, _, _, d_px, _) in measured {
            if let Some(s) = truth.trajectory.iter().find(|s| s.t_us >= t_us - lag_us) {
                let rect = r.transpose() * (Vector3::from(s.p_m) - t0);
                let q = geom.project(&rect).expect("in front");
                errors.push(d_px - q.z);
            }
        }
    }
    errors
}

/// RMS of the errors within 2 px (a measurement further off has matched something else, which
/// the filter's gate deals with) and their number.
fn rms_within_2px(errors: &[f64]) -> (f64, usize) {
    let kept: Vec<f64> = errors.iter().copied().filter(|e| e.abs() <= 2.0).collect();
    let n = kept.len();
    (
        (kept.iter().map(|e| e * e).sum::<f64>() / n.max(1) as f64).sqrt(),
        n,
    )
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

/// The share of `errors` more than 0.4 px low.
fn low_share(errors: &[f64]) -> f64 {
    errors.iter().filter(|&&e| e < -0.4).count() as f64 / errors.len().max(1) as f64
}

#[test]
fn the_cells_sampling_adds_little_disparity_noise() {
    let wide = catalog::load_rig("dvs128-4mm").expect("rig");
    // The same focal length and baseline, no distortion, identical cameras: pixels on cells.
    let mut exact = wide.clone();
    for cam in [&mut exact.left, &mut exact.right] {
        cam.intrinsics.fx = 100.0;
        cam.intrinsics.fy = 100.0;
        cam.intrinsics.cx = 63.5;
        cam.intrinsics.cy = 63.5;
        cam.distortion = Default::default();
    }
    exact.extrinsics.r = nalgebra::Rotation3::identity();
    exact.extrinsics.t = Vector3::new(-0.15, 0.0, 0.0);
    let lag_us = PredictorConfig::default().ekf.lag_d_us as i64;
    let resampled = PredictorConfig::default();
    assert!(resampled.disparity.resample);
    let mut cells = resampled.clone();
    cells.disparity.resample = false;
    let mut whole_cells = cells.clone();
    whole_cells.disparity.interpolate_rows = false;
    whole_cells.disparity.fill_holes = false;
    let seeds = 700..716;
    let errors = |rig: &Rig, config: &PredictorConfig| {
        let e = disparity_errors(rig, seeds.clone(), config, lag_us);
        let (rms, n) = rms_within_2px(&e);
        (rms, n, low_share(&e))
    };
    let (e_exact, n_exact, low_exact) = errors(&exact, &resampled);
    let (e_wide, n_wide, low_wide) = errors(&wide, &resampled);
    let (e_cells, n_cells, low_cells) = errors(&wide, &cells);
    let (e_old, n_old, _) = errors(&wide, &whole_cells);
    eprintln!(
        "disparity rms (share more than 0.4 px low): exact rig {e_exact:.3} px ({n_exact}, \
         {low_exact:.3}), dvs128-4mm resampled {e_wide:.3} px ({n_wide}, {low_wide:.3}), on \
         cells {e_cells:.3} px ({n_cells}, {low_cells:.3}), on whole rows of cells without hole \
         filling {e_old:.3} px ({n_old})"
    );
    assert!(n_exact > 1000 && n_wide > 1000, "{n_exact} {n_wide}");
    assert!(
        e_wide < 1.05 * e_exact,
        "dvs128-4mm's resampled disparity rms {e_wide:.3} px is not within 1.05x the exact \
         rig's {e_exact:.3} px"
    );
    assert!(
        e_wide < e_cells && low_wide < low_cells,
        "resampled ({e_wide:.3} px, {low_wide:.3} low) should scatter less than the cells \
         ({e_cells:.3} px, {low_cells:.3} low)"
    );
    assert!(
        e_old > e_cells,
        "whole rows and holes ({e_old:.3} px) should scatter more than {e_cells:.3} px"
    );
}
