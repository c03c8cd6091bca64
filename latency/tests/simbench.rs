//! The whole bench through a pseudo-terminal and the MAVLink PX4 emulator.

use evade_latency::bench::BenchError;
use evade_latency::fit::{Period, bootstrap, mle};
use evade_latency::paper::{TABLES, lookup};
use evade_latency::samples::{Direction, Samples};
use evade_latency::simbench::{self, SimBench};
use evade_latency::trigger::MavMode;
use evade_rigs::mavlink::emulator::Faults;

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
