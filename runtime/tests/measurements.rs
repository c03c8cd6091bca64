//! Stereo measurements against the simulator's truth, over eight throws (hits and misses) on
//! the paper's rig: every measurement before a hit enters the safety sphere, at every depth,
//! compared with the ball's true centre as
//! of the EKF's measurement model, a lag before the measurement's time (`lag_uv_us`,
//! `lag_d_us`; interpolated between the truth's 1 ms samples, taken from the body frame into
//! the rectified one and projected with eq. 10).
//!
//! Asserted, per axis `u`, `v`, `d`, against the noise model the EKF assumes, whose error is a
//! white part (`sigma_uv_px`, `sigma_d_px`) plus a persistent part (`bias_uv_radii` of the measured radius, `bias_d_px`)
//! that it carries as states: a bias within the persistent part's σ (an offset that state
//! covers) and a median absolute error within a Gaussian's (0.6745 σ) of the whole error; and
//! for every single measurement, bounds from the geometry of what is measured (see [`Bounds`]):
//! the disparity within 4 σ of the truth, the image position on the ball's image as swept over
//! the centroid's window. Measurements of a fragment of a near ball's image (a tracker
//! under a third of the image's radius) are bounded apart: at most 3 % of them, and only of
//! a ball at least 5 px in radius. The same checks are shown
//! to fail against a truth displaced by one standard deviation in each axis, and against a
//! truth 10 ms late, so they discriminate.
//!
//! The test this replaces asserted the bias and the spread about the mean (not the error),
//! against a truth taken up to 1 ms after the measurement, projected from the body frame as
//! if it were the rectified one (the same on this rig only), and silently dropped every
//! measurement nearer than 12 px of disparity.
//!
//! Measured when written (1 305 measurements, the truth at the measurement's time): bias u
//! 0.075, v 0.012, d -0.147 px; median absolute error u 0.200, v 0.413, d 0.163 px; largest
//! disparity error 0.88 px; largest position beyond the swept ball 0.77 px (bound 1.5 px).
//! With the lags: see the test's output (the disparity's bias, about −0.11 px and the same
//! sign on every throw, is the SAE matching's, not yet explained).

// The evaluation lives in the CLI (it needs the simulator); the tests include its file.
#[allow(dead_code)]
mod measured;
#[path = "../../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

use evade_rigs::catalog;
use evade_rigs::sim::truth::ThrowTruth;
use evade_runtime::{PredictorConfig, RectifiedRig};
use nalgebra::Vector3;

/// One measurement against the truth.
#[derive(Clone, Copy, Debug)]
struct Error {
    /// Measured minus true `(u, v, d)`, px.
    e: [f64; 3],
    /// How far the measured image position may lie from the true centre on the ball's
    /// image, px (see [`Bounds::on_ball`]).
    reach_px: f64,
    /// The EKF's whole error σ per axis for this measurement, white and persistent, px.
    sigma: [f64; 3],
    /// Its persistent part, px (the position's is a fraction of the measured radius).
    persistent: [f64; 3],
    /// The ball's true image radius, px.
    true_radius_px: f64,
    /// The measured tracker's radius, px.
    tracker_radius_px: f64,
}

impl Error {
    /// The tracker covers only a fragment of the ball's image (its radius under a third of
    /// the image's): a near ball's outline, pixels across, holds trackers on parts of it, and
    /// a pair of such fragments measures their own part's disparity, not the centre's.
    fn is_fragment(&self) -> bool {
        self.tracker_radius_px < self.true_radius_px / 3.0
    }
}

/// The truth's ball centre at `t_us` in the rectified frame, linearly interpolated between
/// its 1 ms samples (`None` outside the flight).
fn true_centre(truth: &ThrowTruth, geom: &RectifiedRig, t_us: i64) -> Option<Vector3<f64>> {
    let tr = &truth.trajectory;
    let i = tr.iter().position(|s| s.t_us >= t_us)?;
    let b = &tr[i];
    let p = if i == 0 || b.t_us == t_us {
        Vector3::from(b.p_m)
    } else {
        let a = &tr[i - 1];
        let f = (t_us - a.t_us) as f64 / (b.t_us - a.t_us) as f64;
        Vector3::from(a.p_m) * (1.0 - f) + Vector3::from(b.p_m) * f
    };
    // Body to rectified: the inverse of `rect_to_body`.
    let r = geom.rect_to_body_rotation();
    let t = geom.rect_to_body(&Vector3::zeros());
    Some(r.transpose() * (p - t))
}

/// The measurements of throws `1..9` against the truth `late_us` after each measurement's
/// time (0: the measurement's own time).
fn errors(late_us: i64) -> Vec<Error> {
    let rig = catalog::load_rig("paper").expect("rig");
    let config = PredictorConfig::default();
    let centroid_dt_us = config.disparity.centroid_dt_us as i64;
    let (lag_uv_us, lag_d_us) = (
        config.ekf.lag_uv_us.round() as i64,
        config.ekf.lag_d_us.round() as i64,
    );
    let mut out = Vec::new();
    for seed in 1..9u64 {
        let (truth, geom, measured) = measured::measured_throw(&rig, seed, &config);
        let e = &config.ekf;
        for (t_us, u_px, v_px, d_px, r_px) in measured {
            let m = [u_px, v_px, d_px];
            // Up to the ball's entry into the safety sphere: after it nothing is decided, and
            // the ball, tens of pixels across and leaving the image, is measured on fragments
            // of its outline (measured: throw 6, 15 ms after its entry, 34.4 px against 40.6).
            if truth.safety_entry_us.is_some_and(|e| t_us >= e) {
                continue;
            }
            let persistent_uv = e.bias_uv_radii * r_px;
            let (uv, d) = (
                e.sigma_uv_px.hypot(persistent_uv),
                e.sigma_d_px.hypot(e.bias_d_px),
            );
            let at = |lag_us: i64| true_centre(&truth, &geom, t_us + late_us - lag_us);
            let (Some(now), Some(now_d)) = (at(lag_uv_us), at(lag_d_us)) else {
                continue;
            };
            let q = geom.project(&now).expect("in front");
            let q_d = geom.project(&now_d).expect("in front");
            // The centroid averages the outline's events of the last `centroid_dt_us`: they
            // lie on the ball's image (radius f r / Z) anywhere along its path over that time.
            let then = at(centroid_dt_us).unwrap_or(now);
            let before = geom.project(&then).expect("in front");
            let swept_px = (q.x - before.x).hypot(q.y - before.y);
            let radius_px = geom.f_px() * truth.ball_radius_m / now.z.min(then.z);
            out.push(Error {
                e: [m[0] - q.x, m[1] - q.y, m[2] - q_d.z],
                reach_px: radius_px + swept_px,
                sigma: [uv, uv, d],
                persistent: [persistent_uv, persistent_uv, e.bias_d_px],
                true_radius_px: geom.f_px() * truth.ball_radius_m / now.z,
                tracker_radius_px: r_px,
            });
        }
    }
    out
}

/// The bounds, from the EKF's noise model (each measurement's σ, [`Error::sigma`]) and the
/// geometry of what is measured.
struct Bounds;

impl Bounds {
    /// Least number of measurements: eight throws of 80-200 ticks each that measure.
    const MIN_MEASUREMENTS: usize = 500;
    /// A bias within the persistent part's σ: the EKF carries that part as a state, so an
    /// offset of that size is one it expects.
    const BIAS: f64 = 1.0;
    /// A median absolute error within a Gaussian's (0.6745 σ), plus three standard errors
    /// of a sample median of `n` ([`Bounds::median_allowance`]): an honest σ gives a sample
    /// median above 0.6745 σ half of the time.
    const MEDIAN: f64 = 0.6745;

    /// Three standard errors of the median of `n` absolute standard normal errors:
    /// `3 · √(1/4n) / f(m)`, `f(m) = 2φ(0.6745) = 0.6356` the density of `|Z|` at its median
    /// (0.062 σ for 1,450 measurements).
    fn median_allowance(n: f64) -> f64 {
        let density =
            2.0 * (-0.5 * Self::MEDIAN * Self::MEDIAN).exp() / (2.0 * std::f64::consts::PI).sqrt();
        3.0 * (0.25 / n).sqrt() / density
    }
    /// Every disparity within 4 σ of the truth (a gross error beyond): the largest of 1 300
    /// Gaussian errors passes 4 σ with a probability of 8 %, 3 σ with 97 %.
    const D_MAX: f64 = 4.0;
    /// Every image position within the ball's swept image plus this, px: half a pixel of
    /// rounding to the SAE's grid and the DVS's one pixel of edge width on each side.
    const ON_BALL_PX: f64 = 1.5;

    /// At most this share of the measurements are of fragments ([`Error::is_fragment`]),
    /// each of a ball whose image is at least `FRAGMENT_MIN_RADIUS_PX` across: only a near
    /// ball's outline holds separate trackers (measured: 3 of 1 428 since a far tracker's
    /// stereo partner may vouch for it, `tracker.vouch_beyond_m`; 25 of 1 448 when the vouching
    /// reached every depth and was remembered, those beyond the bounds below all in the last
    /// 30 ms before the ball entered the safety sphere, its image 8-12 px in radius, their
    /// disparity off by up to 3.6 px).
    const MAX_FRAGMENT_SHARE: f64 = 0.03;
    const FRAGMENT_MIN_RADIUS_PX: f64 = 5.0;

    /// Whether `errors` meet the bounds; the first that fails if not. Fragments' measurements
    /// are bounded apart (their share and where they occur); the others as below.
    fn check(&self, all: &[Error]) -> Result<(), String> {
        let fragments: Vec<&Error> = all.iter().filter(|x| x.is_fragment()).collect();
        if fragments.len() as f64 > Self::MAX_FRAGMENT_SHARE * all.len() as f64 {
            return Err(format!(
                "{} of {} measurements of fragments",
                fragments.len(),
                all.len()
            ));
        }
        if let Some(x) = fragments
            .iter()
            .find(|x| x.true_radius_px < Self::FRAGMENT_MIN_RADIUS_PX)
        {
            return Err(format!(
                "a fragment (tracker radius {:.1} px) of a ball {:.1} px in radius",
                x.tracker_radius_px, x.true_radius_px
            ));
        }
        let errors: Vec<Error> = all.iter().filter(|x| !x.is_fragment()).copied().collect();
        if errors.len() < Self::MIN_MEASUREMENTS {
            return Err(format!("only {} measurements", errors.len()));
        }
        let n = errors.len() as f64;
        for k in 0..3 {
            let bias = errors.iter().map(|x| x.e[k]).sum::<f64>() / n;
            let persistent = errors.iter().map(|x| x.persistent[k]).sum::<f64>() / n;
            // The median of the errors in units of their σ.
            let mut z: Vec<f64> = errors.iter().map(|x| (x.e[k] / x.sigma[k]).abs()).collect();
            z.sort_by(f64::total_cmp);
            let median = z[z.len() / 2];
            if bias.abs() > Self::BIAS * persistent {
                return Err(format!("axis {k}: bias {bias:.3} px"));
            }
            if median > Self::MEDIAN + Self::median_allowance(n) {
                return Err(format!("axis {k}: median |error| {median:.3} σ"));
            }
        }
        if let Some(x) = errors
            .iter()
            .find(|x| x.e[2].abs() > Self::D_MAX * x.sigma[2])
        {
            return Err(format!("a disparity {:.3} px off", x.e[2]));
        }
        if let Some(x) = errors
            .iter()
            .find(|x| x.e[0].hypot(x.e[1]) > x.reach_px + Self::ON_BALL_PX)
        {
            return Err(format!(
                "a position {:.2} px off, the ball's swept image reaching {:.2} px",
                x.e[0].hypot(x.e[1]),
                x.reach_px
            ));
        }
        Ok(())
    }
}

fn report(errors: &[Error]) {
    let n = errors.len() as f64;
    for k in 0..3 {
        let bias = errors.iter().map(|x| x.e[k]).sum::<f64>() / n;
        let mut abs: Vec<f64> = errors.iter().map(|x| x.e[k].abs()).collect();
        abs.sort_by(f64::total_cmp);
        eprintln!(
            "axis {k}: n {} bias {bias:.3} median|e| {:.3} p95 {:.3} max {:.3}",
            abs.len(),
            abs[abs.len() / 2],
            abs[abs.len() * 95 / 100],
            abs[abs.len() - 1]
        );
    }
    let fragments = errors.iter().filter(|x| x.is_fragment()).count();
    eprintln!("{fragments} of {} measurements of fragments", errors.len());
    let excess = errors
        .iter()
        .map(|x| x.e[0].hypot(x.e[1]) - x.reach_px)
        .fold(f64::NEG_INFINITY, f64::max);
    eprintln!("largest position excess over the swept ball {excess:.3} px");
}

#[test]
fn measurements_sit_on_the_true_ball() {
    let bounds = Bounds;
    let errors = errors(0);
    report(&errors);
    bounds.check(&errors).unwrap_or_else(|e| panic!("{e}"));
    // The checks discriminate: against a truth displaced by one standard deviation in any
    // axis they fail.
    for k in 0..3 {
        let moved: Vec<Error> = errors
            .iter()
            .map(|x| {
                let mut y = *x;
                y.e[k] -= y.sigma[k];
                y
            })
            .collect();
        assert!(
            bounds.check(&moved).is_err(),
            "axis {k}: a truth one sigma off passes"
        );
    }
}

/// A truth as late as the centroid's window (`centroid_dt_us`, 10 ms): the ball moves by
/// several pixels in the image and by up to a pixel in disparity near the end in that time,
/// and the checks must notice. (A truth one measurement interval, 2 ms, late still passes:
/// the bounds are of the order of the noise model's σ, and the ball moves about half a pixel
/// in 2 ms at mid-range.)
#[test]
fn a_late_truth_does_not_pass() {
    let config = PredictorConfig::default();
    let late = errors(config.disparity.centroid_dt_us as i64);
    report(&late);
    let checked = Bounds.check(&late);
    assert!(checked.is_err(), "a truth 10 ms late passes");
}
