//! The whole bench without hardware: a PX4 emulator on the far end of a pseudo-terminal pair,
//! reached through the same serial-port and MAVLink code as a real board, driving an LED that
//! a simulated sensor watches. Runs on a virtual clock, so thousands of trials take seconds.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serialport::SerialPort;

use crate::bench::{self, BenchConfig, BenchError, BenchSummary, Trial};
use crate::paper::Row;
use crate::sensor::SimSensor;
use crate::trigger::{ConnectOptions, MavMode, MavlinkTrigger, Trigger};
use evade_rigs::clock::Clock;
use evade_rigs::mavlink::emulator::{BoardLog, EmulatedBoard, Px4Config};
use evade_rigs::mavlink::link::COMPANION_COMPONENT_ID;
use evade_rigs::mavlink::{Link, LinkConfig};

/// Options of a simulated bench run.
#[derive(Clone, Debug)]
pub struct SimBench {
    /// The sensor's true parameters.
    pub row: Row,
    /// The emulated board.
    pub board: Px4Config,
    /// The trial loop.
    pub bench: BenchConfig,
    /// How the board moves the LED.
    pub mode: MavMode,
    /// How the bench finds the board.
    pub connect: ConnectOptions,
    /// Probability that the sensor misses an edge.
    pub blind_probability: f64,
    /// Seed of the board and the sensor.
    pub seed: u64,
}

impl SimBench {
    /// The paper's bench for `row`: the default emulated board in camera-trigger mode (500 ms
    /// pulses from its TRIG_ACT_TIME) and `trials` trials, no misses.
    pub fn new(row: Row, trials: usize, seed: u64) -> Self {
        SimBench {
            row,
            board: Px4Config::default(),
            bench: BenchConfig {
                trials,
                seed,
                ..BenchConfig::default()
            },
            mode: MavMode::DigiCam { pulse_ms: None },
            connect: ConnectOptions::default(),
            blind_probability: 0.0,
            seed,
        }
    }
}

fn open(path: &str) -> Result<Box<dyn SerialPort>, BenchError> {
    serialport::new(path, 921_600)
        .timeout(Duration::from_millis(50))
        .open()
        .map_err(|e| BenchError::Board(format!("cannot open {path}: {e}")))
}

/// Runs `sim` to `samples`, through a pty pair and the MAVLink emulator. Returns the trigger's
/// description and the run summary.
pub fn run(
    sim: &SimBench,
    samples: &Path,
    resume: bool,
    on_trial: &mut dyn FnMut(&Trial),
) -> Result<(String, BenchSummary), BenchError> {
    run_logged(
        sim,
        samples,
        resume,
        on_trial,
        &Arc::new(Mutex::new(BoardLog::default())),
    )
}

/// [`run`], with what the emulated board saw in `log`.
pub fn run_logged(
    sim: &SimBench,
    samples: &Path,
    resume: bool,
    on_trial: &mut dyn FnMut(&Trial),
    log: &Arc<Mutex<BoardLog>>,
) -> Result<(String, BenchSummary), BenchError> {
    let clock = Clock::virtual_clock();
    let board = EmulatedBoard::spawn(clock.clone(), sim.board, sim.seed, Arc::clone(log))
        .map_err(|e| BenchError::Board(format!("cannot start the emulated board: {e}")))?;
    let (path, led) = (board.path.clone(), Arc::clone(&board.led));
    let port = open(&path)?;
    let port_reader = port
        .try_clone()
        .map_err(|e| BenchError::Board(e.to_string()))?;
    let link = Link::new(
        Box::new(port_reader),
        Box::new(port),
        clock.clone(),
        LinkConfig::companion(sim.board.system_id, COMPANION_COMPONENT_ID),
    );
    let mut trigger = MavlinkTrigger::connect(link, sim.mode, &path, sim.connect)?;
    let mut sensor = SimSensor::new(sim.row, led, clock.clone(), sim.seed ^ 0x5E75);
    sensor.blind_probability = sim.blind_probability;
    let describe = trigger.describe();
    let summary = bench::run(
        &mut trigger,
        &mut sensor,
        &clock,
        &sim.bench,
        samples,
        resume,
        on_trial,
    )?;
    drop(trigger);
    drop(board);
    Ok((describe, summary))
}
