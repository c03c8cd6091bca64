//! Checkerboards on a flickering screen: only the white squares make events, so a window's
//! event-count image is the board's picture (white squares bright, black squares and the
//! surroundings dark). Inverted, it is a dark-squares-on-white checkerboard with a white
//! margin, which OpenCV's `findChessboardCornersSB` finds on the image upsampled 2x, with
//! `CALIB_CB_ACCURACY` (its own sub-pixel refinement). `cornerSubPix` on the coarse count
//! image made corners worse (the same still view's windows then disagreed by 0.7-2.6 px at
//! their worst corner, against 0.2-0.6 px without it), so it is not used.
//!
//! The count image is coarse (one DVS pixel per sample) and its grey levels are a
//! non-linear function of the white fraction each pixel sees; both are symmetric about an
//! inner corner (point reflection maps white onto white), so the saddle point stays at the
//! corner. `tests/checkerboard.rs` measures the detector on synthetic renders with known
//! corners.

use evade_rigs::board::Checkerboard;
use evade_rigs::{Board, Event};
use nalgebra::Vector2;
use opencv::calib3d;
use opencv::core::{CV_8UC1, CV_32FC1, Mat, Point2f, Scalar, Size, Vector};
use opencv::imgproc;
use opencv::prelude::*;

use crate::grid::GridError;
use crate::views::{ViewConfig, Window};

/// The count image is upsampled by this factor before OpenCV looks at it.
pub const UPSAMPLE: i32 = 2;

/// How checkerboard views are found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CheckerConfig {
    /// Window length, µs (several flicker periods: a 30 Hz screen toggles 6 times in 200 ms).
    pub window_us: i64,
    /// Windows whose corners all agree within this many pixels belong to one still view.
    pub still_px: f64,
    /// A view needs at least this many agreeing windows.
    pub min_windows: usize,
}

impl Default for CheckerConfig {
    fn default() -> Self {
        CheckerConfig {
            window_us: 150_000,
            still_px: 1.0,
            min_windows: 2,
        }
    }
}

impl CheckerConfig {
    /// As a [`ViewConfig`] for [`crate::views::still_views`].
    pub fn view_config(&self) -> ViewConfig {
        ViewConfig {
            window_us: self.window_us,
            still_px: self.still_px,
            min_windows: self.min_windows,
            ..ViewConfig::default()
        }
    }
}

/// Events per pixel of `events` on a `width` x `height` sensor, row-major.
pub fn count_image(events: &[Event], width: u16, height: u16) -> Vec<u32> {
    let mut img = vec![0u32; width as usize * height as usize];
    for e in events {
        if e.x < width && e.y < height {
            let i = e.y as usize * width as usize + e.x as usize;
            img[i] = img[i].saturating_add(1);
        }
    }
    img
}

fn cv_err(call: &str) -> impl Fn(opencv::Error) -> GridError + '_ {
    move |e| GridError::Corners(format!("OpenCV {call}: {}", e.message))
}

/// The inverted, normalised and upsampled (bilinear) 8-bit picture OpenCV searches.
fn prepared(counts: &[u32], width: u16, height: u16) -> Result<Mat, GridError> {
    let (w, h) = (width as i32, height as i32);
    // Normalise so a typical white-square pixel is full scale: the median of the pixels
    // with at least 30 % of the 99th percentile's events (hot pixels and noise do not set
    // the scale).
    let mut lit: Vec<u32> = counts.iter().copied().filter(|&c| c > 0).collect();
    if lit.len() < 16 {
        return Err(GridError::Corners("no events".into()));
    }
    lit.sort_unstable();
    let p99 = lit[(lit.len() - 1) * 99 / 100] as f64;
    let bright: Vec<u32> = lit
        .iter()
        .copied()
        .filter(|&c| c as f64 >= 0.3 * p99)
        .collect();
    let top = bright[bright.len() / 2].max(1) as f32;
    let mut small =
        Mat::new_rows_cols_with_default(h, w, CV_32FC1, Scalar::all(0.0)).map_err(cv_err("Mat"))?;
    for y in 0..h {
        for x in 0..w {
            let c = counts[(y * w + x) as usize] as f32;
            *small.at_2d_mut::<f32>(y, x).map_err(cv_err("Mat::at"))? =
                255.0 * (1.0 - (c / top).min(1.0));
        }
    }
    let mut big = Mat::default();
    imgproc::resize(
        &small,
        &mut big,
        Size::new(w * UPSAMPLE, h * UPSAMPLE),
        0.0,
        0.0,
        imgproc::INTER_LINEAR,
    )
    .map_err(cv_err("resize"))?;
    let mut img8 = Mat::default();
    big.convert_to(&mut img8, CV_8UC1, 1.0, 0.0)
        .map_err(cv_err("convertTo"))?;
    Ok(img8)
}

/// The board's inner corners in a count image, row-major (`rows` lines of `cols`), in sensor
/// pixel coordinates; node (0, 0) is the end of the grid nearest the image's top-left.
pub fn find_corners(
    counts: &[u32],
    width: u16,
    height: u16,
    board: &Checkerboard,
) -> Result<Vec<Vector2<f64>>, GridError> {
    let img8 = prepared(counts, width, height)?;
    let pattern = Size::new(board.cols as i32, board.rows as i32);
    let mut corners = Vector::<Point2f>::new();
    let found = calib3d::find_chessboard_corners_sb(
        &img8,
        pattern,
        &mut corners,
        calib3d::CALIB_CB_ACCURACY,
    )
    .map_err(cv_err("findChessboardCornersSB"))?;
    let want = (board.rows * board.cols) as usize;
    if !found || corners.len() != want {
        return Err(GridError::Corners(format!(
            "findChessboardCornersSB found no {} x {} inner corners",
            board.cols, board.rows
        )));
    }
    // Upsampled pixel centres: x_small = (x_big + 0.5) / s - 0.5.
    let s = UPSAMPLE as f64;
    let mut pts: Vec<Vector2<f64>> = corners
        .iter()
        .map(|p| Vector2::new((p.x as f64 + 0.5) / s - 0.5, (p.y as f64 + 0.5) / s - 0.5))
        .collect();
    orient(&mut pts, board.rows as usize, board.cols as usize);
    let spacing = (pts[1] - pts[0]).norm();
    if spacing.is_nan() || spacing < 3.0 {
        return Err(GridError::TooClose(spacing));
    }
    Ok(pts)
}

/// OpenCV's order is row-major but may start at any corner and run either way round: the
/// rows are put in the order that keeps the board's handedness (column axis × row axis
/// positive in image coordinates, y down, as for a board seen from its front), then node
/// (0, 0) is made the end nearest the image's top-left (a 180° turn of the board is the only
/// ambiguity left for a grid with `rows ≠ cols`; both choices give the same intrinsics).
fn orient(pts: &mut [Vector2<f64>], rows: usize, cols: usize) {
    let at = |p: &[Vector2<f64>], r: usize, c: usize| p[r * cols + c];
    let across = at(pts, 0, cols - 1) - at(pts, 0, 0);
    let down = at(pts, rows - 1, 0) - at(pts, 0, 0);
    if across.x * down.y - across.y * down.x < 0.0 {
        let copy = pts.to_vec();
        for r in 0..rows {
            for c in 0..cols {
                pts[r * cols + c] = copy[(rows - 1 - r) * cols + c];
            }
        }
    }
    let (first, last) = (pts[0], pts[rows * cols - 1]);
    if last.x + last.y < first.x + first.y {
        pts.reverse();
    }
}

/// Streaming checkerboard detection: one [`Window`] per `window_us` of stream.
#[derive(Clone, Debug)]
pub struct CheckerDetector {
    board: Checkerboard,
    width: u16,
    height: u16,
    window_us: i64,
    start_us: Option<i64>,
    counts: Vec<u32>,
    events: u64,
}

impl CheckerDetector {
    /// A detector for `board` on a `width` x `height` sensor.
    pub fn new(width: u16, height: u16, board: &Checkerboard, config: &CheckerConfig) -> Self {
        CheckerDetector {
            board: *board,
            width,
            height,
            window_us: config.window_us.max(1),
            start_us: None,
            counts: vec![0; width as usize * height as usize],
            events: 0,
        }
    }

    fn close(&mut self, out: &mut Vec<Window>) {
        let Some(start_us) = self.start_us else {
            return;
        };
        let grid = find_corners(&self.counts, self.width, self.height, &self.board);
        let image = if grid.is_ok() {
            (0..self.counts.len() as u32)
                .filter(|&i| self.counts[i as usize] > 0)
                .map(|i| (i, self.counts[i as usize]))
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
        self.counts.iter_mut().for_each(|c| *c = 0);
        self.events = 0;
        self.start_us = Some(start_us + self.window_us);
    }

    /// Feeds `events` (time-ordered); completed windows are appended to `out`.
    pub fn push(&mut self, events: &[Event], out: &mut Vec<Window>) {
        let w = self.width as usize;
        for e in events {
            let start = *self.start_us.get_or_insert(e.t_us);
            if e.t_us >= start + self.window_us {
                self.close(out);
                // Skip empty windows of a gap in one step.
                let s = self.start_us.unwrap_or(e.t_us);
                if e.t_us >= s + self.window_us {
                    let k = (e.t_us - s) / self.window_us;
                    self.start_us = Some(s + k * self.window_us);
                }
            }
            if e.x < self.width && e.y < self.height {
                let i = e.y as usize * w + e.x as usize;
                self.counts[i] = self.counts[i].saturating_add(1);
            }
            self.events += 1;
        }
    }

    /// Closes the last window if it is at least half as long as the others (a short tail
    /// makes a dim, noisy picture).
    pub fn finish(mut self, out: &mut Vec<Window>, last_us: i64) {
        if let Some(s) = self.start_us
            && self.events > 0
            && 2 * (last_us - s) >= self.window_us
        {
            self.close(out);
        }
    }
}

/// The checkerboard's corners as the object points of an LED-style board: an LED [`Board`]
/// with the checkerboard's rows, columns and spacing (so the calibration path is shared).
pub fn as_grid_board(board: &Checkerboard) -> Board {
    Board {
        rows: board.rows,
        cols: board.cols,
        spacing_m: board.square_m,
        blink_hz: board.flicker_hz.unwrap_or(30.0),
        marker: None,
        led_radius_m: board.square_m / 4.0,
        duty: 0.5,
    }
}
