//! A simulated throw's stereo measurements as the predictor outputs them, for the tests that
//! run a filter of their own on them (`consistency.rs`, `nees_measure.rs`). The including
//! test has the throw evaluation (`src/eval/throws.rs`) as `mod throws` at its root.

use evade_rigs::Rig;
use evade_rigs::sim::PixelParams;
use evade_rigs::sim::throw::{Aim, ThrowConfig};
use evade_rigs::sim::truth::ThrowTruth;
use evade_runtime::{Output, Predictor, PredictorConfig, RectifiedRig};

/// One stereo measurement: `(t_us, u_px, v_px, d_px, r_px)`.
pub type Meas = (i64, f64, f64, f64, f64);

/// Throw `seed` at `rig` (a hit for even seeds, a miss for odd ones; default throw and
/// pixels): its truth, the rig's geometry and the predictor's measurements, in order.
pub fn measured_throw(
    rig: &Rig,
    seed: u64,
    config: &PredictorConfig,
) -> (ThrowTruth, RectifiedRig, Vec<Meas>) {
    let aim = if seed % 2 == 0 { Aim::Hit } else { Aim::Miss };
    let (truth, ev) = super::throws::simulate_throw(
        rig,
        aim,
        seed,
        &ThrowConfig::default(),
        &PixelParams::default(),
    )
    .expect("sim");
    let geom = RectifiedRig::new(rig).expect("geometry");
    let mut p = Predictor::new(geom.clone(), config).expect("predictor");
    let mut ms = Vec::new();
    p.push_streams(&ev[0], &ev[1], &mut |o| {
        if let Output::Measurement {
            t_us,
            u_px,
            v_px,
            d_px,
            r_px,
        } = o
        {
            ms.push((t_us, u_px, v_px, d_px, r_px));
        }
    });
    (truth, geom, ms)
}
