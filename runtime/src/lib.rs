//! evade-runtime: the onboard collision predictor of the paper's section V, fed by two
//! calibrated DVS event streams and ending in a maneuver decision. It builds without OpenCV.
//!
//! - [`config`]: every parameter, with the paper's values as defaults (and the documented
//!   places where evade differs), loadable from YAML.
//! - [`decay`]: the fast `exp(-x)` of the per-event decays.
//! - [`noise`]: the background-activity filter in front of everything.
//! - [`geometry`]: the rectified pair (per-pixel tables) and eq. 10.
//! - [`tracker`]: one circle tracker, eqs. 1-4; [`bank`]: a camera's trackers, the
//!   assignment of events to them and their life cycle; `seeding`: spawning from unexplained
//!   events; `lanes`: the vectorised choice of tracker (eq. 1).
//! - [`stereo`]: matching trackers across cameras (section V-B).
//! - [`sae`]: Surfaces of Active Events and the sub-pixel disparity, eqs. 5-7.
//! - [`ekf`]: the mixed-state EKF, eqs. 9-12.
//! - [`clock`]: a robust running clock per camera, in front of the predictor.
//! - [`closest`]: the critical time, eqs. 13-14.
//! - [`decision`]: propagation and the maneuver decision, eqs. 15-19.
//! - [`idle`]: real recordings paired with a shifted copy (nothing approaches), for the
//!   false-warning figure.
//! - [`predictor`]: the event pipeline tying them together; [`replay`] feeds it two event
//!   lists; [`eval`] runs it on simulated throws.

#![deny(missing_docs)]

pub mod bank;
mod camera;
pub mod clock;
pub mod closest;
pub mod config;
pub mod decay;
pub mod decision;
pub mod ekf;
pub mod eval;
pub mod geometry;
pub mod idle;
mod lanes;
pub mod noise;
pub mod predictor;
pub mod replay;
pub mod sae;
mod seeding;
pub mod stereo;
pub mod tracker;
