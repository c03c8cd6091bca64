//! The automatic choice of the tangential distortion terms, on exact projections of the
//! simulator's board poses with Gaussian detection noise: left out when the lens has none
//! (and the principal point is then better), kept when it has some; and the F distribution's
//! survival function against hand-computed values.

use evade_calib::calibrate::{LensModel, Tangential, calibrate_mono, f_survival, flags};
use evade_rigs::sim::board_sweep::{BoardSweepConfig, sample_poses};
use evade_rigs::{CameraModel, catalog};
use nalgebra::Vector2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// 30 views of the 5x5 board by `camera` (as the paper rig's left camera), noise `sigma_px`.
fn views(camera: &CameraModel, seed: u64, sigma_px: f64) -> Vec<Vec<Vector2<f64>>> {
    let mut rig = catalog::load_rig("paper").expect("rig");
    rig.left = *camera;
    let board = catalog::load_board("led-board-5x5-marker").expect("board");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let config = BoardSweepConfig {
        poses: 30,
        ..BoardSweepConfig::default()
    };
    let poses = sample_poses(&rig, &board, &config, &mut rng).expect("poses");
    let noise = Normal::new(0.0, sigma_px).expect("normal");
    poses
        .iter()
        .map(|p| {
            board
                .leds()
                .map(|(_, _, x, _)| {
                    let uv = camera.project(&(p.r * x + p.t)).expect("in front");
                    uv + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng))
                })
                .collect()
        })
        .collect()
}

fn principal_error(a: &CameraModel, b: &CameraModel) -> f64 {
    (a.intrinsics.cx - b.intrinsics.cx)
        .abs()
        .max((a.intrinsics.cy - b.intrinsics.cy).abs())
}

#[test]
fn tangential_terms_are_fitted_only_when_the_lens_has_them() {
    let board = catalog::load_board("led-board-5x5-marker").expect("board");
    let plain = catalog::load_rig("paper").expect("rig").left;
    let mut decentred = plain;
    decentred.distortion.p1 = 0.02;
    decentred.distortion.p2 = -0.015;
    let auto = LensModel::default();
    let fit = LensModel {
        tangential: Tangential::Fit,
        ..auto
    };
    let (mut pp_auto, mut pp_fit) = (0.0, 0.0);
    for seed in 1..=6 {
        let v = views(&plain, seed, 0.085);
        let a = calibrate_mono(&v, &board, (128, 128), auto).expect("calibrates");
        let f = calibrate_mono(&v, &board, (128, 128), fit).expect("calibrates");
        let test = a.tangential_test.expect("auto tests");
        assert!(
            a.flags & flags::ZERO_TANGENT_DIST != 0,
            "seed {seed}: no tangential distortion, yet kept ({test:?})"
        );
        assert!(f.flags & flags::ZERO_TANGENT_DIST == 0 && f.tangential_test.is_none());
        pp_auto += principal_error(&a.camera, &plain);
        pp_fit += principal_error(&f.camera, &plain);

        let v = views(&decentred, seed, 0.085);
        let a = calibrate_mono(&v, &board, (128, 128), auto).expect("calibrates");
        let test = a.tangential_test.expect("auto tests");
        assert!(
            a.flags & flags::ZERO_TANGENT_DIST == 0,
            "seed {seed}: p1, p2 = 0.02, -0.015 dropped ({test:?})"
        );
        assert!(test.p_value < 1e-6, "{test:?}");
        assert!(
            (a.camera.distortion.p1 - 0.02).abs() < 0.004,
            "{:?}",
            a.camera
        );
    }
    // Without the unneeded pair the principal point is better (on average over the seeds).
    assert!(
        pp_auto < 0.7 * pp_fit,
        "auto {pp_auto:.3} px, fit {pp_fit:.3} px in all"
    );
    // Forced zero.
    let v = views(&decentred, 1, 0.085);
    let zero = LensModel {
        tangential: Tangential::Zero,
        ..auto
    };
    let z = calibrate_mono(&v, &board, (128, 128), zero).expect("calibrates");
    assert_eq!(z.camera.distortion.p1, 0.0);
    assert!(z.tangential_test.is_none());
}

#[test]
fn f_survival_matches_tabulated_values() {
    // The 5 % critical value of F(2, 10) is 4.1028; of F(2, 30), 3.3158.
    assert!((f_survival(2, 4.1028, 10) - 0.05).abs() < 1e-4);
    assert!((f_survival(2, 3.3158, 30) - 0.05).abs() < 1e-4);
    // Large dof: chi-square(2) / 2, whose survival is exp(-f).
    assert!((f_survival(2, 6.9078, 1_000_000_000) - 1e-3).abs() < 1e-6);
    assert_eq!(f_survival(2, 0.0, 10), 1.0);
    assert_eq!(f_survival(2, -1.0, 10), 1.0);
}

/// 30 stereo views of the 5x5 board by `rig`, Gaussian detection noise `sigma_px`.
fn stereo_views(rig: &evade_rigs::Rig, seed: u64, sigma_px: f64) -> [Vec<Vec<Vector2<f64>>>; 2] {
    let board = catalog::load_board("led-board-5x5-marker").expect("board");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let config = BoardSweepConfig {
        poses: 30,
        ..BoardSweepConfig::default()
    };
    let poses = sample_poses(rig, &board, &config, &mut rng).expect("poses");
    let noise = Normal::new(0.0, sigma_px).expect("normal");
    let mut out = [Vec::new(), Vec::new()];
    for p in &poses {
        for (k, cam) in [(0, &rig.left), (1, &rig.right)] {
            out[k].push(
                board
                    .leds()
                    .map(|(_, _, x, _)| {
                        let mut pc = p.r * x + p.t;
                        if k == 1 {
                            pc = rig.left_to_right(&pc);
                        }
                        let uv = cam.project(&pc).expect("in front");
                        uv + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng))
                    })
                    .collect(),
            );
        }
    }
    out
}

/// The stereo joint fit with `Tangential::Prior` (p1, p2 fitted under the lens prior): on a rig without decentering the
/// fitted p1, p2 lie within 3σ of zero (none invented), on a rig with decentering of real
/// lenses' size within 3σ of the truth (none dropped), and the principal points' errors
/// within 3σ on both.
#[test]
fn prior_joint_fit_neither_invents_nor_drops_tangential_terms() {
    use evade_calib::calibrate::calibrate_stereo;
    let board = catalog::load_board("led-board-5x5-marker").expect("board");
    let plain = catalog::load_rig("paper").expect("rig");
    let mut decentred = plain.clone();
    decentred.left.distortion.k1 = -0.3;
    decentred.left.distortion.p1 = 0.002;
    decentred.left.distortion.p2 = -0.0015;
    decentred.right.distortion.k1 = -0.25;
    decentred.right.distortion.p1 = -0.0015;
    decentred.right.distortion.p2 = 0.002;
    for seed in 1..=3 {
        for (name, rig) in [("plain", &plain), ("decentred", &decentred)] {
            let [l, r] = stereo_views(rig, seed, 0.1);
            let pairs: Vec<(usize, usize)> = (0..l.len()).map(|i| (i, i)).collect();
            let c = calibrate_stereo(
                &l,
                &r,
                &pairs,
                &board,
                [(128, 128), (128, 128)],
                LensModel {
                    tangential: Tangential::Prior,
                    ..LensModel::default()
                },
                true,
            )
            .expect("calibrates");
            assert_eq!(c.tangential_prior_sd, Some(0.001));
            assert!(c.sigma.is_some(), "{name} seed {seed}: no joint fit sigma");
            for (t, g) in [(&rig.left, &c.left), (&rig.right, &c.right)] {
                let (td, gd, sd) = (t.distortion, g.camera.distortion, g.sigma.distortion);
                eprintln!(
                    "{name} seed {seed}: p1 {:+.5} ± {:.5} (true {:+.4}), p2 {:+.5} ± {:.5} (true {:+.4}), cx error {:+.3} ± {:.3} px, cy error {:+.3} ± {:.3} px",
                    gd.p1,
                    sd[2],
                    td.p1,
                    gd.p2,
                    sd[3],
                    td.p2,
                    g.camera.intrinsics.cx - t.intrinsics.cx,
                    g.sigma.cx,
                    g.camera.intrinsics.cy - t.intrinsics.cy,
                    g.sigma.cy
                );
                for (e, s) in [
                    (gd.p1 - td.p1, sd[2]),
                    (gd.p2 - td.p2, sd[3]),
                    (g.camera.intrinsics.cx - t.intrinsics.cx, g.sigma.cx),
                    (g.camera.intrinsics.cy - t.intrinsics.cy, g.sigma.cy),
                ] {
                    assert!(
                        s > 0.0 && e.abs() <= 3.0 * s,
                        "{name} seed {seed}: {e} vs σ {s}"
                    );
                }
                assert!(
                    g.flags & flags::ZERO_TANGENT_DIST == 0,
                    "{name} seed {seed}: p1, p2 dropped"
                );
            }
        }
    }
}
