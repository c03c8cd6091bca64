//! Times a stereo board sweep on one thread: CPU time, x real time, the split between the
//! board's holds and its moves, and the events made (a quick check while optimising; `cargo
//! bench --bench sim` is the bench).
//!
//! `sweep_time [REPS] [full|accept|hold|move] [exact|replay]`: the bench's 3 poses by default,
//! `full` the default sweep (12 poses, 9.35 s), `accept` the calibrator's acceptance runs'
//! sweep (16 poses of 0.25 s, 0.2 s moves: 7.05 s), `hold` one 2.1 s hold,
//! `move` one 1 s move; `Solve::Fast` unless `exact` or `replay`. To see what a phase's time
//! goes to: `notex` (no board texture), `nomotion` (the board redrawn once a second while
//! moving: the LED spots' share), `nojitter` (no timestamp jitter), `everystep` (the board
//! redrawn at every motion step, `motion_step_px` 0).

use std::time::Instant;

/// This thread's CPU time so far, s (Linux's scheduler statistics; 0 elsewhere).
fn cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(0.0, |ns| ns * 1e-9)
}

use evade_rigs::sim::PixelParams;
use evade_rigs::sim::board_sweep::{self, BoardSweepConfig, Solve};
use evade_rigs::{Board, Rig, catalog};

/// The sensors are flushed (the sink called) every this many µs.
const FLUSH_US: f64 = 1000.0;

fn main() {
    let rig: Rig = catalog::load_rig("paper").expect("rig");
    let board: Board = catalog::load_board("led-board-5x5-marker").expect("board");
    let mut params = PixelParams::default();
    if std::env::args().any(|a| a == "nojitter") {
        params.jitter_us = 0.0;
    }
    let has = |w: &str| std::env::args().any(|a| a == w);
    let config = if has("move") {
        BoardSweepConfig {
            poses: 2,
            hold_s: 0.01,
            move_s: 1.0,
            lead_in_s: 0.0,
            ..BoardSweepConfig::default()
        }
    } else if has("full") {
        BoardSweepConfig::default()
    } else if has("accept") {
        // The calibrator's 40-rig acceptance runs (`calib/tests/random_rigs.rs`): 16 poses
        // held 0.2-0.3 s, 0.2 s moves.
        BoardSweepConfig {
            poses: 16,
            hold_s: 0.25,
            move_s: 0.2,
            ..BoardSweepConfig::default()
        }
    } else if has("hold") {
        BoardSweepConfig {
            poses: 1,
            hold_s: 2.1,
            ..BoardSweepConfig::default()
        }
    } else {
        BoardSweepConfig {
            poses: 3,
            ..BoardSweepConfig::default()
        }
    };
    let mut config = config;
    if has("notex") {
        config.board_texture = 0.0;
    }
    if has("everystep") {
        config.motion_step_px = 0.0;
    }
    if has("nomotion") {
        config.motion_step_us = 1e6;
    }
    let (lead_us, hold_us, move_us) = (
        config.lead_in_s * 1e6,
        config.hold_s * 1e6,
        config.move_s * 1e6,
    );
    let sweep_s = config.lead_in_s
        + config.poses as f64 * config.hold_s
        + (config.poses - 1) as f64 * config.move_s;
    // Whether the board moves during the flush interval ending at `t_us` (its midpoint).
    let poses = config.poses;
    let moving_at = move |t_us: f64| {
        let local = t_us - 0.5 * FLUSH_US - lead_us;
        let period = hold_us + move_us;
        local > 0.0 && local < (poses - 1) as f64 * period + hold_us && local % period > hold_us
    };
    let solve = if has("exact") {
        Solve::Exact
    } else if has("replay") {
        Solve::Replay
    } else {
        Solve::Fast
    };
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(5);
    for _ in 0..reps {
        let (mut n, mut hash) = (0usize, 0u64);
        // CPU seconds and simulated seconds spent while the board holds ([0]) and moves ([1]):
        // the clock is read when the phase changes between flushes.
        let (mut cpu_phase, mut sim_phase) = ([0.0f64; 2], [0.0f64; 2]);
        let (mut flushes, mut phase, mut mark) = (0usize, 0usize, 0.0);
        let t0 = Instant::now();
        let c0 = cpu_s();
        mark += c0;
        board_sweep::simulate_with(&rig, &board, &config, &params, 7, solve, &mut |k, ev| {
            n += ev.len();
            for e in ev {
                hash = hash.wrapping_mul(0x100000001b3).wrapping_add(
                    (e.t_us as u64)
                        ^ ((e.x as u64) << 40)
                        ^ ((e.y as u64) << 50)
                        ^ ((k as u64) << 62)
                        ^ (e.polarity.is_on() as u64) << 63,
                );
            }
            if k == 1 {
                flushes += 1;
                let t_us = (flushes as f64 * FLUSH_US).min(sweep_s * 1e6);
                let now = usize::from(moving_at(t_us));
                if now != phase {
                    let c = cpu_s();
                    cpu_phase[phase] += c - mark;
                    (mark, phase) = (c, now);
                }
                sim_phase[now] += FLUSH_US * 1e-6;
            }
            Ok(())
        })
        .expect("sim");
        let wall = t0.elapsed().as_secs_f64();
        let cpu = cpu_s() - c0;
        cpu_phase[phase] += c0 + cpu - mark;
        let ratio = |p: usize| sim_phase[p] / cpu_phase[p].max(1e-12);
        println!(
            "CPU {:.1} ms ({:.2}x real time), wall {:.1} ms, {n} events, hash {hash:016x}; \
             holds {:.2} s in {:.1} ms ({:.2}x), moves {:.2} s in {:.1} ms ({:.2}x)",
            cpu * 1e3,
            sweep_s / cpu,
            wall * 1e3,
            sim_phase[0],
            cpu_phase[0] * 1e3,
            ratio(0),
            sim_phase[1],
            cpu_phase[1] * 1e3,
            ratio(1),
        );
    }
}
