//! One module per subcommand.

#[cfg(feature = "opencv")]
pub mod calib;
pub mod convert;
#[cfg(feature = "opencv")]
pub mod demo;
pub mod devices;
pub mod eval;
pub mod info;
pub mod latency;
pub mod live;
pub mod outdir;
pub mod record;
pub mod run;
pub mod run_plot;
pub mod sim;
