//! Everything `evade calib` writes into its output folder, each file atomically:
//! `calibration.yaml` (evade), `left.yaml`/`right.yaml` (ROS camera_info), `stereo.yaml`
//! (OpenCV FileStorage), `camchain.yaml` (Kalibr), `report.json`, and the pictures
//! `views_left`/`views_right` (detected LEDs over the accumulated events of a few views) and
//! `reprojection` (per-view RMS error), each as SVG and PNG. A mono calibration writes
//! `camera.yaml` (ROS, `R = I`, `P = [K|0]`), `report.json` and its pictures.

use std::path::{Path, PathBuf};

use evade_rigs::calibration::{self, RmsPx, StereoCalibrationFile, ros};
use evade_rigs::plot::{Figure, write_svg_png};
use evade_rigs::recording::AtomicFile;
use evade_rigs::{Board, CameraModel, Rig};
use nalgebra::Vector2;
use plotters::prelude::*;
use serde_json::{Value, json};

use crate::calibrate::{MonoCalibration, TangentialTest, view_reprojection};
use crate::session::{CameraViews, MonoOutcome, RejectedView, StereoOutcome};

/// A file could not be written.
#[derive(Debug, thiserror::Error)]
#[error("{}: {cause}", path.display())]
pub struct WriteError {
    /// The file or folder.
    pub path: PathBuf,
    /// Why.
    pub cause: String,
}

fn put(dir: &Path, name: &str, text: &str, written: &mut Vec<PathBuf>) -> Result<(), WriteError> {
    let path = dir.join(name);
    AtomicFile::write_all_to(&path, text.as_bytes()).map_err(|e| WriteError {
        path: path.clone(),
        cause: e.to_string(),
    })?;
    written.push(path);
    Ok(())
}

/// The calibrated rig: `base` (name, serials, body frame, gravity, safety radius) with the
/// calibrated cameras and extrinsics.
pub fn calibrated_rig(base: &Rig, outcome: &StereoOutcome) -> Rig {
    let c = &outcome.calibration;
    let mut rig = base.clone();
    rig.left = c.left.camera;
    rig.right = c.right.camera;
    rig.extrinsics = c.extrinsics;
    rig
}

fn camera_json(cam: &CameraModel) -> Value {
    let i = cam.intrinsics;
    json!({
        "resolution": [cam.width, cam.height],
        "intrinsics": [i.fx, i.fy, i.cx, i.cy],
        "distortion": cam.distortion.to_array(),
    })
}

fn per_view(views: &CameraViews, mono: &MonoCalibration) -> Vec<Value> {
    mono.per_view_px
        .iter()
        .map(|&(i, e)| {
            let v = &views.views[i];
            json!({"view": i, "start_us": v.start_us, "end_us": v.end_us, "rms_px": e})
        })
        .collect()
}

/// Standard deviations of the intrinsics (same layout as `camera_json`).
fn sigma_json(s: &crate::calibrate::IntrinsicSigma) -> Value {
    json!({
        "intrinsics": [s.fx, s.fy, s.cx, s.cy],
        "distortion": s.distortion,
    })
}

/// Whether the tangential terms are in the final model, the prior they were fitted under (if
/// any) and the test that chose or, with a prior, was only run (if one ran).
fn tangential_json(fitted: bool, test: Option<TangentialTest>, prior_sd: Option<f64>) -> Value {
    json!({
        "fitted": fitted,
        "prior_sd": prior_sd,
        "test": test.map(|t| json!({
            "coefficients": t.coefficients,
            "f_statistic": t.f_statistic,
            "p_value": t.p_value,
            "dof": t.dof,
            "keep_below_p": crate::calibrate::TANGENTIAL_P_VALUE,
        })),
    })
}

fn camera_report(views: &CameraViews, mono: &MonoCalibration) -> Value {
    json!({
        "events": views.events,
        "windows": views.windows.len(),
        "windows_rejected": views.rejected_windows(),
        "views_found": views.views.len(),
        "views_used": mono.per_view_px.len(),
        "rms_px": mono.rms_px,
        "camera": camera_json(&mono.camera),
        "sigma": sigma_json(&mono.sigma),
        "tangential": tangential_json(
            mono.flags & crate::calibrate::flags::ZERO_TANGENT_DIST == 0,
            mono.tangential_test,
            None,
        ),
        "per_view": per_view(views, mono),
    })
}

/// `report.json` of a stereo calibration.
pub fn stereo_report(outcome: &StereoOutcome, board_name: &str) -> Value {
    let c = &outcome.calibration;
    let [l, r] = &outcome.cameras;
    let rect = evade_rigs::camera::stereo_rectify(&c.left.camera, &c.right.camera, &c.extrinsics);
    json!({
        "mode": "stereo",
        "board": board_name,
        "views_found": outcome.pairs_found,
        "views_used": c.pairs.len(),
        "views_rejected": outcome.rejected,
        "rms_px": {"left": c.left.rms_px, "right": c.right.rms_px, "stereo": c.rms_px},
        "baseline_m": c.extrinsics.baseline_m(),
        "rotation_deg": c.extrinsics.r.angle().to_degrees(),
        "T_m": [c.extrinsics.t.x, c.extrinsics.t.y, c.extrinsics.t.z],
        "sigma": c.sigma.map(|s| json!({
            "rotation_rad": s.rotation_rad,
            "T_m": s.translation_m,
            "baseline_m": s.baseline_m,
        })),
        "rectified_f_px": rect.f_px,
        "tangential": tangential_json(
            c.left.flags & crate::calibrate::flags::ZERO_TANGENT_DIST == 0,
            c.tangential_test,
            c.tangential_prior_sd,
        ),
        "pairs": c.pairs,
        "per_view": {
            "left": per_view(l, &c.left),
            "right": per_view(r, &c.right),
            "stereo": c.per_pair_px.iter().zip(&c.pairs).map(|(e, p)| json!({"pair": p, "rms_px": e})).collect::<Vec<_>>(),
        },
        "left": camera_report(l, &c.left),
        "right": camera_report(r, &c.right),
    })
}

/// Creates `dir` and its parents.
fn create_dir(dir: &Path) -> Result<(), WriteError> {
    std::fs::create_dir_all(dir).map_err(|e| WriteError {
        path: dir.into(),
        cause: e.to_string(),
    })
}

/// Writes a stereo calibration's files into `dir`; returns what was written.
pub fn write_stereo(
    dir: &Path,
    outcome: &StereoOutcome,
    base_rig: &Rig,
    board: &Board,
    board_name: &str,
) -> Result<Vec<PathBuf>, WriteError> {
    create_dir(dir)?;
    let c = &outcome.calibration;
    let file = StereoCalibrationFile {
        rig: calibrated_rig(base_rig, outcome),
        rms_px: RmsPx {
            left: c.left.rms_px,
            right: c.right.rms_px,
            stereo: c.rms_px,
        },
        board: board_name.into(),
        views_used: c.pairs.len(),
        e: c.e,
        f: c.f,
    };
    let rect = file.rectification();
    let mut written = Vec::new();
    put(
        dir,
        "calibration.yaml",
        &calibration::evade::write(&file),
        &mut written,
    )?;
    for (name, cam, r, p) in [
        ("left", &file.rig.left, rect.r1, rect.p1()),
        ("right", &file.rig.right, rect.r2, rect.p2()),
    ] {
        let info = ros::CameraInfo {
            name: format!("dvs_{name}"),
            camera: *cam,
            rectification: r,
            projection: p,
        };
        put(
            dir,
            &format!("{name}.yaml"),
            &ros::write(&info),
            &mut written,
        )?;
    }
    put(
        dir,
        "stereo.yaml",
        &calibration::opencv::write(&file),
        &mut written,
    )?;
    put(
        dir,
        "camchain.yaml",
        &calibration::kalibr::write(&file),
        &mut written,
    )?;
    let report =
        serde_json::to_string_pretty(&stereo_report(outcome, board_name)).unwrap_or_default();
    put(dir, "report.json", &report, &mut written)?;
    let [l, r] = &outcome.cameras;
    for (name, views, mono) in [("left", l, &c.left), ("right", r, &c.right)] {
        written.extend(views_picture(dir, name, views, mono, board)?);
    }
    written.extend(reprojection_picture(
        dir,
        &[("left", &c.left), ("right", &c.right)],
    )?);
    Ok(written)
}

/// Writes a mono calibration's files into `dir`.
pub fn write_mono(
    dir: &Path,
    outcome: &MonoOutcome,
    board: &Board,
    board_name: &str,
) -> Result<Vec<PathBuf>, WriteError> {
    create_dir(dir)?;
    let c = &outcome.calibration;
    let mut written = Vec::new();
    put(
        dir,
        "camera.yaml",
        &ros::write(&ros::CameraInfo::mono("dvs", &c.camera)),
        &mut written,
    )?;
    let rejected: &[RejectedView] = &outcome.rejected;
    let report = json!({
        "mode": "mono",
        "board": board_name,
        "views_found": outcome.camera.views.len(),
        "views_used": c.per_view_px.len(),
        "views_rejected": rejected,
        "rms_px": {"mono": c.rms_px},
        "camera": camera_report(&outcome.camera, c),
    });
    put(
        dir,
        "report.json",
        &serde_json::to_string_pretty(&report).unwrap_or_default(),
        &mut written,
    )?;
    written.extend(views_picture(dir, "mono", &outcome.camera, c, board)?);
    written.extend(reprojection_picture(dir, &[("mono", c)])?);
    Ok(written)
}

/// One view's picture: its index, accumulated events, detected and reprojected LEDs.
type Panel = (usize, Vec<u32>, Vec<Vector2<f64>>, Vec<Vector2<f64>>);

/// Up to four used views: accumulated events (grey), detected LEDs (red crosses) and the
/// calibrated model's reprojection of the board (green circles).
struct ViewsFigure<'a> {
    name: &'a str,
    size: (u16, u16),
    panels: Vec<Panel>,
}

impl Figure for ViewsFigure<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
        text: bool,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let n = self.panels.len().max(1);
        let areas = root.split_evenly((1, n));
        let (w, h) = (self.size.0 as f64, self.size.1 as f64);
        for (area, (view, img, detected, reprojected)) in areas.iter().zip(&self.panels) {
            let caption = format!("{} view {view}", self.name);
            let mut b = ChartBuilder::on(area);
            b.margin(6);
            if text {
                b.caption(&caption, ("sans-serif", 16));
            }
            let mut chart = b
                .build_cartesian_2d(-0.5..w - 0.5, h - 0.5..-0.5)
                .map_err(e)?;
            let peak = img.iter().copied().max().unwrap_or(1).max(1) as f64;
            chart
                .draw_series(
                    img.iter()
                        .enumerate()
                        .filter(|(_, c)| **c > 0)
                        .map(|(i, &c)| {
                            let (x, y) = (
                                (i % self.size.0 as usize) as f64,
                                (i / self.size.0 as usize) as f64,
                            );
                            let g = (255.0 * (1.0 - (c as f64 / peak).sqrt())) as u8;
                            Rectangle::new(
                                [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)],
                                RGBColor(g, g, g).filled(),
                            )
                        }),
                )
                .map_err(e)?;
            chart
                .draw_series(
                    detected
                        .iter()
                        .map(|p| Cross::new((p.x, p.y), 3, RED.stroke_width(1))),
                )
                .map_err(e)?;
            chart
                .draw_series(
                    reprojected
                        .iter()
                        .map(|p| Circle::new((p.x, p.y), 4, GREEN.stroke_width(1))),
                )
                .map_err(e)?;
        }
        Ok(())
    }
}

fn views_picture(
    dir: &Path,
    name: &str,
    views: &CameraViews,
    mono: &MonoCalibration,
    board: &Board,
) -> Result<Vec<PathBuf>, WriteError> {
    let used = &mono.per_view_px;
    let step = (used.len() / 4).max(1);
    let panels = used
        .iter()
        .zip(&mono.poses)
        .step_by(step)
        .take(4)
        .map(|(&(i, _), pose)| {
            let v = &views.views[i];
            let reprojected = view_reprojection(&mono.camera, board, pose);
            (i, views.view_image(v), v.points.clone(), reprojected)
        })
        .collect();
    let fig = ViewsFigure {
        name,
        size: views.size,
        panels,
    };
    let files =
        write_svg_png(dir, &format!("views_{name}"), (1200, 340), &fig).map_err(|cause| {
            WriteError {
                path: dir.into(),
                cause,
            }
        })?;
    Ok(files.to_vec())
}

/// Per-view RMS reprojection error of each camera's used views.
struct ReprojectionFigure<'a> {
    cameras: Vec<(&'a str, Vec<(usize, f64)>)>,
}

impl Figure for ReprojectionFigure<'_> {
    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
        text: bool,
    ) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let n = self
            .cameras
            .iter()
            .map(|c| c.1.len())
            .max()
            .unwrap_or(1)
            .max(1);
        let top = self
            .cameras
            .iter()
            .flat_map(|c| c.1.iter().map(|v| v.1))
            .fold(0.05, f64::max)
            * 1.15;
        let mut b = ChartBuilder::on(&root);
        b.margin(10).x_label_area_size(36).y_label_area_size(56);
        if text {
            b.caption("Per-view reprojection error", ("sans-serif", 18));
        }
        let mut chart = b
            .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..top)
            .map_err(e)?;
        if text {
            chart
                .configure_mesh()
                .x_desc("used view")
                .y_desc("RMS error (px)")
                .draw()
                .map_err(e)?;
        }
        let colours = [RGBColor(31, 119, 180), RGBColor(255, 127, 14)];
        let k = self.cameras.len() as f64;
        for (c, (name, errs)) in self.cameras.iter().enumerate() {
            let colour = colours[c % 2];
            let w = 0.8 / k;
            let s = chart
                .draw_series(errs.iter().enumerate().map(|(j, &(_, v))| {
                    let x0 = j as f64 - 0.4 + c as f64 * w;
                    Rectangle::new([(x0, 0.0), (x0 + w, v)], colour.filled())
                }))
                .map_err(e)?;
            if text {
                s.label(*name).legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 10, y + 5)], colour.filled())
                });
            }
        }
        if text {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(e)?;
        }
        Ok(())
    }
}

fn reprojection_picture(
    dir: &Path,
    cameras: &[(&str, &MonoCalibration)],
) -> Result<Vec<PathBuf>, WriteError> {
    let fig = ReprojectionFigure {
        cameras: cameras
            .iter()
            .map(|(n, m)| (*n, m.per_view_px.clone()))
            .collect(),
    };
    let files =
        write_svg_png(dir, "reprojection", (900, 420), &fig).map_err(|cause| WriteError {
            path: dir.into(),
            cause,
        })?;
    Ok(files.to_vec())
}
