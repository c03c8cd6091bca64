//! The command line, as clap derive structs. Parsing only: no I/O happens here.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// See a thrown object coming with two event cameras and decide in time to dodge it.
#[derive(Parser, Debug)]
#[command(name = "evade", version, about, long_about = None)]
pub struct Cli {
    /// More log output (-v info, -vv debug); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// The largest decompressed AEDAT 4 packet, ROS bag chunk or MCAP chunk a recording may hold, MiB
    /// (1-4096): more is refused as a decompression bomb. Raise it for a file written with
    /// unusually large packets or chunks; memory grows with it.
    #[arg(long, global = true, value_name = "MIB", default_value_t = 64,
          value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub max_unpacked_mib: u64,
    /// The clock of `event_camera_msgs/EventPacket` events in ROS bags and MCAP files: `sensor`
    /// (time_base + dt, or the EVT time) or `ros` (the sensor clock anchored at the topic's
    /// first header stamp, the ROS time of its first packet's start).
    #[arg(long, global = true, value_enum, default_value_t = PacketTimeArg::Sensor)]
    pub packet_time: PacketTimeArg,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// `--packet-time`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PacketTimeArg {
    /// The sensor's clock.
    Sensor,
    /// ROS time from the header stamps.
    Ros,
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
    #[cfg(feature = "opencv")]
    Demo(DemoArgs),
    /// Simulate a stereo DVS rig: an LED-board sweep or a ball throw.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Calibrate a stereo DVS rig (or one camera) from a blinking LED board.
    #[cfg(feature = "opencv")]
    Calib(CalibArgs),
    /// Sensor round-trip latency: the bench, its simulation, reports and fits.
    #[command(subcommand)]
    Latency(LatencyCommand),
    /// Run the collision predictor on a stereo recording, or live on two DVS128.
    Run(RunArgs),
    /// Evaluate the predictor on simulated throws.
    #[command(subcommand)]
    Eval(EvalCommand),
}

/// `evade calib`.
#[cfg(feature = "opencv")]
#[derive(Args, Debug)]
pub struct CalibArgs {
    /// The board: a catalog name (led-board-5x5-marker, led-board-5x5,
    /// led-board-4x6-marker, checkerboard-8x4-55mm) or a board YAML file (an LED board, or
    /// `type: checkerboard` for a checkerboard on a flickering screen, with --events).
    #[arg(long)]
    pub board: String,
    /// Left camera: a recording (any readable format), or with --live a DVS128 serial.
    #[arg(long)]
    pub left: Option<String>,
    /// Right camera: a recording, or with --live a DVS128 serial.
    #[arg(long)]
    pub right: Option<String>,
    /// One camera's recordings (one or more, each one or more views): calibrate it alone
    /// (mono).
    #[arg(long, num_args = 1.., conflicts_with_all = ["left", "right", "live"])]
    pub events: Vec<PathBuf>,
    /// Read two DVS128 cameras live (left is the timestamp master) instead of recordings.
    #[arg(long)]
    pub live: bool,
    /// With --live: stop once this many stereo views are in and every image region has some.
    #[arg(long, default_value_t = 20)]
    pub views: usize,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// A rig file (or catalog name) giving the rig's name, serials, sensor size, body frame,
    /// gravity and safety radius; its cameras are what is calibrated.
    #[arg(long)]
    pub rig: Option<String>,
    /// Also estimate k3 (OpenCV's CALIB_FIX_K3 is on by default).
    #[arg(long)]
    pub k3: bool,
    /// Tangential distortion p1, p2: `auto` fits them only when they reduce the residuals
    /// significantly (an F-test at p < 1e-6; when a stereo fit leaves them out, its σ count
    /// what p1, p2 of real lenses' size would move), `fit` always, `prior` (stereo) under a
    /// prior of σ 0.001 (real DVS128 lenses' ±0.002 as 2σ), `zero` never
    /// (CALIB_ZERO_TANGENT_DIST).
    #[arg(long, value_enum, default_value_t = TangentialArg::Auto)]
    pub tangential: TangentialArg,
    /// Keep each camera's mono intrinsics in the stereo fit (no joint refinement).
    #[arg(long)]
    pub no_joint: bool,
    /// Calibrate from at most this many views, chosen to spread over position, size and tilt.
    #[arg(long, default_value_t = 40)]
    pub max_views: usize,
    /// Detection window, ms (the board must not move by more than --still-px within it).
    #[arg(long, default_value_t = 40.0)]
    pub window_ms: f64,
    /// Windows whose LEDs agree within this many pixels belong to one still view.
    #[arg(long, default_value_t = 0.3)]
    pub still_px: f64,
    /// The pixel array of recordings that do not state it (text files), WIDTHxHEIGHT. Such a
    /// recording needs it (or --rig); a recording that states another size is an error.
    #[arg(long, value_name = "WIDTHxHEIGHT", value_parser = parse_sensor_size, conflicts_with = "live")]
    pub sensor_size: Option<(u16, u16)>,
}

/// `evade calib --tangential`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TangentialArg {
    /// Fit p1, p2 only when they reduce the residuals significantly.
    Auto,
    /// Always fit p1, p2.
    Fit,
    /// Stereo: fit p1, p2 in the joint fit under a prior of σ 0.001 (mono: as `fit`).
    Prior,
    /// Keep p1, p2 at zero.
    Zero,
}

/// `evade run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// Stereo calibration: evade's calibration.yaml, an OpenCV stereo YAML or a Kalibr
    /// camchain.yaml (recognised by content), a ROS camera_info pair `left.yaml,right.yaml`,
    /// or a rig file / catalog name.
    #[arg(long)]
    pub calibration: String,
    /// Left recording (any readable format), or with --live the left DVS128's serial.
    #[arg(long)]
    pub left: String,
    /// Right recording, or with --live the right DVS128's serial.
    #[arg(long)]
    pub right: String,
    /// Run on two DVS128 (left is the timestamp master) instead of recordings.
    #[arg(long)]
    pub live: bool,
    /// Pace the replay by the recording's timestamps.
    #[arg(long)]
    pub realtime: bool,
    /// Write JSON lines (measurements, states, warnings, a summary) to stdout.
    #[arg(long)]
    pub json: bool,
    /// Draw the run (u, v, d over time, as the paper's Fig. 9; the 3D trajectory, Fig. 10)
    /// into this folder.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// A simulator truth file (truth.yaml of `evade sim throw`) to draw against.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Predictor parameters (YAML; missing keys keep the defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Safety radius, m (default: from the calibration, else 0.5).
    #[arg(long)]
    pub safety_radius_m: Option<f64>,
    /// Gravity in the left camera frame, m/s², as X,Y,Z (default: from the calibration,
    /// else 0,9.81,0).
    #[arg(long, value_delimiter = ',', num_args = 3)]
    pub gravity_mps2: Option<Vec<f64>>,
    /// Send each warning to a flight controller: mavlink:PORT[:BAUD] (as a MAVLink
    /// COLLISION; see --warning-message).
    #[arg(long)]
    pub trigger: Option<String>,
    /// The pixel array of recordings that do not state it (text files), WIDTHxHEIGHT: it
    /// must equal the calibration's. Without it, such a recording's events are only checked
    /// one by one against the calibration's size.
    #[arg(long, value_name = "WIDTHxHEIGHT", value_parser = parse_sensor_size)]
    pub sensor_size: Option<(u16, u16)>,
    /// Our MAVLink identity and the autopilot to talk to (with --trigger).
    #[command(flatten)]
    pub mavlink: MavlinkArgs,
    /// Warnings sent a second at most (the first goes at once), with --trigger.
    #[arg(long, default_value_t = 20.0)]
    pub warning_rate_hz: f64,
    /// The message of each warning: collision (standard), debug-vect (logging) or both.
    #[arg(long, value_enum, default_value_t = WarningMessage::Collision)]
    pub warning_message: WarningMessage,
    /// What the vehicle does with a warning: none (report it), or offboard (evade flies an
    /// escape through PX4's offboard mode; off by default, never arms; see README).
    #[arg(long, value_enum, default_value_t = Maneuver::None)]
    pub maneuver: Maneuver,
    /// The escape's largest acceleration, m/s² (with --maneuver offboard).
    #[arg(long, default_value_t = 5.0)]
    pub max_accel_mps2: f64,
    /// The longest the escape holds before handing back, s (with --maneuver offboard).
    #[arg(long, default_value_t = 1.0)]
    pub max_hold_s: f64,
    /// The calibration's body axes: camera (x right, y down, z forward) or frd (PX4's).
    #[arg(long, value_enum, default_value_t = BodyAxesArg::Camera)]
    pub body_axes: BodyAxesArg,
}

/// `--warning-message`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum WarningMessage {
    /// MAVLink COLLISION (247).
    Collision,
    /// DEBUG_VECT "EVADE" (logged by PX4).
    DebugVect,
    /// Both.
    Both,
}

/// `--maneuver`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Maneuver {
    /// Report only.
    None,
    /// Fly the escape in PX4's offboard mode.
    Offboard,
}

/// `--body-axes`.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyAxesArg {
    /// x right, y down, z forward (the left camera's axes).
    Camera,
    /// x forward, y right, z down (PX4's body frame).
    Frd,
}

/// `evade eval` subjects.
#[derive(Subcommand, Debug)]
pub enum EvalCommand {
    /// Simulate throws (half hits, half misses), run the predictor on each, and report.
    Throws(EvalThrowsArgs),
}

/// `evade eval throws`.
#[derive(Args, Debug)]
pub struct EvalThrowsArgs {
    /// The true rig of the simulation (rig file or catalog name).
    #[arg(long, default_value = "paper")]
    pub rig: String,
    /// The calibration the predictor uses (default: the true rig).
    #[arg(long)]
    pub calibration: Option<String>,
    /// Number of throws.
    #[arg(long, default_value_t = 100)]
    pub n: u64,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder: throws.csv, summary.md, summary.json, margins.svg/png.
    #[arg(long)]
    pub out: PathBuf,
    /// Background noise, events per pixel per second.
    #[arg(long, default_value_t = 0.1)]
    pub noise_hz: f64,
    /// Quadratic air drag of the ball, 1/m (a 10 cm, 60 g ball: about 0.04).
    #[arg(long, default_value_t = 0.0)]
    pub drag: f64,
    /// Worker threads (default: the machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Predictor parameters (YAML).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Draw every throw's rig at random (focal length 110-160 px, k1 in [-0.35, 0.05], k2
    /// in [-0.05, 0.15], p1, p2 within ±0.002, principal point at the centre ± 6 px, relative
    /// rotation up to 2°, baseline 0.10-0.14 m), from --rig's sensors; the predictor uses
    /// each throw's true rig.
    #[arg(long, conflicts_with = "calibration")]
    pub random_rigs: bool,
    /// Vary every throw: ball diameter 3-12 cm, speed 6-15 m/s, the vehicle hovering half the
    /// time.
    #[arg(long)]
    pub vary_throws: bool,
}

/// `evade info`.
#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The recording (AEDAT 2.0/4.0, text, Prophesee .raw/.dat, ROS bag, ROS 2 MCAP;
    /// recognised by content; `-` reads standard input; `rec.bag#/topic` or
    /// `rec.mcap#/topic` names a topic).
    pub file: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// AEDAT 4: the event stream's id (default: the first EVTS stream).
    #[arg(long)]
    pub stream: Option<i32>,
    /// ROS bag or MCAP: the event topic (default: from `FILE#/topic`, or the file's only
    /// event topic).
    #[arg(long)]
    pub topic: Option<String>,
}

/// `evade convert`.
#[derive(Args, Debug)]
pub struct ConvertArgs {
    /// Input recording (any readable format; `-` for standard input; `rec.bag#/topic`,
    /// `rec.mcap#/topic`).
    pub input: PathBuf,
    /// Output file; replaced atomically when the conversion succeeds (`out.bag#/topic` or
    /// `out.mcap#/topic` sets the topic, default /dvs/events).
    pub output: PathBuf,
    /// Output format: aedat2, aedat4, txt, evt2, evt3, dat, bag or mcap (default: from OUT's
    /// extension; .raw is EVT 3.0).
    #[arg(long = "to", value_name = "FORMAT")]
    pub to: Option<String>,
    /// AEDAT 4 input: the event stream's id.
    #[arg(long)]
    pub stream: Option<i32>,
    /// ROS bag or MCAP input: the event topic.
    #[arg(long)]
    pub topic: Option<String>,
    /// Shift all timestamps so that the first event is at 0 (for DV's Unix-time timestamps,
    /// which do not fit AEDAT 2.0's int32).
    #[arg(long)]
    pub rebase: bool,
    /// The pixel array of an input that does not state it (text files), WIDTHxHEIGHT: written
    /// into the output, and every event must lie inside it. An AEDAT 4 output needs it for
    /// such an input; an input that states another size is an error.
    #[arg(long, value_name = "WIDTHxHEIGHT", value_parser = parse_sensor_size)]
    pub sensor_size: Option<(u16, u16)>,
}

/// Parses `--sensor-size WIDTHxHEIGHT` (both positive, at most 65535).
pub fn parse_sensor_size(spec: &str) -> Result<(u16, u16), String> {
    let bad = || "want WIDTHxHEIGHT, e.g. 128x128".to_string();
    let (w, h) = spec.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h) = (
        w.trim().parse::<u16>().map_err(|_| bad())?,
        h.trim().parse::<u16>().map_err(|_| bad())?,
    );
    if w == 0 || h == 0 {
        return Err(bad());
    }
    Ok((w, h))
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
#[cfg(feature = "opencv")]
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// A smaller, faster run (for CI).
    #[arg(long)]
    pub quick: bool,
    /// Where to write the demo's outputs.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
}

/// `evade sim` scenes.
#[derive(Subcommand, Debug)]
pub enum SimCommand {
    /// An LED calibration board held still at N poses in front of the rig.
    Board(SimBoardArgs),
    /// A ball thrown at the hovering vehicle.
    Throw(SimThrowArgs),
}

/// Options shared by every scene.
#[derive(Args, Debug)]
pub struct SimCommon {
    /// Rig file, or a catalog name (paper, dvs128-4mm).
    #[arg(long, default_value = "paper")]
    pub rig: String,
    /// Random seed: the same seed gives the same bytes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder: left.aedat, right.aedat (or .txt) and truth.yaml.
    #[arg(long)]
    pub out: PathBuf,
    /// Recording format: aedat2 or txt.
    #[arg(long, default_value = "aedat2")]
    pub format: String,
    /// Background-activity noise, events per pixel per second.
    #[arg(long)]
    pub noise_hz: Option<f64>,
    /// Mean contrast threshold (ON and OFF), log units.
    #[arg(long)]
    pub threshold: Option<f64>,
    /// Per-pixel threshold mismatch (1 sigma), log units.
    #[arg(long)]
    pub threshold_sigma: Option<f64>,
    /// Refractory period, microseconds.
    #[arg(long)]
    pub refractory_us: Option<f64>,
    /// Timestamp jitter (1 sigma), microseconds.
    #[arg(long)]
    pub jitter_us: Option<f64>,
    /// Limit the event rate of each sensor's bus, events per second.
    #[arg(long)]
    pub bus_limit_hz: Option<f64>,
}

/// `evade sim board`.
#[derive(Args, Debug)]
pub struct SimBoardArgs {
    /// Rig, seed, output and sensor options.
    #[command(flatten)]
    pub common: SimCommon,
    /// Board file, or a catalog name (led-board-5x5-marker, led-board-5x5, led-board-4x6-marker).
    #[arg(long, default_value = "led-board-5x5-marker")]
    pub board: String,
    /// Number of still poses.
    #[arg(long, default_value_t = 12)]
    pub poses: usize,
    /// Seconds each pose is held.
    #[arg(long, default_value_t = 0.5)]
    pub hold: f64,
    /// Seconds each move between poses takes.
    #[arg(long = "move", default_value_t = 0.3)]
    pub move_s: f64,
}

/// `evade sim throw`.
#[derive(Args, Debug)]
#[command(group(clap::ArgGroup::new("aim").required(true).args(["hit", "miss", "miss_distance"])))]
pub struct SimThrowArgs {
    /// Rig, seed, output and sensor options.
    #[command(flatten)]
    pub common: SimCommon,
    /// Aim into the safety sphere.
    #[arg(long)]
    pub hit: bool,
    /// Aim well outside the safety sphere.
    #[arg(long)]
    pub miss: bool,
    /// Aim for this closest approach of the ball's centre to the body origin, metres.
    #[arg(long, value_name = "D")]
    pub miss_distance: Option<f64>,
    /// Quadratic air drag k (1/m) in a = g - k|v|v; about 0.04 for a 10 cm, 60 g ball.
    #[arg(long, default_value_t = 0.0)]
    pub drag: f64,
    /// Ball radius, metres.
    #[arg(long, default_value_t = 0.05)]
    pub ball_radius: f64,
    /// Let the hovering vehicle jitter (the background then produces events).
    #[arg(long)]
    pub hover_jitter: bool,
}

/// `evade latency` subcommands.
#[derive(Subcommand, Debug)]
pub enum LatencyCommand {
    /// Fit Y = N(mu, sigma) + U(0, dt) to latency samples by maximum likelihood.
    Fit(LatencyFitArgs),
    /// Run the whole bench against an emulated PX4 (over a pseudo-terminal) and a simulated sensor.
    Sim(LatencySimArgs),
    /// Run the bench on hardware: a trigger (PX4 or a serial line) and a sensor.
    Bench(LatencyBenchArgs),
    /// Fit and report one or more bench folders (report.md/json, histogram.svg/png).
    Report(LatencyReportArgs),
}

/// `evade latency sim`.
#[derive(Args, Debug)]
pub struct LatencySimArgs {
    /// Simulated sensor: dvs, bluefox or xtion (or sim:dvs, ...).
    #[arg(long)]
    pub sensor: String,
    /// laptop (paper Table I) or embedded (Table II).
    #[arg(long, default_value = "laptop")]
    pub platform: String,
    /// Trials (on and off alternate).
    #[arg(long, default_value_t = 2000)]
    pub trials: usize,
    /// How the PX4 moves the LED: digicam (camera-trigger pulse, board-timed) or actuator.
    #[arg(long, default_value = "digicam")]
    pub mode: String,
    /// Output folder: samples.csv and the report.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue an interrupted run in OUT.
    #[arg(long)]
    pub resume: bool,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// `evade latency bench`.
#[derive(Args, Debug)]
pub struct LatencyBenchArgs {
    /// mavlink:PORT[:BAUD], rts:PORT or dtr:PORT.
    #[arg(long)]
    pub trigger: String,
    /// dvs128[:SERIAL] or camera:INDEX[:ROI].
    #[arg(long)]
    pub sensor: String,
    /// With mavlink: digicam (camera-trigger GPIO pulse) or actuator (DO_SET_ACTUATOR).
    #[arg(long, default_value = "digicam")]
    pub mode: String,
    /// With mavlink digicam: the pulse length, ms (default: the board's TRIG_ACT_TIME; giving
    /// it overrides the board with a warning).
    #[arg(long)]
    pub pulse_ms: Option<f64>,
    /// Our MAVLink identity and the autopilot to talk to.
    #[command(flatten)]
    pub mavlink: MavlinkArgs,
    /// Trials (on and off alternate).
    #[arg(long, default_value_t = 2000)]
    pub trials: usize,
    /// A trial without a detection this long after its edge is a miss, ms.
    #[arg(long, default_value_t = 1000.0)]
    pub timeout_ms: f64,
    /// Stop after this many consecutive misses.
    #[arg(long, default_value_t = 20)]
    pub max_misses: usize,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue an interrupted run in OUT.
    #[arg(long)]
    pub resume: bool,
}

/// How evade appears on a MAVLink network: a companion computer of the vehicle.
#[derive(Args, Debug, Clone)]
pub struct MavlinkArgs {
    /// Our MAVLink system id: the vehicle's (PX4's MAV_SYS_ID, 1 by default).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=255))]
    pub system_id: u8,
    /// Our MAVLink component id (191: MAV_COMP_ID_ONBOARD_COMPUTER; 192-194 for more).
    #[arg(long, default_value_t = 191, value_parser = clap::value_parser!(u8).range(1..=255))]
    pub component_id: u8,
    /// The autopilot's system id (default: the first autopilot HEARTBEAT; ground stations
    /// and other companions are skipped).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=255))]
    pub target_system: Option<u8>,
}

/// `evade latency report`.
#[derive(Args, Debug)]
pub struct LatencyReportArgs {
    /// Bench folders (each with samples.csv); several make one comparison figure.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where to write the report (default: the first folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The frame period dt in ms, overriding the measured one.
    #[arg(long)]
    pub frame_period_ms: Option<f64>,
    /// Bootstrap replicates.
    #[arg(long, default_value_t = 500)]
    pub replicates: usize,
    /// The most rows a samples.csv may have (a bench run has at most 1 000 000).
    #[arg(long, default_value_t = evade_latency::samples::DEFAULT_MAX_ROWS)]
    pub max_rows: u64,
}

/// `evade latency fit`.
#[derive(Args, Debug)]
pub struct LatencyFitArgs {
    /// CSV with a header, a latency_ms column and an optional direction column (on/off).
    pub samples: PathBuf,
    /// The frame period dt in ms (1000 / frame rate); 0 (the default) for a DVS.
    #[arg(long, value_name = "DT", conflicts_with = "estimate_period")]
    pub frame_period_ms: Option<f64>,
    /// Estimate dt jointly with mu and sigma.
    #[arg(long)]
    pub estimate_period: bool,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Parametric-bootstrap replicates for the intervals and the goodness of fit.
    #[arg(long, default_value_t = 500)]
    pub replicates: usize,
    /// Seed of the bootstrap.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The most rows the samples file may have (memory grows with them).
    #[arg(long, default_value_t = evade_latency::samples::DEFAULT_MAX_ROWS)]
    pub max_rows: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_sizes_parse_or_are_refused() {
        assert_eq!(parse_sensor_size("320x240").expect("ok"), (320, 240));
        assert_eq!(parse_sensor_size("128X128").expect("ok"), (128, 128));
        for bad in ["320", "0x240", "320x", "axb", "70000x1"] {
            assert!(parse_sensor_size(bad).is_err(), "{bad}");
        }
    }
}
