//! The whole bench through a pseudo-terminal and the MAVLink PX4 emulator.

use evade_latency::bench::BenchError;
use evade_latency::fit::{Period, bootstrap, mle};
use evade_latency::paper::{TABLES, lookup};
use evade_latency::samples::{Direction, Samples};
use evade_latency::simbench::{self, SimBench};
use evade_latency::trigger::MavMode;
use std::sync::{Arc, Mutex};

use evade_latency::trigger::{ConnectOptions, MavlinkTrigger, Trigger};
use evade_rigs::clock::Clock;
use evade_rigs::mavlink::emulator::{BoardLog, EmulatedBoard, Faults, Px4Config};
use evade_rigs::mavlink::{Link, LinkConfig, open_serial};
use mavlink::dialects::common::MavType;

fn sim(sensor: &str, platform: &str, trials: usize) -> SimBench {
    SimBench {
        seed: 3,
        ..SimBench::new(lookup(sensor, platform).expect("row"), trials, 1)
    }
}

#[test]
fn every_row_is_reproduced_through_the_pty_and_the_emulator() {
    for row in TABLES {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("samples.csv");
        let s = sim(row.sensor, row.platform, 2000);
        let (_, summary) = simbench::run(&s, &path, false, &mut |_| {}).expect("bench");
        assert_eq!((summary.trials, summary.misses), (2000, 0));
        let samples = Samples::load(&path).expect("samples");
        for (d, truth) in [(Direction::On, row.on), (Direction::Off, row.off)] {
            let y = samples.of(d);
            assert_eq!(y.len(), 1000);
            let period = Period::Known(summary.frame_period_ms.unwrap_or(0.0));
            let f = mle(&y, period).expect("fit");
            let b = bootstrap(&y, &f, period, 300, 5).expect("bootstrap");
            // Three standard errors (99.7 %): twelve directions must all pass.
            let se_mu = (b.mu_ci95.1 - b.mu_ci95.0) / 3.92;
            assert!(
                (f.model.mu - truth.mu_ms).abs() < 3.0 * se_mu,
                "{} {} {d:?}: mu {:.3} vs {} (CI {:?})",
                row.sensor,
                row.platform,
                f.model.mu,
                truth.mu_ms,
                b.mu_ci95
            );
            let se_s = (b.sigma_ci95.1 - b.sigma_ci95.0) / 3.92;
            assert!(
                (f.model.sigma - truth.sigma_ms).abs() < 3.0 * se_s,
                "{} {} {d:?}: sigma {:.3} vs {} (CI {:?})",
                row.sensor,
                row.platform,
                f.model.sigma,
                truth.sigma_ms,
                b.sigma_ci95
            );
        }
    }
}

#[test]
fn actuator_mode_and_resume() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("samples.csv");
    let mut s = sim("dvs", "laptop", 40);
    s.mode = MavMode::Actuator;
    let (_, first) = simbench::run(&s, &path, false, &mut |_| {}).expect("bench");
    assert_eq!(first.trials, 40);
    s.bench.trials = 60;
    let (_, more) = simbench::run(&s, &path, true, &mut |_| {}).expect("resume");
    assert_eq!(more.trials, 20);
    let samples = Samples::load(&path).expect("samples");
    assert_eq!(samples.latency_ms.len(), 60);
    // Without board timestamps the latency includes the board's command path (the 400 Hz
    // actuator update and the receiver delay): more than the sensor's 2.8 ms.
    let mean = samples.latency_ms.iter().sum::<f64>() / 60.0;
    assert!(mean > 2.8 && mean < 8.0, "{mean}");
}

#[test]
fn a_silent_board_is_a_clear_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut s = sim("dvs", "laptop", 10);
    s.board.faults = Faults {
        silent: true,
        ..Faults::default()
    };
    let e = simbench::run(&s, &dir.path().join("s.csv"), false, &mut |_| {}).expect_err("silent");
    assert!(
        matches!(e, BenchError::Board(_)) && e.to_string().contains("HEARTBEAT"),
        "{e}"
    );
}

#[test]
fn a_vanishing_port_keeps_the_samples_so_far() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("s.csv");
    let mut s = sim("bluefox", "laptop", 100);
    s.board.faults = Faults {
        vanish_after_commands: Some(7),
        ..Faults::default()
    };
    let e = simbench::run(&s, &path, false, &mut |_| {}).expect_err("vanished");
    assert!(matches!(e, BenchError::Board(_)), "{e}");
    let samples = Samples::load(&path).expect("kept");
    // Seven on-commands: fourteen trials (each pulse gives an on and an off edge).
    assert_eq!(samples.latency_ms.len(), 14, "{e}");
}

#[test]
fn a_blind_sensor_is_reported_per_trial_and_stops_the_run() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("s.csv");
    let mut s = sim("dvs", "laptop", 100);
    s.blind_probability = 1.0;
    s.bench.max_consecutive_misses = 5;
    let mut seen = Vec::new();
    let e = simbench::run(&s, &path, false, &mut |t| seen.push(t.detected)).expect_err("blind");
    assert!(matches!(e, BenchError::TooManyMisses(5)), "{e}");
    assert_eq!(seen, vec![false; 5]);
    let text = std::fs::read_to_string(&path).expect("file");
    assert_eq!(text.matches(",miss,").count(), 5);
}

/// Runs `s` and returns the samples, the description and what the board saw.
fn run_faulty(s: &SimBench) -> (Samples, String, evade_rigs::mavlink::emulator::BoardLog) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("s.csv");
    let log = Arc::new(Mutex::new(BoardLog::default()));
    let (describe, summary) =
        simbench::run_logged(s, &path, false, &mut |_| {}, &log).expect("bench");
    assert_eq!((summary.trials, summary.misses), (s.bench.trials, 0));
    let samples = Samples::load(&path).expect("samples");
    let log = std::mem::take(&mut *log.lock().expect("log"));
    (samples, describe, log)
}

/// Every latency is the DVS's own (2.8 ms ± 0.2 on the laptop, Table I), not a board delay
/// or a mismatched trigger (which was off by hundreds of ms).
fn assert_sane(samples: &Samples) {
    for &y in &samples.latency_ms {
        assert!(y > 1.0 && y < 6.0, "latency {y} ms");
    }
}

#[test]
fn a_ground_station_on_the_link_is_not_the_target() {
    let mut s = sim("dvs", "laptop", 40);
    s.board.faults.ground_station = true;
    let (samples, describe, log) = run_faulty(&s);
    assert!(describe.contains("PX4 1/1"), "{describe}");
    assert_sane(&samples);
    // The bench introduced itself as a companion of vehicle 1.
    assert!(
        log.heartbeats
            .iter()
            .any(|h| (h.0, h.1) == (1, 191) && h.2.mavtype == MavType::MAV_TYPE_ONBOARD_CONTROLLER),
        "{:?}",
        log.heartbeats
    );
}

#[test]
fn lost_and_duplicated_acks_corrupt_no_sample() {
    let mut s = sim("dvs", "laptop", 100);
    s.board.faults.lose_ack_every = Some(3);
    s.board.faults.duplicate_acks = true;
    let (samples, _, log) = run_faulty(&s);
    assert_eq!(samples.latency_ms.len(), 100);
    assert_sane(&samples);
    // A lost ACK's CAMERA_TRIGGER proves the shot: no retry, so no second shot.
    assert_eq!(log.shots.len(), 50);
}

#[test]
fn a_reboot_mid_run_is_noticed_and_survived() {
    let mut s = sim("dvs", "laptop", 30);
    s.board.faults.reboot_at_command = Some(6);
    s.board.faults.reboot_silence_ms = 2000.0;
    let (samples, _, log) = run_faulty(&s);
    assert_eq!(log.reboots, 1);
    assert_eq!(samples.latency_ms.len(), 30);
    // Clocks re-synchronised after the reboot: the board's new boot time maps right.
    assert_sane(&samples);
}

#[test]
fn px4_defaults_are_refused_with_the_values_to_set() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut s = sim("dvs", "laptop", 10);
    s.board = Px4Config::px4_defaults();
    let e = simbench::run(&s, &dir.path().join("s.csv"), false, &mut |_| {}).expect_err("refused");
    let text = e.to_string();
    for want in [
        "set TRIG_MODE to 1",
        "set TRIG_INTERFACE to 1",
        "set TRIG_POLARITY to 1",
    ] {
        assert!(text.contains(want), "{text}");
    }
    s.board = Px4Config::default();
    s.board.params.capture_feedback = Some(1);
    let e = simbench::run(&s, &dir.path().join("s.csv"), false, &mut |_| {}).expect_err("refused");
    assert!(e.to_string().contains("set CAM_CAP_FBACK to 0"), "{e}");
}

#[test]
fn the_pulse_comes_from_trig_act_time_unless_overridden() {
    let mut s = sim("dvs", "laptop", 20);
    s.board.params.act_time_ms = Some(40.0);
    let (samples, describe, _) = run_faulty(&s);
    assert!(describe.contains("40 ms pulse"), "{describe}");
    // Off edges 40 ms after each shot: the off latencies are the sensor's.
    assert_sane(&samples);
    s.mode = MavMode::DigiCam {
        pulse_ms: Some(60.0),
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let (describe, _) =
        simbench::run(&s, &dir.path().join("s.csv"), false, &mut |_| {}).expect("bench");
    assert!(describe.contains("60 ms pulse"), "{describe}");
}

#[test]
fn no_shot_falls_inside_a_pulse() {
    // Shots asked for back to back (as a DVS calibration's 150 ms windows did with 500 ms
    // pulses) wait for the pulse to end: the pin gets two pulses, not one re-armed one.
    let clock = Clock::virtual_clock();
    let log = Arc::new(Mutex::new(BoardLog::default()));
    let board = EmulatedBoard::spawn(clock.clone(), Px4Config::default(), 3, log).expect("pty");
    let (r, w) = open_serial(&board.path, 921_600).expect("open");
    let link = Link::new(r, w, clock.clone(), LinkConfig::companion(1, 191));
    let mut t = MavlinkTrigger::connect(
        link,
        MavMode::DigiCam { pulse_ms: None },
        &board.path,
        ConnectOptions::default(),
    )
    .expect("connect");
    for _ in 0..3 {
        t.switch(true).expect("on");
        t.switch(false).expect("off");
        clock.sleep_us(150_000.0);
    }
    let shots = board.log.lock().expect("log").shots.clone();
    assert_eq!(shots.len(), 3);
    for w in shots.windows(2) {
        assert!(w[1] - w[0] > 500_000.0, "{shots:?}");
    }
    let edges = board.led.lock().expect("led").edges.clone();
    assert_eq!(edges.iter().filter(|e| e.1).count(), 3);
    assert_eq!(edges.iter().filter(|e| !e.1).count(), 3);
}
