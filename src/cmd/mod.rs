//! One module per subcommand.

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
    let status = match name {
        "calib" => evade_calib::STATUS,
        _ => evade_runtime::STATUS,
    };
    eprintln!("evade {name}: {status}");
    Ok(ExitCode::from(2))
}
