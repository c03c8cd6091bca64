//! LED detection on simulated board sweeps: blobs at the truth's projected LED positions.

use evade_calib::blink::BlinkMap;
use evade_calib::blobs::find_blobs;
use evade_rigs::sim::PixelParams;
use evade_rigs::sim::board_sweep::{self, BoardSweepConfig};
use evade_rigs::{Event, catalog};
use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};

#[test]
fn blobs_sit_on_the_projected_leds() {
    let board = catalog::load_board("led-board-5x5-marker").expect("board");
    for (rig_name, seed, noise) in [("paper", 3, 0.1), ("dvs128-4mm", 4, 1.0)] {
        let rig = catalog::load_rig(rig_name).expect("rig");
        let config = BoardSweepConfig {
            poses: 2,
            hold_s: 0.2,
            move_s: 0.2,
            ..BoardSweepConfig::default()
        };
        let params = PixelParams {
            noise_hz: noise,
            ..PixelParams::default()
        };
        let mut left: Vec<Event> = Vec::new();
        let truth = board_sweep::simulate(&rig, &board, &config, &params, seed, &mut |k, e| {
            if k == 0 {
                left.extend_from_slice(e);
            }
            Ok(())
        })
        .expect("sim");
        for hold in &truth.holds {
            let r = Rotation3::from_matrix_unchecked(Matrix3::from_fn(|i, j| {
                hold.board_in_left.r[i][j]
            }));
            let t = Vector3::from(hold.board_in_left.t);
            let leds: Vec<Vector2<f64>> = board
                .leds()
                .map(|(_, _, p, _)| rig.left.project(&(r * p + t)).expect("front"))
                .collect();
            // A 50 ms window in the middle of the hold.
            let mid = (hold.start_us + hold.end_us) / 2;
            let window: Vec<Event> = left
                .iter()
                .filter(|e| (e.t_us - mid).abs() < 25_000)
                .copied()
                .collect();
            let mut map = BlinkMap::new(
                128,
                128,
                &[board.blink_hz, board.marker.expect("marker").blink_hz],
            );
            map.push(&window);
            let blobs = find_blobs(&map, 10, 100.0);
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

/// Detected blobs of one view, with the truth's projected LEDs in board order.
type View = (Vec<evade_calib::blobs::Blob>, Vec<Vector2<f64>>);

fn views(
    rig_name: &str,
    board_name: &str,
    seed: u64,
    poses: usize,
) -> (evade_rigs::Board, Vec<View>) {
    let board = catalog::load_board(board_name).expect("board");
    let rig = catalog::load_rig(rig_name).expect("rig");
    let config = BoardSweepConfig {
        poses,
        hold_s: 0.15,
        move_s: 0.15,
        ..BoardSweepConfig::default()
    };
    let mut left: Vec<Event> = Vec::new();
    let truth = board_sweep::simulate(
        &rig,
        &board,
        &config,
        &PixelParams::default(),
        seed,
        &mut |k, e| {
            if k == 0 {
                left.extend_from_slice(e);
            }
            Ok(())
        },
    )
    .expect("sim");
    let mut freqs = vec![board.blink_hz];
    if let Some(m) = board.marker {
        freqs.push(m.blink_hz);
    }
    let mut out = Vec::new();
    for hold in &truth.holds {
        let r =
            Rotation3::from_matrix_unchecked(Matrix3::from_fn(|i, j| hold.board_in_left.r[i][j]));
        let t = Vector3::from(hold.board_in_left.t);
        let leds: Vec<Vector2<f64>> = board
            .leds()
            .map(|(_, _, p, _)| rig.left.project(&(r * p + t)).expect("front"))
            .collect();
        let mid = (hold.start_us + hold.end_us) / 2;
        let window: Vec<Event> = left
            .iter()
            .filter(|e| (e.t_us - mid).abs() < 25_000)
            .copied()
            .collect();
        let mut map = BlinkMap::new(128, 128, &freqs);
        map.push(&window);
        out.push((find_blobs(&map, 10, 100.0), leds));
    }
    (board, out)
}

#[test]
fn grids_are_ordered_as_the_board_is() {
    use evade_calib::grid::{GridError, order};
    for (rig, board_name, seed) in [
        ("paper", "led-board-5x5-marker", 11),
        ("dvs128-4mm", "led-board-4x6-marker", 12),
        ("paper", "led-board-5x5", 13),
    ] {
        let (board, vs) = views(rig, board_name, seed, 6);
        let marker = board.marker.map(|m| ((m.row as usize, m.col as usize), 1));
        let (mut ok, mut ambiguous) = (0, 0);
        for (blobs, leds) in &vs {
            match order(blobs, board.rows as usize, board.cols as usize, marker) {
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
            let partial = &blobs[1..];
            assert!(matches!(
                order(partial, board.rows as usize, board.cols as usize, marker),
                Err(GridError::Count { .. })
            ));
            // A displaced LED breaks the grid.
            let mut bent = blobs.clone();
            let p7 = Vector2::new(bent[7].x, bent[7].y);
            let far = bent
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != 7)
                .map(|(_, b)| (Vector2::new(b.x, b.y) - p7).norm())
                .fold(f64::MAX, f64::min);
            bent[7].x += 0.45 * far;
            bent[7].y -= 0.3 * far;
            assert!(
                order(&bent, board.rows as usize, board.cols as usize, marker).is_err(),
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
    use evade_calib::views::{ViewConfig, pair, still_views, windows};
    let board = catalog::load_board("led-board-5x5-marker").expect("board");
    let rig = catalog::load_rig("paper").expect("rig");
    let config = BoardSweepConfig {
        poses: 5,
        hold_s: 0.25,
        move_s: 0.2,
        ..BoardSweepConfig::default()
    };
    let params = PixelParams {
        noise_hz: 1.0,
        ..PixelParams::default()
    };
    let mut ev: [Vec<Event>; 2] = [Vec::new(), Vec::new()];
    let truth = board_sweep::simulate(&rig, &board, &config, &params, 21, &mut |k, e| {
        ev[k].extend_from_slice(e);
        Ok(())
    })
    .expect("sim");
    let vc = ViewConfig::default();
    let per_cam: Vec<_> = ev
        .iter()
        .map(|e| still_views(&windows(e, 128, 128, &board, &vc), &vc))
        .collect();
    for (k, vs) in per_cam.iter().enumerate() {
        assert_eq!(vs.len(), 5, "camera {k}: {} views for 5 holds", vs.len());
        for (v, hold) in vs.iter().zip(&truth.holds) {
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
