//! ROS `camera_info` YAML, as `camera_calibration_parsers` writes it: `image_width`,
//! `image_height`, `camera_name`, `camera_matrix`, `distortion_model: plumb_bob`,
//! `distortion_coefficients`, `rectification_matrix` and `projection_matrix`, each matrix as
//! `rows`, `cols` and a flow-sequence `data` (no `dt`, no tag).
//!
//! A pair of them (as rpg_dvs_ros `dvs_calibration` and stereo datasets such as ESVO's and
//! MVSEC's ship them) is a stereo calibration: [`read_pair`]. The distortion model must be
//! `plumb_bob` (or `radtan`); `equidistant` (fisheye) and the others are refused by name,
//! never read as radtan.
//!
//! Written line by line rather than by serde_yaml: rospy reads with PyYAML (YAML 1.1), which
//! takes serde_yaml's float form `1e-5` for a string ([`super::py_float`] writes `1.0e-5`),
//! and `camera_calibration_parsers` writes flow sequences, which serde_yaml cannot. Read back
//! with serde_yaml in `rigs/tests/calibration_files.rs` and `rigs/tests/camera_info.rs`.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::{py_float, rig_from_parts, yaml_floats};
use crate::camera::{CameraModel, Distortion, Intrinsics, StereoExtrinsics};
use crate::error::{Error, Result};
use crate::rig::Rig;

/// One camera's `camera_info`: the camera, its rectification rotation and its 3x4 projection.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraInfo {
    /// `camera_name`.
    pub name: String,
    /// Intrinsics, distortion and size.
    pub camera: CameraModel,
    /// `rectification_matrix`.
    pub rectification: Matrix3<f64>,
    /// `projection_matrix`, row-major.
    pub projection: [[f64; 4]; 3],
}

impl CameraInfo {
    /// A mono calibration's info: `R = I`, `P = [K | 0]` (what ROS's calibrator writes).
    pub fn mono(name: &str, camera: &CameraModel) -> Self {
        let i = camera.intrinsics;
        CameraInfo {
            name: name.into(),
            camera: *camera,
            rectification: Matrix3::identity(),
            projection: [
                [i.fx, 0.0, i.cx, 0.0],
                [0.0, i.fy, i.cy, 0.0],
                [0.0, 0.0, 1.0, 0.0],
            ],
        }
    }
}

fn matrix(out: &mut String, name: &str, rows: usize, cols: usize, data: &[f64]) {
    let v: Vec<String> = data.iter().map(|&x| py_float(x)).collect();
    let _ = writeln!(
        out,
        "{name}:\n  rows: {rows}\n  cols: {cols}\n  data: [{}]",
        v.join(", ")
    );
}

/// `text` as one YAML scalar: serde_yaml quotes it where a plain scalar would be read as
/// something else (`a: b`, `#`, `yes`, `1.0`, a leading space), so any camera name reads back.
fn yaml_scalar(text: &str) -> String {
    serde_yaml::to_string(text)
        .map(|s| s.trim_end_matches('\n').to_string())
        .unwrap_or_else(|_| format!("{text:?}"))
}

/// The file's text.
pub fn write(info: &CameraInfo) -> String {
    let c = &info.camera;
    let k = c.intrinsics.matrix();
    let mut out = String::new();
    let _ = writeln!(out, "image_width: {}", c.width);
    let _ = writeln!(out, "image_height: {}", c.height);
    let _ = writeln!(out, "camera_name: {}", yaml_scalar(&info.name));
    let k9: Vec<f64> = (0..3)
        .flat_map(|i| (0..3).map(move |j| k[(i, j)]))
        .collect();
    matrix(&mut out, "camera_matrix", 3, 3, &k9);
    let _ = writeln!(out, "distortion_model: plumb_bob");
    matrix(
        &mut out,
        "distortion_coefficients",
        1,
        5,
        &c.distortion.to_array(),
    );
    let r = info.rectification;
    let r9: Vec<f64> = (0..3)
        .flat_map(|i| (0..3).map(move |j| r[(i, j)]))
        .collect();
    matrix(&mut out, "rectification_matrix", 3, 3, &r9);
    let p: Vec<f64> = info.projection.iter().flatten().copied().collect();
    matrix(&mut out, "projection_matrix", 3, 4, &p);
    out
}

/// Reads a `camera_info` YAML.
pub fn read(text: &str, path: &Path) -> Result<CameraInfo> {
    let doc: serde_yaml::Value = serde_yaml::from_str(text).map_err(|e| Error::Config {
        path: path.into(),
        reason: format!("not YAML: {e}"),
    })?;
    let get = |k: &str| {
        doc.get(k).ok_or_else(|| Error::Config {
            path: path.into(),
            reason: format!("missing key {k}"),
        })
    };
    let data = |k: &str, n: usize| -> Result<Vec<f64>> {
        let node = get(k)?.get("data").ok_or_else(|| Error::Config {
            path: path.into(),
            reason: format!("{k}.data: missing"),
        })?;
        yaml_floats(node, &format!("{k}.data"), Some(n), path)
    };
    let dim = |k: &str| -> Result<u16> {
        get(k)?
            .as_u64()
            .filter(|&v| v > 0 && v <= u16::MAX as u64)
            .map(|v| v as u16)
            .ok_or_else(|| Error::Config {
                path: path.into(),
                reason: format!("{k}: not a positive integer"),
            })
    };
    let k = data("camera_matrix", 9)?;
    let dnode = get("distortion_coefficients")?
        .get("data")
        .ok_or_else(|| Error::Config {
            path: path.into(),
            reason: "distortion_coefficients.data: missing".into(),
        })?;
    let d = yaml_floats(dnode, "distortion_coefficients.data", None, path)?;
    match doc.get("distortion_model").and_then(|v| v.as_str()) {
        None | Some("plumb_bob") | Some("radtan") => {}
        Some(other) => {
            return Err(Error::Config {
                path: path.into(),
                reason: format!(
                    "distortion_model: '{other}' is not supported (only plumb_bob, the \
                     radial-tangential model, is); it is refused rather than read as plumb_bob"
                ),
            });
        }
    }
    if d.len() > 5 && d[5..].iter().any(|&v| v != 0.0) {
        return Err(Error::Config {
            path: path.into(),
            reason: format!(
                "distortion_coefficients: {} coefficients; plumb_bob has at most 5",
                d.len()
            ),
        });
    }
    let r = data("rectification_matrix", 9)?;
    let p = data("projection_matrix", 12)?;
    Ok(CameraInfo {
        name: doc
            .get("camera_name")
            .and_then(|v| v.as_str())
            .unwrap_or("unknown")
            .into(),
        camera: CameraModel {
            width: dim("image_width")?,
            height: dim("image_height")?,
            intrinsics: Intrinsics {
                fx: k[0],
                fy: k[4],
                cx: k[2],
                cy: k[5],
            },
            distortion: Distortion::from_slice(&d[..d.len().min(5)]).unwrap_or_default(),
        },
        rectification: Matrix3::from_row_slice(&r),
        projection: [
            [p[0], p[1], p[2], p[3]],
            [p[4], p[5], p[6], p[7]],
            [p[8], p[9], p[10], p[11]],
        ],
    })
}

/// The nearest rotation to `m`, which must be one to within `tol` (files print 6 digits).
fn near_rotation(m: Matrix3<f64>, tol: f64, what: &str, path: &Path) -> Result<Rotation3<f64>> {
    let err = (m.transpose() * m - Matrix3::identity()).abs().max();
    if !m.iter().all(|v| v.is_finite()) || err > tol || m.determinant() <= 0.0 {
        return Err(Error::Config {
            path: path.into(),
            reason: format!("{what}: not a rotation matrix (|RᵀR - I| = {err:.2e})"),
        });
    }
    Ok(Rotation3::from_matrix_eps(
        &m,
        1e-12,
        100,
        Rotation3::identity(),
    ))
}

/// The `T_right_left` 3x4 (or 4x4) transform some camera_info files carry (ESVO, MVSEC): the
/// right camera frame from the left's, `x_right = R x_left + t`.
pub fn read_t_right_left(text: &str, path: &Path) -> Result<Option<StereoExtrinsics>> {
    let doc: serde_yaml::Value = serde_yaml::from_str(text).map_err(|e| Error::Config {
        path: path.into(),
        reason: format!("not YAML: {e}"),
    })?;
    let Some(node) = doc.get("T_right_left") else {
        return Ok(None);
    };
    let data = node.get("data").ok_or_else(|| Error::Config {
        path: path.into(),
        reason: "T_right_left.data: missing".into(),
    })?;
    let v = yaml_floats(data, "T_right_left.data", None, path)?;
    if v.len() != 12 && v.len() != 16 {
        return Err(Error::Config {
            path: path.into(),
            reason: format!(
                "T_right_left.data: {} numbers, expected 12 (3x4) or 16",
                v.len()
            ),
        });
    }
    let m = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
    let r = near_rotation(m, 1e-4, "T_right_left", path)?;
    Ok(Some(StereoExtrinsics {
        r,
        t: Vector3::new(v[3], v[7], v[11]),
    }))
}

/// The extrinsics a rectified pair's `R` and `P` imply: with `x_rect = R_i x_i` in both
/// cameras and the right projection's `P[0][3] = -f B` (and `P[1][3]` for a vertical rig), the
/// right rectified camera sits at `t_rect = (P[0][3] / P[0][0], P[1][3] / P[1][1], 0)`
/// from the left's, so `x_right = R_rᵀ (R_l x_left + t_rect)`.
pub fn extrinsics_from_rectification(
    left: &CameraInfo,
    right: &CameraInfo,
    path: &Path,
) -> Result<StereoExtrinsics> {
    let r1 = near_rotation(left.rectification, 1e-4, "left rectification_matrix", path)?;
    let r2 = near_rotation(
        right.rectification,
        1e-4,
        "right rectification_matrix",
        path,
    )?;
    let p = &right.projection;
    let pl = &left.projection;
    if p[0][0] <= 0.0 || p[1][1] <= 0.0 {
        return Err(Error::Config {
            path: path.into(),
            reason: "right projection_matrix: non-positive focal length".into(),
        });
    }
    let t_rect = Vector3::new(
        (p[0][3] - pl[0][3]) / p[0][0],
        (p[1][3] - pl[1][3]) / p[1][1],
        0.0,
    );
    Ok(StereoExtrinsics {
        r: r2.inverse() * r1,
        t: r2.inverse() * t_rect,
    })
}

/// A stereo calibration from a left and a right `camera_info` file. The extrinsics are the
/// files' `T_right_left` when present (both files must agree), otherwise those the
/// rectification and projection matrices imply ([`extrinsics_from_rectification`]).
pub fn read_pair(left: &Path, right: &Path) -> Result<Rig> {
    let text = |p: &Path| std::fs::read_to_string(p).map_err(|e| Error::io(p, e));
    let (lt, rt) = (text(left)?, text(right)?);
    let (li, ri) = (read(&lt, left)?, read(&rt, right)?);
    let (lx, rx) = (
        read_t_right_left(&lt, left)?,
        read_t_right_left(&rt, right)?,
    );
    let extrinsics = match (lx, rx) {
        (Some(a), Some(b)) => {
            let dr = (a.r.inverse() * b.r).angle();
            if dr > 1e-6 || (a.t - b.t).norm() > 1e-9 {
                return Err(Error::Config {
                    path: right.into(),
                    reason: format!(
                        "T_right_left differs from the one in {} ({:.3e} rad, {:.3e} m)",
                        left.display(),
                        dr,
                        (a.t - b.t).norm()
                    ),
                });
            }
            a
        }
        (Some(a), None) | (None, Some(a)) => a,
        (None, None) => extrinsics_from_rectification(&li, &ri, right)?,
    };
    rig_from_parts("camera_info", li.camera, ri.camera, extrinsics, right)
}
