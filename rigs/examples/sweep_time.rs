//! Times the bench's stereo board sweep (3 poses) on one thread: CPU time, x real time, and
//! the events made (a quick check while optimising; `cargo bench --bench sim` is the figure).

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

fn main() {
    let rig: Rig = catalog::load_rig("paper").expect("rig");
    let board: Board = catalog::load_board("led-board-5x5-marker").expect("board");
    let params = PixelParams::default();
    // `hold`: one 2.1 s hold (no moves), to time the holds alone; `move`: a 1 s move.
    let config = if std::env::args().any(|a| a == "move") {
        BoardSweepConfig {
            poses: 2,
            hold_s: 0.01,
            move_s: 1.0,
            lead_in_s: 0.0,
            ..BoardSweepConfig::default()
        }
    } else if std::env::args().any(|a| a == "hold") {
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
    let sweep_s = config.lead_in_s
        + config.poses as f64 * config.hold_s
        + (config.poses - 1) as f64 * config.move_s;
    // `exact`, `replay`: those solvers instead of the default (`Solve::Fast`).
    let solve = if std::env::args().any(|a| a == "exact") {
        Solve::Exact
    } else if std::env::args().any(|a| a == "replay") {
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
        let t0 = Instant::now();
        let c0 = cpu_s();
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
            Ok(())
        })
        .expect("sim");
        let wall = t0.elapsed().as_secs_f64();
        let cpu = cpu_s() - c0;
        println!(
            "CPU {:.1} ms ({:.2}x real time), wall {:.1} ms, {n} events, hash {hash:016x}",
            cpu * 1e3,
            sweep_s / cpu,
            wall * 1e3
        );
    }
}
