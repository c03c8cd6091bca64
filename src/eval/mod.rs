//! Evaluation against simulated truth and idle real scenes: the CLI's, not the onboard
//! runtime's (it needs the simulator). `throws` runs the predictor on simulated throws
//! (`evade eval throws`); `idle` pairs real recordings with shifted copies (`evade demo`'s
//! false-warning figure).

// Only `evade demo` (built with the calibrator, feature `opencv`) uses it.
#[cfg(feature = "opencv")]
pub mod idle;
pub mod throws;
