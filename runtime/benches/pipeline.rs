//! Throughput of the whole predictor (rectification, SAE, trackers, matching, disparity,
//! EKF, decision) over simulated stereo throws replayed back to back, a dense simulated LED
//! board and a real DVS128 recording (as recorded, and 100 times faster), and the cost of one
//! measurement step (from the event that completes a measurement to its warning).

// The evaluation lives in the CLI (it needs the simulator); the benches include its file.
#[path = "../../src/eval/throws.rs"]
#[allow(dead_code)]
mod throws;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use evade_rigs::sim::PixelParams;
use evade_rigs::sim::throw::Aim;
use evade_rigs::{Event, catalog};
use evade_runtime::Predictor;
use evade_runtime::PredictorConfig;
use evade_runtime::RectifiedRig;
use evade_runtime::replay;

/// Eight throws (hits and misses, noise 1 Hz per pixel) one after another on one clock.
fn streams() -> [Vec<Event>; 2] {
    let rig = catalog::load_rig("paper").expect("rig");
    let mut out: [Vec<Event>; 2] = [Vec::new(), Vec::new()];
    let mut offset = 0i64;
    for seed in 0..8u64 {
        let aim = if seed % 2 == 0 { Aim::Hit } else { Aim::Miss };
        let (_, ev) = throws::simulate_noisy_throw(&rig, aim, seed, 1.0).expect("sim");
        let end = ev
            .iter()
            .filter_map(|v| v.last())
            .map(|e| e.t_us)
            .max()
            .unwrap_or(0);
        for k in 0..2 {
            out[k].extend(ev[k].iter().map(|e| Event {
                t_us: e.t_us + offset,
                ..*e
            }));
        }
        offset += end + 1000;
    }
    out
}

/// A dense stereo stream: an LED board (25 LEDs at 1 kHz) held in front of the rig for a
/// second, about a million events per second per camera (a DVS128's bus limit is near).
fn dense() -> [Vec<Event>; 2] {
    use evade_rigs::sim::board_sweep::{self, BoardSweepConfig};
    let rig = catalog::load_rig("paper").expect("rig");
    let board = catalog::load_board("led-board-5x5-marker").expect("board");
    let mut out: [Vec<Event>; 2] = [Vec::new(), Vec::new()];
    board_sweep::simulate(
        &rig,
        &board,
        &BoardSweepConfig {
            poses: 2,
            hold_s: 0.4,
            move_s: 0.2,
            ..BoardSweepConfig::default()
        },
        &PixelParams::default(),
        1,
        &mut |k, e| {
            out[k].extend_from_slice(e);
            Ok(())
        },
    )
    .expect("sim");
    out
}

/// A real DVS128 recording (`shared/realdata/eber_pendulo2.aedat`: a pendulum, 160 k events
/// in 12 s) as the left stream and the same events 6 px to the left as the right: recorded
/// event statistics (sensor noise, bursts, polarities) through the whole pipeline. Panics,
/// naming the file, when the shared data is absent: a bench that quietly measured less would
/// report figures that look whole.
fn recorded() -> Option<[Vec<Event>; 2]> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/realdata/eber_pendulo2.aedat");
    let mut reader = evade_rigs::recording::open(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (the bench needs the shared real recordings)",
            path.display()
        )
    });
    let mut left = Vec::new();
    let mut batch = evade_rigs::EventBatch::default();
    while reader.read_batch(&mut batch).expect("read") {
        left.extend_from_slice(&batch.events);
    }
    let right = left
        .iter()
        .filter(|e| e.x >= 6)
        .map(|e| Event { x: e.x - 6, ..*e })
        .collect();
    Some([left, right])
}

/// `stream` replayed `k` times faster: the same events (a real scene's spatial structure and
/// order) at `k` times the rate, so that the per-event path rather than the measurement steps
/// sets the pace.
fn faster(stream: &[Event], k: i64) -> Vec<Event> {
    let t0 = stream.first().map_or(0, |e| e.t_us);
    stream
        .iter()
        .map(|e| Event {
            t_us: t0 + (e.t_us - t0) / k,
            ..*e
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let rig = catalog::load_rig("paper").expect("rig");
    let [l, r] = streams();
    let n = (l.len() + r.len()) as u64;
    let mut g = c.benchmark_group("predictor");
    g.throughput(Throughput::Elements(n));
    // A fresh predictor per run, built outside the timing (its tables are built once per
    // flight: `predictor_setup` below).
    let fresh = || {
        Predictor::new(
            RectifiedRig::new(&rig).expect("geom"),
            &PredictorConfig::default(),
        )
        .expect("predictor")
    };
    g.bench_function("replay_8_throws", |b| {
        b.iter_batched(
            fresh,
            |mut p| {
                let mut warnings = 0u32;
                replay(&mut p, &l, &r, &mut |o| {
                    if let evade_runtime::Output::Warning { .. } = o {
                        warnings += 1;
                    }
                });
                let s = p.stats();
                (warnings, s.ticks, s.tick_ns_total, s.tick_ns_max)
            },
            BatchSize::LargeInput,
        )
    });
    // A stream whose outputs are not looked at (the warnings are counted above).
    let mut replay_stream = |name: &str, l: &[Event], r: &[Event]| {
        g.throughput(Throughput::Elements((l.len() + r.len()) as u64));
        g.bench_function(name, |b| {
            b.iter_batched(
                fresh,
                |mut p| {
                    replay(&mut p, l, r, &mut |_| {});
                    p.stats().ticks
                },
                BatchSize::LargeInput,
            )
        });
    };
    let [dl, dr] = dense();
    replay_stream("replay_dense_led_board", &dl, &dr);
    let recorded = recorded();
    let recorded_fast = recorded
        .as_ref()
        .map(|[rl, rr]| [faster(rl, 100), faster(rr, 100)]);
    if let (Some([rl, rr]), Some([fl, fr])) = (&recorded, &recorded_fast) {
        replay_stream("replay_recorded_pendulum", rl, rr);
        replay_stream("replay_recorded_pendulum_100x", fl, fr);
    }
    g.finish();
    c.bench_function("predictor_setup", |b| {
        b.iter(|| {
            Predictor::new(
                RectifiedRig::new(&rig).expect("geom"),
                &PredictorConfig::default(),
            )
            .expect("predictor")
            .stats()
            .ticks
        })
    });
    // The measurement step's cost, from the predictor's own timing, and the real-time factor
    // of each stream (recording time over processing time).
    let mut streams = vec![("8 throws", &l, &r), ("dense LED board", &dl, &dr)];
    if let Some([rl, rr]) = &recorded {
        streams.push(("recorded pendulum", rl, rr));
    }
    if let Some([fl, fr]) = &recorded_fast {
        streams.push(("recorded pendulum, 100x faster", fl, fr));
    }
    for (name, l, r) in streams {
        let mut p = Predictor::new(
            RectifiedRig::new(&rig).expect("geom"),
            &PredictorConfig::default(),
        )
        .expect("predictor");
        let started = std::time::Instant::now();
        replay(&mut p, l, r, &mut |_| {});
        let wall_s = started.elapsed().as_secs_f64();
        let span = |v: &[Event]| v.last().map_or(0, |e| e.t_us) - v.first().map_or(0, |e| e.t_us);
        let rec_s = span(l).max(span(r)) as f64 * 1e-6;
        let s = p.stats();
        let n = (l.len() + r.len()) as f64;
        eprintln!(
            "{name}: {n} events in {rec_s:.2} s of recording ({:.2} M events/s recorded), processed in {:.1} ms ({:.1} M events/s, {:.0}x real time); {} measurement steps, mean {:.1} µs, max {:.1} µs from the completing event to the decision",
            n / rec_s / 1e6,
            wall_s * 1e3,
            n / wall_s / 1e6,
            rec_s / wall_s,
            s.ticks,
            s.tick_ns_total as f64 / s.ticks.max(1) as f64 / 1e3,
            s.tick_ns_max as f64 / 1e3
        );
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
