//! `evade`: the command-line front of the evade toolkit. `main` only parses and dispatches;
//! each subcommand lives in `cmd/` and wires library objects together.

mod cli;
mod cmd;
mod eval;
mod progress;
mod signals;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    init_logging(args.verbose);
    // Every recording this process opens is bounded by the same limit (range-checked by clap).
    evade_rigs::recording::set_max_unpacked(
        usize::try_from(args.max_unpacked_mib << 20).unwrap_or(usize::MAX),
    );
    evade_rigs::recording::set_packet_time(match args.packet_time {
        cli::PacketTimeArg::Sensor => evade_rigs::recording::PacketTime::Sensor,
        cli::PacketTimeArg::Ros => evade_rigs::recording::PacketTime::Ros,
    });
    if let Err(e) = signals::install() {
        eprintln!("error: {e:#}");
        return ExitCode::from(1);
    }
    match run(args) {
        Ok(code) => code,
        // A closed pipe (`evade info f | head`) is not an error.
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "warn",
        1 => "info",
        2 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .without_time()
        .init();
}

fn run(args: cli::Cli) -> anyhow::Result<ExitCode> {
    use cli::Command;
    match args.command {
        Command::Info(a) => cmd::info::run(&a),
        Command::Convert(a) => cmd::convert::run(&a),
        Command::Devices(a) => cmd::devices::run(&a),
        Command::Record(a) => cmd::record::run(&a),
        #[cfg(feature = "opencv")]
        Command::Demo(a) => cmd::demo::run(&a),
        Command::Sim(a) => cmd::sim::run(&a),
        Command::Latency(a) => cmd::latency::run(&a),
        #[cfg(feature = "opencv")]
        Command::Calib(a) => cmd::calib::run(&a),
        Command::Run(a) => cmd::run::run(&a),
        Command::Eval(a) => cmd::eval::run(&a),
    }
}
