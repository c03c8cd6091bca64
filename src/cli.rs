//! The command line, as clap derive structs. Parsing only: no I/O happens here.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// See a thrown object coming with two event cameras and decide in time to dodge it.
#[derive(Parser, Debug)]
#[command(name = "evade", version, about, long_about = None)]
pub struct Cli {
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Summarise a recording: format, sensor, size, counts, time span, rates, monotonicity.
    Info(InfoArgs),
    /// Convert a recording between AEDAT 2.0, AEDAT 4.0 and text.
    Convert(ConvertArgs),
    /// List connected DVS128 cameras.
    Devices(DevicesArgs),
    /// Record one DVS128 or a synchronised stereo pair to AEDAT 2.0.
    Record(RecordArgs),
    /// Run the end-to-end demonstration.
    Demo(DemoArgs),
    /// Simulate a stereo DVS rig (not implemented yet).
    Sim,
    /// Calibrate a stereo DVS rig from an LED board (not implemented yet).
    Calib,
    /// Measure sensor round-trip latency (not implemented yet).
    Latency,
    /// Run the collision predictor (not implemented yet).
    Run,
    /// Evaluate the predictor on simulated throws (not implemented yet).
    Eval,
}

impl Command {
    /// The subcommand's name.
    pub fn name(&self) -> &'static str {
        match self {
            Command::Info(_) => "info",
            Command::Convert(_) => "convert",
            Command::Devices(_) => "devices",
            Command::Record(_) => "record",
            Command::Demo(_) => "demo",
            Command::Sim => "sim",
            Command::Calib => "calib",
            Command::Latency => "latency",
            Command::Run => "run",
            Command::Eval => "eval",
        }
    }
}

/// `evade info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The recording (AEDAT 2.0, AEDAT 4.0 or text; recognised by content).
    pub file: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// AEDAT 4: the event stream's id (default: the first EVTS stream).
    #[arg(long)]
    pub stream: Option<i32>,
}

/// `evade convert`.
#[derive(Args, Debug)]
pub struct ConvertArgs {
    /// Input recording (any readable format).
    pub input: PathBuf,
    /// Output file; replaced atomically when the conversion succeeds.
    pub output: PathBuf,
    /// Output format: aedat2, aedat4 or txt (default: from OUT's extension).
    #[arg(long = "to", value_name = "FORMAT")]
    pub to: Option<String>,
    /// AEDAT 4 input: the event stream's id.
    #[arg(long)]
    pub stream: Option<i32>,
    /// Shift all timestamps so that the first event is at 0 (for DV's Unix-time timestamps,
    /// which do not fit AEDAT 2.0's int32).
    #[arg(long)]
    pub rebase: bool,
}

/// `evade devices`.
#[derive(Args, Debug)]
pub struct DevicesArgs {
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `evade record`.
#[derive(Args, Debug)]
pub struct RecordArgs {
    /// Serial of the left camera (timestamp master).
    #[arg(long, requires = "right", conflicts_with = "mono")]
    pub left: Option<String>,
    /// Serial of the right camera (timestamp slave, clocked by the left's OUT pin).
    #[arg(long, requires = "left")]
    pub right: Option<String>,
    /// Serial of a single camera to record alone (as master).
    #[arg(long)]
    pub mono: Option<String>,
    /// Output folder: left.aedat and right.aedat, or events.aedat for --mono.
    #[arg(long)]
    pub out: PathBuf,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Bias set (YAML with the twelve DVS128 bias keys); default: the "fast" preset.
    #[arg(long)]
    pub biases: Option<PathBuf>,
}

/// `evade demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// A smaller, faster run (for CI).
    #[arg(long)]
    pub quick: bool,
    /// Where to write the demo's outputs.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
}
