//! Stereo calibration files: evade's own `calibration.yaml`, OpenCV FileStorage stereo YAML,
//! Kalibr `camchain.yaml` and ROS `camera_info` YAML. `evade calib` writes all four; the
//! runtime reads the first three through [`load`], which recognises them by content, and a
//! `left.yaml,right.yaml` pair of camera_info files through [`load_spec`].

pub mod evade;
pub mod kalibr;
pub mod opencv;
pub mod ros;

use std::path::Path;

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::CameraModel;
use crate::camera::{Rectification, StereoExtrinsics, stereo_rectify};
use crate::error::{Error, Result};
use crate::rig::Rig;

/// Reprojection errors of a calibration, pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RmsPx {
    /// Left camera's mono calibration.
    pub left: f64,
    /// Right camera's mono calibration.
    pub right: f64,
    /// The stereo calibration.
    pub stereo: f64,
}

/// A stereo calibration: both cameras, their extrinsics and what it was computed from.
#[derive(Clone, Debug, PartialEq)]
pub struct StereoCalibrationFile {
    /// The rig (cameras, extrinsics, body frame, gravity, safety radius).
    pub rig: Rig,
    /// Reprojection errors.
    pub rms_px: RmsPx,
    /// The board's name.
    pub board: String,
    /// View pairs used.
    pub views_used: usize,
    /// Essential matrix (`stereoCalibrate`'s `E`).
    pub e: Matrix3<f64>,
    /// Fundamental matrix.
    pub f: Matrix3<f64>,
}

impl StereoCalibrationFile {
    /// Bouguet rectification of the pair (OpenCV's `stereoRectify`).
    pub fn rectification(&self) -> Rectification {
        stereo_rectify(&self.rig.left, &self.rig.right, &self.rig.extrinsics)
    }
}

/// Which format a calibration file was in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CalibrationFormat {
    /// evade's `calibration.yaml` (or a rig file).
    Evade,
    /// OpenCV FileStorage stereo YAML.
    OpenCv,
    /// Kalibr `camchain.yaml`.
    Kalibr,
    /// A pair of ROS `camera_info` YAML files.
    RosCameraInfo,
}

/// Loads a stereo calibration named the way the CLI's `--calibration` takes it: one file
/// ([`load`]) or `left.yaml,right.yaml`, a pair of ROS `camera_info` files
/// ([`ros::read_pair`]).
pub fn load_spec(spec: &str) -> Result<(Rig, CalibrationFormat)> {
    if !Path::new(spec).exists()
        && let Some((l, r)) = spec.split_once(',')
    {
        let rig = ros::read_pair(Path::new(l.trim()), Path::new(r.trim()))?;
        return Ok((rig, CalibrationFormat::RosCameraInfo));
    }
    load(Path::new(spec))
}

/// Loads a stereo calibration from evade's `calibration.yaml` or a rig file, an OpenCV
/// FileStorage stereo YAML (K1, D1, K2, D2, R, T, image_width, image_height) or a Kalibr
/// `camchain.yaml`, recognised by content. Formats without a body frame, gravity or safety
/// radius get the rig defaults (body = left camera, gravity +y 9.81 m/s², 0.5 m).
pub fn load(path: &Path) -> Result<(Rig, CalibrationFormat)> {
    let text = crate::yaml::read_text(path)?;
    from_text(&text, path)
}

/// [`load`] on text already read; `path` names it in errors.
pub fn from_text(text: &str, path: &Path) -> Result<(Rig, CalibrationFormat)> {
    crate::yaml::check(text).map_err(|reason| Error::Config {
        path: path.into(),
        reason,
    })?;
    let head = text.trim_start();
    if head.starts_with("%YAML") || text.contains("!!opencv-matrix") || has_key(text, "K1") {
        return Ok((opencv::read(text, path)?, CalibrationFormat::OpenCv));
    }
    if has_key(text, "cam0") {
        return Ok((kalibr::read(text, path)?, CalibrationFormat::Kalibr));
    }
    if has_key(text, "rig") {
        return Ok((Rig::from_yaml(text, path)?, CalibrationFormat::Evade));
    }
    if has_key(text, "camera_matrix") && has_key(text, "projection_matrix") {
        return Err(Error::Config {
            path: path.into(),
            reason: "one ROS camera_info file is one camera: give the stereo pair as \
                     --calibration left.yaml,right.yaml"
                .into(),
        });
    }
    Err(Error::Config {
        path: path.into(),
        reason: "not a calibration: expected evade's calibration.yaml (key `rig`), an OpenCV \
                 stereo YAML (keys K1, D1, K2, D2, R, T) or a Kalibr camchain.yaml (key `cam0`)"
            .into(),
    })
}

/// Whether `key:` starts a line (a top-level YAML key).
fn has_key(text: &str, key: &str) -> bool {
    text.lines().any(|l| {
        l.strip_prefix(key)
            .is_some_and(|rest| rest.trim_start().starts_with(':'))
    })
}

/// The camera models and extrinsics as a rig with the default body frame, gravity and safety
/// radius.
pub(crate) fn rig_from_parts(
    name: &str,
    left: CameraModel,
    right: CameraModel,
    extrinsics: StereoExtrinsics,
    path: &Path,
) -> Result<Rig> {
    let mut rig = Rig::paper();
    rig.name = name.into();
    for (key, cam) in [("left", &left), ("right", &right)] {
        cam.validate().map_err(|reason| Error::Config {
            path: path.into(),
            reason: format!("{key} camera: {reason}"),
        })?;
    }
    if !extrinsics.t.iter().all(|v| v.is_finite()) || extrinsics.t.norm() < 1e-6 {
        return Err(Error::Config {
            path: path.into(),
            reason: "T: the baseline must be finite and non-zero".into(),
        });
    }
    if extrinsics.t.norm() > crate::rig::MAX_BASELINE_M {
        return Err(Error::Config {
            path: path.into(),
            reason: format!(
                "T: a baseline of {} m is implausible (at most {} m)",
                extrinsics.t.norm(),
                crate::rig::MAX_BASELINE_M
            ),
        });
    }
    rig.left = left;
    rig.right = right;
    rig.extrinsics = extrinsics;
    Ok(rig)
}

/// A number as OpenCV's FileStorage writes a double (`1.2900000000000000e+02`, zero as `0.`).
pub(crate) fn cv_float(v: f64) -> String {
    if v == 0.0 {
        return "0.".into();
    }
    let s = format!("{v:.16e}");
    match s.split_once('e') {
        Some((m, e)) => {
            let (sign, digits) = e.strip_prefix('-').map_or(("+", e), |d| ("-", d));
            format!("{m}e{sign}{digits:0>2}")
        }
        None => s,
    }
}

/// A finite float that Python reads as a float (Kalibr, ROS): `129.0`, not `129`; `1.0e-5`,
/// not `1e-5`; `1.5e+16`, not `1.5e16`. PyYAML (YAML 1.1) takes a plain scalar for a float
/// only with a dot in the mantissa and a signed exponent; anything else is a string. This is
/// why the Kalibr and ROS writers are not serde_yaml, whose floats are ryu's shortest form
/// (`1e-5`).
pub(crate) fn py_float(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains(['N', 'i']) {
        return s;
    }
    let (mantissa, exponent) = match s.split_once('e') {
        Some((m, e)) => (m, Some(e)),
        None => (s.as_str(), None),
    };
    let mut out = mantissa.to_string();
    if !out.contains('.') {
        out.push_str(".0");
    }
    if let Some(e) = exponent {
        out.push('e');
        if !e.starts_with('-') {
            out.push('+');
        }
        out.push_str(e);
    }
    out
}

/// Reads a numeric sequence under `key` of a YAML mapping.
pub(crate) fn yaml_floats(
    v: &serde_yaml::Value,
    key: &str,
    n: Option<usize>,
    path: &Path,
) -> Result<Vec<f64>> {
    let bad = |reason: String| Error::Config {
        path: path.into(),
        reason: format!("{key}: {reason}"),
    };
    let seq = v
        .as_sequence()
        .ok_or_else(|| bad("expected a list of numbers".into()))?;
    let out = seq
        .iter()
        .map(|x| {
            x.as_f64()
                .filter(|f| f.is_finite())
                .ok_or_else(|| bad(format!("not a finite number: {x:?}")))
        })
        .collect::<Result<Vec<f64>>>()?;
    if let Some(n) = n
        && out.len() != n
    {
        return Err(bad(format!("expected {n} numbers, got {}", out.len())));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// PyYAML's (YAML 1.1) float rule for a plain decimal scalar:
    /// `[-+]?[0-9][0-9_]*\.[0-9_]*([eE][-+][0-9]+)?`.
    fn pyyaml_reads_a_float(s: &str) -> bool {
        let s = s.strip_prefix(['-', '+']).unwrap_or(s);
        let (mantissa, exponent) = match s.split_once(['e', 'E']) {
            Some((m, e)) => (m, Some(e)),
            None => (s, None),
        };
        let Some((int, frac)) = mantissa.split_once('.') else {
            return false;
        };
        let digits = |t: &str| t.chars().all(|c| c.is_ascii_digit() || c == '_');
        let int_ok = int.starts_with(|c: char| c.is_ascii_digit()) && digits(int);
        let exp_ok = exponent.is_none_or(|e| {
            e.strip_prefix(['-', '+'])
                .is_some_and(|d| !d.is_empty() && d.chars().all(|c| c.is_ascii_digit()))
        });
        int_ok && digits(frac) && exp_ok
    }

    /// The bug: `1e-5` and `1.5e16` were written as such, which PyYAML (Kalibr, rospy) reads
    /// as strings.
    #[test]
    fn py_floats_are_floats_to_pyyaml_and_exact() {
        for v in [
            0.0,
            -0.0,
            1.0,
            129.0,
            -3.5,
            0.1,
            1e-5,
            -1e-5,
            1.2e-5,
            1.5e16,
            1e300,
            5e-324,
            0.000123,
            123456789.125,
            -2.2250738585072014e-308,
        ] {
            let s = py_float(v);
            assert!(pyyaml_reads_a_float(&s), "{v:?} written as {s}");
            let back: f64 = s.parse().expect("parses");
            assert_eq!(back.to_bits(), v.to_bits(), "{v:?} written as {s}");
        }
        assert_eq!(py_float(1e-5), "1.0e-5");
        assert_eq!(py_float(1.5e16), "1.5e+16");
        assert!(!pyyaml_reads_a_float("1e-5") && !pyyaml_reads_a_float("129"));
    }
}
