//! Detected LED centres against the truth on both simulated spot models (a Gaussian spot, and
//! a disc convolved with a per-camera PSF, warped by the lens distortion, saturating, with a
//! brightness-limited photoreceptor) on random rigs. Asserted: the mean radial error (along
//! the ray from the principal point; a bias there shortens or lengthens the focal length)
//! stays under 0.02 px. The RMS error is printed and bounded at 0.2 px: the target of
//! 0.06 px is not met. The centres weigh the events of the polarity with more of them (the OFF
//! bursts), each by the time from it to the LED's next edge (see
//! `evade_calib::blobs::find_blobs`): 0.065-0.069 px on Gaussian spots and 0.111-0.115 px on
//! disc spots here, 0.062-0.070 and 0.103-0.124 px on seeds 4-8 (event counts of both
//! polarities: 0.084-0.089 and 0.123-0.130 px here, 0.080-0.087 and 0.122-0.134 px on seeds
//! 4-8). What is left is mostly the pixels' threshold mismatch: without it the same centres
//! miss by 0.050-0.057 px (Gaussian) and 0.064-0.073 px (disc); on a plateau of saturated
//! pixels the weights differ by the mismatch alone. Neither longer holds (the simulated
//! pixels repeat themselves from period to period) nor other weightings removed it: the
//! latency of each pixel's first event after the LED edges, as a weight or a fitted quadratic
//! surface, did no better than the counts (it follows the brightness but also the pixel's
//! threshold, the reference level its previous burst left behind and, for ON bursts, the
//! refractory period of the OFF burst before), nor did adding the ON events' time integral
//! (0.082-0.087 px on Gaussian spots, 0.103-0.106 px on disc spots).

mod common;

use common::{Sweep, disc_spot, random_rig, sweep_rig};
use evade_calib::session::detect_events;
use evade_calib::views::ViewConfig;
use evade_rigs::sim::PixelParams;
use evade_rigs::sim::board_sweep::{BoardSweepConfig, SpotModel};
use nalgebra::Vector2;

/// Per used view point: (error vector, radial unit vector, radius).
fn errors(s: &Sweep) -> Vec<(Vector2<f64>, Vector2<f64>, f64)> {
    let vc = ViewConfig::default();
    let mut out = Vec::new();
    for k in 0..2 {
        let cam = if k == 0 { &s.rig.left } else { &s.rig.right };
        let pp = Vector2::new(cam.intrinsics.cx, cam.intrinsics.cy);
        let views = detect_events(&s.events[k], (128, 128), &s.board, &vc).views;
        for v in &views {
            let mid = (v.start_us + v.end_us) / 2;
            let Some(hold) = s
                .truth
                .holds
                .iter()
                .find(|h| h.start_us <= mid && mid <= h.end_us)
            else {
                continue;
            };
            for (p, t) in v.points.iter().zip(s.projected_leds(hold, k)) {
                let r = t - pp;
                out.push((p - t, r / r.norm().max(1e-9), r.norm()));
            }
        }
    }
    out
}

#[test]
fn detected_centres_are_unbiased_on_both_spot_models() {
    let config = BoardSweepConfig {
        poses: 8,
        hold_s: 0.2,
        move_s: 0.15,
        ..BoardSweepConfig::default()
    };
    let mut failures = Vec::new();
    for seed in [1u64, 2, 3] {
        for disc in [false, true] {
            let (spot, params) = if disc {
                disc_spot(seed)
            } else {
                (SpotModel::Gaussian, PixelParams::default())
            };
            let params = PixelParams {
                noise_hz: 0.1 + 0.3 * seed as f64,
                ..params
            };
            let cfg = BoardSweepConfig {
                spot,
                ..config.clone()
            };
            let s = sweep_rig(
                random_rig(seed),
                "led-board-5x5-marker",
                &cfg,
                &params,
                seed,
            );
            let e = errors(&s);
            assert!(
                e.len() >= 2 * 6 * 25,
                "seed {seed}: only {} points",
                e.len()
            );
            let n = e.len() as f64;
            let radial = e.iter().map(|(d, u, _)| d.dot(u)).sum::<f64>() / n;
            let rms = (e.iter().map(|(d, _, _)| d.norm_squared()).sum::<f64>() / n).sqrt();
            // The radial error's trend with radius (px per 100 px): what a focal-length bias
            // looks like (-0.3 px per 100 px is a focal length 0.3 % short).
            let (sr, srr) = e.iter().fold((0.0, 0.0), |(a, b), (d, u, r)| {
                (a + d.dot(u) * r, b + r * r)
            });
            let slope = 100.0 * sr / srr;
            eprintln!(
                "seed {seed} {}: {} points, mean radial {radial:+.4} px, RMS {rms:.4} px, radial/radius {slope:+.4} px per 100 px",
                if disc { "disc" } else { "gaussian" },
                e.len()
            );
            if radial.abs() >= 0.02 || slope.abs() >= 0.1 || rms >= 0.2 {
                failures.push(format!(
                    "seed {seed} disc {disc}: mean radial {radial:+.4}, slope {slope:+.4}, RMS {rms:.4}"
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:?}");
}
