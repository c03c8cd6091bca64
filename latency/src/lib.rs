//! evade-latency: sensor round-trip latency, measured the way Mueggler et al. 2015 (section
//! IV) do and reported honestly.
//!
//! - [`model::GaussUniform`]: `Y = N(μ, σ) + U(0, Δt)`, density and distribution function.
//! - [`fit`]: the paper's method of moments, maximum likelihood on the exact density,
//!   parametric-bootstrap intervals and goodness of fit.
//! - [`paper`]: Tables I and II, the true parameters of the simulated sensors.
//! - [`samples`]: sample CSV files; [`summary`]: one fitted direction as the CLI prints it.
//! - [`bench`]: the trial loop, writing `samples.csv` as it goes; [`trigger`]: a PX4 over
//!   MAVLink (`evade_rigs::mavlink`) or an RTS/DTR line; [`sensor`], [`detect`] and [`hw`]:
//!   simulated sensors, the DVS burst and frame-threshold detectors, the DVS128 and (with the
//!   `opencv` feature) OpenCV frame-camera sensors.
//! - [`simbench`]: the whole bench against rigs' PX4 emulator behind a pseudo-terminal, on a
//!   virtual clock.
//! - [`report`]: `report.md`/`report.json` and the Fig. 5-style histograms.
//!

#![deny(missing_docs)]

pub mod bench;
pub mod detect;
pub mod fit;
#[cfg(feature = "opencv")]
mod framecam;
pub mod hw;
pub mod model;
pub mod paper;
pub mod report;
pub mod samples;
pub mod sensor;
pub mod simbench;
pub mod summary;
pub mod trigger;
