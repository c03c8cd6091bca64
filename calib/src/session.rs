//! A whole calibration: recordings in, a [`StereoOutcome`] (or [`MonoOutcome`]) out, with
//! every view's fate recorded for the report.

use std::collections::BTreeMap;

use evade_rigs::recording::EventReader;
use evade_rigs::{Board, EventBatch};
use nalgebra::Vector2;
use serde::Serialize;

use crate::calibrate::{
    CalibError, LensModel, MonoCalibration, StereoCalibration, calibrate_mono, calibrate_stereo,
};
use crate::views::{View, ViewConfig, Window, WindowDetector, pair, still_views};

/// How a calibration is run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// View detection.
    pub view: ViewConfig,
    /// The lens model: OpenCV flags (`CALIB_FIX_K3` by default) and the choice of the
    /// tangential terms (kept when significant, by default).
    pub model: LensModel,
    /// After `stereoCalibrate` with fixed intrinsics, refine everything jointly.
    pub refine_jointly: bool,
    /// Calibrate from at most this many views (pairs), chosen to spread over image position,
    /// size and tilt ([`spread_subset`]); OpenCV's cost grows quickly with the view count.
    pub max_views: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            view: ViewConfig::default(),
            model: LensModel::default(),
            refine_jointly: true,
            max_views: 40,
        }
    }
}

/// What one camera's stream gave.
#[derive(Clone, Debug)]
pub struct CameraViews {
    /// Sensor size.
    pub size: (u16, u16),
    /// Events read.
    pub events: u64,
    /// Every window, in order.
    pub windows: Vec<Window>,
    /// The still views.
    pub views: Vec<View>,
}

impl CameraViews {
    /// Windows without a board, by reason.
    pub fn rejected_windows(&self) -> BTreeMap<&'static str, usize> {
        let mut m = BTreeMap::new();
        for w in &self.windows {
            if let Err(e) = &w.grid {
                *m.entry(e.kind()).or_insert(0) += 1;
            }
        }
        m
    }

    /// The accumulated events of view `v` (its windows summed), row-major.
    pub fn view_image(&self, v: &View) -> Vec<u32> {
        let mut img = vec![0u32; self.size.0 as usize * self.size.1 as usize];
        for w in &self.windows[v.first_window..(v.first_window + v.windows).min(self.windows.len())]
        {
            for &(i, c) in &w.image {
                if let Some(p) = img.get_mut(i as usize) {
                    *p = p.saturating_add(c);
                }
            }
        }
        img
    }
}

/// Reads `reader` to its end and finds the board's views; `progress` gets the bytes read so
/// far after each batch.
pub fn detect(
    reader: &mut dyn EventReader,
    size: (u16, u16),
    board: &Board,
    config: &ViewConfig,
    progress: &mut dyn FnMut(u64),
) -> evade_rigs::Result<CameraViews> {
    let mut det = WindowDetector::new(size.0, size.1, board, config);
    let mut windows = Vec::new();
    let mut batch = EventBatch::default();
    let mut events = 0u64;
    while reader.read_batch(&mut batch)? {
        events += batch.events.len() as u64;
        det.push(&batch.events, &mut windows);
        progress(reader.position());
    }
    det.finish(&mut windows);
    let views = still_views(&windows, config);
    Ok(CameraViews {
        size,
        events,
        windows,
        views,
    })
}

/// Finds the board's views in events already in memory (time-ordered).
pub fn detect_events(
    events: &[evade_rigs::Event],
    size: (u16, u16),
    board: &Board,
    config: &ViewConfig,
) -> CameraViews {
    let windows = crate::views::windows(events, size.0, size.1, board, config);
    let views = still_views(&windows, config);
    CameraViews {
        size,
        events: events.len() as u64,
        windows,
        views,
    }
}

/// What distinguishes one view from another for calibration: where the board is, how big
/// it looks and which way it is tilted (ratios of opposite edge lengths of the grid).
fn view_features(points: &[Vector2<f64>], rows: usize, cols: usize, size: (u16, u16)) -> [f64; 5] {
    let n = points.len().max(1) as f64;
    let c = points.iter().fold(Vector2::zeros(), |a, p| a + p) / n;
    let spread = (points.iter().map(|p| (p - c).norm_squared()).sum::<f64>() / n).sqrt();
    let at = |r: usize, k: usize| points.get(r * cols + k).copied().unwrap_or(c);
    let edge = |a: Vector2<f64>, b: Vector2<f64>| (a - b).norm().max(1e-6);
    let (last_r, last_c) = (rows.saturating_sub(1), cols.saturating_sub(1));
    let horizontal = (edge(at(0, 0), at(0, last_c)) / edge(at(last_r, 0), at(last_r, last_c))).ln();
    let vertical = (edge(at(0, 0), at(last_r, 0)) / edge(at(0, last_c), at(last_r, last_c))).ln();
    let w = size.0.max(1) as f64;
    [
        c.x / w,
        c.y / size.1.max(1) as f64,
        2.0 * spread / w,
        horizontal,
        vertical,
    ]
}

/// Picks at most `max` of `views` (indices, in order) by farthest-point sampling of
/// `view_features` (centre, size and edge-length ratios), starting from the view nearest the mean: positions, sizes and tilts as
/// different as the sweep allows.
pub fn spread_subset(
    views: &[&[Vector2<f64>]],
    rows: usize,
    cols: usize,
    size: (u16, u16),
    max: usize,
) -> Vec<usize> {
    if views.len() <= max {
        return (0..views.len()).collect();
    }
    let f: Vec<[f64; 5]> = views
        .iter()
        .map(|v| view_features(v, rows, cols, size))
        .collect();
    let mean = f.iter().fold([0.0; 5], |mut a, x| {
        for k in 0..5 {
            a[k] += x[k] / f.len() as f64;
        }
        a
    });
    let d2 =
        |a: &[f64; 5], b: &[f64; 5]| a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>();
    let first = (0..f.len())
        .min_by(|&i, &j| d2(&f[i], &mean).total_cmp(&d2(&f[j], &mean)))
        .unwrap_or(0);
    let mut chosen = vec![first];
    let mut nearest: Vec<f64> = f.iter().map(|x| d2(x, &f[first])).collect();
    while chosen.len() < max {
        let Some(next) = (0..f.len())
            .filter(|i| !chosen.contains(i))
            .max_by(|&i, &j| nearest[i].total_cmp(&nearest[j]))
        else {
            break;
        };
        chosen.push(next);
        for (i, x) in f.iter().enumerate() {
            nearest[i] = nearest[i].min(d2(x, &f[next]));
        }
    }
    chosen.sort_unstable();
    chosen
}

/// Why a view was not used.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RejectedView {
    /// `left`, `right` or `mono`.
    pub camera: &'static str,
    /// The view's index in its camera's list.
    pub view: usize,
    /// Start, µs.
    pub start_us: i64,
    /// End, µs.
    pub end_us: i64,
    /// Why.
    pub reason: String,
}

/// A stereo calibration and how it went.
#[derive(Clone, Debug)]
pub struct StereoOutcome {
    /// Both cameras' views.
    pub cameras: [CameraViews; 2],
    /// The calibration.
    pub calibration: StereoCalibration,
    /// Pairs found (before outlier rejection).
    pub pairs_found: usize,
    /// Views not used, with reasons.
    pub rejected: Vec<RejectedView>,
}

const NAMES: [&str; 2] = ["left", "right"];

fn rejections(
    camera: &'static str,
    views: &[View],
    mono: Option<&MonoCalibration>,
    paired: &[bool],
) -> Vec<RejectedView> {
    let mut out = Vec::new();
    for (i, v) in views.iter().enumerate() {
        let outlier = mono.and_then(|m| m.rejected.iter().find(|r| r.0 == i));
        let reason = if let Some((_, e)) = outlier {
            format!("reprojection error {e:.3} px above mean + 2σ")
        } else if !paired.get(i).copied().unwrap_or(true) {
            "no view of the other camera at the same time".to_string()
        } else {
            continue;
        };
        out.push(RejectedView {
            camera,
            view: i,
            start_us: v.start_us,
            end_us: v.end_us,
            reason,
        });
    }
    out
}

/// Calibrates a stereo rig from both cameras' views.
pub fn calibrate_views(
    left: CameraViews,
    right: CameraViews,
    board: &Board,
    options: &Options,
) -> Result<StereoOutcome, CalibError> {
    let all_pairs = pair(&left.views, &right.views);
    let lp: Vec<&[Vector2<f64>]> = all_pairs
        .iter()
        .map(|p| &left.views[p.0].points[..])
        .collect();
    let keep = spread_subset(
        &lp,
        board.rows as usize,
        board.cols as usize,
        left.size,
        options.max_views,
    );
    let pairs: Vec<(usize, usize)> = keep.iter().map(|&k| all_pairs[k]).collect();
    let (in_l, in_r): (Vec<usize>, Vec<usize>) = pairs.iter().copied().unzip();
    // Both cameras are calibrated from the chosen pairs' views, then indices are mapped back.
    let lv: Vec<_> = in_l.iter().map(|&i| left.views[i].points.clone()).collect();
    let rv: Vec<_> = in_r
        .iter()
        .map(|&j| right.views[j].points.clone())
        .collect();
    let local: Vec<(usize, usize)> = (0..pairs.len()).map(|k| (k, k)).collect();
    let mut calibration = calibrate_stereo(
        &lv,
        &rv,
        &local,
        board,
        [left.size, right.size],
        options.model,
        options.refine_jointly,
    )?;
    for (mono, map) in [
        (&mut calibration.left, &in_l),
        (&mut calibration.right, &in_r),
    ] {
        for v in mono.per_view_px.iter_mut().chain(mono.rejected.iter_mut()) {
            v.0 = map[v.0];
        }
    }
    calibration.pairs = calibration
        .pairs
        .iter()
        .map(|&(a, b)| (in_l[a], in_r[b]))
        .collect();
    let mut rejected = Vec::new();
    for (k, (cam, chosen)) in [(&left, &in_l), (&right, &in_r)].into_iter().enumerate() {
        for (i, v) in cam.views.iter().enumerate() {
            let paired = all_pairs
                .iter()
                .any(|p| if k == 0 { p.0 == i } else { p.1 == i });
            if paired && !chosen.contains(&i) {
                rejected.push(RejectedView {
                    camera: NAMES[k],
                    view: i,
                    start_us: v.start_us,
                    end_us: v.end_us,
                    reason: format!(
                        "not needed: {} better-spread views were kept (--max-views)",
                        options.max_views
                    ),
                });
            }
        }
    }
    for (k, (cam, mono)) in [(&left, &calibration.left), (&right, &calibration.right)]
        .into_iter()
        .enumerate()
    {
        let mut paired = vec![false; cam.views.len()];
        for p in &all_pairs {
            paired[if k == 0 { p.0 } else { p.1 }] = true;
        }
        rejected.extend(rejections(NAMES[k], &cam.views, Some(mono), &paired));
    }
    Ok(StereoOutcome {
        cameras: [left, right],
        pairs_found: all_pairs.len(),
        calibration,
        rejected,
    })
}

/// A mono calibration and how it went.
#[derive(Clone, Debug)]
pub struct MonoOutcome {
    /// The camera's views.
    pub camera: CameraViews,
    /// The calibration.
    pub calibration: MonoCalibration,
    /// Views not used.
    pub rejected: Vec<RejectedView>,
}

/// Calibrates one camera from its views.
pub fn calibrate_mono_views(
    camera: CameraViews,
    board: &Board,
    options: &Options,
) -> Result<MonoOutcome, CalibError> {
    let all: Vec<&[Vector2<f64>]> = camera.views.iter().map(|v| &v.points[..]).collect();
    let keep = spread_subset(
        &all,
        board.rows as usize,
        board.cols as usize,
        camera.size,
        options.max_views,
    );
    let v: Vec<_> = keep
        .iter()
        .map(|&i| camera.views[i].points.clone())
        .collect();
    let mut calibration = calibrate_mono(&v, board, camera.size, options.model)?;
    for x in calibration
        .per_view_px
        .iter_mut()
        .chain(calibration.rejected.iter_mut())
    {
        x.0 = keep[x.0];
    }
    let rejected = rejections("mono", &camera.views, Some(&calibration), &[]);
    Ok(MonoOutcome {
        camera,
        calibration,
        rejected,
    })
}

/// Reads a recording of a checkerboard on a flickering screen to its end and finds its still
/// views: corners per window, runs of agreeing windows, each view's corners then found again
/// on the summed count image of its windows.
pub fn detect_checker(
    reader: &mut dyn EventReader,
    size: (u16, u16),
    board: &evade_rigs::board::Checkerboard,
    config: &crate::checker::CheckerConfig,
    progress: &mut dyn FnMut(u64),
) -> evade_rigs::Result<CameraViews> {
    use crate::checker::{CheckerDetector, find_corners};
    let mut det = CheckerDetector::new(size.0, size.1, board, config);
    let mut windows = Vec::new();
    let mut batch = EventBatch::default();
    let (mut events, mut last_us) = (0u64, i64::MIN);
    while reader.read_batch(&mut batch)? {
        events += batch.events.len() as u64;
        if let Some(e) = batch.events.last() {
            last_us = e.t_us;
        }
        det.push(&batch.events, &mut windows);
        progress(reader.position());
    }
    det.finish(&mut windows, last_us);
    let vc = config.view_config();
    let mut cam = CameraViews {
        size,
        events,
        windows,
        views: Vec::new(),
    };
    let mut views = still_views(&cam.windows, &vc);
    for v in &mut views {
        let sum = cam.view_image(v);
        if let Ok(p) = find_corners(&sum, size.0, size.1, board)
            && p.iter()
                .zip(&v.points)
                .all(|(a, b)| (a - b).norm() <= vc.still_px)
        {
            v.points = p;
        }
    }
    cam.views = views;
    Ok(cam)
}

impl CameraViews {
    /// The views of several recordings of one camera, as one set (windows and views in file
    /// order).
    pub fn concat(parts: Vec<CameraViews>) -> Option<CameraViews> {
        let mut it = parts.into_iter();
        let mut all = it.next()?;
        for p in it {
            let offset = all.windows.len();
            all.events += p.events;
            all.windows.extend(p.windows);
            all.views.extend(p.views.into_iter().map(|mut v| {
                v.first_window += offset;
                v
            }));
        }
        Some(all)
    }
}
