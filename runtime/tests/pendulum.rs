//! Real stereo tracking (issue 14 item 4): the stereo eDVS pendulum of `../shared/realdata`
//! (`stereo-edvs-pendulum/`, see its SOURCES.md: a ball on a string about 30 cm from two
//! 128 x 128 eDVS on one clock, swinging mostly in depth, 13.7 s; no calibration), replayed
//! through the predictor, whose measurements must follow the ball through the whole
//! recording. Needs `../shared/realdata` and fails loudly without it.
//!
//! **The independent estimate** uses only the raw events, no tracker: in every 50 ms bin and
//! each camera, the densest 17 x 17 px window of the bin's events (the ball: the scene's
//! largest moving thing), moved three times to the mean of the events within 12 px (the
//! nearest ball's image has a radius of about 9 px), and there the middle of the events'
//! extent (their 5th and 95th percentiles; a moving ball's events crowd unevenly on its
//! leading and trailing edges, and their mean follows the crowd by up to 3 px). A bin counts
//! as one where the ball moves when both cameras have at least [`MIN_BALL_EVENTS`] events
//! there. The independent disparity of a bin is the left column minus the right; the swing is
//! its 5th and 95th percentiles over the bins, the period the lag of the highest
//! autocorrelation of the bins' series between 0.5 and 3 s (refined through a parabola).
//!
//! **The calibration** is built from what is known plus what the data says, nothing fitted to
//! the predictor's output: DVS128 intrinsics as on the paper's rig (f = 129 px, principal
//! point at the centre, no distortion) for both cameras, rotation the identity; the right
//! camera's principal point moved up by the rows' offset between the cameras, the median of
//! the bins' left-minus-right ball rows (the source's authors shifted the right camera's rows,
//! SOURCES.md; the whole-image medians say about +3 px, the ball's rows +1.0 px); the baseline
//! that puts the ball at 30 cm (SOURCES.md) at the median independent disparity,
//! `b = 0.30 m d_med / f`; gravity along +y (the cameras level); and a safety radius of
//! 0.1 m, a desk rig's own extent (there is no vehicle). The stereo search's reach is its
//! default for that rig and radius (`stereo.max_disparity_px` unset).
//!
//! What must hold, with the figures measured when this was written in brackets (274 bins, all
//! with the ball in both cameras; independent disparity 16.5-41.5 px at 5-95 %, 15.5-45.5 px
//! in all, period 1.764 s; the right camera's principal point at row 62.5, baseline 5.5 cm):
//! - the default search reaches the nearest independent disparity (86.0 px against 45.5);
//! - in at least 90 % of the measured bins, the median measured disparity is within
//!   [`D_TOL_PX`] of the independent one and the measured column within [`U_TOL_PX`] of the
//!   left ball's (95.4 %), and the same measurements 4 px off do not pass (25.4 %);
//! - the measured disparities' swing (5th and 95th percentiles over the measured bins) within
//!   [`SWING_TOL_PX`] of the independent swing (16.5-39.6 px), their period within 5 % of the
//!   independent period (1.757 s);
//! - no warning (none), the ball never coming within the safety radius by the independent
//!   estimate (nearest 0.155 m);
//! - the coverage, the ball measured in at least 90 % of the bins where it moves
//!   (94.9 %, 260 of 274 bins).
//!
//! **Why bins were missed**, and what changed (coverage in brackets): with the rows unaligned
//! (the right camera's principal point at the left's) the stereo row checks refuse most pairs
//! (48 %, before the widening below); with this calibration (73.7 %) the bins missed were at mid-swing (disparity
//! 20-32 px: 49 of 98 measured, against 85 of 96 at the far end), where the ball crosses the
//! right camera fastest: there the right camera's bank splits the ball (radius 5-7 px) into
//! two trackers of radius 3-4 px on its leading and trailing edges, more than
//! `tracker.merge_fraction` of a radius apart, while the left camera has one on the whole
//! ball; the pairs' rows then differ by more than `stereo.max_row_difference_px` and their
//! disparities by several px from the ball's, so the refinement's search (3 px either side)
//! ended at its edge or strayed beyond `disparity.max_refinement_px`. The runtime now widens
//! the search and its tolerance for trackers larger than the search, and the row check for
//! pairs whose smaller tracker is (`sae::search_scale`: radius / `search_px`, up to the
//! window's 12 px), which measures 89.4 %. The pieces were then merged, not dropped: two
//! trackers whose circles overlap become their union (`tracker.merge_fraction`, see
//! `runtime/src/bank.rs`), at once (`tracker.merge_min_age_us` 0), which measures 91.6 %
//! (90.5 % with the merge's former 10 ms minimum age); with circles widened by their spread
//! for the overlap, 94.5 %, and with the seeding's 4 px cells over 20 ms, 94.9 %. Widening the row check
//! by the larger tracker's radius instead measures 90.5 % but makes the fast predictor and the
//! reference differ by 2.8 px in position at the end of a simulated throw
//! (`runtime/tests/reference.rs`, 2 px allowed), so it was not kept. The coverage is also
//! sensitive to the rows' offset: with the calibration's offset half a pixel off the data's
//! 1.0 px, 175 of the bins were measured at 0.5 px and 69 at 1.5 px (before the widening).

#[allow(dead_code)]
mod realdata;

use evade_rigs::{Event, Rig};
use evade_runtime::{Output, Predictor, PredictorConfig, RectifiedRig};

/// The bins, µs.
const BIN_US: i64 = 50_000;
/// Half the side of the window that finds the ball, px.
const HALF_PX: i64 = 8;
/// Half the side of the window whose events' mean is the ball's centre, px: the nearest
/// ball's image (radius about 9 px) fits.
const SHIFT_PX: f64 = 12.0;
/// A camera sees the ball in a bin with at least this many events in its window.
const MIN_BALL_EVENTS: usize = 20;
/// A measured bin agrees with the independent estimate within this disparity, px...
const D_TOL_PX: f64 = 3.0;
/// ... and this column, px.
const U_TOL_PX: f64 = 4.0;
/// The swings' percentiles agree within this, px.
const SWING_TOL_PX: f64 = 2.0;

/// The ball in one camera's bin: mean column and row of the densest window's events, and
/// their number.
fn ball(events: &[Event]) -> Option<(f64, f64, usize)> {
    const N: usize = 128;
    // Integral image of the event counts.
    let mut s = vec![0u32; (N + 1) * (N + 1)];
    for e in events {
        let (x, y) = (usize::from(e.x), usize::from(e.y));
        if x < N && y < N {
            s[(y + 1) * (N + 1) + x + 1] += 1;
        }
    }
    for y in 1..=N {
        for x in 1..=N {
            s[y * (N + 1) + x] +=
                s[(y - 1) * (N + 1) + x] + s[y * (N + 1) + x - 1] - s[(y - 1) * (N + 1) + x - 1];
        }
    }
    let sum = |x0: i64, y0: i64, x1: i64, y1: i64| {
        let c = |v: i64| v.clamp(0, N as i64) as usize;
        let (x0, y0, x1, y1) = (c(x0), c(y0), c(x1 + 1), c(y1 + 1));
        s[y1 * (N + 1) + x1] + s[y0 * (N + 1) + x0] - s[y0 * (N + 1) + x1] - s[y1 * (N + 1) + x0]
    };
    let mut best = (0u32, 0i64, 0i64);
    for y in 0..N as i64 {
        for x in 0..N as i64 {
            let c = sum(x - HALF_PX, y - HALF_PX, x + HALF_PX, y + HALF_PX);
            if c > best.0 {
                best = (c, x, y);
            }
        }
    }
    // From the densest window, the mean of the events within `SHIFT_PX` moved there, twice
    // (mean shift): a near ball is larger than the window.
    let (mut cx, mut cy) = (best.1 as f64, best.2 as f64);
    let mut n = 0;
    for _ in 0..3 {
        let (mut sx, mut sy) = (0.0, 0.0);
        n = 0;
        for e in events {
            let (x, y) = (f64::from(e.x), f64::from(e.y));
            if (x - cx).abs() <= SHIFT_PX && (y - cy).abs() <= SHIFT_PX {
                sx += x;
                sy += y;
                n += 1;
            }
        }
        if n == 0 {
            return None;
        }
        (cx, cy) = (sx / n as f64, sy / n as f64);
    }
    if n < MIN_BALL_EVENTS {
        return None;
    }
    // The centre is the middle of the events' extent there (their 5th and 95th
    // percentiles): a moving ball's events crowd on its leading and trailing edges, unevenly,
    // and their mean follows the crowd.
    let near: Vec<(f64, f64)> = events
        .iter()
        .map(|e| (f64::from(e.x), f64::from(e.y)))
        .filter(|(x, y)| (x - cx).abs() <= SHIFT_PX && (y - cy).abs() <= SHIFT_PX)
        .collect();
    let mid = |v: Vec<f64>| 0.5 * (quantile(&v, 0.05) + quantile(&v, 0.95));
    Some((
        mid(near.iter().map(|p| p.0).collect()),
        mid(near.iter().map(|p| p.1).collect()),
        n,
    ))
}

/// The ball in both cameras in one bin: `(x_left, y_left, x_right, y_right)`.
type Bin = Option<(f64, f64, f64, f64)>;

/// The independent estimate: the ball in each 50 ms bin of the recording.
fn independent(left: &[Event], right: &[Event]) -> Vec<Bin> {
    let end = left
        .last()
        .expect("left")
        .t_us
        .max(right.last().expect("right").t_us);
    let n = (end / BIN_US + 1) as usize;
    let of = |ev: &[Event], b: usize| {
        let (t0, t1) = (b as i64 * BIN_US, (b as i64 + 1) * BIN_US);
        let i = ev.partition_point(|e| e.t_us < t0);
        let j = ev.partition_point(|e| e.t_us < t1);
        ball(&ev[i..j])
    };
    (0..n)
        .map(|b| {
            let (xl, yl, _) = of(left, b)?;
            let (xr, yr, _) = of(right, b)?;
            Some((xl, yl, xr, yr))
        })
        .collect()
}

fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    assert!(!s.is_empty(), "no values");
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * q).round() as usize]
}

/// The period of a series sampled every `BIN_US` (`NaN`: no sample), s: the lag of the
/// highest autocorrelation between 0.5 and 3 s, refined through a parabola.
fn period_s(series: &[f64]) -> f64 {
    let valid: Vec<f64> = series.iter().copied().filter(|x| x.is_finite()).collect();
    let mean = valid.iter().sum::<f64>() / valid.len() as f64;
    let dt = BIN_US as f64 * 1e-6;
    let ac = |k: usize| {
        let (mut s, mut n) = (0.0, 0);
        for i in 0..series.len().saturating_sub(k) {
            let (a, b) = (series[i], series[i + k]);
            if a.is_finite() && b.is_finite() {
                s += (a - mean) * (b - mean);
                n += 1;
            }
        }
        s / n.max(1) as f64
    };
    let (lo, hi) = ((0.5 / dt) as usize, (3.0 / dt) as usize);
    let best = (lo..=hi)
        .max_by(|&a, &b| ac(a).total_cmp(&ac(b)))
        .expect("lags");
    let (a, b, c) = (ac(best - 1), ac(best), ac(best + 1));
    let curvature = a - 2.0 * b + c;
    let offset = if curvature < 0.0 {
        0.5 * (a - c) / curvature
    } else {
        0.0
    };
    (best as f64 + offset) * dt
}

struct Run {
    /// `(t_us, u_px, d_px)`.
    meas: Vec<(i64, f64, f64)>,
    warnings: usize,
    max_disparity_px: f64,
}

fn run(rig: &Rig, config: &PredictorConfig, left: &[Event], right: &[Event]) -> Run {
    let geom = RectifiedRig::new(rig).expect("geometry");
    let mut p = Predictor::new(geom, config).expect("predictor");
    let mut out = Run {
        meas: Vec::new(),
        warnings: 0,
        max_disparity_px: p.max_disparity_px(),
    };
    p.push_streams(left, right, &mut |o| match o {
        Output::Measurement {
            t_us, u_px, d_px, ..
        } => out.meas.push((t_us, u_px, d_px)),
        Output::Warning { .. } => out.warnings += 1,
        Output::State { .. } => {}
    });
    out
}

/// The figures of one replay of the pendulum (see the module's documentation).
struct Figures {
    /// Bins where the ball moves (seen by both cameras).
    moving: usize,
    /// ... of them with a measurement.
    covered: usize,
    /// ... of those whose median measurement is on the ball.
    agree: usize,
    /// ... and with every measured disparity 4 px more (the check can fail).
    agree_shifted: usize,
    swing_ind: (f64, f64),
    swing: (f64, f64),
    period_ind: f64,
    period: f64,
    /// The search's reach, px, and the nearest independent disparity.
    reach_px: f64,
    nearest_px: f64,
    /// The ball's nearest depth by the independent estimate, m.
    nearest_m: f64,
    warnings: usize,
}

fn evaluate() -> Figures {
    let dir = realdata::realdata().join("stereo-edvs-pendulum");
    let (left, _) = realdata::read_all(&dir.join("left.txt"));
    let (right, _) = realdata::read_all(&dir.join("right.txt"));
    assert!(left.len() > 100_000 && right.len() > 200_000, "recordings");

    let bins = independent(&left, &right);
    let moving: Vec<usize> = (0..bins.len()).filter(|&b| bins[b].is_some()).collect();
    let d_ind: Vec<f64> = bins
        .iter()
        .map(|b| b.map_or(f64::NAN, |(xl, _, xr, _)| xl - xr))
        .collect();
    let rows: Vec<f64> = bins.iter().flatten().map(|b| b.1 - b.3).collect();
    let row_offset = quantile(&rows, 0.5);
    let d_med = quantile(&d_ind, 0.5);
    let swing_ind = (quantile(&d_ind, 0.05), quantile(&d_ind, 0.95));
    let period_ind = period_s(&d_ind);
    let nearest_px = quantile(&d_ind, 1.0);
    eprintln!(
        "independent: {} of {} bins see the ball; rows offset {row_offset:.2} px; disparity \
         median {d_med:.1} px, 5-95 % {:.1}-{:.1} px, range {:.1}-{nearest_px:.1} px; period \
         {period_ind:.3} s",
        moving.len(),
        bins.len(),
        swing_ind.0,
        swing_ind.1,
        quantile(&d_ind, 0.0),
    );
    // The estimate sees the recording's pendulum (SOURCES.md: 17-41 px, about 1.5 s).
    assert!(
        moving.len() * 10 >= bins.len() * 8,
        "the estimate lost the ball"
    );
    assert!(
        swing_ind.0 > 12.0 && swing_ind.1 < 50.0,
        "swing {swing_ind:?}"
    );
    assert!(swing_ind.1 - swing_ind.0 > 15.0, "swing {swing_ind:?}");
    assert!((1.2..2.2).contains(&period_ind), "period {period_ind}");

    // The figures other tests build this rig from (`reference.rs`).
    assert!(
        (row_offset - realdata::PENDULUM_ROW_OFFSET_PX).abs() < 1e-9
            && (d_med - realdata::PENDULUM_MEDIAN_DISPARITY_PX).abs() < 1e-9,
        "the independent estimate moved: rows {row_offset}, disparity {d_med}"
    );
    let rig = realdata::pendulum_rig(row_offset, d_med);
    let config = PredictorConfig::default();
    assert_eq!(config.stereo.max_disparity_px, None, "the default reach");
    let r = run(&rig, &config, &left, &right);
    let f_b = realdata::DVS128_F_PX * rig.extrinsics.t.x.abs();
    let nearest_m = f_b / nearest_px;
    eprintln!(
        "rig: right cy {:.2}, baseline {:.4} m, search to {:.1} px (depth {:.3} m); the \
         ball nearest at {nearest_m:.3} m",
        rig.right.intrinsics.cy,
        rig.extrinsics.t.x.abs(),
        r.max_disparity_px,
        f_b / r.max_disparity_px,
    );

    // Per bin: the measurements' median disparity and column.
    let mut per_bin: Vec<Vec<(f64, f64)>> = vec![Vec::new(); bins.len()];
    for &(t, u, d) in &r.meas {
        if let Some(v) = per_bin.get_mut((t / BIN_US) as usize) {
            v.push((u, d));
        }
    }
    let mut d_meas = vec![f64::NAN; bins.len()];
    let (mut covered, mut agree, mut agree_shifted) = (0, 0, 0);
    for &b in &moving {
        let m = &per_bin[b];
        if m.is_empty() {
            continue;
        }
        covered += 1;
        let (xl, _, xr, _) = bins[b].expect("moving");
        let d = quantile(&m.iter().map(|m| m.1).collect::<Vec<_>>(), 0.5);
        let u = quantile(&m.iter().map(|m| m.0).collect::<Vec<_>>(), 0.5);
        d_meas[b] = d;
        let on_ball = |d: f64| (d - (xl - xr)).abs() <= D_TOL_PX && (u - xl).abs() <= U_TOL_PX;
        agree += usize::from(on_ball(d));
        agree_shifted += usize::from(on_ball(d + 4.0));
    }
    let f = Figures {
        moving: moving.len(),
        covered,
        agree,
        agree_shifted,
        swing_ind,
        swing: (quantile(&d_meas, 0.05), quantile(&d_meas, 0.95)),
        period_ind,
        period: period_s(&d_meas),
        reach_px: r.max_disparity_px,
        nearest_px,
        nearest_m,
        warnings: r.warnings,
    };
    eprintln!(
        "predictor: {} measurements, {covered} of {} moving bins measured ({:.1} %), {:.1} % \
         of them on the ball ({:.1} % 4 px off); swing {:.1}-{:.1} px; period {:.3} s; {} \
         warnings",
        r.meas.len(),
        f.moving,
        100.0 * f.coverage(),
        100.0 * f.agreement(f.agree),
        100.0 * f.agreement(f.agree_shifted),
        f.swing.0,
        f.swing.1,
        f.period,
        f.warnings,
    );
    f
}

impl Figures {
    fn coverage(&self) -> f64 {
        self.covered as f64 / self.moving as f64
    }

    fn agreement(&self, n: usize) -> f64 {
        n as f64 / self.covered.max(1) as f64
    }
}

/// Everything but the coverage: the reach, the measurements on the ball, the swing and the
/// period, no warning.
#[test]
fn stereo_measurements_follow_the_real_pendulum() {
    let f = evaluate();
    assert!(
        f.reach_px >= f.nearest_px,
        "the default search ({:.1} px) does not reach the ball's nearest disparity ({:.1} px)",
        f.reach_px,
        f.nearest_px
    );
    assert!(
        f.agreement(f.agree) >= 0.9,
        "{:.1} % of the measured bins on the ball",
        100.0 * f.agreement(f.agree)
    );
    // The check can fail: the same measurements 4 px off do not pass.
    assert!(
        f.agreement(f.agree_shifted) < 0.9,
        "measurements 4 px off pass ({:.1} %)",
        100.0 * f.agreement(f.agree_shifted)
    );
    assert!(
        (f.swing.0 - f.swing_ind.0).abs() <= SWING_TOL_PX
            && (f.swing.1 - f.swing_ind.1).abs() <= SWING_TOL_PX,
        "swing {:?} against {:?}",
        f.swing,
        f.swing_ind
    );
    assert!(
        (f.period / f.period_ind - 1.0).abs() <= 0.05,
        "period {} s against {} s",
        f.period,
        f.period_ind
    );
    // The ball never comes within the safety radius: a warning would be false.
    assert!(
        f.nearest_m > realdata::PENDULUM_SAFETY_RADIUS_M,
        "the ball comes within the radius"
    );
    assert_eq!(f.warnings, 0, "false warnings");
}

/// The requirement: the ball measured in at least 90 % of the bins where it moves.
#[test]
fn the_ball_is_measured_in_nine_bins_of_ten() {
    let f = evaluate();
    assert!(
        f.coverage() >= 0.9,
        "coverage {:.1} %",
        100.0 * f.coverage()
    );
}
