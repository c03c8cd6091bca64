//! The fast predictor ([`Predictor::new`]) against the paper-literal reference
//! ([`Predictor::reference`]: per event, eq. 1's argmax over all trackers in `f64`, exact
//! decays, std `exp` and `sqrt`, no lanes, blocks or lazy reference times; the disparity of
//! eqs. 6-7 summed directly over the SAEs) on the same streams: simulated throws and the shared real recordings (`../shared/realdata`, which must
//! be there: a missing copy fails the test, naming the path). The tolerances, and why, are on
//! [`ThrowTolerance`] and [`RealTolerance`]; every comparison is shown to be able to fail on
//! a deliberately perturbed reference (the right camera one pixel further left, i.e. one
//! pixel more disparity; or four more consecutive decisions needed for a warning).
//!
//! **Throws** (one ball, a clean scene): the two agree nearly tick for tick and are compared
//! tightly. Measured on the 16 throws when this was written: at least 90 % of each run's
//! measurements at common ticks (the rest at the track's end), |Δd| 0 at the 95th
//! percentile and 0.4 px at most, |Δ(u, v)| 0 at the 95th percentile and 1.6 px at most,
//! |Δp| 0.019 m and |Δv| 0.45 m/s at most, the same 8 throws warned, each first warning at
//! the same microsecond.
//!
//! **Noisy throws** (`noisy_throws_fast_and_reference_agree`): they agree since the bug this
//! test found in the fast bank's block assignment was fixed, see that test.
//!
//! **Real recordings** (many objects, noise): which tracker an event feeds, and so which
//! trackers exist and which pair is measured, is chaotic there: dropping one event in a
//! thousand from one camera changes the fast path's own measurement count by up to a factor
//! 1.6 (and the reference's by as much). So there the comparison is of what is not chaotic:
//! the disparity at the ticks where both measure, the disparities' accuracy against the known
//! shift, the EKF depth's accuracy against the scene's known depth, the number of
//! measurements within a factor, and the (absent) warnings. Measured on the 12 shifted pairs
//! and the stereo pendulum: |Δd| at most 0.1 px at the 95th percentile, counts within a
//! factor 1.47 (`eber_Lapiseira` at 3 px, 2623 fast against 1789; the stereo pendulum, on its
//! own calibration, 3980 against 3987), 99.6 % or more of each run's
//! disparities within `D_SCALE_PX` (0.5 px) of the shift in both, 70-100 % of the states within one
//! measurement's depth error of the true depth (the two runs' shares at most 0.11 apart),
//! no warnings.

#[path = "../../src/eval/idle.rs"]
#[allow(dead_code)]
mod idle;
#[allow(dead_code)]
mod realdata;
#[path = "../../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

use evade_rigs::sim::PixelParams;
use evade_rigs::sim::throw::{Aim, ThrowConfig};
use evade_rigs::{Event, Rig, catalog};
use evade_runtime::{Output, Predictor, PredictorConfig, RectifiedRig};
use idle::{Shift, shifted_pair};

/// What a predictor put out on a pair of streams.
#[derive(Debug, Default)]
struct Run {
    /// `(t_us, [u_px, v_px, d_px])`.
    meas: Vec<(i64, [f64; 3])>,
    /// `(t_us, p_m, v_mps)`.
    states: Vec<(i64, [f64; 3], [f64; 3])>,
    /// Warning times, µs.
    warnings: Vec<i64>,
}

impl Run {
    /// The run before `t_us` (all of it for `None`): what a throw's comparison covers, up to
    /// the ball's entry into the safety sphere. After it nothing is decided any more, and
    /// the ball, tens of pixels across and leaving the image, is tracked in fragments whose
    /// placement a tiny difference moves (measured: throw 10 of the paper's rig, 8 ms after
    /// its entry, measured 40.5 and 37.5 px on two fragments).
    fn until(mut self, t_us: Option<i64>) -> Run {
        if let Some(t) = t_us {
            self.meas.retain(|m| m.0 < t);
            self.states.retain(|s| s.0 < t);
            self.warnings.retain(|&w| w < t);
        }
        self
    }
}

fn run(rig: &Rig, config: &PredictorConfig, reference: bool, l: &[Event], r: &[Event]) -> Run {
    let geom = RectifiedRig::new(rig).expect("geometry");
    let mut p = if reference {
        Predictor::reference(geom, config)
    } else {
        Predictor::new(geom, config)
    }
    .expect("predictor");
    let mut out = Run::default();
    p.push_streams(l, r, &mut |o| match o {
        Output::Measurement {
            t_us,
            u_px,
            v_px,
            d_px,
            ..
        } => out.meas.push((t_us, [u_px, v_px, d_px])),
        Output::State { t_us, p_m, v_mps } => out.states.push((t_us, p_m, v_mps)),
        Output::Warning { t_us, .. } => out.warnings.push(t_us),
    });
    out
}

/// The `q` quantile of `v` (nearest rank); 0 for none.
fn quantile(v: &[f64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(((v.len().max(1) - 1) as f64 * q).round() as usize)
        .copied()
        .unwrap_or(0.0)
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The differences between two runs on the same streams, at the ticks where both measured
/// (the measurement ticks depend on the event times only, so both runs share them).
#[derive(Debug, Default)]
struct Differences {
    /// Measurements of each run.
    counts: [usize; 2],
    /// Ticks where both measured.
    common: usize,
    /// `|Δd|` per common tick, px.
    d_px: Vec<f64>,
    /// `max(|Δu|, |Δv|)` per common tick, px.
    uv_px: Vec<f64>,
    /// `|Δp|`, m, and `|Δv|`, m/s, per state at a common time.
    p_m: Vec<f64>,
    v_mps: Vec<f64>,
}

fn differences(a: &Run, b: &Run) -> Differences {
    let mut out = Differences {
        counts: [a.meas.len(), b.meas.len()],
        ..Differences::default()
    };
    for (t, x) in &a.meas {
        if let Some((_, y)) = b.meas.iter().find(|(s, _)| s == t) {
            out.common += 1;
            out.d_px.push((x[2] - y[2]).abs());
            out.uv_px.push((x[0] - y[0]).abs().max((x[1] - y[1]).abs()));
        }
    }
    for (t, p, v) in &a.states {
        if let Some((_, q, w)) = b.states.iter().find(|(s, _, _)| s == t) {
            out.p_m.push(dist(p, q));
            out.v_mps.push(dist(v, w));
        }
    }
    out
}

/// The scale of a measurement's image-position error the tolerances are set in, px: the
/// recent-event centroid's errors are up to about a pixel (the whole error's σ is 0.49 px in
/// the EKF's model; `sigma_uv_px` is only its white part).
const UV_SCALE_PX: f64 = 1.0;
/// The scale of a disparity error the tolerances are set in, px: beyond it a disparity is a
/// gross error (2.6 times the whole error's σ in the EKF's model, 0.19 px).
const D_SCALE_PX: f64 = 0.5;

/// The tolerances on a throw (one ball), with their reasons.
#[derive(Clone, Copy, Debug)]
struct ThrowTolerance {
    /// Most measurements of a run, as a share of its measurements, at ticks where the other
    /// did not measure, not counting those within `tracker.tau_us` of the end of either
    /// track (0.05). Where a track ends is fragile: the ball, far and a few pixels across,
    /// leaves the refinement's reach or its tracker's activity (time constant τ = 100 ms)
    /// falls below `min_activity`, a threshold crossing that a small difference in activity
    /// moves by a fraction of τ. Elsewhere a refused or gated measurement may differ at a
    /// few of a track's 80-200 ticks.
    stray: f64,
    /// Least share of each run's measurements at common ticks (0.5): the excused window at
    /// a track's end (τ, 50 ticks) is at most half of a track of 100 ticks or more; so a run
    /// that measures nothing (or another track) where the other measures does not pass.
    min_common: f64,
    /// `tracker.tau_us`, µs.
    tau_us: i64,
    /// 95th percentile of `|Δd|` at common ticks: one fine step of the refinement (0.1 px,
    /// a fifth of `D_SCALE_PX`): the same shift found, to its resolution.
    d_p95_px: f64,
    /// Largest `|Δd|`: one coarse step (1 px, 2 `D_SCALE_PX`): the EKF gates such outliers.
    d_max_px: f64,
    /// 95th percentile of `max(|Δu|, |Δv|)`: a tenth of `UV_SCALE_PX` (0.1 px).
    uv_p95_px: f64,
    /// Largest: 2 `UV_SCALE_PX` (2 px), where the window moved with a differing tracker.
    uv_max_px: f64,
    /// Largest `|Δp|` of the EKF's states at common times: a tenth of the safety radius
    /// (0.05 m of 0.5 m), far below what moves a decision.
    p_max_m: f64,
    /// 95th percentile of `|Δv|` at common times: 0.5 m/s, half the EKF's own velocity
    /// uncertainty over a track's first tens of updates (see `v_max_mps`; measured 0.28 m/s
    /// with the filter that carries the measurements' persistent errors, 0.25 was the bound
    /// before it).
    v_p95_mps: f64,
    /// Largest `|Δv|`: 1 m/s, a fifth of a throw's speed: early in a track (its first tens
    /// of updates) the EKF's velocity is uncertain by about that much in depth, and one
    /// measurement more or less (allowed by `stray`) moves it by up to its uncertainty.
    v_max_mps: f64,
    /// Largest difference of the first warnings' times: `decision.consecutive` measurement
    /// intervals (6 ms): a decision near the threshold flipped at that many ticks delays
    /// the streak by as many.
    warning_us: i64,
}

impl ThrowTolerance {
    fn new(config: &PredictorConfig) -> Self {
        ThrowTolerance {
            stray: 0.05,
            min_common: 0.5,
            tau_us: config.tracker.tau_us as i64,
            d_p95_px: config.disparity.fine_step_px,
            d_max_px: config.disparity.coarse_step_px,
            uv_p95_px: 0.1 * UV_SCALE_PX,
            uv_max_px: 2.0 * UV_SCALE_PX,
            p_max_m: 0.05,
            v_p95_mps: 0.5,
            v_max_mps: 1.0,
            warning_us: config.decision.consecutive as i64 * config.disparity.interval_us,
        }
    }

    /// Whether `fast` and `reference` agree on one throw; the first disagreement if not.
    fn check(&self, fast: &Run, reference: &Run) -> Result<(), String> {
        const EPS: f64 = 1e-9;
        let d = differences(fast, reference);
        let last = |r: &Run| r.meas.last().map_or(i64::MIN, |m| m.0);
        let end_us = last(fast).min(last(reference)).saturating_sub(self.tau_us);
        for (k, &n) in d.counts.iter().enumerate() {
            if (d.common as f64) < self.min_common * n as f64 {
                return Err(format!("run {k}: {} of {n} measurements common", d.common));
            }
        }
        for (k, (a, b)) in [(fast, reference), (reference, fast)]
            .into_iter()
            .enumerate()
        {
            let stray = a
                .meas
                .iter()
                .filter(|m| m.0 < end_us && !b.meas.iter().any(|n| n.0 == m.0))
                .count();
            if stray as f64 > self.stray * a.meas.len() as f64 {
                return Err(format!(
                    "run {k}: {stray} of {} measurements at ticks the other lacks",
                    a.meas.len()
                ));
            }
        }
        let checks = [
            ("|Δd| p95", quantile(&d.d_px, 0.95), self.d_p95_px),
            ("|Δd| max", quantile(&d.d_px, 1.0), self.d_max_px),
            ("|Δuv| p95", quantile(&d.uv_px, 0.95), self.uv_p95_px),
            ("|Δuv| max", quantile(&d.uv_px, 1.0), self.uv_max_px),
            ("|Δp| max", quantile(&d.p_m, 1.0), self.p_max_m),
            ("|Δv| p95", quantile(&d.v_mps, 0.95), self.v_p95_mps),
            ("|Δv| max", quantile(&d.v_mps, 1.0), self.v_max_mps),
        ];
        for (what, got, bound) in checks {
            if got > bound + EPS {
                return Err(format!("{what} {got} > {bound}"));
            }
        }
        match (fast.warnings.first(), reference.warnings.first()) {
            (None, None) => Ok(()),
            (Some(a), Some(b)) if (a - b).abs() <= self.warning_us => Ok(()),
            (a, b) => Err(format!("first warnings {a:?} vs {b:?}")),
        }
    }
}

/// The right camera's events one pixel further left: one pixel more disparity.
fn shifted_right(events: &[Event]) -> Vec<Event> {
    events
        .iter()
        .filter(|e| e.x >= 1)
        .map(|e| Event { x: e.x - 1, ..*e })
        .collect()
}

/// Summarises the throws' differences (for the record; asserted per throw).
fn report_throws(d: &[Differences]) {
    let all = |f: fn(&Differences) -> &Vec<f64>| d.iter().flat_map(f).copied().collect::<Vec<_>>();
    let (dd, duv, dp, dv) = (
        all(|x| &x.d_px),
        all(|x| &x.uv_px),
        all(|x| &x.p_m),
        all(|x| &x.v_mps),
    );
    let coverage = d
        .iter()
        .map(|x| x.common as f64 / x.counts[0].max(x.counts[1]).max(1) as f64)
        .fold(1.0, f64::min);
    eprintln!(
        "throws: least coverage {coverage:.3}; |Δd| p95 {:.3} max {:.3} px; |Δuv| p95 {:.3} max \
         {:.3} px; |Δp| p95 {:.4} max {:.4} m; |Δv| p95 {:.4} max {:.4} m/s",
        quantile(&dd, 0.95),
        quantile(&dd, 1.0),
        quantile(&duv, 0.95),
        quantile(&duv, 1.0),
        quantile(&dp, 0.95),
        quantile(&dp, 1.0),
        quantile(&dv, 0.95),
        quantile(&dv, 1.0),
    );
}

/// Runs throws `seeds` (even seeds aimed at the vehicle) on the paper's rig with `pixel`
/// through both predictors and asserts that they agree within [`ThrowTolerance`] (which
/// includes warning on the same throws); on the first two, that a perturbed reference does
/// not pass. Returns the hits and how many throws warned.
fn throws_agree(
    seeds: std::ops::Range<u64>,
    pixel: &PixelParams,
    uv_max_px: f64,
) -> (usize, usize) {
    let rig = catalog::load_rig("paper").expect("rig");
    let config = PredictorConfig::default();
    let tol = ThrowTolerance {
        uv_max_px,
        ..ThrowTolerance::new(&config)
    };
    let mut diffs = Vec::new();
    let (mut warned, mut hits) = (0, 0);
    let first = seeds.start;
    for seed in seeds {
        let aim = if seed % 2 == 0 { Aim::Hit } else { Aim::Miss };
        let (truth, ev) =
            throws::simulate_throw(&rig, aim, seed, &ThrowConfig::default(), pixel).expect("sim");
        let entry = truth.safety_entry_us;
        let fast = run(&rig, &config, false, &ev[0], &ev[1]).until(entry);
        let reference = run(&rig, &config, true, &ev[0], &ev[1]).until(entry);
        tol.check(&fast, &reference)
            .unwrap_or_else(|e| panic!("throw {seed}: {e}"));
        hits += usize::from(truth.enters_safety_sphere);
        warned += usize::from(!fast.warnings.is_empty());
        diffs.push(differences(&fast, &reference));
        if seed < first + 2 {
            // The comparison can fail: a reference seeing one pixel more disparity (as with a
            // rectification off by a pixel) fails on the disparity ...
            // (Whichever check fails first: such a run also measures at other ticks.)
            let off = run(&rig, &config, true, &ev[0], &shifted_right(&ev[1]));
            tol.check(&fast, &off)
                .expect_err("a reference one pixel off passes");
            let d_p95 = quantile(&differences(&fast, &off).d_px, 0.95);
            assert!(
                d_p95 > tol.d_p95_px,
                "throw {seed}: a reference one pixel off differs by {d_p95} px in disparity"
            );
            // ... and one that needs four more consecutive decisions to warn (8 ms later) on
            // the warnings.
            if !fast.warnings.is_empty() {
                let mut late = config.clone();
                late.decision.consecutive += 4;
                let slow = run(&rig, &late, true, &ev[0], &ev[1]);
                let e = tol
                    .check(&fast, &slow)
                    .expect_err("a reference warning four ticks later passes");
                assert!(e.contains("first warnings"), "throw {seed}: {e}");
            }
        }
    }
    report_throws(&diffs);
    (hits, warned)
}

/// Sixteen simulated throws on the paper's rig (eight aimed at the vehicle) with the default
/// pixels: the fast path and the reference agree within [`ThrowTolerance`], warn on the same
/// throws (all hits), and a perturbed reference does not pass.
#[test]
fn throws_fast_and_reference_agree() {
    let (hits, warned) = throws_agree(1..17, &PixelParams::default(), 2.0 * UV_SCALE_PX);
    assert!(
        hits >= 6 && warned >= hits,
        "{warned} warned of {hits} hits"
    );
}

/// The same with background noise of 1 Hz per pixel and a 5 % contrast-threshold mismatch
/// (the acceptance's noisy case), the largest position difference allowed 3 px (a stray
/// tracker near the ball, which noise makes, can hold the measured pair for a tick: the
/// ball's image radius at 2 m). This found a bug: the fast bank's block assignment seeded an
/// event that no tracker explained at the block's start even when a predecessor in the block
/// had since moved or widened a tracker to explain it, where the reference (and the one-event
/// `push`) assign it; in noise the ball's track then ended early (seed 24: 168 fast
/// measurements against 266; seed 23: 130 against 184). The bank now tries the trackers as
/// they are before seeding; measured since: coverage at least 0.914, every p95 difference 0,
/// |Δuv| 2.63 px at most, |Δv| 0.54 m/s at most.
#[test]
fn noisy_throws_fast_and_reference_agree() {
    let noisy = PixelParams {
        noise_hz: 1.0,
        c_sigma: 0.05,
        ..PixelParams::default()
    };
    let (hits, warned) = throws_agree(13..25, &noisy, 3.0 * UV_SCALE_PX);
    assert!(
        hits >= 4 && warned >= hits,
        "{warned} warned of {hits} hits"
    );
}

/// The share of `run`'s EKF states whose depth (in the rectified frame) is within one
/// measurement's depth error (`Z sigma_d / d`) of the idle scene's true `f b / shift`.
fn depth_share(run: &Run, geom: &RectifiedRig, shift_px: f64, sigma_d_px: f64) -> f64 {
    let z_true = geom.f_px() * geom.baseline_m() / shift_px;
    let r = geom.rect_to_body_rotation();
    let t = geom.rect_to_body(&nalgebra::Vector3::zeros());
    let near = run.states.iter().filter(|(_, p, _)| {
        let rect = r.transpose() * (nalgebra::Vector3::from(*p) - t);
        (rect.z - z_true).abs() <= z_true * sigma_d_px / shift_px
    });
    near.count() as f64 / run.states.len().max(1) as f64
}

/// The tolerances on a real idle pair (a recording and its copy shifted by `shift_px`), with
/// their reasons (see the module docs for why there is no per-tick comparison of the
/// matched pair's position or of the track).
#[derive(Clone, Copy, Debug)]
struct RealTolerance {
    /// 95th percentile of `|Δd|` at the ticks where both measured: two fine steps (0.2 px,
    /// 0.4 `D_SCALE_PX`; a fractional shift rounded at random per event leaves the optimum
    /// flat over a fine step).
    d_p95_px: f64,
    /// The measurement counts within this factor of each other (2): dropping one event in a
    /// thousand changes the fast path's own count by up to a factor 1.6 on these scenes.
    count_factor: f64,
    /// Least share of each run's disparities within `D_SCALE_PX` of the true shift (0.95):
    /// the scene sits at one depth, so beyond `D_SCALE_PX` is a gross error.
    min_share: f64,
    /// The two runs' shares within this of each other (0.02): the reference makes no more
    /// than two gross errors per hundred measurements more or fewer than the fast path.
    share_diff: f64,
    /// Least share of each run's EKF states whose depth is within one measurement's depth
    /// error (`Z sigma_d / d`) of the scene's `f b / shift` (0.5): fed disparities within
    /// `D_SCALE_PX` of the shift, the track leaves that band only by its ballistic model's
    /// extrapolation of an object that moves sideways (measured 0.70-1.0).
    min_depth_share: f64,
    /// The two runs' depth shares within this of each other (0.2; measured up to 0.11, on
    /// the pendulum's right camera at 3 px, where the tracks differ most).
    depth_share_diff: f64,
}

impl RealTolerance {
    fn new() -> Self {
        RealTolerance {
            d_p95_px: 0.2,
            count_factor: 2.0,
            min_share: 0.95,
            share_diff: 0.02,
            min_depth_share: 0.5,
            depth_share_diff: 0.2,
        }
    }

    /// Whether `fast` and `reference` agree on a pair seen with `geom` whose true disparity
    /// is `shift_px` (`None`: unknown); the first disagreement if not.
    fn check(
        &self,
        fast: &Run,
        reference: &Run,
        geom: &RectifiedRig,
        shift_px: Option<f64>,
        sigma_d_px: f64,
    ) -> Result<(), String> {
        if !(fast.warnings.is_empty() && reference.warnings.is_empty()) {
            return Err(format!(
                "warnings {:?} vs {:?}",
                fast.warnings, reference.warnings
            ));
        }
        let d = differences(fast, reference);
        let [a, b] = d.counts.map(|n| n as f64);
        if a.max(b) > self.count_factor * a.min(b) {
            return Err(format!("measurements {a} vs {b}"));
        }
        let p95 = quantile(&d.d_px, 0.95);
        if p95 > self.d_p95_px + 1e-9 {
            return Err(format!("|Δd| p95 {p95} > {}", self.d_p95_px));
        }
        if let Some(s) = shift_px {
            let share = |r: &Run| {
                r.meas
                    .iter()
                    .filter(|m| (m.1[2] - s).abs() <= sigma_d_px)
                    .count() as f64
                    / r.meas.len() as f64
            };
            let (x, y) = (share(fast), share(reference));
            // No measurement at all (the same in both, by the count's check) is no error.
            if !fast.meas.is_empty()
                && (x.min(y) < self.min_share || (x - y).abs() > self.share_diff)
            {
                return Err(format!("shares within sigma_d of the shift: {x} vs {y}"));
            }
            let (x, y) = (
                depth_share(fast, geom, s, sigma_d_px),
                depth_share(reference, geom, s, sigma_d_px),
            );
            if !fast.states.is_empty()
                && (x.min(y) < self.min_depth_share || (x - y).abs() > self.depth_share_diff)
            {
                return Err(format!("depth shares {x} vs {y}"));
            }
        }
        Ok(())
    }
}

/// The real recordings as idle pairs (shifts of 3 and 5.5 px, the paper's rig) and the real
/// stereo pendulum: the fast path and the reference agree within [`RealTolerance`], neither
/// warns, and a reference one pixel off does not pass.
#[test]
fn real_recordings_fast_and_reference_agree() {
    let rig = catalog::load_rig("paper").expect("rig");
    let config = PredictorConfig::default();
    let sigma_d = D_SCALE_PX;
    let tol = RealTolerance::new();
    let mut measured = 0;
    for (name, ev) in &realdata::recordings() {
        for shift_px in [3.0, 5.5] {
            let s = Shift {
                shift_px,
                dy_px: 0,
                speed: 1,
                seed: 1,
            };
            let [l, r] = shifted_pair(ev, 128, 128, &s);
            let fast = run(&rig, &config, false, &l, &r);
            let reference = run(&rig, &config, true, &l, &r);
            let d = differences(&fast, &reference);
            let share = |r: &Run| {
                let near = r
                    .meas
                    .iter()
                    .filter(|m| (m.1[2] - shift_px).abs() <= sigma_d);
                near.count() as f64 / r.meas.len().max(1) as f64
            };
            let geom = RectifiedRig::new(&rig).expect("geometry");
            let depth = |r: &Run| depth_share(r, &geom, shift_px, sigma_d);
            eprintln!(
                "{name} {shift_px} px: measurements {:?}, {} common, |Δd| p95 {:.2} max {:.2} \
                 px; within sigma_d of the shift {:.3} / {:.3}; states {} / {}, depth within \
                 sigma {:.3} / {:.3}",
                d.counts,
                d.common,
                quantile(&d.d_px, 0.95),
                quantile(&d.d_px, 1.0),
                share(&fast),
                share(&reference),
                fast.states.len(),
                reference.states.len(),
                depth(&fast),
                depth(&reference),
            );
            tol.check(&fast, &reference, &geom, Some(shift_px), sigma_d)
                .unwrap_or_else(|e| panic!("{name} {shift_px} px: {e}"));
            if d.common > 100 {
                measured += 1;
                // The comparison can fail: a reference one pixel off.
                let off = run(&rig, &config, true, &l, &shifted_right(&r));
                assert!(
                    tol.check(&fast, &off, &geom, Some(shift_px), sigma_d)
                        .is_err(),
                    "{name} {shift_px} px: a reference one pixel off passes"
                );
            }
        }
    }
    let dir = realdata::realdata().join("stereo-edvs-pendulum");
    let (l, _) = realdata::read_all(&dir.join("left.txt"));
    let (r, _) = realdata::read_all(&dir.join("right.txt"));
    // On its own calibration (`pendulum.rs`): on the paper's rig, 12 cm apart, its ball
    // would be 0.4-0.9 m away, inside the vehicle's 0.5 m safety radius, and a warning right.
    let rig = realdata::pendulum_rig(
        realdata::PENDULUM_ROW_OFFSET_PX,
        realdata::PENDULUM_MEDIAN_DISPARITY_PX,
    );
    let fast = run(&rig, &config, false, &l, &r);
    let reference = run(&rig, &config, true, &l, &r);
    let d = differences(&fast, &reference);
    eprintln!(
        "stereo pendulum: measurements {:?}, {} common, |Δd| p95 {:.2} max {:.2} px",
        d.counts,
        d.common,
        quantile(&d.d_px, 0.95),
        quantile(&d.d_px, 1.0),
    );
    let geom = RectifiedRig::new(&rig).expect("geometry");
    tol.check(&fast, &reference, &geom, None, sigma_d)
        .unwrap_or_else(|e| panic!("stereo pendulum: {e}"));
    // The pairs exercised the comparison.
    assert!(measured >= 8, "only {measured} pairs measured");
}
