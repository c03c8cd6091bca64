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
