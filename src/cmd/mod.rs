//! One module per subcommand.

/// `println!` that returns the write's error instead of panicking, for `?`: a closed pipe
/// (`evade calib ... | head`) then ends the command quietly (`main` takes a broken pipe as
/// success) rather than with a panic.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout(), $($arg)*)
    }};
}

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
