//! Evaluation on simulated throws: simulate a throw with the true rig, run the predictor with
//! (possibly another) calibration, and compare its first warning with the truth
//! (`evade eval throws`, `evade demo`).
//!
//! It lives in the CLI, not in the onboard runtime, because it needs the simulator and its
//! truth. The runtime's tests and benches, and the end-to-end tests, include this file
//! (`#[path]`); it names everything by absolute paths so that it compiles in each.

use evade_rigs::sim::PixelParams;
use evade_rigs::sim::throw::{self, Aim, ThrowConfig};
use evade_rigs::sim::truth::ThrowTruth;
use evade_rigs::{Event, Rig};
use serde::Serialize;

use evade_rigs::sim::SimError;
use evade_runtime::{
    GeometryError, Output, Predictor, PredictorConfig, PredictorError, RectifiedRig, replay,
};

/// Why a throw could not be evaluated.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The simulator refused the throw or its pixels.
    #[error("simulating throw {seed}: {source}")]
    Simulation {
        /// The throw's seed.
        seed: u64,
        /// The simulator's error.
        source: SimError,
    },
    /// The calibration cannot drive the predictor.
    #[error("the calibration cannot drive the predictor: {0}")]
    Geometry(#[from] GeometryError),
    /// The predictor refused its configuration.
    #[error("the predictor: {0}")]
    Predictor(#[from] PredictorError),
}

/// One throw's outcome.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ThrowResult {
    /// Seed of the throw.
    pub seed: u64,
    /// Aimed at the vehicle.
    pub aimed_hit: bool,
    /// The ball's centre entered the safety sphere (the truth).
    pub hit: bool,
    /// Closest approach, m.
    pub closest_m: f64,
    /// Launch, µs.
    pub launch_us: i64,
    /// Entry into the safety sphere, µs.
    pub entry_us: Option<i64>,
    /// The first warning, µs.
    pub first_warning_us: Option<i64>,
    /// Entry minus first warning, s.
    pub margin_s: Option<f64>,
    /// When the ball's image first reached a radius of [`RESOLVED_RADIUS_PX`] in the true
    /// rig's left camera after launch, µs: the truth's bound on how early any tracker can
    /// hold it.
    pub resolved_us: Option<i64>,
    /// Events per camera.
    pub events: [u64; 2],
    /// Stereo measurements.
    pub measurements: u64,
    /// EKF resets.
    pub resets: u64,
}

/// The image radius from which a ball counts as resolved, px: a ball whose image is smaller
/// covers less than one pixel's width either side of its centre.
pub const RESOLVED_RADIUS_PX: f64 = 1.0;

/// The first trajectory sample after launch at which the ball's centre is in `rig`'s left
/// image and its image radius there
/// (`f r / (z - r)`, as the simulator draws it) reaches [`RESOLVED_RADIUS_PX`], µs.
pub fn resolved_us(rig: &Rig, truth: &ThrowTruth) -> Option<i64> {
    let cam = &rig.left;
    let f = cam.intrinsics.fx.max(cam.intrinsics.fy);
    let r = truth.ball_radius_m;
    truth
        .trajectory
        .iter()
        .filter(|s| s.t_us >= truth.launch_us)
        .find(|s| {
            let c = rig.body_to_left(&nalgebra::Vector3::from(s.p_m));
            let in_view = cam.project(&c).is_some_and(|q| {
                (0.0..f64::from(cam.width)).contains(&q.x)
                    && (0.0..f64::from(cam.height)).contains(&q.y)
            });
            c.z > r && in_view && f * r / (c.z - r) >= RESOLVED_RADIUS_PX
        })
        .map(|s| s.t_us)
}

/// Simulates throw `seed` (`aim`) with `rig`: the truth and both cameras' events.
pub fn simulate_throw(
    rig: &Rig,
    aim: Aim,
    seed: u64,
    throw_config: &ThrowConfig,
    pixel: &PixelParams,
) -> Result<(ThrowTruth, [Vec<Event>; 2]), EvalError> {
    let mut ev: [Vec<Event>; 2] = [Vec::new(), Vec::new()];
    let truth = throw::simulate(
        rig,
        &ThrowConfig {
            aim,
            ..throw_config.clone()
        },
        pixel,
        seed,
        &mut |k, e| {
            ev[k].extend_from_slice(e);
            Ok(())
        },
    )
    .map_err(|source| EvalError::Simulation { seed, source })?;
    Ok((truth, ev))
}

/// [`simulate_throw`] with the default throw and pixels but background noise of `noise_hz`
/// per pixel: the streams of the runtime's tests and benches.
// Used by the runtime's tests and benches only, not by the CLI.
#[allow(dead_code)]
pub fn simulate_noisy_throw(
    rig: &Rig,
    aim: Aim,
    seed: u64,
    noise_hz: f64,
) -> Result<(ThrowTruth, [Vec<Event>; 2]), EvalError> {
    let pixel = PixelParams {
        noise_hz,
        ..PixelParams::default()
    };
    simulate_throw(rig, aim, seed, &ThrowConfig::default(), &pixel)
}

/// Simulates throw `seed` (`aim`) with `true_rig` and runs the predictor with `calibration`.
pub fn run_throw(
    true_rig: &Rig,
    calibration: &Rig,
    aim: Aim,
    seed: u64,
    throw_config: &ThrowConfig,
    pixel: &PixelParams,
    config: &PredictorConfig,
) -> Result<ThrowResult, EvalError> {
    let (truth, ev) = simulate_throw(true_rig, aim, seed, throw_config, pixel)?;
    let geom = RectifiedRig::new(calibration)?;
    let mut p = Predictor::new(geom, config)?;
    let mut first = None;
    replay(&mut p, &ev[0], &ev[1], &mut |o| {
        if let Output::Warning { t_us, .. } = o
            && first.is_none()
        {
            first = Some(t_us);
        }
    });
    let s = p.stats();
    Ok(ThrowResult {
        seed,
        aimed_hit: matches!(aim, Aim::Hit),
        hit: truth.enters_safety_sphere,
        closest_m: truth.closest_approach_m,
        launch_us: truth.launch_us,
        entry_us: truth.safety_entry_us,
        first_warning_us: first,
        margin_s: truth
            .safety_entry_us
            .zip(first)
            .map(|(e, w)| (e - w) as f64 * 1e-6),
        resolved_us: resolved_us(true_rig, &truth),
        events: [ev[0].len() as u64, ev[1].len() as u64],
        measurements: s.measurements,
        resets: s.resets,
    })
}

/// The table of an evaluation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Throws that entered the safety sphere.
    pub hits: usize,
    /// Of those, warned before entry.
    pub hits_predicted: usize,
    /// Throws that did not.
    pub misses: usize,
    /// Of those, never warned.
    pub misses_rejected: usize,
    /// Median margin of the predicted hits, s.
    pub median_margin_s: Option<f64>,
    /// 10th percentile of the margins, s.
    pub p10_margin_s: Option<f64>,
    /// Smallest margin, s.
    pub min_margin_s: Option<f64>,
    /// Median over the hits of the time from the ball's image reaching
    /// [`RESOLVED_RADIUS_PX`] to its entry into the safety sphere, s: the margin a predictor
    /// that holds a ball from the moment it is resolved could have at best (the resolution's
    /// bound on the median margin).
    pub median_resolved_margin_s: Option<f64>,
}

/// Summarises results: a hit counts as predicted when warned before it entered the sphere.
pub fn summarise(results: &[ThrowResult]) -> Summary {
    let hits: Vec<&ThrowResult> = results.iter().filter(|r| r.hit).collect();
    let mut margins: Vec<f64> = hits
        .iter()
        .filter_map(|r| r.margin_s)
        .filter(|m| *m > 0.0)
        .collect();
    margins.sort_by(f64::total_cmp);
    // The one percentile definition of the workspace (linear interpolation, Hyndman-Fan 7).
    let q = |p: f64| evade_rigs::quantile_sorted(&margins, p);
    let mut resolved: Vec<f64> = hits
        .iter()
        .filter_map(|r| {
            let (e, v) = r.entry_us.zip(r.resolved_us)?;
            Some((e - v).max(0) as f64 * 1e-6)
        })
        .collect();
    resolved.sort_by(f64::total_cmp);
    let misses = results.len() - hits.len();
    Summary {
        hits: hits.len(),
        hits_predicted: margins.len(),
        misses,
        misses_rejected: results
            .iter()
            .filter(|r| !r.hit && r.first_warning_us.is_none())
            .count(),
        median_margin_s: q(0.5),
        p10_margin_s: q(0.1),
        min_margin_s: margins.first().copied(),
        median_resolved_margin_s: evade_rigs::quantile_sorted(&resolved, 0.5),
    }
}
