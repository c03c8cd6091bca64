//! Simulated LED-board sweeps for the calibrator's tests.
#![allow(dead_code)]

use evade_rigs::sim::PixelParams;
use evade_rigs::sim::board_sweep::{self, BoardSweepConfig};
use evade_rigs::sim::truth::{BoardHold, BoardTruth};
use evade_rigs::{Board, Event, Rig, catalog};
use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};

/// A simulated sweep: the rig, the board, the truth and both cameras' events.
pub struct Sweep {
    pub rig: Rig,
    pub board: Board,
    pub truth: BoardTruth,
    pub events: [Vec<Event>; 2],
}

/// Simulates `poses` holds of `hold_s` with `move_s` moves, noise `noise_hz` per pixel.
pub fn sweep(
    rig: &str,
    board: &str,
    poses: usize,
    hold_s: f64,
    move_s: f64,
    noise_hz: f64,
    seed: u64,
) -> Sweep {
    let config = BoardSweepConfig {
        poses,
        hold_s,
        move_s,
        ..BoardSweepConfig::default()
    };
    sweep_with(rig, board, &config, noise_hz, seed)
}

/// Simulates a sweep as `config` says, noise `noise_hz` per pixel.
pub fn sweep_with(
    rig: &str,
    board: &str,
    config: &BoardSweepConfig,
    noise_hz: f64,
    seed: u64,
) -> Sweep {
    let rig = catalog::load_rig(rig).expect("rig");
    let board = catalog::load_board(board).expect("board");
    let params = PixelParams {
        noise_hz,
        ..PixelParams::default()
    };
    let mut events: [Vec<Event>; 2] = [Vec::new(), Vec::new()];
    let truth = board_sweep::simulate(&rig, &board, config, &params, seed, &mut |k, e| {
        events[k].extend_from_slice(e);
        Ok(())
    })
    .expect("sim");
    Sweep {
        rig,
        board,
        truth,
        events,
    }
}

impl Sweep {
    /// The true image positions of the LEDs during `hold` in camera `k` (0 left), board order.
    pub fn projected_leds(&self, hold: &BoardHold, k: usize) -> Vec<Vector2<f64>> {
        let r =
            Rotation3::from_matrix_unchecked(Matrix3::from_fn(|i, j| hold.board_in_left.r[i][j]));
        let t = Vector3::from(hold.board_in_left.t);
        let cam = if k == 0 {
            &self.rig.left
        } else {
            &self.rig.right
        };
        self.board
            .leds()
            .map(|(_, _, p, _)| {
                let mut pc = r * p + t;
                if k == 1 {
                    pc = self.rig.left_to_right(&pc);
                }
                cam.project(&pc).expect("in front")
            })
            .collect()
    }

    /// Camera `k`'s events within `half_us` of `t_us`.
    pub fn window(&self, k: usize, t_us: i64, half_us: i64) -> Vec<Event> {
        self.events[k]
            .iter()
            .filter(|e| (e.t_us - t_us).abs() < half_us)
            .copied()
            .collect()
    }

    /// The board's blink frequencies: the grid's, then the marker's if any.
    pub fn frequencies(&self) -> Vec<f64> {
        let mut f = vec![self.board.blink_hz];
        if let Some(m) = self.board.marker {
            f.push(m.blink_hz);
        }
        f
    }
}

/// A random rig from the ranges of real DVS128 stereo rigs (issue 15): focal length
/// 110-160 px, principal point 64 ± 6 px, k1 in [-0.35, 0.05], k2 in [-0.05, 0.15], p1, p2
/// within ±0.002, relative rotation up to 2°, baseline 0.10-0.14 m.
pub fn random_rig(seed: u64) -> Rig {
    use evade_rigs::camera::{CameraModel, Distortion, Intrinsics, StereoExtrinsics};
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_0015);
    let camera = |rng: &mut rand_chacha::ChaCha8Rng| {
        let f = rng.random_range(110.0..160.0);
        CameraModel {
            width: 128,
            height: 128,
            intrinsics: Intrinsics {
                fx: f,
                fy: f * rng.random_range(0.995..1.005),
                cx: rng.random_range(58.0..70.0),
                cy: rng.random_range(58.0..70.0),
            },
            distortion: Distortion::from_slice(&[
                rng.random_range(-0.35..0.05),
                rng.random_range(-0.05..0.15),
                rng.random_range(-0.002..0.002),
                rng.random_range(-0.002..0.002),
                0.0,
            ])
            .expect("five coefficients"),
        }
    };
    let (left, right) = (camera(&mut rng), camera(&mut rng));
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    )
    .normalize();
    let angle = rng.random_range(0.0..2.0f64).to_radians();
    let baseline = rng.random_range(0.10..0.14);
    let dir = Vector3::new(
        -1.0,
        rng.random_range(-0.03..0.03),
        rng.random_range(-0.03..0.03),
    )
    .normalize();
    let mut rig = Rig::paper();
    rig.name = format!("random-{seed}");
    rig.left = left;
    rig.right = right;
    rig.extrinsics = StereoExtrinsics {
        r: Rotation3::new(axis * angle),
        t: dir * baseline,
    };
    rig
}

/// The independent LED model: a disc convolved with a PSF of σ 0.6-1.0 px, different per
/// camera, warped by the lens distortion, saturating, and a photoreceptor whose bandwidth
/// follows brightness over a wider range (dim pixels well below the blink frequency).
pub fn disc_spot(seed: u64) -> (evade_rigs::sim::board_sweep::SpotModel, PixelParams) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xD15C);
    let spot = evade_rigs::sim::board_sweep::SpotModel::DiscPsf {
        psf_sigma_px: [rng.random_range(0.6..1.0), rng.random_range(0.6..1.0)],
        saturation: rng.random_range(8.0..25.0),
    };
    let params = PixelParams {
        cutoff_hz_at_unit: 400.0,
        cutoff_hz_max: 3000.0,
        ..PixelParams::default()
    };
    (spot, params)
}

/// Simulates a sweep on `rig` (already built) with `config` and pixel `params`.
pub fn sweep_rig(
    rig: Rig,
    board: &str,
    config: &BoardSweepConfig,
    params: &PixelParams,
    seed: u64,
) -> Sweep {
    let board = catalog::load_board(board).expect("board");
    let mut events: [Vec<Event>; 2] = [Vec::new(), Vec::new()];
    let truth = board_sweep::simulate(&rig, &board, config, params, seed, &mut |k, e| {
        events[k].extend_from_slice(e);
        Ok(())
    })
    .expect("sim");
    Sweep {
        rig,
        board,
        truth,
        events,
    }
}
