//! From an event stream to calibration views: the stream is cut into short windows (so a
//! moving board cannot smear a view), each window's blobs are ordered into the grid or
//! rejected with a reason, and runs of consecutive windows whose grids agree (the board held
//! still) become one view, the average of its windows. Stereo views are paired by event
//! timestamps on the rig's shared clock, each view used at most once.

use evade_rigs::{Board, Event};
use nalgebra::Vector2;

use crate::blink::BlinkMap;
use crate::blobs::find_blobs;
use crate::grid::{GridError, order};

/// How views are found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewConfig {
    /// Window length, µs.
    pub window_us: i64,
    /// Windows whose grid points all agree within this many pixels belong to one still period.
    pub still_px: f64,
    /// A still period needs at least this many agreeing windows.
    pub min_windows: usize,
    /// Matching-interval count that makes a pixel blinking, per 10 ms of window.
    pub min_count_per_10ms: f64,
}

impl Default for ViewConfig {
    fn default() -> Self {
        ViewConfig {
            window_us: 40_000,
            still_px: 0.3,
            min_windows: 3,
            min_count_per_10ms: 2.0,
        }
    }
}

/// One window's outcome.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// Start, µs.
    pub start_us: i64,
    /// Events in the window.
    pub events: u64,
    /// Events per pixel `(index, count)` of a window whose grid was found (for pictures).
    pub image: Vec<(u32, u32)>,
    /// The ordered grid, or why there is none.
    pub grid: Result<Vec<Vector2<f64>>, GridError>,
}

/// A view: the board held still.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// First window's start, µs.
    pub start_us: i64,
    /// Last window's end, µs.
    pub end_us: i64,
    /// Grid points, row-major, averaged over the windows.
    pub points: Vec<Vector2<f64>>,
    /// Windows averaged.
    pub windows: usize,
    /// Index of the first window of the view in the window list.
    pub first_window: usize,
}

/// Streaming board detection: feed events in time order, get one [`Window`] per
/// `window_us` of stream.
#[derive(Clone, Debug)]
pub struct WindowDetector {
    map: BlinkMap,
    rows: usize,
    cols: usize,
    marker: Option<((usize, usize), usize)>,
    min_count: u16,
    min_mass: f64,
    window_us: i64,
    start_us: Option<i64>,
    events: u64,
}

impl WindowDetector {
    /// A detector for `board` seen by a `width` x `height` sensor.
    pub fn new(width: u16, height: u16, board: &Board, config: &ViewConfig) -> Self {
        let mut freqs = vec![board.blink_hz];
        let marker = board.marker.map(|m| {
            freqs.push(m.blink_hz);
            ((m.row as usize, m.col as usize), 1)
        });
        let min_count = ((config.min_count_per_10ms * config.window_us as f64 / 10_000.0).round()
            as u16)
            .max(2);
        WindowDetector {
            map: BlinkMap::new(width, height, &freqs),
            rows: board.rows as usize,
            cols: board.cols as usize,
            marker,
            min_count,
            min_mass: 2.0 * min_count as f64,
            window_us: config.window_us.max(1),
            start_us: None,
            events: 0,
        }
    }

    fn close(&mut self, out: &mut Vec<Window>) {
        let Some(start_us) = self.start_us else {
            return;
        };
        let blobs = find_blobs(&self.map, self.min_count, self.min_mass);
        let grid = order(&blobs, self.rows, self.cols, self.marker).map(|g| g.points);
        let image = if grid.is_ok() {
            let ev = self.map.events();
            (0..ev.len() as u32)
                .filter(|&i| ev[i as usize] > 0)
                .map(|i| (i, ev[i as usize]))
                .collect()
        } else {
            Vec::new()
        };
        out.push(Window {
            start_us,
            events: self.events,
            image,
            grid,
        });
        self.map.clear();
        self.events = 0;
        self.start_us = Some(start_us + self.window_us);
    }

    /// Feeds `events` (time-ordered, continuing earlier calls); completed windows are
    /// appended to `out`.
    pub fn push(&mut self, events: &[Event], out: &mut Vec<Window>) {
        let mut rest = events;
        while let Some(first) = rest.first() {
            let start = *self.start_us.get_or_insert(first.t_us);
            let end = start + self.window_us;
            if first.t_us >= end {
                self.close(out);
                continue;
            }
            let n = rest.partition_point(|e| e.t_us < end);
            self.map.push(&rest[..n]);
            self.events += n as u64;
            rest = &rest[n..];
        }
    }

    /// Closes the last, partial window.
    pub fn finish(mut self, out: &mut Vec<Window>) {
        if self.events > 0 {
            self.close(out);
        }
    }
}

/// Detects the board in every window of `events` (time-ordered) from a `width` x `height`
/// sensor.
pub fn windows(
    events: &[Event],
    width: u16,
    height: u16,
    board: &Board,
    config: &ViewConfig,
) -> Vec<Window> {
    let mut d = WindowDetector::new(width, height, board, config);
    let mut out = Vec::new();
    d.push(events, &mut out);
    d.finish(&mut out);
    out
}

/// Groups windows into still periods; one view per period.
pub fn still_views(windows: &[Window], config: &ViewConfig) -> Vec<View> {
    let mut views = Vec::new();
    let mut run: Vec<&Window> = Vec::new();
    let index_of = |w: &Window| windows.iter().position(|x| std::ptr::eq(x, w)).unwrap_or(0);
    let flush = |run: &mut Vec<&Window>, views: &mut Vec<View>| {
        if run.len() >= config.min_windows {
            let grids: Vec<&Vec<Vector2<f64>>> =
                run.iter().filter_map(|w| w.grid.as_ref().ok()).collect();
            let n = grids[0].len();
            let points = (0..n)
                .map(|k| {
                    grids
                        .iter()
                        .map(|g| g[k])
                        .fold(Vector2::zeros(), |a, b| a + b)
                        / grids.len() as f64
                })
                .collect();
            views.push(View {
                start_us: run[0].start_us,
                end_us: run[run.len() - 1].start_us + config.window_us,
                points,
                windows: run.len(),
                first_window: index_of(run[0]),
            });
        }
        run.clear();
    };
    for w in windows {
        match (&w.grid, run.last()) {
            (Ok(g), Some(prev)) => {
                let p = prev.grid.as_ref().ok();
                let agrees = p.is_some_and(|p| {
                    p.iter()
                        .zip(g)
                        .all(|(a, b)| (a - b).norm() <= config.still_px)
                });
                if !agrees {
                    flush(&mut run, &mut views);
                }
                run.push(w);
            }
            (Ok(_), None) => run.push(w),
            (Err(_), _) => flush(&mut run, &mut views),
        }
    }
    flush(&mut run, &mut views);
    views
}

/// Pairs left and right views whose time intervals overlap most (each view used once; a pair
/// needs at least half of the shorter interval in common).
pub fn pair(left: &[View], right: &[View]) -> Vec<(usize, usize)> {
    let mut cands: Vec<(i64, usize, usize)> = Vec::new();
    for (i, l) in left.iter().enumerate() {
        for (j, r) in right.iter().enumerate() {
            let overlap = l.end_us.min(r.end_us) - l.start_us.max(r.start_us);
            let shorter = (l.end_us - l.start_us).min(r.end_us - r.start_us);
            if overlap > 0 && 2 * overlap >= shorter {
                cands.push((overlap, i, j));
            }
        }
    }
    cands.sort_by_key(|c| std::cmp::Reverse(c.0));
    let (mut used_l, mut used_r) = (vec![false; left.len()], vec![false; right.len()]);
    let mut out = Vec::new();
    for (_, i, j) in cands {
        if !used_l[i] && !used_r[j] {
            used_l[i] = true;
            used_r[j] = true;
            out.push((i, j));
        }
    }
    out.sort_unstable();
    out
}
