//! Filter consistency on simulated throws: the EKF's normalised estimation error squared
//! (NEES, 6 dof, against the simulator's truth) and its normalised innovations squared (NIS,
//! 3 dof), averaged over many throws at each update counted from the initialisation, against
//! their two-sided 95 % χ² bands (`χ²(n N) / N` for N throws).
//!
//! The measurements are the predictor's own (replayed throws); a standalone [`Ekf`] with the
//! predictor's configuration runs on them in the same order, which is what the predictor's
//! filter sees, and exposes the covariance.
//!
//! Tracks that did not start on the ball (their first state outside the 99.9 % bound of the
//! truth: 1 of 41 on the paper's rig) are data-association failures, counted apart.
//!
//! Known to fail (run with `--ignored`). The filter models the measurements' lags and their
//! persistent errors (states beside eq. 9's; see `ekf.rs`), with a noise model measured on
//! other throws (`EkfConfig`'s documentation). On these throws (both rigs are reported before
//! the assertion), with the SAE matched between rows and without holes, `bias_uv_radii` 0.15
//! (was 0.3), the trackers' uniformity hysteresis (0.7 to start counting, 0.6 to go on) and
//! far stereo partners vouched for (`tracker.vouch_beyond_m`):
//! - paper's rig: mean NEES 6.9 at the first state, 4.2-6.9 over the first 40 updates;
//!   mean NIS 1.9-3.5; 21 of the 80 means outside (NEES below its band after update 20);
//! - dvs128-4mm, with the surfaces resampled from the raw pixels (`disparity.resample`):
//!   NEES 4.7-7.0 (5.7 at the first state), NIS 2.1-3.9, 13 of 80 outside (NEES just below
//!   the band over updates 19-30), all 38 tracks on the ball; on the cells before, NEES
//!   4.6-8.6, NIS 2.4-4.1, 24 of 80 outside (NEES above the band over updates 3-9, below it
//!   over 21-28), 41 tracks on the ball and 2 elsewhere (13 of 80 before the vouching, which
//!   adds tracks that start further away). Per state, resampled: disparity 1.9-2.4, column
//!   0.27-0.55, row 0.49-1.56, `Ẏ` 1.1-1.9.
//!
//! Before those changes (figures with the trackers' merges as unions and the seeding's 4 px
//! cells over 20 ms):
//! - paper's rig: mean NEES 5.9 at the first state, 3.9-6.0 over the first 40 updates (band
//!   about [4.96, 7.13]); mean NIS 1.4-3.3 (band about [2.28, 3.82]); 53 of the 80 means are
//!   below their bands, none above: the covariance is up to 1.5 times too large;
//! - dvs128-4mm: NEES 4.1-8.2 and NIS 1.7-3.6, 20 of 80 means outside, above the band over
//!   updates 4-6 and 35, below it over 15-27.
//!
//! Before those two changes, 65 and 11 of 80 were outside.
//!
//! Why, measured on other throws (`nees_measure.rs`, seeds 1000-1079, the measurements of the
//! filter's tracks against the truth a lag earlier, binned by the measured image radius `r`):
//! where tracks start (r 1.5-1.7 px, 80 % of the first 40 updates' measurements) the image
//! position's errors are 0.17-0.22 px rms, two thirds of their variance gone within 4 ms,
//! where the model's `bias_uv_radii r` alone is 0.45-0.5 px (the state's position then has
//! a normalised squared error of 0.1-0.2 instead of 1); the persistent part grows as about
//! `0.65 (r − 1.35 px)` as the ball approaches (0.4 px at r 1.9, 1.2 px at 3, 3 px at 4.6,
//! time constant about 60 ms) on both rigs. The disparity's persistent part is 0.15 px on the
//! paper's rig and 0.23 px on dvs128-4mm, whose throws share an offset of −0.15 to −0.2 px;
//! the white parts are 0.10-0.13 px (disparity) and 0.13-0.16 px (position).
//!
//! Tried, and not taken (both change the decision's warnings on misses, which must not rise):
//! - a noise model following those measurements (persistent errors growing with
//!   `r − 1.35 px`, white 0.11 and 0.15 px, persistent 0.19 and 0.07 px, time constants 50
//!   and 60 ms) plus the fix below: 22 of 80 means outside on the paper's rig (NEES 4.2-6.8,
//!   NIS 2.1-3.8; the NEES drifts below the band after 20 updates: `accel_noise_z_mps2` is
//!   for drag, which these throws lack), 19 on dvs128-4mm (NEES up to 9, and 26 and 24 from
//!   single tracks: its larger disparity errors); but a miss warned on the paper's rig
//!   calibrated by `evade calib` (1 of 53), in the noisy case of `acceptance.rs` and on a
//!   shifted real recording of `real_idle.rs`;
//! - the initialisation's state placed a lag after the fitted line (the measurements are of
//!   the ball a lag before their time stamps): without it, the tighter model above starts 13-18
//!   of 80 tracks beyond the 99.9 % bound of the truth (the image position off by `ℓ ẏ`, up
//!   to a pixel); with it and the current noise model, 76 and 13 means outside, and 2 of the
//!   53 misses on random rigs warned (1 before);
//! - the initialisation's slope variance with the persistent errors' drift over the
//!   collected measurements added (`σ_b² Σᵢⱼ aᵢ aⱼ exp(−|tᵢ − tⱼ|/τ)` for the least-squares
//!   weights `aᵢ`, the variance a Gauss-Markov error adds to the slope): 11 of 80 outside on
//!   dvs128-4mm (from 24), 24 on the paper's rig (from 21), the table of
//!   `tests/acceptance_settings.rs` unchanged; but under the filter's own model (the unit
//!   test `persistent_errors_and_lags_are_estimated_consistently`, measurements drawn from
//!   exactly that model) the first update's mean NEES fell to 5.21, below its band [5.53,
//!   6.50]: the formula leaves out the velocity's correlation with the current `b`, and
//!   what it fixed on dvs128-4mm is that rig's larger errors, not the initialisation;
//! - the disparity's noise (white and persistent) scaled by the match's own quality: the SSD's
//!   least-squares σ of the shift, `√(2 SSD_min / (n κ))` (`n` non-empty window values, `κ`
//!   the SSD's curvature at the best whole pixel), over 0.109 px (its RMS at disparities 3-5
//!   px on the paper's rig, throws 41-80), clamped to [0.5, 4] and smoothed (0.3 a
//!   measurement): 8 of 80 outside on the paper's rig (from 21) but 29 on dvs128-4mm (from
//!   24: NEES 7-8 over updates 4-23, below the band after 24), and on throws 101-140 25 and
//!   45 (from 43 and 32: these throws' figures depend on the set); in the table of
//!   `tests/acceptance_settings.rs` 4 more hits (4 mm varied 24 to 30 of 38, random varied 33
//!   to 37) and one fewer miss warned, but the median margins fell (4 mm 321 to 294 ms, below
//!   the 0.30 s asked; 4 mm varied 191 to 161 ms; random varied 252 to 226 ms).
//!
//! - the throws with air drag (`drag_per_m` 0.04, a 10 cm ball of 60 g: the deceleration of
//!   about 4 m/s² that `accel_noise_z_mps2` stands for), to see whether the NEES falling
//!   below its band late on drag-free throws is that process noise: 40 of 80 means outside
//!   on the paper's rig (NEES 3.3-6.0, below the band from update 9; 6 of 42 tracks started
//!   elsewhere), 6 on dvs128-4mm (NEES 5.1-6.6 all in band, NIS below it at updates 2-5, 36
//!   and 37; from 13); the drag-free throws stay the test's, as a different set of throws
//!   (each aimed again through the drag) moved the paper's rig the other way.
//!
//! Per state (the test prints the mean of `eᵢ² / Pᵢᵢ` over ten updates at a time, 1 when
//! honest): on these throws the disparity is overconfident on both rigs (1.9-2.6 on the
//! paper's, 1.8-2.7 on dvs128-4mm), the image column underconfident (0.23-0.46 and
//! 0.21-0.56), `Ẏ` overconfident early (2.2-2.4 and 1.4-2.3), `Ż` and `Ẋ` near 1; on throws
//! 101-140 the same (disparity 1.8-2.1 and 3.3-4.2, column 0.16-0.94 and 0.36-0.42). A 6-dof
//! NEES near 6 hides a disparity whose error is 1.4-2x its σ behind a column whose σ is too
//! large: that, not the total, is where the next noise model should start.
//!
//! Before the persistent errors were modelled (white noise of 0.5 and 1.0 px), the mean
//! NEES on the paper's rig grew from 1.7 to 13 over 40 updates and the mean NIS stayed at 0.2:
//! every one of the 80 means was outside.

// The evaluation lives in the CLI (it needs the simulator); the tests include its file.
#[allow(dead_code)]
mod measured;
#[path = "../../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

use evade_rigs::{Rig, catalog};
use evade_runtime::PredictorConfig;
use evade_runtime::{Ekf, Measurement, Update};
use nalgebra::{Vector3, Vector6};

/// The χ² quantile of `dof` degrees of freedom at the standard normal quantile `z`
/// (Wilson-Hilferty; relative error well below 1 % for the hundreds of degrees of freedom of
/// an average over throws).
fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).powi(3)
}

/// The 99.9 % χ² bound of 6 dof: a track whose first state is further than this from the
/// ball's truth did not start on the ball (a data-association failure, counted apart), so its
/// NEES says nothing about the filter's consistency.
const ON_THE_BALL: f64 = 22.46;

/// One track's NEES, NIS and per-state normalised squared errors (`eᵢ² / Pᵢᵢ` for eq. 9's six
/// states) per update.
type Track = (Vec<f64>, Vec<f64>, Vec<[f64; 6]>);

/// Per track that started on the ball: NEES, NIS and the per-state errors at each update after
/// the initialisation (index 0 is the state the initialisation made; NIS from index 1 on); and
/// the number of tracks that started elsewhere.
fn run(rig: &Rig, seed: u64, config: &PredictorConfig) -> (Vec<Track>, usize) {
    let (truth, geom, ms) = measured::measured_throw(rig, seed, config);
    let c = geom.centre();
    let (f, b) = (geom.f_px(), geom.baseline_m());
    let r = geom.rect_to_body_rotation();
    let t0 = geom.rect_to_body(&Vector3::zeros());
    let mut ekf = Ekf::new(&config.ekf, f, b, geom.gravity_rect_mps2());
    let mut track = Track::default();
    let mut tracks = Vec::new();
    let mut elsewhere = 0;
    let mut close = |track: &mut Track, tracks: &mut Vec<Track>| {
        let track = std::mem::take(track);
        match track.0.first() {
            Some(&first) if first <= ON_THE_BALL => tracks.push(track),
            Some(_) => elsewhere += 1,
            None => {}
        }
    };
    for (t_us, u, v, d, r_px) in ms {
        let up = ekf.update(Measurement {
            t_us,
            d,
            x: u - c.x,
            y: v - c.y,
            radius_px: r_px,
        });
        match up {
            Update::Initialised => close(&mut track, &mut tracks),
            Update::Accepted(e) => track.1.push(e),
            Update::Reset(_) => {
                close(&mut track, &mut tracks);
                continue;
            }
            _ => continue,
        }
        // The truth at the update's time, in the filter's state (eq. 9).
        let Some(s) = truth.trajectory.iter().find(|s| s.t_us >= t_us) else {
            break;
        };
        let dt = (s.t_us - t_us) as f64 * 1e-6;
        let (pb, vb) = (Vector3::from(s.p_m), Vector3::from(s.v_mps));
        let pb = pb - vb * dt;
        let pr = r.transpose() * (pb - t0);
        let vr = r.transpose() * vb;
        let truth_x = Vector6::new(
            f * b / pr.z,
            vr.z,
            f * pr.x / pr.z,
            vr.x,
            f * pr.y / pr.z,
            vr.y,
        );
        let (x, _) = ekf.state();
        let e = x - truth_x;
        let p = ekf.covariance();
        let Some(chol) = p.cholesky() else {
            break;
        };
        track.0.push(e.dot(&chol.solve(&e)));
        track
            .2
            .push(std::array::from_fn(|i| e[i] * e[i] / p[(i, i)]));
    }
    close(&mut track, &mut tracks);
    (tracks, elsewhere)
}

#[test]
#[ignore = "known inconsistent: correlated measurement errors (see the module documentation)"]
fn nees_and_nis_stay_in_their_95_percent_bands_from_the_first_update() {
    let config = PredictorConfig::default();
    let n_throws = 40u64;
    let upto = 40;
    // Both rigs are measured before the assertion, so a failure shows both.
    let mut all_outside = Vec::new();
    for rig_name in ["paper", "dvs128-4mm"] {
        let rig = catalog::load_rig(rig_name).expect("rig");
        let per_throw: Vec<(Vec<Track>, usize)> = std::thread::scope(|s| {
            let workers: Vec<_> = (0..2u64)
                .map(|w| {
                    let (rig, config) = (&rig, &config);
                    s.spawn(move || {
                        (1..=n_throws)
                            .filter(|i| i % 2 == w)
                            .map(|i| run(rig, 900 + i, config))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            workers
                .into_iter()
                .flat_map(|w| w.join().expect("worker"))
                .collect()
        });
        let elsewhere: usize = per_throw.iter().map(|t| t.1).sum();
        let runs: Vec<Track> = per_throw.into_iter().flat_map(|t| t.0).collect();
        eprintln!(
            "{rig_name}: {} tracks started on the ball, {elsewhere} elsewhere",
            runs.len()
        );
        assert!(runs.len() as u64 >= n_throws / 2, "{} tracks", runs.len());
        let mut outside = Vec::new();
        for (what, dof, pick) in [
            ("NEES", 6.0, 0usize), // index 0: the initialised state
            ("NIS", 3.0, 1),
        ] {
            let mut line = format!("{rig_name} {what}:");
            for k in 0..upto {
                let vals: Vec<f64> = runs
                    .iter()
                    .filter_map(|r| if pick == 0 { &r.0 } else { &r.1 }.get(k).copied())
                    .collect();
                if vals.len() < 10 {
                    break;
                }
                let n = vals.len() as f64;
                let mean = vals.iter().sum::<f64>() / n;
                let (lo, hi) = (
                    chi2_quantile(dof * n, -1.959_964) / n,
                    chi2_quantile(dof * n, 1.959_964) / n,
                );
                line.push_str(&format!(" {mean:.1}"));
                if !(lo..=hi).contains(&mean) {
                    outside.push(format!(
                        "{rig_name} {what} at update {k}: {mean:.2} outside [{lo:.2}, {hi:.2}] ({n} throws)"
                    ));
                }
            }
            eprintln!("{line}");
        }
        // Per state, over ten updates at a time: which state's error its variance
        // understates (above 1) or overstates (below 1); a 6-dof NEES near 6 can hide both.
        for from in (0..upto).step_by(10) {
            let vals: Vec<&[f64; 6]> = runs
                .iter()
                .flat_map(|r| r.2.iter().skip(from).take(10))
                .collect();
            if vals.is_empty() {
                break;
            }
            let means: String = ["d", "Ż", "x", "Ẋ", "y", "Ẏ"]
                .iter()
                .enumerate()
                .map(|(i, name)| {
                    let mean = vals.iter().map(|v| v[i]).sum::<f64>() / vals.len() as f64;
                    format!(" {name} {mean:.2}")
                })
                .collect();
            eprintln!("{rig_name} e²/P, updates {from}-{}:{means}", from + 9);
        }
        for o in &outside {
            eprintln!("  {o}");
        }
        eprintln!(
            "{rig_name}: {} of the means outside their bands",
            outside.len()
        );
        all_outside.extend(outside);
    }
    assert!(all_outside.is_empty(), "{}", all_outside.join("\n"));
}
