//! Kalibr's `camchain.yaml`: `cam0` and `cam1` with `camera_model: pinhole`, `intrinsics`
//! `[fu, fv, pu, pv]` (floats), `distortion_model: radtan` with exactly four
//! `distortion_coeffs` `[k1, k2, p1, p2]`, `resolution` `[width, height]`, `rostopic`, and for
//! `cam1` `T_cn_cnm1`, the 4x4 transform taking cam0 coordinates to cam1 coordinates.
//!
//! Written line by line rather than by serde_yaml: Kalibr reads with PyYAML (YAML 1.1), which
//! takes serde_yaml's float form `1e-5` for a string ([`super::py_float`] writes `1.0e-5`).
//! Read back with serde_yaml in `rigs/tests/calibration_files.rs`.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Vector3;

use super::{StereoCalibrationFile, py_float, rig_from_parts, yaml_floats};
use crate::camera::{CameraModel, Distortion, Intrinsics, StereoExtrinsics};
use crate::error::{Error, Result};
use crate::rig::{Rig, TransformFile};

fn list(v: &[f64]) -> String {
    let s: Vec<String> = v.iter().map(|&x| py_float(x)).collect();
    format!("[{}]", s.join(", "))
}

fn camera(out: &mut String, cam: &CameraModel, topic: &str) {
    let i = cam.intrinsics;
    let d = cam.distortion.to_array();
    let _ = writeln!(out, "  camera_model: pinhole");
    let _ = writeln!(out, "  distortion_coeffs: {}", list(&d[..4]));
    let _ = writeln!(out, "  distortion_model: radtan");
    let _ = writeln!(out, "  intrinsics: {}", list(&[i.fx, i.fy, i.cx, i.cy]));
    let _ = writeln!(out, "  resolution: [{}, {}]", cam.width, cam.height);
    let _ = writeln!(out, "  rostopic: {topic}");
}

/// The file's text. Kalibr's radtan model has no `k3`: a non-zero `k3` is dropped (evade
/// calibrates with `k3` fixed at zero by default).
pub fn write(cal: &StereoCalibrationFile) -> String {
    let rig = &cal.rig;
    let mut out = String::from("cam0:\n");
    let _ = writeln!(out, "  cam_overlaps: [1]");
    camera(&mut out, &rig.left, "/dvs_left/events");
    out.push_str("cam1:\n  T_cn_cnm1:\n");
    let m = rig.extrinsics.r.matrix();
    let t = rig.extrinsics.t;
    for i in 0..3 {
        let _ = writeln!(
            out,
            "  - {}",
            list(&[m[(i, 0)], m[(i, 1)], m[(i, 2)], t[i]])
        );
    }
    let _ = writeln!(out, "  - [0.0, 0.0, 0.0, 1.0]");
    let _ = writeln!(out, "  cam_overlaps: [0]");
    camera(&mut out, &rig.right, "/dvs_right/events");
    out
}

fn read_camera(doc: &serde_yaml::Value, key: &str, path: &Path) -> Result<CameraModel> {
    let bad = |reason: String| Error::Config {
        path: path.into(),
        reason: format!("{key}.{reason}"),
    };
    let node = doc.get(key).ok_or_else(|| Error::Config {
        path: path.into(),
        reason: format!("missing key {key}"),
    })?;
    let field = |f: &str| node.get(f).ok_or_else(|| bad(format!("{f}: missing")));
    let model = field("camera_model")?.as_str().unwrap_or_default();
    if model != "pinhole" {
        return Err(bad(format!(
            "camera_model: only pinhole is supported, got {model:?}"
        )));
    }
    let i = yaml_floats(
        field("intrinsics")?,
        &format!("{key}.intrinsics"),
        Some(4),
        path,
    )?;
    let res = yaml_floats(
        field("resolution")?,
        &format!("{key}.resolution"),
        Some(2),
        path,
    )?;
    if res
        .iter()
        .any(|&r| r < 1.0 || r > u16::MAX as f64 || r.fract() != 0.0)
    {
        return Err(bad("resolution: expected two positive integers".into()));
    }
    let dm = node
        .get("distortion_model")
        .and_then(|v| v.as_str())
        .unwrap_or("none");
    let distortion = match dm {
        "radtan" => {
            let d = yaml_floats(
                field("distortion_coeffs")?,
                &format!("{key}.distortion_coeffs"),
                Some(4),
                path,
            )?;
            Distortion::from_slice(&d).unwrap_or_default()
        }
        "none" => Distortion::default(),
        other => {
            return Err(bad(format!(
                "distortion_model: only radtan and none are supported, got {other:?}"
            )));
        }
    };
    Ok(CameraModel {
        width: res[0] as u16,
        height: res[1] as u16,
        intrinsics: Intrinsics {
            fx: i[0],
            fy: i[1],
            cx: i[2],
            cy: i[3],
        },
        distortion,
    })
}

/// Reads a Kalibr camera chain (its first two cameras).
pub fn read(text: &str, path: &Path) -> Result<Rig> {
    let doc: serde_yaml::Value = serde_yaml::from_str(text).map_err(|e| Error::Config {
        path: path.into(),
        reason: format!("not YAML: {e}"),
    })?;
    let left = read_camera(&doc, "cam0", path)?;
    let right = read_camera(&doc, "cam1", path)?;
    let t = doc
        .get("cam1")
        .and_then(|c| c.get("T_cn_cnm1"))
        .and_then(|t| t.as_sequence())
        .ok_or_else(|| Error::Config {
            path: path.into(),
            reason: "cam1.T_cn_cnm1: missing (a 4x4 list of rows)".into(),
        })?;
    if t.len() != 4 {
        return Err(Error::Config {
            path: path.into(),
            reason: format!("cam1.T_cn_cnm1: expected 4 rows, got {}", t.len()),
        });
    }
    let mut m = [[0.0; 4]; 4];
    for (i, row) in t.iter().enumerate() {
        let r = yaml_floats(row, &format!("cam1.T_cn_cnm1[{i}]"), Some(4), path)?;
        m[i].copy_from_slice(&r);
    }
    let bottom = m[3];
    if bottom
        .iter()
        .zip([0.0, 0.0, 0.0, 1.0])
        .any(|(a, b)| (a - b).abs() > 1e-9)
    {
        return Err(Error::Config {
            path: path.into(),
            reason: format!("cam1.T_cn_cnm1: the bottom row must be [0, 0, 0, 1], got {bottom:?}"),
        });
    }
    let tf = TransformFile {
        r: [
            [m[0][0], m[0][1], m[0][2]],
            [m[1][0], m[1][1], m[1][2]],
            [m[2][0], m[2][1], m[2][2]],
        ],
        t: [m[0][3], m[1][3], m[2][3]],
    };
    let r = tf.rotation().map_err(|reason| Error::Config {
        path: path.into(),
        reason: format!("cam1.T_cn_cnm1: {reason}"),
    })?;
    rig_from_parts(
        "kalibr",
        left,
        right,
        StereoExtrinsics {
            r,
            t: Vector3::from(tf.t),
        },
        path,
    )
}
