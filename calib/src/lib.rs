//! evade-calib: the LED-board stereo calibrator.
//!
//! - [`blink`]: per-pixel blink detection (ON→ON and OFF→OFF burst intervals).
//! - [`blobs`]: LED blobs and their event-weighted centres.
//! - [`checker`]: checkerboards on a flickering screen (corners from event-count images).
//! - [`covariance`]: standard deviations of a stereo rig's joint fit.
//! - [`grid`]: ordering the blobs into the board's grid, or a reason not to.
//! - [`views`]: windows, still views, stereo pairing by event time.
//! - [`calibrate`]: the OpenCV calls (calibrateCamera, stereoCalibrate).
//! - [`session`]: a whole calibration from recordings; [`live`]: from cameras as they stream.
//! - [`output`]: the files and pictures written.

#![deny(missing_docs)]

pub mod blink;
pub mod blobs;
pub mod calibrate;
pub mod checker;
pub mod covariance;
pub mod grid;
pub mod live;
pub mod output;
pub mod session;
pub mod views;
