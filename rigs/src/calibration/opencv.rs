//! OpenCV FileStorage stereo YAML, as `cv::FileStorage` writes it: a `%YAML:1.0` line, `---`,
//! then `image_width`, `image_height`, `K1`, `D1`, `K2`, `D2`, `R`, `T`, `E`, `F`, `R1`, `R2`,
//! `P1`, `P2`, `Q` as `!!opencv-matrix` nodes (`rows`, `cols`, `dt: d`, `data`) and `rms`.
//! The reader also takes OpenCV's sample names `M1`/`M2` for the camera matrices.
//!
//! Written line by line rather than by serde_yaml, which can produce neither the `%YAML:1.0`
//! directive nor the `!!opencv-matrix` tags `cv::FileStorage` requires; OpenCV itself reads the
//! output in `calib/tests/files_vs_opencv.rs`.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::{StereoCalibrationFile, cv_float, rig_from_parts, yaml_floats};
use crate::camera::{CameraModel, Distortion, Intrinsics, StereoExtrinsics};
use crate::error::{Error, Result};
use crate::rig::Rig;

fn matrix(out: &mut String, name: &str, rows: usize, cols: usize, data: &[f64]) {
    let values: Vec<String> = data.iter().map(|&v| cv_float(v)).collect();
    let _ = writeln!(
        out,
        "{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {} ]",
        values.join(", ")
    );
}

fn m3(m: &Matrix3<f64>) -> Vec<f64> {
    (0..3)
        .flat_map(|i| (0..3).map(move |j| m[(i, j)]))
        .collect()
}

fn rows<const C: usize>(m: &[[f64; C]]) -> Vec<f64> {
    m.iter().flatten().copied().collect()
}

/// The file's text.
pub fn write(cal: &StereoCalibrationFile) -> String {
    let rig = &cal.rig;
    let rect = cal.rectification();
    let mut out = String::from("%YAML:1.0\n---\n");
    let _ = writeln!(out, "image_width: {}", rig.left.width);
    let _ = writeln!(out, "image_height: {}", rig.left.height);
    matrix(&mut out, "K1", 3, 3, &m3(&rig.left.intrinsics.matrix()));
    matrix(&mut out, "D1", 1, 5, &rig.left.distortion.to_array());
    matrix(&mut out, "K2", 3, 3, &m3(&rig.right.intrinsics.matrix()));
    matrix(&mut out, "D2", 1, 5, &rig.right.distortion.to_array());
    matrix(&mut out, "R", 3, 3, &m3(rig.extrinsics.r.matrix()));
    let t = rig.extrinsics.t;
    matrix(&mut out, "T", 3, 1, &[t.x, t.y, t.z]);
    matrix(&mut out, "E", 3, 3, &m3(&cal.e));
    matrix(&mut out, "F", 3, 3, &m3(&cal.f));
    matrix(&mut out, "R1", 3, 3, &m3(&rect.r1));
    matrix(&mut out, "R2", 3, 3, &m3(&rect.r2));
    matrix(&mut out, "P1", 3, 4, &rows(&rect.p1()));
    matrix(&mut out, "P2", 3, 4, &rows(&rect.p2()));
    matrix(&mut out, "Q", 4, 4, &rows(&rect.q()));
    let _ = writeln!(out, "rms: {}", cv_float(cal.rms_px.stereo));
    out
}

/// Parses a FileStorage YAML into a generic value: the `%YAML:1.x` directive and the
/// `!!opencv-matrix` tags, which generic YAML parsers reject, are dropped first.
fn parse(text: &str, path: &Path) -> Result<serde_yaml::Value> {
    let body: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("%YAML"))
        .map(|l| l.replace("!!opencv-matrix", ""))
        .collect::<Vec<_>>()
        .join("\n");
    serde_yaml::from_str(&body).map_err(|e| Error::Config {
        path: path.into(),
        reason: format!("not OpenCV FileStorage YAML: {e}"),
    })
}

fn mat(doc: &serde_yaml::Value, keys: &[&str], path: &Path) -> Result<(usize, usize, Vec<f64>)> {
    let (key, node) = keys
        .iter()
        .find_map(|k| doc.get(*k).map(|n| (*k, n)))
        .ok_or_else(|| Error::Config {
            path: path.into(),
            reason: format!("missing key {}", keys.join(" or ")),
        })?;
    let dim = |d: &str| {
        node.get(d)
            .and_then(|v| v.as_u64())
            .map(|v| v as usize)
            .ok_or_else(|| Error::Config {
                path: path.into(),
                reason: format!("{key}.{d}: missing or not an integer"),
            })
    };
    let (r, c) = (dim("rows")?, dim("cols")?);
    let data = node.get("data").ok_or_else(|| Error::Config {
        path: path.into(),
        reason: format!("{key}.data: missing"),
    })?;
    let v = yaml_floats(data, &format!("{key}.data"), Some(r * c), path)?;
    Ok((r, c, v))
}

fn camera(
    doc: &serde_yaml::Value,
    k: &[&str],
    d: &str,
    size: (u16, u16),
    path: &Path,
) -> Result<CameraModel> {
    let (r, c, kv) = mat(doc, k, path)?;
    if (r, c) != (3, 3) {
        return Err(Error::Config {
            path: path.into(),
            reason: format!("{}: expected 3x3, got {r}x{c}", k[0]),
        });
    }
    let (_, _, dv) = mat(doc, &[d], path)?;
    let distortion =
        Distortion::from_slice(&dv[..dv.len().min(5)]).ok_or_else(|| Error::Config {
            path: path.into(),
            reason: format!("{d}: want 4 or 5 coefficients, got {}", dv.len()),
        })?;
    if dv.len() > 5 && dv[5..].iter().any(|&x| x != 0.0) {
        return Err(Error::Config {
            path: path.into(),
            reason: format!("{d}: only the radtan model (k1, k2, p1, p2, k3) is supported"),
        });
    }
    Ok(CameraModel {
        width: size.0,
        height: size.1,
        intrinsics: Intrinsics {
            fx: kv[0],
            fy: kv[4],
            cx: kv[2],
            cy: kv[5],
        },
        distortion,
    })
}

/// Reads an OpenCV stereo calibration.
pub fn read(text: &str, path: &Path) -> Result<Rig> {
    let doc = parse(text, path)?;
    let dim = |k: &str| {
        doc.get(k)
            .and_then(|v| v.as_u64())
            .filter(|&v| v > 0 && v <= u16::MAX as u64)
            .map(|v| v as u16)
            .ok_or_else(|| Error::Config {
                path: path.into(),
                reason: format!("{k}: missing or not a positive integer"),
            })
    };
    let size = (dim("image_width")?, dim("image_height")?);
    let left = camera(&doc, &["K1", "M1", "cameraMatrix1"], "D1", size, path)?;
    let right = camera(&doc, &["K2", "M2", "cameraMatrix2"], "D2", size, path)?;
    let (_, _, r) = mat(&doc, &["R"], path)?;
    let (_, _, t) = mat(&doc, &["T"], path)?;
    if r.len() != 9 || t.len() != 3 {
        return Err(Error::Config {
            path: path.into(),
            reason: "R must be 3x3 and T 3x1".into(),
        });
    }
    let rm = Matrix3::from_row_slice(&r);
    let rot = crate::rig::TransformFile {
        r: [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]],
        t: [t[0], t[1], t[2]],
    }
    .rotation()
    .map_err(|reason| Error::Config {
        path: path.into(),
        reason: format!("R: {reason}"),
    })?;
    debug_assert!((rot.matrix() - rm).abs().max() < 1e-12);
    let rig = rig_from_parts(
        "opencv",
        left,
        right,
        StereoExtrinsics {
            r: Rotation3::from_matrix_unchecked(*rot.matrix()),
            t: Vector3::new(t[0], t[1], t[2]),
        },
        path,
    )?;
    // The optional stereoRectify outputs are not used, but a file that holds broken ones is
    // not trusted: all finite, R1 and R2 rotations.
    for (key, n) in [
        ("E", 9),
        ("F", 9),
        ("R1", 9),
        ("R2", 9),
        ("P1", 12),
        ("P2", 12),
        ("Q", 16),
    ] {
        if doc.get(key).is_none() {
            continue;
        }
        let (_, _, v) = mat(&doc, &[key], path)?;
        if v.len() != n {
            return Err(Error::Config {
                path: path.into(),
                reason: format!("{key}: expected {n} values, got {}", v.len()),
            });
        }
        if key.starts_with('R') {
            crate::rig::TransformFile {
                r: [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]],
                t: [0.0; 3],
            }
            .rotation()
            .map_err(|reason| Error::Config {
                path: path.into(),
                reason: format!("{key}: {reason}"),
            })?;
        }
    }
    Ok(rig)
}
