//! `evade run`: the collision predictor on a stereo recording (as fast as it goes, or paced
//! by its timestamps) or live on two DVS128; JSON lines out, the flight-controller link
//! (rigs::mavlink::companion), plots.

use std::io::{BufWriter, Write};
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use evade_rigs::mavlink::companion::Companion;
use evade_rigs::mavlink::warning::Warning;
use evade_rigs::recording::{self, EventReader};
use evade_rigs::{Event, EventBatch, Rig, catalog};
use evade_runtime::PredictorConfig;
use evade_runtime::RectifiedRig;
use evade_runtime::{ClockGuard, ClockStats};
use evade_runtime::{Output, Predictor, Side};
use nalgebra::Vector3;
use serde_json::json;

use super::run_plot::{History, write_plots};
use crate::cli::RunArgs;

/// Loads a calibration (evade, OpenCV or Kalibr file, by content; `left.yaml,right.yaml`
/// ROS camera_info pair) or a rig file or catalog name.
pub fn load_calibration(spec: &str) -> anyhow::Result<Rig> {
    let path = Path::new(spec);
    if path.exists() || spec.contains(',') {
        let (rig, format) = evade_rigs::calibration::load_spec(spec)?;
        tracing::info!("{spec}: {format:?} calibration");
        return Ok(rig);
    }
    catalog::load_rig(spec).with_context(|| format!("no calibration file or catalog rig {spec}"))
}

/// Reads predictor parameters.
pub fn load_config(path: Option<&Path>) -> anyhow::Result<PredictorConfig> {
    let Some(p) = path else {
        return Ok(PredictorConfig::default());
    };
    let text = evade_rigs::yaml::read_text(p)?;
    PredictorConfig::from_yaml(&text).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))
}

/// The flight-controller link of `--trigger mavlink:PORT[:BAUD]`, from the options.
fn open_companion(args: &RunArgs, spec: &str, rig: &Rig) -> anyhow::Result<Companion> {
    use crate::cli::{BodyAxesArg, Maneuver, WarningMessage};
    use evade_rigs::mavlink::escape::EscapeLimits;
    use evade_rigs::mavlink::frames::BodyAxes;
    use evade_rigs::mavlink::offboard::ManeuverOptions;
    use evade_rigs::mavlink::warning::{FlightOptions, WarningMessages};
    use mavlink::dialects::common::MavCollisionAction;
    let rest = spec
        .strip_prefix("mavlink:")
        .with_context(|| format!("--trigger {spec}: want mavlink:PORT[:BAUD]"))?;
    let (port, baud) = evade_rigs::mavlink::parse_port(rest, 921_600).with_context(|| {
        format!("--trigger {spec}: want mavlink:PORT[:BAUD] with a positive baud rate")
    })?;
    if !(args.warning_rate_hz.is_finite() && args.warning_rate_hz > 0.0) {
        bail!(
            "--warning-rate-hz must be positive, got {}",
            args.warning_rate_hz
        );
    }
    let maneuver = match args.maneuver {
        Maneuver::None => None,
        Maneuver::Offboard => {
            if !(args.max_accel_mps2.is_finite()
                && args.max_accel_mps2 > 0.0
                && args.max_accel_mps2 <= 30.0)
            {
                bail!(
                    "--max-accel-mps2 must be in (0, 30], got {}",
                    args.max_accel_mps2
                );
            }
            if !(args.max_hold_s.is_finite() && args.max_hold_s > 0.0 && args.max_hold_s <= 5.0) {
                bail!("--max-hold-s must be in (0, 5], got {}", args.max_hold_s);
            }
            Some(ManeuverOptions {
                limits: EscapeLimits {
                    max_accel_mps2: args.max_accel_mps2,
                    max_hold_s: args.max_hold_s,
                    ..EscapeLimits::default()
                },
                body_axes: match args.body_axes {
                    BodyAxesArg::Camera => BodyAxes::Camera,
                    BodyAxesArg::Frd => BodyAxes::Frd,
                },
                ..ManeuverOptions::default()
            })
        }
    };
    let options = FlightOptions {
        target_system: args.mavlink.target_system,
        warning_rate_hz: args.warning_rate_hz,
        messages: WarningMessages {
            collision: args.warning_message != WarningMessage::DebugVect,
            debug_vect: args.warning_message != WarningMessage::Collision,
        },
        action: if maneuver.is_some() {
            MavCollisionAction::MAV_COLLISION_ACTION_MOVE_PERPENDICULAR
        } else {
            MavCollisionAction::MAV_COLLISION_ACTION_REPORT
        },
        ..FlightOptions::default()
    };
    let down_body = rig.body_in_left.0.inverse() * rig.gravity_left_mps2;
    let c = Companion::open(
        &port,
        baud,
        (args.mavlink.system_id, args.mavlink.component_id),
        options,
        maneuver,
        down_body,
    )
    .with_context(|| format!("--trigger {spec}"))?;
    eprintln!(
        "flight controller {}/{} on {port}: warnings as {:?}{}",
        c.target().0,
        c.target().1,
        args.warning_message,
        if maneuver.is_some() {
            ", escape in offboard mode armed"
        } else {
            ""
        }
    );
    Ok(c)
}

struct Sinks<'a> {
    json: Option<BufWriter<std::io::StdoutLock<'a>>>,
    trigger: Option<Companion>,
    history: Option<History>,
    first_warning_us: Option<i64>,
    error: Option<anyhow::Error>,
}

impl Sinks<'_> {
    fn take(&mut self, o: Output) {
        if let Some(h) = &mut self.history {
            h.push(&o);
        }
        let line = match o {
            Output::Measurement {
                t_us,
                u_px,
                v_px,
                d_px,
            } => {
                json!({"type": "measurement", "t_us": t_us, "u_px": u_px, "v_px": v_px, "d_px": d_px})
            }
            Output::State { t_us, p_m, v_mps } => {
                if let Some(c) = &mut self.trigger {
                    c.state(v_mps);
                }
                json!({"type": "state", "t_us": t_us, "p_m": p_m, "v_mps": v_mps})
            }
            Output::Warning {
                t_us,
                t_crit_us,
                miss_distance_m,
                miss_vector_m,
                confidence_norm,
                max_eigenvalue_m2,
            } => {
                if self.first_warning_us.is_none() {
                    self.first_warning_us = Some(t_us);
                    if self.json.is_none() {
                        eprintln!(
                            "WARNING at {:.3} s: closest approach {miss_distance_m:.2} m at {:.3} s",
                            t_us as f64 * 1e-6,
                            t_crit_us as f64 * 1e-6
                        );
                    }
                }
                let w = Warning {
                    t_us,
                    t_crit_us,
                    miss_vector_m,
                    miss_distance_m,
                };
                if let Some(c) = &mut self.trigger
                    && let Err(e) = c.warn(&w)
                    && self.error.is_none()
                {
                    self.error = Some(
                        anyhow::Error::new(e)
                            .context("sending the warning to the flight controller"),
                    );
                }
                json!({"type": "warning", "t_us": t_us, "t_crit_us": t_crit_us,
                       "miss_distance_m": miss_distance_m, "miss_vector_m": miss_vector_m,
                       "confidence_norm": confidence_norm, "max_eigenvalue_m2": max_eigenvalue_m2})
            }
        };
        if let Some(w) = &mut self.json {
            let _ = writeln!(w, "{line}");
            if matches!(o, Output::Warning { .. }) {
                let _ = w.flush();
            }
        }
    }
}

/// Runs `evade run`.
pub fn run(args: &RunArgs) -> anyhow::Result<ExitCode> {
    let mut rig = load_calibration(&args.calibration)?;
    if let Some(r) = args.safety_radius_m {
        if !(r.is_finite() && r > 0.0) {
            bail!("--safety-radius-m must be positive");
        }
        rig.safety_radius_m = r;
    }
    if let Some(g) = &args.gravity_mps2 {
        if g.len() != 3 || !g.iter().all(|v| v.is_finite()) {
            bail!("--gravity-mps2 wants three finite numbers X,Y,Z");
        }
        rig.gravity_left_mps2 = Vector3::new(g[0], g[1], g[2]);
    }
    let config = load_config(args.config.as_deref())?;
    let geom = RectifiedRig::new(&rig).context("the calibration cannot drive the predictor")?;
    let history = args.plot.as_ref().map(|_| History::new(&geom));
    let mut predictor = Predictor::new(geom, &config).map_err(|e| anyhow::anyhow!("{e}"))?;
    let stdout = std::io::stdout();
    let mut sinks = Sinks {
        json: args.json.then(|| BufWriter::new(stdout.lock())),
        trigger: args
            .trigger
            .as_deref()
            .map(|t| open_companion(args, t, &rig))
            .transpose()?,
        history,
        first_warning_us: None,
        error: None,
    };
    let started = Instant::now();
    let mut hints: Vec<String> = Vec::new();
    let mut input_report: Option<Inputs> = None;
    if args.live {
        let live = super::live::start(&args.left, &args.right, None)?;
        eprintln!(
            "running live on {} + {}; Ctrl-C stops",
            args.left, args.right
        );
        // The same robust clock per camera as for recordings.
        let mut guards = [ClockGuard::default(), ClockGuard::default()];
        let mut passed: Vec<Event> = Vec::new();
        loop {
            match live.rx.recv_timeout(Duration::from_millis(200)) {
                Ok((k, events)) => {
                    passed.clear();
                    for e in &events {
                        guards[k & 1].push(*e, &mut |e| passed.push(e));
                    }
                    predictor.push_all(Side::BOTH[k & 1], &passed, &mut |o| sinks.take(o));
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            if live.stop.load(Ordering::SeqCst) {
                break;
            }
        }
        super::live::finish(live)?;
    } else {
        let paths = [Path::new(&args.left), Path::new(&args.right)];
        let inputs = replay_files(args, paths, &rig, &mut predictor, &mut |o| sinks.take(o))?;
        let measurements = predictor.stats().measurements;
        // No measurement from two streams that overlap: try them the other way round.
        let swapped = if measurements == 0 && !args.realtime && inputs.worth_swapping() {
            let geom = RectifiedRig::new(&rig).context("the calibration")?;
            let mut other = Predictor::new(geom, &config).map_err(|e| anyhow::anyhow!("{e}"))?;
            replay_files(args, [paths[1], paths[0]], &rig, &mut other, &mut |_| {})?;
            Some(other.stats().measurements)
        } else {
            None
        };
        let same_file = match (paths[0].canonicalize(), paths[1].canonicalize()) {
            (Ok(a), Ok(b)) => a == b,
            _ => false,
        };
        hints = input_hints(&inputs, same_file, measurements, swapped);
        for h in &hints {
            eprintln!("hint: {h}");
        }
        input_report = Some(inputs);
    }
    if let Some(e) = sinks.error.take() {
        return Err(e);
    }
    if let Some(c) = sinks.trigger.take() {
        let r = c.finish();
        eprintln!(
            "flight controller: {} warnings sent, {} held back by the rate limit; {} reboots, {} HEARTBEAT losses, {} messages dropped{}",
            r.sent,
            r.held_back,
            r.reboots,
            r.losses,
            r.dropped,
            match (r.escapes.last(), r.refusals.last()) {
                (Some(o), _) => format!("; escape: {o:?}"),
                (None, Some(why)) => format!("; escape refused: {why}"),
                (None, None) => String::new(),
            }
        );
    }
    let stats = *predictor.stats();
    let summary = json!({
        "type": "summary",
        "warning": sinks.first_warning_us.is_some(),
        "first_warning_t_us": sinks.first_warning_us,
        "events_left": stats.events[0],
        "events_right": stats.events[1],
        "wall_s": started.elapsed().as_secs_f64(),
        "measurements": stats.measurements,
        "ekf_resets": stats.resets,
        "dropped_backwards": stats.backwards,
        "filtered_as_noise": stats.filtered,
        "inputs": input_report.as_ref().map(Inputs::json),
        "input_hints": hints,
    });
    if let Some(mut w) = sinks.json.take() {
        writeln!(w, "{summary}")?;
        w.flush()?;
    } else {
        eprintln!(
            "{} + {} events, {} measurements, {} in {:.2} s",
            stats.events[0],
            stats.events[1],
            stats.measurements,
            match sinks.first_warning_us {
                Some(t) => format!("first warning at {:.3} s", t as f64 * 1e-6),
                None => "no warning".to_string(),
            },
            started.elapsed().as_secs_f64()
        );
    }
    if stats.backwards.iter().any(|&b| b > 0) {
        eprintln!(
            "warning: dropped events whose time went backwards: left {}, right {}",
            stats.backwards[0], stats.backwards[1]
        );
    }
    if let (Some(dir), Some(h)) = (&args.plot, &sinks.history) {
        let truth = match &args.truth {
            Some(p) => Some(load_truth(p)?),
            None => None,
        };
        for f in write_plots(dir, h, truth.as_ref())? {
            eprintln!("wrote {}", f.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn load_truth(p: &Path) -> anyhow::Result<evade_rigs::sim::truth::ThrowTruth> {
    let text = evade_rigs::yaml::read_text(p)?;
    serde_yaml::from_str(&text).with_context(|| format!("{}: not a throw truth file", p.display()))
}

/// Parses `--sensor-size WIDTHxHEIGHT`.
fn parse_size(spec: &str) -> anyhow::Result<(u16, u16)> {
    let bad = || anyhow::anyhow!("--sensor-size {spec}: want WIDTHxHEIGHT, e.g. 128x128");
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

/// One camera's stream: its reader, the events its clock guard passed and the position in
/// them.
struct Stream {
    name: &'static str,
    path: std::path::PathBuf,
    /// The calibration's array: every event must lie on it.
    size: (u16, u16),
    /// Events read so far (for naming a bad one).
    read: u64,
    reader: Box<dyn EventReader>,
    /// The reader's last batch.
    raw: EventBatch,
    /// The events of `raw` that the clock guard passed.
    batch: EventBatch,
    pos: usize,
    done: bool,
    last_us: Option<i64>,
    guard: ClockGuard,
    fingerprint: Fingerprint,
}

impl Stream {
    /// Opens `path`; `declared` is `--sensor-size`, for recordings that do not state theirs.
    fn open(
        path: &Path,
        name: &'static str,
        size: (u16, u16),
        declared: Option<(u16, u16)>,
    ) -> anyhow::Result<Self> {
        let reader = recording::open(path)?;
        let stated = reader.info().geometry.map(|g| (g.width, g.height));
        if let Some((w, h)) = stated.or(declared)
            && (w, h) != size
        {
            bail!(
                "{}: the recording is {w}x{h}{} but the calibration is {}x{}",
                path.display(),
                if stated.is_some() {
                    ""
                } else {
                    " (--sensor-size)"
                },
                size.0,
                size.1
            );
        }
        Ok(Stream {
            name,
            path: path.to_path_buf(),
            size,
            read: 0,
            reader,
            raw: EventBatch::default(),
            batch: EventBatch::default(),
            pos: 0,
            done: false,
            last_us: None,
            guard: ClockGuard::default(),
            fingerprint: Fingerprint::default(),
        })
    }

    /// The next event that the clock guard passed, reading batches when needed.
    fn peek(&mut self) -> anyhow::Result<Option<Event>> {
        while !self.done && self.pos >= self.batch.events.len() {
            self.pos = 0;
            self.batch.events.clear();
            let Stream {
                reader,
                raw,
                batch,
                guard,
                fingerprint,
                ..
            } = self;
            let mut keep = |e: Event| batch.events.push(e);
            if reader.read_batch(raw)? {
                for e in &raw.events {
                    fingerprint.add(e);
                    guard.push(*e, &mut keep);
                }
            } else {
                guard.finish(&mut keep);
                self.done = true;
            }
            let (w, h) = self.size;
            if let Some((i, e)) = self
                .batch
                .events
                .iter()
                .enumerate()
                .find(|(_, e)| e.x >= w || e.y >= h)
            {
                bail!(
                    "{}: event {} (t = {} µs, pixel x = {}, y = {}) is outside the calibration's \
                     {w}x{h} array: the recording is from another sensor or the calibration is \
                     for another camera (for text files, --sensor-size declares the recording's \
                     size)",
                    self.path.display(),
                    self.read + i as u64,
                    e.t_us,
                    e.x,
                    e.y
                );
            }
            self.read += self.batch.events.len() as u64;
        }
        Ok(self.batch.events.get(self.pos).copied())
    }
}

/// A hash of a stream's first [`Fingerprint::EVENTS`] events and their count, to recognise
/// the same recording given twice.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Fingerprint {
    hash: u64,
    events: u64,
}

impl Fingerprint {
    const EVENTS: u64 = 100_000;

    fn add(&mut self, e: &Event) {
        if self.events < Self::EVENTS {
            // FNV-1a over the event's fields.
            for v in [
                e.t_us as u64,
                u64::from(e.x),
                u64::from(e.y),
                u64::from(e.polarity.is_on()),
            ] {
                self.hash = (self.hash ^ v).wrapping_mul(0x0100_0000_01b3);
            }
        }
        self.events += 1;
    }
}

/// What the replay saw of its two inputs.
#[derive(Clone, Copy, Debug)]
struct Inputs {
    clocks: [ClockStats; 2],
    fingerprints: [Fingerprint; 2],
}

impl Inputs {
    /// Both streams have events, are not the same and their clocks overlap: a swap could
    /// explain a run without measurements.
    fn worth_swapping(&self) -> bool {
        let [l, r] = self.clocks;
        match (l.first_us, l.last_us, r.first_us, r.last_us) {
            (Some(a), Some(b), Some(c), Some(d)) => {
                a <= d && c <= b && self.fingerprints[0] != self.fingerprints[1]
            }
            _ => false,
        }
    }

    fn json(&self) -> serde_json::Value {
        let one = |k: usize| {
            let c = &self.clocks[k];
            json!({
                "events": self.fingerprints[k].events,
                "first_t_us": c.first_us,
                "last_t_us": c.last_us,
                "clock_outliers_dropped": c.outliers,
                "clock_jumps_forward": c.jumps_forward,
                "clock_jumps_backward": c.jumps_backward,
            })
        };
        json!({"left": one(0), "right": one(1)})
    }
}

/// Explicit hints about inputs that explain a poor run: an empty camera, the same recording
/// twice, clocks that do not overlap or start or stop apart, timestamps out of line, and
/// swapped cameras (`swapped`: the measurements with the inputs exchanged, when tried).
fn input_hints(
    inputs: &Inputs,
    same_file: bool,
    measurements: u64,
    swapped: Option<u64>,
) -> Vec<String> {
    const NAMES: [&str; 2] = ["left", "right"];
    let secs = |t: i64| t as f64 * 1e-6;
    let mut hints = Vec::new();
    let [l, r] = inputs.clocks;
    for (k, c) in inputs.clocks.iter().enumerate() {
        if c.passed == 0 {
            hints.push(format!("the {} recording has no events", NAMES[k]));
        }
        if c.outliers > 0 {
            hints.push(format!(
                "{} timestamp(s) of the {} camera far out of line with their neighbours were dropped",
                c.outliers, NAMES[k]
            ));
        }
        if c.jumps_forward + c.jumps_backward > 0 {
            hints.push(format!(
                "the {} camera's clock jumps: {} time(s) forward by more than 1 s, {} time(s) back",
                NAMES[k], c.jumps_forward, c.jumps_backward
            ));
        }
    }
    let identical =
        inputs.fingerprints[0] == inputs.fingerprints[1] && inputs.fingerprints[0].events > 0;
    if same_file || identical {
        hints.push(
            "--left and --right are the same recording: a stereo pair needs both cameras".into(),
        );
    }
    if let (Some(a), Some(b), Some(c), Some(d)) = (l.first_us, l.last_us, r.first_us, r.last_us)
        && !identical
    {
        if b < c || d < a {
            hints.push(format!(
                "the cameras' clocks do not overlap (left {:.3}-{:.3} s, right {:.3}-{:.3} s): \
                 recordings of different takes, or clocks offset by {:.3} s",
                secs(a),
                secs(b),
                secs(c),
                secs(d),
                secs(c - a)
            ));
        } else {
            const APART_US: i64 = 250_000;
            if (c - a).abs() > APART_US {
                let (late, early) = if c > a { (1, 0) } else { (0, 1) };
                hints.push(format!(
                    "the {} camera starts {:.3} s after the {} one",
                    NAMES[late],
                    secs((c - a).abs()),
                    NAMES[early]
                ));
            }
            if (d - b).abs() > APART_US {
                let (stops, goes) = if d < b { (1, 0) } else { (0, 1) };
                hints.push(format!(
                    "the {} camera stops {:.3} s before the {} one",
                    NAMES[stops],
                    secs((d - b).abs()),
                    NAMES[goes]
                ));
            }
        }
    }
    if let Some(n) = swapped
        && n > measurements
    {
        hints.push(format!(
            "with --left and --right exchanged the predictor makes {n} measurements instead of \
             {measurements}: the inputs look swapped"
        ));
    }
    if measurements == 0 && hints.is_empty() {
        hints.push(
            "no stereo measurement: check that --left and --right are the calibration's left \
             and right cameras of the same take"
                .into(),
        );
    }
    hints
}

/// Replays the recordings `paths` (left, right) through `predictor`, each behind its clock
/// guard; returns what it saw of them.
fn replay_files(
    args: &RunArgs,
    paths: [&Path; 2],
    rig: &Rig,
    predictor: &mut Predictor,
    out: &mut dyn FnMut(Output),
) -> anyhow::Result<Inputs> {
    let size = (rig.left.width, rig.left.height);
    let declared = args.sensor_size.as_deref().map(parse_size).transpose()?;
    let mut streams = [
        Stream::open(paths[0], "left", size, declared)?,
        Stream::open(paths[1], "right", size, declared)?,
    ];
    let wall0 = Instant::now();
    let mut t0: Option<i64> = None;
    let mut reported = false;
    loop {
        let (a, b) = (streams[0].peek()?, streams[1].peek()?);
        let k = match (a, b) {
            (Some(l), Some(r)) => usize::from(r.t_us < l.t_us),
            (Some(_), None) => 0,
            (None, Some(_)) => 1,
            (None, None) => break,
        };
        let Some(e) = (if k == 0 { a } else { b }) else {
            break;
        };
        let other = if k == 0 { b } else { a };
        // The run of this stream's buffered events that the merge takes before the other
        // stream's head (left first on ties), fed in one call; one event when paced. At least
        // the head, which the merge chose: progress whatever the times.
        let buffered = &streams[k].batch.events[streams[k].pos..];
        let n = if args.realtime {
            1
        } else {
            merge_run(buffered, k, other.map(|o| o.t_us)).max(1)
        }
        .min(buffered.len());
        let last_us = buffered[..n].last().map_or(e.t_us, |l| l.t_us);
        if other.is_none() && !reported {
            // The other camera stopped: say so once this one goes on for more than 50 ms.
            reported = report_stop(&streams[1 - k], last_us);
        }
        if args.realtime {
            let start = *t0.get_or_insert(e.t_us);
            let due = Duration::from_micros((e.t_us - start).max(0) as u64);
            let now = wall0.elapsed();
            if due > now + Duration::from_micros(200) {
                std::thread::sleep(due - now);
            }
        }
        let s = &mut streams[k];
        let run = &s.batch.events[s.pos..s.pos + n];
        s.pos += n;
        s.last_us = Some(last_us);
        predictor.push_all(Side::BOTH[k], run, out);
    }
    Ok(Inputs {
        clocks: streams.each_ref().map(|s| *s.guard.stats()),
        fingerprints: streams.each_ref().map(|s| s.fingerprint),
    })
}

/// Says that `stopped`'s stream ended if the other has gone on to `going_us`, more than 50 ms
/// past its last event; `true` when it said so.
fn report_stop(stopped: &Stream, going_us: i64) -> bool {
    match stopped.last_us {
        Some(end) if going_us > end + 50_000 => {
            eprintln!(
                "{} stream ended at {:.3} s; carrying on with the other camera",
                stopped.name,
                end as f64 * 1e-6
            );
            true
        }
        _ => false,
    }
}

/// How many leading events of camera `k`'s `events` a time merge takes before the other
/// camera's next event at `other_us` (the left camera, 0, first on ties): all of them when the
/// other camera has ended.
fn merge_run(events: &[Event], k: usize, other_us: Option<i64>) -> usize {
    let Some(other) = other_us else {
        return events.len();
    };
    events
        .iter()
        .position(|e| {
            if k == 0 {
                e.t_us > other
            } else {
                e.t_us >= other
            }
        })
        .unwrap_or(events.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use evade_rigs::Polarity;

    #[test]
    fn sensor_sizes_parse_or_are_refused() {
        assert_eq!(parse_size("320x240").expect("ok"), (320, 240));
        assert_eq!(parse_size("128X128").expect("ok"), (128, 128));
        for bad in ["320", "0x240", "320x", "axb", "70000x1"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn merge_runs_stop_where_the_other_stream_comes_first() {
        let ev = |t: i64| Event::new(t, 1, 1, Polarity::On);
        let times = [ev(10), ev(20), ev(20), ev(30)];
        // Left wins ties: it takes 10, 20, 20 before a right event at 20.
        assert_eq!(merge_run(&times, 0, Some(20)), 3);
        // Right yields on ties: before a left event at 20 it takes only 10.
        assert_eq!(merge_run(&times, 1, Some(20)), 1);
        assert_eq!(merge_run(&times, 1, Some(5)), 0);
        assert_eq!(merge_run(&times, 0, Some(99)), 4);
        assert_eq!(merge_run(&times, 1, None), 4);
    }
}
