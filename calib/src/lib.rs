//! evade-calib: the LED-board stereo calibrator (not yet implemented; see the project's
//! calibrator issue). It will find blinking LEDs in event streams, order the grid, call OpenCV
//! and write calibration files.

#![deny(missing_docs)]

pub mod blink;
pub mod blobs;
pub mod calibrate;
pub mod grid;
pub mod views;

/// What this crate does so far, for `evade` to report honestly.
pub const STATUS: &str = "calibrator: not implemented yet";
