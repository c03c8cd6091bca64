//! The MAVLink layer against the PX4 emulator on a pseudo-terminal, on the real clock: what a
//! companion sees and what the board does.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use evade_rigs::clock::Clock;
use evade_rigs::mavlink::command::{Answer, CommandError, command_long};
use evade_rigs::mavlink::emulator::{BoardLog, EmulatedBoard, Faults, Px4Config};
use evade_rigs::mavlink::escape::{EscapeLimits, escape};
use evade_rigs::mavlink::link::COMPANION_COMPONENT_ID;
use evade_rigs::mavlink::offboard::{
    ManeuverOptions, Outcome, Start, accel_setpoint, check_interlocks, fly,
};
use evade_rigs::mavlink::params::{ParamEncoding, TriggerParams};
use evade_rigs::mavlink::px4::Px4Mode;
use evade_rigs::mavlink::{Link, LinkConfig, open_serial};
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavType, PARAM_VALUE_DATA,
};
use nalgebra::Vector3;

fn board(config: Px4Config) -> (EmulatedBoard, Link) {
    let log = Arc::new(Mutex::new(BoardLog::default()));
    let b = EmulatedBoard::spawn(Clock::real(), config, 7, log).expect("pty");
    let (r, w) = open_serial(&b.path, 921_600).expect("open");
    let link = Link::new(
        r,
        w,
        Clock::real(),
        LinkConfig::companion(1, COMPANION_COMPONENT_ID),
    );
    (b, link)
}

fn autopilot(link: &Link) -> (u8, u8) {
    let p = link
        .wait_for_peer(Duration::from_secs(3), |p| p.is_autopilot())
        .expect("link")
        .expect("an autopilot heartbeat");
    (p.system_id, p.component_id)
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().expect("lock")
}

const SHOT: [f32; 7] = [0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0];

#[test]
fn the_autopilot_is_found_past_a_ground_station_and_acks_reach_us_only() {
    let (b, link) = board(Px4Config {
        faults: Faults {
            ground_station: true,
            ..Faults::default()
        },
        ..Px4Config::default()
    });
    let target = autopilot(&link);
    assert_eq!(target, (1, 1));
    // The ground station was heard, and first.
    let peers = link.peers();
    assert_eq!((peers[0].system_id, peers[0].component_id), (255, 190));
    assert!(!peers[0].is_autopilot());
    // Every command is answered for us, though an ACK of the same command addressed to the
    // station precedes each answer.
    for _ in 0..3 {
        let (_, a) = command_long(
            &link,
            target,
            MavCmd::MAV_CMD_DO_DIGICAM_CONTROL,
            SHOT,
            1,
            Duration::from_millis(500),
            |_| false,
        )
        .expect("ack");
        match a {
            Answer::Ack(a) => assert_eq!((a.target_system, a.target_component), (1, 191)),
            Answer::Evidence(_) => panic!("an ACK was expected"),
        }
        std::thread::sleep(Duration::from_millis(600));
    }
    // Our HEARTBEAT: a companion of vehicle 1, not a ground station.
    std::thread::sleep(Duration::from_millis(1300));
    let log = lock(&b.log);
    let ours: Vec<_> = log
        .heartbeats
        .iter()
        .filter(|h| (h.0, h.1) == (1, 191))
        .collect();
    assert!(!ours.is_empty());
    assert!(
        ours.iter()
            .all(|h| h.2.mavtype == MavType::MAV_TYPE_ONBOARD_CONTROLLER
                && h.2.autopilot == MavAutopilot::MAV_AUTOPILOT_INVALID)
    );
    // The board's own TIMESYNC requests were answered by the companion's link.
    assert!(log.timesync_answers >= 1, "{}", log.timesync_answers);
}

#[test]
fn a_shot_during_a_pulse_re_arms_it_one_rising_and_one_falling_edge() {
    let (b, link) = board(Px4Config::default());
    let target = autopilot(&link);
    for _ in 0..2 {
        command_long(
            &link,
            target,
            MavCmd::MAV_CMD_DO_DIGICAM_CONTROL,
            SHOT,
            1,
            Duration::from_millis(500),
            |_| false,
        )
        .expect("ack");
        std::thread::sleep(Duration::from_millis(150));
    }
    let shots = lock(&b.log).shots.clone();
    assert_eq!(shots.len(), 2);
    let edges = lock(&b.led).edges.clone();
    // 500 ms pulses (TRIG_ACT_TIME), the second shot 150 ms into the first pulse.
    assert_eq!(edges, vec![(shots[0], true), (shots[1] + 500_000.0, false)]);
    // CAMERA_TRIGGER seq counts from 0.
    let mut seqs = Vec::new();
    while let Some(m) = link
        .wait_for(Duration::from_millis(300), |m| {
            matches!(m.msg, MavMessage::CAMERA_TRIGGER(_))
        })
        .expect("link")
    {
        if let MavMessage::CAMERA_TRIGGER(c) = m.msg {
            seqs.push(c.seq);
        }
    }
    assert_eq!(seqs, vec![0, 1]);
}

#[test]
fn px4_defaults_come_over_the_wire_and_trig_mode_0_answers_nothing() {
    let (_b, link) = board(Px4Config::px4_defaults());
    let target = autopilot(&link);
    let p = TriggerParams::read(
        &link,
        target,
        ParamEncoding::Bytewise,
        Duration::from_millis(300),
    )
    .expect("link");
    assert_eq!(p, TriggerParams::PX4_DEFAULTS);
    let e = command_long(
        &link,
        target,
        MavCmd::MAV_CMD_DO_DIGICAM_CONTROL,
        SHOT,
        2,
        Duration::from_millis(200),
        |_| false,
    )
    .expect_err("no driver");
    assert!(matches!(e, CommandError::NoAck { attempts: 2, .. }), "{e}");
}

#[test]
fn lost_and_duplicated_acks() {
    let (b, link) = board(Px4Config {
        faults: Faults {
            lose_ack_every: Some(2),
            duplicate_acks: true,
            ..Faults::default()
        },
        ..Px4Config::default()
    });
    let target = autopilot(&link);
    // Every second ACK is lost: the retry (confirmation 1) is answered. The first command's
    // duplicate ACK, arriving late, must not answer the second.
    for _ in 0..2 {
        command_long(
            &link,
            target,
            MavCmd::MAV_CMD_DO_SET_ACTUATOR,
            [1.0; 7],
            3,
            Duration::from_millis(300),
            |_| false,
        )
        .expect("acked in the end");
        std::thread::sleep(Duration::from_millis(100));
    }
    let log = lock(&b.log);
    let confirmations: Vec<u8> = log.commands.iter().map(|c| c.1).collect();
    assert_eq!(confirmations, vec![0, 0, 1], "{confirmations:?}");
}

#[test]
fn the_inbox_is_bounded_and_counts_what_it_drops() {
    // Two links on one pty pair: one floods, the other keeps 8.
    let (mut master, slave) = serialport::TTYPort::pair().expect("pty");
    use serialport::SerialPort;
    master
        .set_timeout(Duration::from_millis(50))
        .expect("timeout");
    let path = slave.name().expect("name");
    let reader = master.try_clone_native().expect("clone");
    let sender = Link::new(
        Box::new(reader),
        Box::new(master),
        Clock::real(),
        LinkConfig {
            heartbeat: None,
            ..LinkConfig::companion(1, 1)
        },
    );
    let (r, w) = open_serial(&path, 921_600).expect("open");
    let receiver = Link::new(
        r,
        w,
        Clock::real(),
        LinkConfig {
            inbox_capacity: 8,
            ..LinkConfig::companion(1, 191)
        },
    );
    for i in 0..100u16 {
        sender
            .send(&MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                param_index: i,
                ..PARAM_VALUE_DATA::DEFAULT
            }))
            .expect("send");
    }
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(receiver.queued(), 8);
    assert_eq!(receiver.dropped(), 92);
    // The newest are kept.
    let m = receiver
        .wait_for(Duration::ZERO, |_| true)
        .expect("link")
        .expect("one");
    assert!(matches!(m.msg, MavMessage::PARAM_VALUE(p) if p.param_index == 92));
    drop(slave);
}

fn armed() -> Px4Config {
    Px4Config {
        armed: true,
        attitude_hz: 100.0,
        ..Px4Config::default()
    }
}

#[test]
fn offboard_needs_a_stream_and_fails_safe_when_it_stops() {
    let (b, link) = board(armed());
    let target = autopilot(&link);
    let offboard = [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let e = command_long(
        &link,
        target,
        MavCmd::MAV_CMD_DO_SET_MODE,
        offboard,
        1,
        Duration::from_millis(300),
        |_| false,
    )
    .expect_err("no stream");
    assert!(
        matches!(
            e,
            CommandError::Refused {
                result: MavResult::MAV_RESULT_DENIED,
                ..
            }
        ),
        "{e}"
    );
    for _ in 0..5 {
        link.send(&accel_setpoint(target, Vector3::zeros(), 0))
            .expect("send");
        std::thread::sleep(Duration::from_millis(20));
    }
    command_long(
        &link,
        target,
        MavCmd::MAV_CMD_DO_SET_MODE,
        offboard,
        1,
        Duration::from_millis(300),
        |_| false,
    )
    .expect("accepted with a stream");
    // The stream stops: after COM_OF_LOSS_T (1 s) the board holds.
    std::thread::sleep(Duration::from_millis(1500));
    let modes: Vec<Px4Mode> = lock(&b.log).modes.iter().map(|m| m.1).collect();
    assert_eq!(modes, vec![Px4Mode::OFFBOARD, Px4Mode::HOLD]);
    let hb = link.peer(1, 1).expect("peer").heartbeat;
    assert_eq!(Px4Mode::from_custom_mode(hb.custom_mode), Px4Mode::HOLD);
}

fn start_of(link: &Link) -> Start {
    std::thread::sleep(Duration::from_millis(200));
    check_interlocks(
        link.peer(1, 1).as_ref(),
        link.attitude().as_ref(),
        link.clock().now_us(),
        &ManeuverOptions::default(),
    )
    .expect("interlocks pass")
}

fn sample_escape() -> evade_rigs::mavlink::escape::Escape {
    escape(
        Vector3::new(0.0, 0.2, 0.0),
        Vector3::new(-8.0, 0.0, 0.0),
        Vector3::z(),
        0.5,
        &EscapeLimits {
            max_accel_mps2: 3.0,
            reaction_s: 0.1,
            max_hold_s: 0.6,
        },
    )
    .expect("escape")
}

#[test]
fn an_escape_streams_first_holds_and_hands_back() {
    let (b, link) = board(armed());
    let target = autopilot(&link);
    let start = start_of(&link);
    let e = sample_escape();
    let outcome = fly(&link, target, &e, &start, &ManeuverOptions::default());
    assert_eq!(outcome, Outcome::HandedBack(Px4Mode::POSITION));
    let log = lock(&b.log);
    let modes: Vec<_> = log.modes.iter().map(|m| (m.0, m.1)).collect();
    assert_eq!(
        modes.iter().map(|m| m.1).collect::<Vec<_>>(),
        vec![Px4Mode::OFFBOARD, Px4Mode::POSITION]
    );
    // Setpoints streamed before the switch, and during the hold at the commanded size.
    let before = log.setpoints.iter().filter(|s| s.0 < modes[0].0).count();
    assert!(before >= 3, "{before}");
    let hold = log
        .setpoints
        .iter()
        .filter(|s| s.0 > modes[0].0 && s.0 < modes[1].0)
        .collect::<Vec<_>>();
    assert!(hold.len() >= 10, "{}", hold.len());
    for s in log.setpoints.iter().filter(|s| s.0 < modes[1].0) {
        let a = Vector3::new(f64::from(s.1[0]), f64::from(s.1[1]), f64::from(s.1[2]));
        assert!((a.norm() - 3.0).abs() < 1e-4 || a.norm() < 1e-6, "{a:?}");
    }
    // The offboard hold lasted about max_hold_s.
    let held_s = (modes[1].0 - modes[0].0) * 1e-6;
    assert!(held_s > 0.5 && held_s < 1.2, "{held_s}");
    // evade never armed the vehicle.
    assert!(
        !log.commands
            .iter()
            .any(|c| c.0 == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM)
    );
}

#[test]
fn the_pilot_wins() {
    let (b, link) = board(Px4Config {
        faults: Faults {
            pilot_takes_over_after_setpoints: Some(5),
            ..Faults::default()
        },
        ..armed()
    });
    let target = autopilot(&link);
    let start = start_of(&link);
    let outcome = fly(
        &link,
        target,
        &sample_escape(),
        &start,
        &ManeuverOptions::default(),
    );
    assert_eq!(outcome, Outcome::PilotTookOver(Px4Mode::POSITION));
    std::thread::sleep(Duration::from_millis(200));
    let log = lock(&b.log);
    let switch = log.modes.last().expect("modes").0;
    // After the pilot's switch evade sent no mode command, and its stream stopped within a
    // setpoint period or two.
    let set_modes = log
        .commands
        .iter()
        .filter(|c| c.0 == MavCmd::MAV_CMD_DO_SET_MODE)
        .count();
    assert_eq!(set_modes, 1);
    let after = log.setpoints.iter().filter(|s| s.0 > switch + 1e3).count();
    assert!(after <= 2, "{after}");
}

#[test]
fn interlocks_refuse_a_disarmed_vehicle_and_a_missing_attitude() {
    let (_b, link) = board(Px4Config {
        attitude_hz: 0.0,
        ..Px4Config::default()
    });
    autopilot(&link);
    std::thread::sleep(Duration::from_millis(100));
    let o = ManeuverOptions::default();
    let now = link.clock().now_us();
    let r = check_interlocks(link.peer(1, 1).as_ref(), link.attitude().as_ref(), now, &o);
    assert_eq!(r, Err(evade_rigs::mavlink::offboard::Refusal::NotArmed));
    let (_b2, link2) = board(Px4Config {
        attitude_hz: 0.0,
        ..armed()
    });
    autopilot(&link2);
    let peer = link2.peer(1, 1).expect("peer");
    assert!(
        peer.heartbeat
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
    );
    let r = check_interlocks(
        Some(&peer),
        link2.attitude().as_ref(),
        link2.clock().now_us(),
        &o,
    );
    assert_eq!(r, Err(evade_rigs::mavlink::offboard::Refusal::NoAttitude));
}

#[test]
fn the_companion_notices_heartbeat_loss_and_a_reboot_and_recovers() {
    use evade_rigs::mavlink::warning::{FlightLink, FlightOptions, Warning};
    let (b, link) = board(Px4Config {
        faults: Faults {
            reboot_at_us: Some(500_000.0),
            reboot_silence_ms: 3800.0,
            ..Faults::default()
        },
        ..Px4Config::default()
    });
    let mut f = FlightLink::connect(link, FlightOptions::default(), Vector3::new(0.0, 9.81, 0.0))
        .expect("connect");
    let before = f.clock_map().expect("map");
    std::thread::sleep(Duration::from_millis(4000));
    // Silent for 3.8 s: the loss (after 3 s) is noticed.
    assert!(f.is_lost());
    std::thread::sleep(Duration::from_millis(2500));
    assert_eq!(lock(&b.log).reboots, 1);
    assert!(!f.is_lost());
    assert_eq!(f.incidents(), (1, 1));
    // The new boot time is the one in use.
    let after = f.clock_map().expect("map");
    assert!(
        before.offset_us - after.offset_us > 0.9e9,
        "{before:?} {after:?}"
    );
    // Warnings go on.
    let w = Warning {
        t_us: 0,
        t_crit_us: 300_000,
        miss_vector_m: [0.1, 0.0, 0.0],
        miss_distance_m: 0.1,
    };
    assert!(f.warn(&w).expect("send"));
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(lock(&b.log).collisions.len(), 1);
}
