//! Ground truth written beside simulated recordings (`truth.yaml`).

use serde::{Deserialize, Serialize};

use crate::rig::{RigFile, TransformFile};

/// A board pose held still for a while.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoardHold {
    /// Start of the hold, µs on the recordings' clock.
    pub start_us: i64,
    /// End of the hold, µs.
    pub end_us: i64,
    /// The board frame in the left camera frame: `X_left = R X_board + T`.
    pub board_in_left: TransformFile,
}

/// Truth of a board sweep.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoardTruth {
    /// The true rig.
    pub rig: RigFile,
    /// The board, as its file states it.
    pub board: crate::board::Board,
    /// Seed of the run.
    pub seed: u64,
    /// Each hold in time order.
    pub holds: Vec<BoardHold>,
}

/// One sample of the ball's flight.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BallSample {
    /// Time, µs.
    pub t_us: i64,
    /// Position in the body frame, metres.
    pub p_m: [f64; 3],
    /// Velocity in the body frame, m/s.
    pub v_mps: [f64; 3],
}

/// Truth of a throw.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThrowTruth {
    /// The true rig.
    pub rig: RigFile,
    /// Seed of the run.
    pub seed: u64,
    /// Ball radius, metres.
    pub ball_radius_m: f64,
    /// Launch time, µs.
    pub launch_us: i64,
    /// Launch speed, m/s.
    pub launch_speed_mps: f64,
    /// Aimed miss distance, metres.
    pub aimed_miss_distance_m: f64,
    /// Closest approach of the ball's centre to the body origin, metres.
    pub closest_approach_m: f64,
    /// When it happens, µs.
    pub closest_approach_us: i64,
    /// Whether the ball's centre enters the safety sphere.
    pub enters_safety_sphere: bool,
    /// When it first does, µs.
    pub safety_entry_us: Option<i64>,
    /// Safety radius used, metres.
    pub safety_radius_m: f64,
    /// Quadratic drag coefficient `k` in `a = g − k·|v|·v`, 1/m.
    pub drag_per_m: f64,
    /// The flight, every millisecond, in the body frame.
    pub trajectory: Vec<BallSample>,
}
