//! ROS `camera_info` YAML, as `camera_calibration_parsers` writes it: `image_width`,
//! `image_height`, `camera_name`, `camera_matrix`, `distortion_model: plumb_bob`,
//! `distortion_coefficients`, `rectification_matrix` and `projection_matrix`, each matrix as
//! `rows`, `cols` and a flow-sequence `data` (no `dt`, no tag).

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Matrix3;

use super::{py_float, yaml_floats};
use crate::camera::{CameraModel, Distortion, Intrinsics};
use crate::error::{Error, Result};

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

/// The file's text.
pub fn write(info: &CameraInfo) -> String {
    let c = &info.camera;
    let k = c.intrinsics.matrix();
    let mut out = String::new();
    let _ = writeln!(out, "image_width: {}", c.width);
    let _ = writeln!(out, "image_height: {}", c.height);
    let _ = writeln!(out, "camera_name: {}", info.name);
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
