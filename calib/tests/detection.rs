//! LED detection on simulated board sweeps: blobs at the truth's projected LED positions,
//! grids in board order, one view per hold, views paired across cameras.

mod common;

use common::{Sweep, sweep};
use evade_calib::blink::BlinkMap;
use evade_calib::blobs::{Blob, find_blobs};
use evade_calib::grid::{GridError, order};
use evade_calib::views::{ViewConfig, pair, still_views, windows};
use nalgebra::Vector2;

/// Blobs of the left camera in a 50 ms window in the middle of each hold, with the truth.
fn views(s: &Sweep) -> Vec<(Vec<Blob>, Vec<Vector2<f64>>)> {
    s.truth
        .holds
        .iter()
        .map(|hold| {
            let mid = (hold.start_us + hold.end_us) / 2;
            let mut map = BlinkMap::new(128, 128, &s.frequencies());
            map.push(&s.window(0, mid, 25_000));
            (find_blobs(&map, 10, 100.0), s.projected_leds(hold, 0))
        })
        .collect()
}

#[test]
fn blobs_sit_on_the_projected_leds() {
    for (rig_name, seed, noise) in [("paper", 3, 0.1), ("dvs128-4mm", 4, 1.0)] {
        let s = sweep(rig_name, "led-board-5x5-marker", 2, 0.2, 0.2, noise, seed);
        for (blobs, leds) in views(&s) {
            assert_eq!(blobs.len(), 25, "{rig_name}: {} blobs", blobs.len());
            let markers: Vec<_> = blobs.iter().filter(|b| b.frequency == 1).collect();
            assert_eq!(markers.len(), 1, "{rig_name}: one marker blob");
            let mut worst: f64 = 0.0;
            for b in &blobs {
                let d = leds
                    .iter()
                    .map(|l| (l - Vector2::new(b.x, b.y)).norm())
                    .fold(f64::MAX, f64::min);
                worst = worst.max(d);
            }
            eprintln!("{rig_name}: worst blob-to-LED distance {worst:.3} px");
            assert!(
                worst < 0.3,
                "{rig_name}: a blob is {worst:.3} px from its LED"
            );
            let m = markers[0];
            assert!(
                (Vector2::new(m.x, m.y) - leds[0]).norm() < 0.3,
                "marker at LED (0, 0)"
            );
        }
    }
}

#[test]
fn grids_are_ordered_as_the_board_is() {
    for (rig, board_name, seed) in [
        ("paper", "led-board-5x5-marker", 11),
        ("dvs128-4mm", "led-board-4x6-marker", 12),
        ("paper", "led-board-5x5", 13),
    ] {
        let s = sweep(rig, board_name, 6, 0.15, 0.15, 0.1, seed);
        let board = s.board;
        let (rows, cols) = (board.rows as usize, board.cols as usize);
        let marker = board.marker.map(|m| ((m.row as usize, m.col as usize), 1));
        let vs = views(&s);
        let (mut ok, mut ambiguous) = (0, 0);
        for (blobs, leds) in &vs {
            match order(blobs, rows, cols, marker) {
                Ok(g) => {
                    ok += 1;
                    for (p, l) in g.points.iter().zip(leds) {
                        assert!(
                            (p - l).norm() < 0.3,
                            "{board_name}: misordered ({p:?} vs {l:?})"
                        );
                    }
                }
                Err(GridError::Ambiguous(_)) if board.marker.is_none() => ambiguous += 1,
                Err(e) => panic!("{board_name}: {e}"),
            }
            // A missing LED is rejected, not misordered.
            assert!(matches!(
                order(&blobs[1..], rows, cols, marker),
                Err(GridError::Count { .. })
            ));
            // A displaced LED breaks the grid.
            let mut bent = blobs.clone();
            let p7 = Vector2::new(bent[7].x, bent[7].y);
            let spacing = bent
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != 7)
                .map(|(_, b)| (Vector2::new(b.x, b.y) - p7).norm())
                .fold(f64::MAX, f64::min);
            bent[7].x += 0.45 * spacing;
            bent[7].y -= 0.3 * spacing;
            assert!(
                order(&bent, rows, cols, marker).is_err(),
                "{board_name}: bent grid accepted"
            );
        }
        assert!(
            ok >= 4,
            "{board_name}: only {ok} of {} views ordered ({ambiguous} ambiguous)",
            vs.len()
        );
    }
}

#[test]
fn one_view_per_hold_paired_across_cameras() {
    let s = sweep("paper", "led-board-5x5-marker", 5, 0.25, 0.2, 1.0, 21);
    let vc = ViewConfig::default();
    let per_cam: Vec<_> = s
        .events
        .iter()
        .map(|e| still_views(&windows(e, 128, 128, &s.board, &vc), &vc))
        .collect();
    for (k, vs) in per_cam.iter().enumerate() {
        assert_eq!(vs.len(), 5, "camera {k}: {} views for 5 holds", vs.len());
        for (v, hold) in vs.iter().zip(&s.truth.holds) {
            // Each view is centred in its hold (the board is also still in the lead-in and at the
            // slow start of a minimum-jerk move, so a view may reach a little beyond it).
            let mid = (v.start_us + v.end_us) / 2;
            assert!(
                mid > hold.start_us && mid < hold.end_us,
                "view {}..{} vs hold {}..{}",
                v.start_us,
                v.end_us,
                hold.start_us,
                hold.end_us
            );
            assert!(v.end_us - v.start_us >= 150_000);
        }
    }
    let pairs = pair(&per_cam[0], &per_cam[1]);
    assert_eq!(pairs, (0..5).map(|i| (i, i)).collect::<Vec<_>>());
}

#[test]
fn boards_partly_out_of_view_are_rejected_not_misordered() {
    use evade_rigs::sim::board_sweep::BoardSweepConfig;
    // LEDs may lie up to 25 px outside the image: some holds show part of the board only.
    let config = BoardSweepConfig {
        poses: 12,
        hold_s: 0.25,
        move_s: 0.2,
        margin_px: -25.0,
        ..BoardSweepConfig::default()
    };
    for (board_name, seed) in [("led-board-5x5-marker", 31), ("led-board-5x5", 32)] {
        let s = common::sweep_with("paper", board_name, &config, 1.0, seed);
        let vc = ViewConfig::default();
        let (mut partial_holds, mut count_rejections, mut checked) = (0, 0, 0);
        for k in 0..2 {
            let ws = windows(&s.events[k], 128, 128, &s.board, &vc);
            count_rejections += ws
                .iter()
                .filter(|w| {
                    matches!(
                        w.grid,
                        Err(GridError::Count { .. }) | Err(GridError::AtBorder)
                    )
                })
                .count();
            for v in still_views(&ws, &vc) {
                let mid = (v.start_us + v.end_us) / 2;
                let Some(hold) = s
                    .truth
                    .holds
                    .iter()
                    .find(|h| h.start_us <= mid && mid <= h.end_us)
                else {
                    continue;
                };
                let truth = s.projected_leds(hold, k);
                let inside = truth
                    .iter()
                    .all(|p| p.x >= 0.0 && p.y >= 0.0 && p.x < 128.0 && p.y < 128.0);
                assert!(
                    inside,
                    "{board_name} camera {k}: a view in a hold with LEDs outside the image"
                );
                for (p, t) in v.points.iter().zip(&truth) {
                    assert!(
                        (p - t).norm() < 1.0,
                        "{board_name}: misordered {p:?} vs {t:?}"
                    );
                }
                checked += 1;
            }
            partial_holds += s
                .truth
                .holds
                .iter()
                .filter(|h| {
                    s.projected_leds(h, k)
                        .iter()
                        .any(|p| p.x < 0.0 || p.y < 0.0 || p.x >= 128.0 || p.y >= 128.0)
                })
                .count();
        }
        assert!(
            partial_holds >= 2,
            "{board_name}: {partial_holds} partial holds"
        );
        assert!(
            count_rejections >= partial_holds,
            "{board_name}: {count_rejections}"
        );
        assert!(checked >= 4, "{board_name}: {checked} views");
    }
}
