//! One module per subcommand.

pub mod calib;
pub mod convert;
pub mod demo;
pub mod devices;
pub mod info;
pub mod latency;
pub mod record;
pub mod sim;

use std::process::ExitCode;

/// The answer of a subcommand whose part of evade is not built yet.
pub fn not_yet(name: &str) -> anyhow::Result<ExitCode> {
    eprintln!("evade {name}: {}", evade_runtime::STATUS);
    Ok(ExitCode::from(2))
}
