//! Live collection from two cameras: events in as they arrive, a running count of stereo
//! views and which parts of the image still lack views, and a verdict on when enough
//! well-spread views are in.

use evade_rigs::{Board, Event};

use crate::session::CameraViews;
use crate::views::{ViewConfig, Window, WindowDetector, pair, still_views};

/// The image is split into `COVERAGE_CELLS` x `COVERAGE_CELLS` regions for the coverage hint.
pub const COVERAGE_CELLS: usize = 3;

const CELL_NAMES: [[&str; 3]; 3] = [
    ["top left", "top", "top right"],
    ["left", "centre", "right"],
    ["bottom left", "bottom", "bottom right"],
];

/// Where collection stands.
#[derive(Clone, Debug, PartialEq)]
pub struct LiveStatus {
    /// Still views per camera.
    pub views: [usize; 2],
    /// Stereo pairs.
    pub pairs: usize,
    /// Per region of the left image: whether an LED of a paired view fell in it.
    pub covered: [[bool; COVERAGE_CELLS]; COVERAGE_CELLS],
    /// Enough well-spread views to calibrate.
    pub done: bool,
}

impl LiveStatus {
    /// The regions still without views, by name (empty when all are covered).
    pub fn missing(&self) -> Vec<&'static str> {
        let mut out = Vec::new();
        for (r, row) in self.covered.iter().enumerate() {
            for (c, &ok) in row.iter().enumerate() {
                if !ok {
                    out.push(CELL_NAMES[r][c]);
                }
            }
        }
        out
    }
}

/// Collects both cameras' windows as events arrive.
#[derive(Debug)]
pub struct LiveCollector {
    detectors: [WindowDetector; 2],
    windows: [Vec<Window>; 2],
    config: ViewConfig,
    size: (u16, u16),
    target_pairs: usize,
    events: [u64; 2],
}

impl LiveCollector {
    /// A collector for `board` on two `size` sensors wanting `target_pairs` pairs.
    pub fn new(size: (u16, u16), board: &Board, config: &ViewConfig, target_pairs: usize) -> Self {
        LiveCollector {
            detectors: [0, 1].map(|_| WindowDetector::new(size.0, size.1, board, config)),
            windows: [Vec::new(), Vec::new()],
            config: *config,
            size,
            target_pairs,
            events: [0; 2],
        }
    }

    /// Camera `k`'s (0 left) next events, time-ordered.
    pub fn push(&mut self, k: usize, events: &[Event]) {
        self.events[k] += events.len() as u64;
        self.detectors[k].push(events, &mut self.windows[k]);
    }

    /// Where collection stands: done once `target_pairs` pairs cover every region, or twice
    /// that many pairs whatever the coverage.
    pub fn status(&self) -> LiveStatus {
        let lv = still_views(&self.windows[0], &self.config);
        let rv = still_views(&self.windows[1], &self.config);
        let pairs = pair(&lv, &rv);
        let mut covered = [[false; COVERAGE_CELLS]; COVERAGE_CELLS];
        let cell = |v: f64, n: u16| {
            ((v / n as f64 * COVERAGE_CELLS as f64).floor().max(0.0) as usize)
                .min(COVERAGE_CELLS - 1)
        };
        for &(i, _) in &pairs {
            for p in &lv[i].points {
                covered[cell(p.y, self.size.1)][cell(p.x, self.size.0)] = true;
            }
        }
        let all = covered.iter().flatten().all(|&c| c);
        let n = pairs.len();
        LiveStatus {
            views: [lv.len(), rv.len()],
            pairs: n,
            covered,
            done: (n >= self.target_pairs && all) || n >= 2 * self.target_pairs,
        }
    }

    /// Ends collection: both cameras' views, ready for
    /// [`calibrate_views`](crate::session::calibrate_views).
    pub fn finish(self) -> [CameraViews; 2] {
        let LiveCollector {
            detectors,
            windows,
            config,
            size,
            events,
            ..
        } = self;
        let make = |d: WindowDetector, mut w: Vec<Window>, n: u64| {
            d.finish(&mut w);
            let views = still_views(&w, &config);
            CameraViews {
                size,
                events: n,
                windows: w,
                views,
            }
        };
        let [d0, d1] = detectors;
        let [w0, w1] = windows;
        [make(d0, w0, events[0]), make(d1, w1, events[1])]
    }
}
