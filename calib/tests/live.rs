//! Live collection: a simulated sweep streamed in transfer-sized chunks to both cameras' detectors
//! gives the same views as the offline path, a coverage map, and stops when told.

mod common;

use common::sweep;
use evade_calib::live::LiveCollector;
use evade_calib::session::detect_events;
use evade_calib::views::ViewConfig;

#[test]
fn streamed_chunks_give_the_offline_views_and_a_verdict() {
    let s = sweep("paper", "led-board-5x5-marker", 8, 0.3, 0.2, 1.0, 11);
    let config = ViewConfig::default();
    let size = (128, 128);
    let mut live = LiveCollector::new(size, &s.board, &config, 4);
    let before = live.status();
    assert_eq!(before.pairs, 0);
    assert_eq!(before.missing().len(), 9);
    assert!(!before.done);
    // Interleave the cameras in chunks of 4096 events, as USB transfers arrive.
    let (mut i, mut j) = (0, 0);
    let (l, r) = (&s.events[0], &s.events[1]);
    while i < l.len() || j < r.len() {
        let ni = (i + 4096).min(l.len());
        live.push(0, &l[i..ni]);
        i = ni;
        let nj = (j + 4096).min(r.len());
        live.push(1, &r[j..nj]);
        j = nj;
    }
    let status = live.status();
    assert_eq!(status.pairs, 8, "{status:?}");
    assert!(status.done, "8 pairs are twice the target of 4");
    // Covered cells are exactly those holding an LED of a paired view.
    let covered = status.covered.iter().flatten().filter(|c| **c).count();
    assert_eq!(covered + status.missing().len(), 9);
    assert!(covered >= 3, "{status:?}");
    let [lv, rv] = live.finish();
    let offline = detect_events(&s.events[0], size, &s.board, &config);
    assert_eq!(lv.views.len(), offline.views.len());
    for (a, b) in lv.views.iter().zip(&offline.views) {
        assert_eq!(a.start_us, b.start_us);
        for (p, q) in a.points.iter().zip(&b.points) {
            assert!((p - q).norm() < 1e-9);
        }
    }
    assert_eq!(rv.events as usize, r.len());
}
