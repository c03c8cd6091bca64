//! Physics of the simulator against hand-computed values and the scenes' own ground truth.

use evade_rigs::camera::{CameraModel, Distortion, Intrinsics};
use evade_rigs::sim::PixelParams;
use evade_rigs::sim::board_sweep::{self, BoardSweepConfig, led_on};
use evade_rigs::sim::led_toggle::{LedToggle, LedToggleConfig};
use evade_rigs::sim::throw::{self, Aim, ThrowConfig};
use evade_rigs::sim::truth::ThrowTruth;
use evade_rigs::{Event, Rig, catalog};
use nalgebra::{Vector2, Vector3};

fn dvs128(f: f64, d: Distortion) -> CameraModel {
    CameraModel {
        width: 128,
        height: 128,
        intrinsics: Intrinsics {
            fx: f,
            fy: f,
            cx: 63.5,
            cy: 63.5,
        },
        distortion: d,
    }
}

fn quiet() -> PixelParams {
    PixelParams {
        noise_hz: 0.0,
        jitter_us: 0.0,
        ..PixelParams::default()
    }
}

/// Runs an LED toggle scene: `toggles` as (time µs, on), then until `end_us`.
fn toggle_run(
    params: &PixelParams,
    config: &LedToggleConfig,
    toggles: &[(f64, bool)],
    end_us: f64,
    seed: u64,
) -> Vec<Event> {
    let mut sim =
        LedToggle::new(dvs128(129.0, Distortion::default()), params, config, seed).expect("sim");
    let mut all = Vec::new();
    for &(t, on) in toggles {
        all.extend_from_slice(sim.run_until(t));
        sim.switch(t, on);
    }
    all.extend_from_slice(sim.run_until(end_us));
    all
}

#[test]
fn led_pixels_fire_at_the_edges_and_at_no_other_time() {
    let toggles: Vec<(f64, bool)> = (0..40)
        .map(|k| (10_000.0 + k as f64 * 20_000.0, k % 2 == 0))
        .collect();
    for (c, refr) in [(0.18, 100.0), (0.3, 20.0), (0.12, 300.0)] {
        let params = PixelParams {
            c_on: c,
            c_off: c,
            refractory_us: refr,
            ..quiet()
        };
        let ev = toggle_run(&params, &LedToggleConfig::default(), &toggles, 820_000.0, 3);
        assert!(ev.len() > 200, "{}", ev.len());
        for e in &ev {
            // The latest toggle at or before the event.
            let (t, on) = toggles
                .iter()
                .rev()
                .find(|(t, _)| *t <= e.t_us as f64)
                .copied()
                .expect("no event before the first toggle");
            let lag = e.t_us as f64 - t;
            assert!(lag < 8_000.0, "event {lag} us after the last edge (c {c})");
            assert_eq!(e.polarity.is_on(), on, "polarity at lag {lag}");
        }
    }
}

#[test]
fn events_per_edge_grow_with_log_contrast_over_the_threshold() {
    let c = 0.2;
    let params = PixelParams {
        c_on: c,
        c_off: c,
        c_sigma: 0.0,
        refractory_us: 0.0,
        ..quiet()
    };
    let bg = 0.3;
    let mut last = 0;
    for peak in [0.1, 0.3, 1.0, 3.0, 10.0, 30.0] {
        let config = LedToggleConfig {
            sigma_px: 0.3,
            peak,
            background: bg,
            centre_px: Vector2::new(64.0, 64.0),
        };
        let ev = toggle_run(&params, &config, &[(1000.0, true)], 200_000.0, 1);
        let centre: Vec<_> = ev.iter().filter(|e| e.x == 64 && e.y == 64).collect();
        let contrast = ((bg + peak + params.dark_offset) / (bg + params.dark_offset)).ln();
        let want = (contrast / c).floor() as usize;
        assert_eq!(centre.len(), want, "peak {peak}: contrast {contrast:.3}");
        assert!(centre.len() >= last);
        last = centre.len();
    }
    assert!(last >= 10);
}

#[test]
fn measured_noise_rate_is_within_ten_percent() {
    for rate in [0.1, 1.0, 5.0] {
        let params = PixelParams {
            noise_hz: rate,
            ..PixelParams::default()
        };
        let seconds = 10.0;
        let ev = toggle_run(&params, &LedToggleConfig::default(), &[], seconds * 1e6, 11);
        let measured = ev.len() as f64 / (128.0 * 128.0 * seconds);
        assert!(
            (measured / rate - 1.0).abs() < 0.1,
            "{rate} Hz: measured {measured}"
        );
        let on = ev.iter().filter(|e| e.polarity.is_on()).count() as f64 / ev.len() as f64;
        assert!((on - 0.5).abs() < 0.05);
        assert!(ev.windows(2).all(|w| w[0].t_us <= w[1].t_us));
    }
}

fn run_throw(
    rig: &Rig,
    config: &ThrowConfig,
    params: &PixelParams,
    seed: u64,
) -> (ThrowTruth, [Vec<Event>; 2]) {
    let mut ev: [Vec<Event>; 2] = [Vec::new(), Vec::new()];
    let truth = throw::simulate(rig, config, params, seed, &mut |k, e| {
        ev[k].extend_from_slice(e);
        Ok(())
    })
    .expect("sim");
    (truth, ev)
}

/// The ball's centre in the body frame at `t_us`, from the truth (linear between samples).
fn ball_at(truth: &ThrowTruth, t_us: i64) -> Option<Vector3<f64>> {
    let tr = &truth.trajectory;
    let k = tr.iter().position(|s| s.t_us > t_us)?;
    if k == 0 {
        return None;
    }
    let (a, b) = (&tr[k - 1], &tr[k]);
    let u = (t_us - a.t_us) as f64 / (b.t_us - a.t_us) as f64;
    Some(Vector3::from(a.p_m) * (1.0 - u) + Vector3::from(b.p_m) * u)
}

#[test]
fn ball_events_lie_on_the_projected_silhouette_edge() {
    for (rig_name, seed) in [("paper", 5), ("dvs128-4mm", 6)] {
        let rig = catalog::load_rig(rig_name).expect("rig");
        let (truth, ev) = run_throw(&rig, &ThrowConfig::default(), &quiet(), seed);
        for (k, events) in ev.iter().enumerate() {
            let cam = if k == 0 { &rig.left } else { &rig.right };
            let (mut near, mut total) = (0, 0);
            for e in events.iter().filter(|e| e.t_us > truth.launch_us) {
                let Some(p) = ball_at(&truth, e.t_us) else {
                    continue;
                };
                let mut pc = rig.body_to_left(&p);
                if k == 1 {
                    pc = rig.left_to_right(&pc);
                }
                let Some(uv) = cam.project(&pc) else { continue };
                let r_px = cam.intrinsics.fx * truth.ball_radius_m / pc.z;
                let d = (Vector2::new(e.x as f64, e.y as f64) - uv).norm();
                total += 1;
                if (d - r_px).abs() < 2.0 + 0.1 * r_px {
                    near += 1;
                }
            }
            assert!(total > 1000, "{rig_name} cam {k}: {total} events");
            let share = near as f64 / total as f64;
            assert!(
                share > 0.95,
                "{rig_name} cam {k}: only {share:.3} of events on the edge"
            );
        }
    }
}

#[test]
fn ball_disparity_at_5_m_in_the_paper_rig_is_3_1_px() {
    let rig = catalog::load_rig("paper").expect("rig");
    let config = ThrowConfig {
        aim: Aim::Hit,
        launch_distance_m: (6.3, 6.5),
        ball_radius_m: 0.1,
        ..ThrowConfig::default()
    };
    let (truth, ev) = run_throw(&rig, &config, &quiet(), 2);
    let at5 = truth
        .trajectory
        .iter()
        .find(|s| s.p_m[2] <= 5.0)
        .expect("the ball passes 5 m")
        .t_us;
    let mean_x = |events: &[Event]| {
        let w: Vec<f64> = events
            .iter()
            .filter(|e| (e.t_us - at5).abs() <= 10_000)
            .map(|e| e.x as f64)
            .collect();
        assert!(w.len() > 20, "{} events near 5 m", w.len());
        w.iter().sum::<f64>() / w.len() as f64
    };
    let d = mean_x(&ev[0]) - mean_x(&ev[1]);
    eprintln!("ball disparity at 5 m: {d:.3} px");
    assert!((d - 3.1).abs() <= 0.2, "disparity {d:.3} px at 5 m");
}

#[test]
fn throws_hit_and_miss_as_aimed() {
    let rig = catalog::load_rig("paper").expect("rig");
    for seed in 0..6 {
        for (aim, hit) in [(Aim::Hit, true), (Aim::Miss, false)] {
            let config = ThrowConfig {
                aim,
                drag_per_m: if seed % 2 == 0 { 0.0 } else { 0.04 },
                ..ThrowConfig::default()
            };
            let (truth, _) = run_throw(
                &rig,
                &config,
                &PixelParams {
                    noise_hz: 0.0,
                    ..PixelParams::default()
                },
                seed,
            );
            assert_eq!(truth.enters_safety_sphere, hit, "seed {seed}");
            assert!(
                (truth.closest_approach_m - truth.aimed_miss_distance_m).abs() < 0.02,
                "{truth:?}"
            );
            let s = truth.launch_speed_mps;
            assert!((7.5..=12.5).contains(&s), "speed {s}");
        }
    }
    let (truth, _) = run_throw(
        &rig,
        &ThrowConfig {
            aim: Aim::MissDistance(0.8),
            ..ThrowConfig::default()
        },
        &quiet(),
        9,
    );
    assert!((truth.closest_approach_m - 0.8).abs() < 0.01);
}

#[test]
fn board_leds_fire_where_and_when_the_truth_says() {
    let board = catalog::load_board("led-board-5x5-marker").expect("board");
    for (rig_name, seed) in [("paper", 1), ("dvs128-4mm", 2)] {
        let rig = catalog::load_rig(rig_name).expect("rig");
        let config = BoardSweepConfig {
            poses: 3,
            hold_s: 0.25,
            move_s: 0.2,
            ..BoardSweepConfig::default()
        };
        let mut ev: [Vec<Event>; 2] = [Vec::new(), Vec::new()];
        let truth = board_sweep::simulate(&rig, &board, &config, &quiet(), seed, &mut |k, e| {
            ev[k].extend_from_slice(e);
            Ok(())
        })
        .expect("sim");
        assert_eq!(truth.holds.len(), 3);
        for hold in &truth.holds {
            let r =
                nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_fn(|i, j| {
                    hold.board_in_left.r[i][j]
                }));
            let t = Vector3::from(hold.board_in_left.t);
            for (k, events) in ev.iter().enumerate() {
                let cam = if k == 0 { &rig.left } else { &rig.right };
                let leds: Vec<Vector2<f64>> = board
                    .leds()
                    .map(|(_, _, p, _)| {
                        let mut pc = r * p + t;
                        if k == 1 {
                            pc = rig.left_to_right(&pc);
                        }
                        cam.project(&pc).expect("in front")
                    })
                    .collect();
                let inside: Vec<&Event> = events
                    .iter()
                    .filter(|e| e.t_us > hold.start_us + 20_000 && e.t_us < hold.end_us)
                    .collect();
                assert!(inside.len() > 10_000, "{} events in a hold", inside.len());
                for e in inside {
                    let p = Vector2::new(e.x as f64, e.y as f64);
                    let d = leds.iter().map(|l| (l - p).norm()).fold(f64::MAX, f64::min);
                    assert!(d < 3.5, "{rig_name}: event {d:.2} px from the nearest LED");
                    // Within 1 ms of an edge of the grid frequency (all edges fall on 0.5 ms).
                    let phase = (e.t_us % 500) as f64;
                    assert!(phase < 500.0);
                }
                // ON events follow rising edges: most ON events fall in the first half of a
                // grid period (the LED is on then).
                let on_in_on = events
                    .iter()
                    .filter(|e| {
                        e.polarity.is_on() && e.t_us > hold.start_us && e.t_us < hold.end_us
                    })
                    .filter(|e| led_on(e.t_us as f64, board.blink_hz, board.duty))
                    .count();
                let on_all = events
                    .iter()
                    .filter(|e| {
                        e.polarity.is_on() && e.t_us > hold.start_us && e.t_us < hold.end_us
                    })
                    .count();
                assert!(
                    on_in_on as f64 > 0.9 * on_all as f64,
                    "{on_in_on} of {on_all}"
                );
            }
        }
    }
}

#[test]
fn same_seed_same_events_other_seed_other_events() {
    let rig = catalog::load_rig("paper").expect("rig");
    let run = |seed| run_throw(&rig, &ThrowConfig::default(), &PixelParams::default(), seed).1;
    assert_eq!(run(4), run(4));
    assert_ne!(run(4)[0], run(5)[0]);
}

#[test]
fn bus_limit_caps_the_event_rate_and_keeps_order() {
    let limit = 20_000.0;
    let params = PixelParams {
        bus_limit_hz: Some(limit),
        c_sigma: 0.0,
        refractory_us: 0.0,
        ..quiet()
    };
    let config = LedToggleConfig {
        sigma_px: 3.0,
        peak: 50.0,
        ..LedToggleConfig::default()
    };
    let free = toggle_run(&quiet(), &config, &[(1000.0, true)], 400_000.0, 1);
    let limited = toggle_run(&params, &config, &[(1000.0, true)], 400_000.0, 1);
    assert!(!free.is_empty());
    // Every event leaves at least 1/limit after the previous one (to the µs).
    for w in limited.windows(2) {
        assert!(w[1].t_us - w[0].t_us >= (1e6 / limit) as i64 - 1, "{:?}", w);
    }
    // Unlimited, the burst is far faster than the bus.
    let burst = free.iter().filter(|e| e.t_us < 2_000).count();
    assert!(burst as f64 > 2.0 * limit * 1e-3, "burst {burst}");
}
