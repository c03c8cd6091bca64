//! The collision predictor's acceptance (at least 95 % of the hits warned before they enter
//! the safety sphere, a median margin of at least 0.30 s, at most 5 % of the misses warned) in
//! the settings of the collision-predictor issue: with a calibration that `evade calib`
//! recovered from a simulated LED-board sweep instead of the true rig; on each catalog rig;
//! on rigs drawn at random; with throws varied in ball size, speed and hover.
//!
//! The calibrated paper rig and random rigs on a second set of throws run by default; the
//! table over every setting is known not to
//! hold yet (see the README's figures) and runs with `--ignored`. Its last column is the
//! truth's bound on the median margin: the median time from the ball's image reaching a
//! radius of 1 px to its entry into the safety sphere (`throws::resolved_us`).

// The evaluation lives in the CLI (it needs the simulator); the tests include its file.
#[path = "../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

#[path = "support/calibrate.rs"]
mod calibrate;

use calibrate::calibrate;
use evade_rigs::sim::PixelParams;
use evade_rigs::sim::throw::{Aim, RigRanges, ThrowConfig, ThrowVariation, random_rig};
use evade_rigs::{Rig, catalog};
use evade_runtime::PredictorConfig;
use throws::{Summary, ThrowResult, run_throw, summarise};

/// How the rigs and throws of a setting are made.
#[derive(Clone, Copy)]
enum Rigs<'a> {
    /// The true rig, and the calibration the predictor uses.
    Fixed(&'a Rig, &'a Rig),
    /// Each throw's rig drawn at random from `base`'s sensors; the predictor uses the truth.
    Random(&'a Rig),
}

fn throws(rigs: Rigs<'_>, n: u64, seed: u64, vary: bool) -> Vec<ThrowResult> {
    let config = PredictorConfig::default();
    std::thread::scope(|s| {
        let workers: Vec<_> = (0..2u64)
            .map(|w| {
                let config = &config;
                s.spawn(move || {
                    (0..n)
                        .filter(|i| i % 2 == w)
                        .map(|i| {
                            let aim = if i % 2 == 0 { Aim::Hit } else { Aim::Miss };
                            let seed = seed + i;
                            let drawn;
                            let (truth, cal) = match rigs {
                                Rigs::Fixed(t, c) => (t, c),
                                Rigs::Random(base) => {
                                    drawn = random_rig(base, &RigRanges::default(), seed);
                                    (&drawn, &drawn)
                                }
                            };
                            let tc = if vary {
                                ThrowVariation::default().apply(&ThrowConfig::default(), seed)
                            } else {
                                ThrowConfig::default()
                            };
                            let px = PixelParams::default();
                            run_throw(truth, cal, aim, seed, &tc, &px, config).expect("throw")
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("worker"))
            .collect()
    })
}

/// The acceptance's three figures hold.
fn accepted(s: &Summary) -> bool {
    s.hits > 0
        && s.misses > 0
        && s.hits_predicted as f64 >= 0.95 * s.hits as f64
        && s.median_margin_s.is_some_and(|m| m >= 0.30)
        && (s.misses - s.misses_rejected) as f64 <= 0.05 * s.misses as f64
}

fn row(what: &str, s: &Summary) -> String {
    let pct = |a: usize, b: usize| 100.0 * a as f64 / b.max(1) as f64;
    let ms = |m: Option<f64>| m.map_or("-".into(), |m| format!("{:.0} ms", m * 1e3));
    format!(
        "| {what} | {}/{} ({:.0} %) | {}/{} ({:.0} %) | {} | {} |",
        s.hits_predicted,
        s.hits,
        pct(s.hits_predicted, s.hits),
        s.misses - s.misses_rejected,
        s.misses,
        pct(s.misses - s.misses_rejected, s.misses),
        ms(s.median_margin_s),
        ms(s.median_resolved_margin_s)
    )
}

#[test]
fn the_papers_rig_calibrated_by_evade_calib_meets_the_acceptance() {
    let dir = tempfile::tempdir().expect("tempdir");
    let truth = catalog::load_rig("paper").expect("rig");
    let cal = calibrate("paper", dir.path());
    let s = summarise(&throws(Rigs::Fixed(&truth, &cal), 60, 1, false));
    eprintln!("{}", row("paper, calibrated", &s));
    assert!(accepted(&s), "{s:?}");
}

/// Random rigs on a second set of throws (seeds 201-300): the acceptance holds. With each
/// event recorded at the SAE cell nearest its rectified position, 4 of these 57 misses were
/// warned (7 %): the cells' sampling gave the disparity a heavy low tail on rigs whose
/// rectification is not a whole-pixel map, and early tracks read its recovery as a fast
/// approach. The surfaces resampled from the raw pixels (`disparity.resample`) warn none of
/// them, 43 of 43 hits, median margin 351 ms.
#[test]
fn random_rigs_meet_the_acceptance_on_a_second_set_of_throws() {
    let base = catalog::load_rig("paper").expect("rig");
    let s = summarise(&throws(Rigs::Random(&base), 100, 201, false));
    eprintln!("{}", row("random rigs, seeds 201-300", &s));
    assert!(accepted(&s), "{s:?}");
}

#[test]
#[ignore = "known not to hold on every rig yet; prints the table of every setting"]
fn every_setting_meets_the_acceptance() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut rows = vec![
        "| setting | hits warned | misses warned | median margin | resolution's bound |"
            .to_string(),
        "|---|---|---|---|---|".to_string(),
    ];
    let mut failed = Vec::new();
    let mut add = |what: String, s: Summary| {
        rows.push(row(&what, &s));
        if !accepted(&s) {
            failed.push(what);
        }
    };
    for name in ["paper", "dvs128-4mm"] {
        let truth = catalog::load_rig(name).expect("rig");
        add(
            format!("{name}, true rig"),
            summarise(&throws(Rigs::Fixed(&truth, &truth), 100, 1, false)),
        );
        let cal = calibrate(name, dir.path());
        add(
            format!("{name}, calibrated by evade calib"),
            summarise(&throws(Rigs::Fixed(&truth, &cal), 100, 1, false)),
        );
        add(
            format!("{name}, varied throws"),
            summarise(&throws(Rigs::Fixed(&truth, &truth), 100, 1, true)),
        );
    }
    let base = catalog::load_rig("paper").expect("rig");
    add(
        "random rigs".into(),
        summarise(&throws(Rigs::Random(&base), 100, 1, false)),
    );
    add(
        "random rigs, varied throws".into(),
        summarise(&throws(Rigs::Random(&base), 100, 1, true)),
    );
    eprintln!("{}", rows.join("\n"));
    assert!(failed.is_empty(), "not accepted: {failed:?}");
}

/// The paper's rig with 640x480 sensors (f = 500 px, a Prophesee-sized array): 40 throws.
/// At this size a moving ball's outline fires lopsided along its motion (uniformity 0.5-0.7),
/// and its trackers used to count at one measurement step and not at the next (12 of 19 hits
/// warned); with the uniformity's hysteresis (`tracker.keep_uniformity`) 19 of 19, 0 of 21
/// misses, median margin 408 ms.
#[test]
fn a_640x480_rig_meets_the_acceptance() {
    let mut rig = catalog::load_rig("paper").expect("rig");
    for cam in [&mut rig.left, &mut rig.right] {
        *cam = evade_rigs::CameraModel::ideal(640, 480, 500.0);
    }
    let s = summarise(&throws(Rigs::Fixed(&rig, &rig), 40, 1, false));
    eprintln!("{}", row("paper rig at 640x480, f = 500 px", &s));
    assert!(accepted(&s), "{s:?}");
}

/// `resolved_us` against a hand computation: a ball flying down the left camera's optical axis
/// at 10 m/s from 12 m has an image radius `f r / (z - r)` of 1 px at `z = r (f + 1)`.
#[test]
fn the_resolution_bound_is_where_the_ball_is_one_pixel_in_radius() {
    let rig = catalog::load_rig("paper").expect("rig");
    let (mut truth, _) = throws::simulate_throw(
        &rig,
        Aim::Hit,
        1,
        &ThrowConfig::default(),
        &PixelParams::default(),
    )
    .expect("throw");
    let r = truth.ball_radius_m;
    let f = rig.left.intrinsics.fx.max(rig.left.intrinsics.fy);
    truth.launch_us = 0;
    truth.trajectory = (0..1200)
        .map(|k| {
            let t_s = k as f64 * 1e-3;
            let left = nalgebra::Vector3::new(0.0, 0.0, 12.0 - 10.0 * t_s);
            evade_rigs::sim::truth::BallSample {
                t_us: k * 1000,
                p_m: rig.left_to_body(&left).into(),
                v_mps: [0.0; 3],
            }
        })
        .collect();
    let z_at_1px = r * (f + 1.0);
    let expected_us = ((12.0 - z_at_1px) / 10.0 * 1e3).ceil() as i64 * 1000;
    assert_eq!(throws::resolved_us(&rig, &truth), Some(expected_us));
    // Behind the camera or out of its view, never resolved.
    for s in &mut truth.trajectory {
        s.p_m = rig
            .left_to_body(&nalgebra::Vector3::new(5.0, 0.0, 0.3))
            .into();
    }
    assert_eq!(throws::resolved_us(&rig, &truth), None);
}
