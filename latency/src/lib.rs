//! evade-latency: sensor round-trip latency, measured the way Mueggler et al. 2015 (section
//! IV) do and reported honestly.
//!
//! - [`model::GaussUniform`]: `Y = N(μ, σ) + U(0, Δt)`, density and distribution function.
//! - [`fit`]: the paper's method of moments, maximum likelihood on the exact density,
//!   parametric-bootstrap intervals and goodness of fit.
//! - [`paper`]: Tables I and II, the true parameters of the simulated sensors.
//! - [`samples`]: sample CSV files; [`summary`]: one fitted direction as the CLI prints it.
//!
//! The bench loop, the PX4/serial triggers, the change detectors and the reports are still to
//! come.

#![deny(missing_docs)]

pub mod bench;
pub mod clock;
pub mod detect;
pub mod emulator;
pub mod fit;
pub mod hw;
pub mod mav;
pub mod model;
pub mod paper;
pub mod report;
pub mod samples;
pub mod sensor;
pub mod simbench;
pub mod summary;
pub mod trigger;

/// What this crate does so far, for `evade` to report honestly.
pub const STATUS: &str = "latency bench: model fitting only; the bench is not implemented yet";
