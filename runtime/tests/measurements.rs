//! Stereo measurements against the simulator's truth: the image position and disparity of
//! the ball, over eight throws (hits and misses), median absolute errors and bias, asserted
//! against the noise model the EKF assumes (`sigma_uv_px`, `sigma_d_px`): a bias within half
//! a standard deviation, and a median absolute deviation within a Gaussian's (0.6745 σ).
//! Measured: u 0.02 / 0.21 px, v 0.05 / 0.47 px, d -0.155 / 0.11 px (bias / median |dev|).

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
                let Some(s) = truth.trajectory.iter().find(|s| s.t_us >= t_us) else {
                    return;
                };
                let q = g2.project(&Vector3::from(s.p_m)).expect("ok");
                if q.z < 12.0 {
                    all.push([u_px - q.x, v_px - q.y, d_px - q.z]);
                }
            }
        });
    }
    assert!(all.len() > 500, "only {} measurements", all.len());
    // (bias, median absolute deviation) bounds per axis u, v, d, from the EKF's noise model.
    let ekf = PredictorConfig::default().ekf;
    let bounds = [ekf.sigma_uv_px, ekf.sigma_uv_px, ekf.sigma_d_px].map(|s| (0.5 * s, 0.6745 * s));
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
