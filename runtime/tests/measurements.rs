//! Stereo measurements against the simulator's truth: the image position and disparity of
//! the ball, over eight throws (hits and misses), median absolute errors and bias, asserted
//! against the noise model the EKF assumes. The truth is taken as of the model's lags
//! (`lag_uv_us`, `lag_d_us`); a measurement's error is its white part (`sigma_uv_px`,
//! `sigma_d_px`) plus its persistent part (`bias_uv_px`, `bias_d_px`), which the filter
//! carries as states. Asserted: the mean error within the persistent part's σ (an offset the
//! filter's persistent-error state covers), and a median absolute deviation within a
//! Gaussian's (0.6745 σ) of the whole error.
//! Measured: u −0.016 / 0.14 px, v −0.068 / 0.19 px, d −0.109 / 0.11 px (bias / median
//! |dev|). The disparity's bias (−0.11 px, 0.7 of `bias_d_px`) is the same sign on every
//! throw: the SAE matching's, not yet explained.

// The evaluation lives in the CLI (it needs the simulator); the tests include its file.
#[path = "../../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

use evade_rigs::catalog;
use evade_rigs::sim::PixelParams;
use evade_rigs::sim::throw::{Aim, ThrowConfig};
use evade_runtime::PredictorConfig;
use evade_runtime::RectifiedRig;
use evade_runtime::replay;
use evade_runtime::{Output, Predictor};
use nalgebra::Vector3;
use throws::simulate_throw;

#[test]
fn measurements_sit_on_the_true_ball() {
    let rig = catalog::load_rig("paper").expect("ok");
    let ekf = PredictorConfig::default().ekf;
    let mut all = vec![[0.0f64; 3]; 0];
    for seed in 1..9u64 {
        let aim = if seed % 2 == 0 { Aim::Hit } else { Aim::Miss };
        let (truth, ev) = simulate_throw(
            &rig,
            aim,
            seed,
            &ThrowConfig::default(),
            &PixelParams::default(),
        )
        .expect("sim");
        let g = RectifiedRig::new(&rig).expect("ok");
        let g2 = g.clone();
        let mut p = Predictor::new(g, &PredictorConfig::default()).expect("ok");
        replay(&mut p, &ev[0], &ev[1], &mut |o| {
            if let Output::Measurement {
                t_us,
                u_px,
                v_px,
                d_px,
            } = o
            {
                // The truth as of the measurement model's lags (see `ekf.rs`).
                let at = |lag_us: f64| {
                    let t = t_us - lag_us.round() as i64;
                    let s = truth.trajectory.iter().find(|s| s.t_us >= t)?;
                    g2.project(&Vector3::from(s.p_m))
                };
                let (Some(q_uv), Some(q_d)) = (at(ekf.lag_uv_us), at(ekf.lag_d_us)) else {
                    return;
                };
                if q_d.z < 12.0 {
                    all.push([u_px - q_uv.x, v_px - q_uv.y, d_px - q_d.z]);
                }
            }
        });
    }
    assert!(all.len() > 500, "only {} measurements", all.len());
    // (bias, median absolute deviation) bounds per axis u, v, d, from the EKF's noise model:
    // a measurement's whole error, white and persistent.
    let whole = |white: f64, persistent: f64| (persistent, 0.6745 * white.hypot(persistent));
    let bounds = [
        whole(ekf.sigma_uv_px, ekf.bias_uv_px),
        whole(ekf.sigma_uv_px, ekf.bias_uv_px),
        whole(ekf.sigma_d_px, ekf.bias_d_px),
    ];
    for k in 0..3 {
        let n = all.len() as f64;
        let m = all.iter().map(|a| a[k]).sum::<f64>() / n;
        let sd = (all.iter().map(|a| (a[k] - m).powi(2)).sum::<f64>() / n).sqrt();
        let mut v: Vec<f64> = all.iter().map(|a| (a[k] - m).abs()).collect();
        v.sort_by(f64::total_cmp);
        eprintln!(
            "axis {k}: n {} mean {m:.3} sd {sd:.3} median|dev| {:.3} p95 {:.3}",
            all.len(),
            v[v.len() / 2],
            v[v.len() * 95 / 100]
        );
        let (bias, mad) = bounds[k];
        assert!(m.abs() <= bias, "axis {k}: bias {m}");
        assert!(
            v[v.len() / 2] <= mad,
            "axis {k}: median |dev| {}",
            v[v.len() / 2]
        );
    }
}
