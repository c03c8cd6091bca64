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
