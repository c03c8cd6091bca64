//! evade-rigs: the shared vocabulary and the hardware of evade.
//!
//! - [`Event`], [`Polarity`], [`SpecialEvent`] and the reusable [`EventBatch`] that every
//!   reader fills and every pipeline consumes.
//! - [`recording`]: streaming readers and writers for AEDAT 2.0, AEDAT 4.0 and the text
//!   format, with format detection ([`recording::open`], [`recording::create`]).
//! - [`dvs128`]: the DVS128 USB driver (nusb): discovery, biases, master/slave sync,
//!   streaming, and the pure event-word decoder.
//! - [`StreamStats`]: counts, span, peak rate and monotonicity of a stream.
//! - [`Rig`] and [`Board`]: rig and LED-board files (YAML), validated; `rigs/catalog/` ships
//!   known ones.
//! - [`calibration`]: stereo calibration files (evade, OpenCV, Kalibr, ROS) and a loader
//!   that recognises them.
//! - [`camera`]: pinhole + radtan projection, undistortion and stereo rectification.
//! - `sim` (feature `sim`, on by default): the event-camera simulator (LED board sweeps, ball
//!   throws, LED toggles). The onboard runtime builds without it.
//! - [`mavlink`]: the flight-controller link (MAVLink 2): TIMESYNC, commands, parameters,
//!   warnings, the offboard escape and a PX4 emulator; [`clock`]: real or virtual time.
//!
//! Image coordinates have their origin top left, x right, y down; timestamps are `i64` µs.
//!
//! ```
//! use evade_rigs::{Event, EventBatch, Polarity};
//! use evade_rigs::recording::{EventReader, text};
//!
//! let data = b"0.000001000 3 4 1\n0.000002500 5 6 0\n";
//! let mut reader = text::Reader::new(&data[..], "mem.txt".as_ref())?;
//! let mut batch = EventBatch::default();
//! reader.read_batch(&mut batch)?;
//! assert_eq!(batch.events[1], Event::new(3, 5, 6, Polarity::Off)); // 2.5 µs rounds up
//! # Ok::<(), evade_rigs::Error>(())
//! ```

#![deny(missing_docs)]

pub mod board;
pub mod calibration;
pub mod camera;
pub mod catalog;
pub mod clock;
pub mod dvs128;
mod error;
mod event;
pub mod mavlink;
#[cfg(feature = "plot")]
pub mod plot;
pub mod recording;
pub mod rig;
#[cfg(feature = "sim")]
pub mod sim;
mod stats;
pub mod yaml;

pub use board::Board;
pub use camera::CameraModel;
pub use error::{Error, Result};
pub use event::{Event, EventBatch, Polarity, SpecialEvent, SpecialKind};
pub use rig::Rig;
pub use stats::{BackwardJump, StreamStats, quantile_sorted};
