//! evade-runtime: the onboard collision predictor (in progress: so far the rectified stereo
//! geometry, [`geometry`], and the critical time of eq. 14, [`closest`]). It must build without OpenCV.

#![deny(missing_docs)]

pub mod closest;
pub mod config;
pub mod decision;
pub mod ekf;
pub mod eval;
pub mod geometry;
pub mod noise;
pub mod predictor;
pub mod replay;
pub mod sae;
pub mod stereo;
pub mod tracker;

/// What this crate does so far, for `evade` to report honestly.
pub const STATUS: &str = "collision predictor: not implemented yet (rectified geometry only)";
