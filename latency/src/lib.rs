//! evade-latency: the sensor round-trip latency bench (not yet implemented; see the project's
//! latency issue).

#![deny(missing_docs)]

/// What this crate does so far, for `evade` to report honestly.
pub const STATUS: &str = "latency bench: not implemented yet";
