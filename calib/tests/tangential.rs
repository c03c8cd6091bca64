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
