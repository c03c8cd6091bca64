//! Simulator speed: simulated seconds per wall second for a stereo 128 x 128 board sweep of 3
//! poses (with the still board's pixels replayed, the default, and solved exactly), the default
//! sweep of 12 poses, and throws (events discarded, so file I/O is not measured).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use evade_rigs::sim::PixelParams;
use evade_rigs::sim::board_sweep::{self, BoardSweepConfig, Solve};
use evade_rigs::sim::throw::{self, Aim, ThrowConfig};
use evade_rigs::{Board, Rig, catalog};

fn scenes(c: &mut Criterion) {
    let rig: Rig = catalog::load_rig("paper").expect("rig");
    let board: Board = catalog::load_board("led-board-5x5-marker").expect("board");
    let params = PixelParams::default();
    let mut g = c.benchmark_group("sim");
    g.sample_size(10);
    let config = BoardSweepConfig {
        poses: 3,
        ..BoardSweepConfig::default()
    };
    let sweep_s = config.lead_in_s
        + config.poses as f64 * config.hold_s
        + (config.poses - 1) as f64 * config.move_s;
    // The default (still boards' pixels replayed, fast exp and ln), the replay with libm, and
    // the exact solver they are tested against.
    for (name, solve) in [
        ("board_sweep", Solve::Fast),
        ("replay_sweep", Solve::Replay),
        ("exact_sweep", Solve::Exact),
    ] {
        g.bench_function(format!("{name}_3_poses_{sweep_s:.2}s"), |b| {
            b.iter(|| {
                let mut n = 0usize;
                board_sweep::simulate_with(
                    &rig,
                    &board,
                    &config,
                    &params,
                    7,
                    solve,
                    &mut |_, ev| {
                        n += ev.len();
                        Ok(())
                    },
                )
                .expect("sim");
                black_box(n)
            })
        });
    }
    // The default sweep (12 poses, 9.35 s: the acceptance runs' scene), default solver.
    let config = BoardSweepConfig::default();
    let sweep_s = config.lead_in_s
        + config.poses as f64 * config.hold_s
        + (config.poses - 1) as f64 * config.move_s;
    g.bench_function(format!("board_sweep_default_{sweep_s:.2}s"), |b| {
        b.iter(|| {
            let mut n = 0usize;
            board_sweep::simulate(&rig, &board, &config, &params, 7, &mut |_, ev| {
                n += ev.len();
                Ok(())
            })
            .expect("sim");
            black_box(n)
        })
    });
    for (name, aim) in [("throw_hit", Aim::Hit), ("throw_miss", Aim::Miss)] {
        let config = ThrowConfig {
            aim,
            ..ThrowConfig::default()
        };
        let truth = throw::simulate(&rig, &config, &params, 3, &mut |_, _| Ok(())).expect("sim");
        let sim_s = truth
            .trajectory
            .last()
            .map_or(0.0, |s| s.t_us as f64 * 1e-6);
        g.bench_function(format!("{name}_{sim_s:.3}s"), |b| {
            b.iter(|| {
                let mut n = 0usize;
                throw::simulate(&rig, &config, &params, 3, &mut |_, ev| {
                    n += ev.len();
                    Ok(())
                })
                .expect("sim");
                black_box(n)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, scenes);
criterion_main!(benches);
