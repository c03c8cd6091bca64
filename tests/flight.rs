//! `evade run --trigger mavlink:PTY` end to end, against the PX4 emulator on a
//! pseudo-terminal (real clock): the warning the autopilot receives, the rate limit, the
//! escape through offboard mode and its interlocks.

use std::path::Path;
use std::process::{Command, Output};
use std::sync::{Arc, Mutex};

use evade_rigs::clock::Clock;
use evade_rigs::mavlink::emulator::{BoardLog, EmulatedBoard, Faults, Px4Config};
use evade_rigs::mavlink::px4::Px4Mode;
use mavlink::dialects::common::{MavCmd, MavCollisionAction, MavCollisionThreatLevel};

fn evade(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_evade"))
        .args(args)
        .output()
        .expect("evade runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A simulated throw straight at the rig (the predictor warns).
fn hit_throw(dir: &Path) -> (String, String) {
    let out = dir.join("t");
    let o = evade(&[
        "sim",
        "throw",
        "--hit",
        "--seed",
        "23",
        "--format",
        "txt",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let p = |n: &str| out.join(n).to_str().expect("utf8").to_string();
    (p("left.txt"), p("right.txt"))
}

fn board(config: Px4Config) -> EmulatedBoard {
    EmulatedBoard::spawn(
        Clock::real(),
        config,
        5,
        Arc::new(Mutex::new(BoardLog::default())),
    )
    .expect("pty")
}

fn run(board: &EmulatedBoard, left: &str, right: &str, extra: &[&str]) -> Output {
    let trigger = format!("mavlink:{}", board.path);
    let mut args = vec![
        "run",
        "--calibration",
        "paper",
        "--left",
        left,
        "--right",
        right,
        "--trigger",
        &trigger,
    ];
    args.extend_from_slice(extra);
    evade(&args)
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().expect("lock")
}

#[test]
fn warnings_reach_the_autopilot_as_collision_rate_limited_past_a_ground_station() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (left, right) = hit_throw(dir.path());
    let b = board(Px4Config {
        attitude_hz: 250.0,
        faults: Faults {
            ground_station: true,
            ..Faults::default()
        },
        ..Px4Config::default()
    });
    let started = std::time::Instant::now();
    let o = run(
        &b,
        &left,
        &right,
        &["--realtime", "--warning-message", "both"],
    );
    let wall_s = started.elapsed().as_secs_f64();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("flight controller 1/1"), "{err}");
    // ATTITUDE at 250 Hz and the board's TIMESYNC requests queue nothing.
    assert!(err.contains(" 0 messages dropped"), "{err}");
    let log = lock(&b.log);
    eprintln!(
        "{} COLLISION, {} DEBUG_VECT in {wall_s:.2} s",
        log.collisions.len(),
        log.debug_vects
    );
    assert!(!log.collisions.is_empty(), "{err}");
    // 20 Hz at most, the first at once.
    assert!(
        (log.collisions.len() as f64) <= 1.0 + 20.0 * wall_s,
        "{} in {wall_s} s",
        log.collisions.len()
    );
    assert_eq!(log.debug_vects, log.collisions.len());
    for c in &log.collisions {
        assert!(
            c.time_to_minimum_delta > 0.0 && c.time_to_minimum_delta < 2.0,
            "{c:?}"
        );
        assert_eq!(
            c.threat_level,
            MavCollisionThreatLevel::MAV_COLLISION_THREAT_LEVEL_HIGH
        );
        assert_eq!(c.action, MavCollisionAction::MAV_COLLISION_ACTION_REPORT);
        assert!(c.horizontal_minimum_delta.is_finite() && c.altitude_minimum_delta >= 0.0);
    }
    // Nothing but the warnings (no command was sent to anyone).
    assert!(log.commands.is_empty(), "{:?}", log.commands);
}

#[test]
fn the_escape_is_flown_through_offboard_and_handed_back() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (left, right) = hit_throw(dir.path());
    let b = board(Px4Config {
        armed: true,
        ..Px4Config::default()
    });
    let o = run(
        &b,
        &left,
        &right,
        &["--maneuver", "offboard", "--max-accel-mps2", "4"],
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("HandedBack"), "{err}");
    let log = lock(&b.log);
    let modes: Vec<Px4Mode> = log.modes.iter().map(|m| m.1).collect();
    assert_eq!(modes, vec![Px4Mode::OFFBOARD, Px4Mode::POSITION], "{err}");
    let switched = log.modes[0].0;
    assert!(log.setpoints.iter().filter(|s| s.0 < switched).count() >= 3);
    for s in &log.setpoints {
        let a =
            s.1.iter()
                .map(|v| f64::from(*v).powi(2))
                .sum::<f64>()
                .sqrt();
        assert!(a <= 4.0 + 1e-4, "{a}");
    }
    assert!(
        log.collisions
            .iter()
            .all(|c| c.action == MavCollisionAction::MAV_COLLISION_ACTION_MOVE_PERPENDICULAR)
    );
    assert!(
        !log.commands
            .iter()
            .any(|c| c.0 == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
    );
}

#[test]
fn a_disarmed_vehicle_or_a_pilot_in_charge_wins() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (left, right) = hit_throw(dir.path());
    // Disarmed: refused, nothing streamed, no mode command.
    let b = board(Px4Config::default());
    let o = run(&b, &left, &right, &["--maneuver", "offboard"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("escape refused: the vehicle is not armed"),
        "{err}"
    );
    {
        let log = lock(&b.log);
        assert!(log.setpoints.is_empty() && log.commands.is_empty() && log.modes.is_empty());
    }
    // The pilot switches to position mode during the escape: evade lets go at once.
    let b = board(Px4Config {
        armed: true,
        faults: Faults {
            pilot_takes_over_after_setpoints: Some(4),
            ..Faults::default()
        },
        ..Px4Config::default()
    });
    let o = run(&b, &left, &right, &["--maneuver", "offboard"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("PilotTookOver"), "{err}");
    let log = lock(&b.log);
    let set_modes = log
        .commands
        .iter()
        .filter(|c| c.0 == MavCmd::MAV_CMD_DO_SET_MODE)
        .count();
    assert_eq!(set_modes, 1, "{:?}", log.commands);
}

#[test]
fn no_autopilot_no_run() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (left, right) = hit_throw(dir.path());
    // Only a ground station on the link (the board is silent).
    let b = board(Px4Config {
        faults: Faults {
            silent: true,
            ..Faults::default()
        },
        ..Px4Config::default()
    });
    let o = run(&b, &left, &right, &[]);
    let err = stderr(&o);
    assert!(!o.status.success(), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains("no autopilot HEARTBEAT"), "{err}");
    // Bad options are refused before the port is opened.
    let o = run(&b, &left, &right, &["--warning-rate-hz", "0"]);
    assert!(stderr(&o).contains("--warning-rate-hz must be positive"));
    let o = run(
        &b,
        &left,
        &right,
        &["--maneuver", "offboard", "--max-accel-mps2", "nan"],
    );
    assert!(stderr(&o).contains("--max-accel-mps2 must be in"));
}

#[test]
fn the_escape_survives_lost_and_duplicated_acks() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (left, right) = hit_throw(dir.path());
    let b = board(Px4Config {
        armed: true,
        faults: Faults {
            lose_ack_every: Some(2),
            duplicate_acks: true,
            ..Faults::default()
        },
        ..Px4Config::default()
    });
    let o = run(&b, &left, &right, &["--maneuver", "offboard"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("HandedBack"), "{err}");
    let log = lock(&b.log);
    let modes: Vec<Px4Mode> = log.modes.iter().map(|m| m.1).collect();
    assert_eq!(modes.first(), Some(&Px4Mode::OFFBOARD), "{err}");
    assert_eq!(modes.last(), Some(&Px4Mode::POSITION), "{err}");
    // The lost ACK of the hand-back was retried (confirmation 1).
    assert!(log.commands.iter().any(|c| c.1 == 1), "{:?}", log.commands);
}
