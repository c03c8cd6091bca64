//! evade-runtime: the onboard collision predictor (not yet implemented; see the project's
//! runtime issue). It must build without OpenCV.

#![deny(missing_docs)]

/// What this crate does so far, for `evade` to report honestly.
pub const STATUS: &str = "collision predictor: not implemented yet";
