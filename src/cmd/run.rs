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
use evade_rigs::{Event, Rig, catalog};
use evade_runtime::ClockGuard;
use evade_runtime::PredictorConfig;
use evade_runtime::RectifiedRig;
use evade_runtime::{Inputs, ReplayOptions, input_hints, replay_files};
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
                r_px,
            } => {
                json!({"type": "measurement", "t_us": t_us, "u_px": u_px, "v_px": v_px, "d_px": d_px, "r_px": r_px})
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
        let size = (rig.left.width, rig.left.height);
        let options = ReplayOptions {
            declared_size: args.sensor_size,
            realtime: args.realtime,
        };
        let notice = &mut |n: String| eprintln!("{n}");
        let inputs = replay_files(
            paths,
            size,
            &options,
            &mut predictor,
            &mut |o| sinks.take(o),
            notice,
        )?;
        let measurements = predictor.stats().measurements;
        // No measurement from two streams that overlap: try them the other way round.
        let swapped = if measurements == 0 && !args.realtime && inputs.worth_swapping() {
            let geom = RectifiedRig::new(&rig).context("the calibration")?;
            let mut other = Predictor::new(geom, &config).map_err(|e| anyhow::anyhow!("{e}"))?;
            replay_files(
                [paths[1], paths[0]],
                size,
                &options,
                &mut other,
                &mut |_| {},
                &mut |_| {},
            )?;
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
        "inputs": input_report.as_ref().map(inputs_json),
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

/// The summary's `inputs`: per camera, its events and what its clock guard saw.
fn inputs_json(inputs: &Inputs) -> serde_json::Value {
    let one = |side: Side| {
        let c = inputs.clock(side);
        json!({
            "events": inputs.events(side),
            "first_t_us": c.first_us,
            "last_t_us": c.last_us,
            "clock_outliers_dropped": c.outliers,
            "clock_jumps_forward": c.jumps_forward,
            "clock_jumps_backward": c.jumps_backward,
        })
    };
    json!({"left": one(Side::Left), "right": one(Side::Right)})
}

fn load_truth(p: &Path) -> anyhow::Result<evade_rigs::sim::truth::ThrowTruth> {
    let text = evade_rigs::yaml::read_text(p)?;
    serde_yaml::from_str(&text).with_context(|| format!("{}: not a throw truth file", p.display()))
}
