//! Rig files: the cameras of a stereo DVS rig, their extrinsics, the vehicle's body frame,
//! gravity and the safety radius. Written by `evade calib`, read by the simulator and the
//! runtime.
//!
//! ```yaml
//! rig:
//!   name: paper
//!   cameras:
//!     left:  {model: DVS128, serial: "0273", resolution: [128, 128],
//!             intrinsics: [129.0, 129.0, 63.5, 63.5], distortion: [0, 0, 0, 0, 0],
//!             timestamp_master: true}
//!     right: {model: DVS128, serial: "0272", resolution: [128, 128],
//!             intrinsics: [129.0, 129.0, 63.5, 63.5], distortion: [0, 0, 0, 0, 0]}
//!   extrinsics: {R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], T: [-0.12, 0, 0]}  # X_right = R X_left + T
//!   body_in_left: {R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], T: [0, 0, 0]}    # X_left = R X_body + T
//!   gravity_mps2: [0, 9.81, 0]                                              # in the left frame
//!   safety_radius_m: 0.5
//! ```
//! `body_in_left`, `gravity_mps2` and `safety_radius_m` are optional (defaults as shown).

use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::{CameraModel, Distortion, Intrinsics, StereoExtrinsics};
use crate::error::{Error, Result};

/// The longest stereo baseline accepted, m.
pub const MAX_BASELINE_M: f64 = 100.0;
/// The largest gravity magnitude accepted, m/s² (ten times Earth's).
pub const MAX_GRAVITY_MPS2: f64 = 100.0;
/// Standard gravity, m/s².
pub const STANDARD_GRAVITY_MPS2: f64 = 9.81;
/// The paper's safety radius, metres.
pub const DEFAULT_SAFETY_RADIUS_M: f64 = 0.5;

/// A rigid transform as it appears in files: `R` (3x3, row-major) and `T` (metres).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransformFile {
    /// Rotation matrix rows.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation.
    #[serde(rename = "T")]
    pub t: [f64; 3],
}

impl TransformFile {
    /// The identity.
    pub const IDENTITY: TransformFile = TransformFile {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0; 3],
    };

    /// From a rotation and a translation.
    pub fn new(r: &Rotation3<f64>, t: &Vector3<f64>) -> Self {
        let m = r.matrix();
        TransformFile {
            r: [
                [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
            ],
            t: [t.x, t.y, t.z],
        }
    }

    /// Checks that `R` is a rotation (orthonormal to 1e-6, determinant +1) and all is finite,
    /// and returns it.
    pub fn rotation(&self) -> std::result::Result<Rotation3<f64>, String> {
        let m = Matrix3::from_fn(|i, j| self.r[i][j]);
        if m.iter().chain(self.t.iter()).any(|v| !v.is_finite()) {
            return Err("R and T must be finite".into());
        }
        let err = (m.transpose() * m - Matrix3::identity()).abs().max();
        if err > 1e-6 || (m.determinant() - 1.0).abs() > 1e-6 {
            return Err(format!(
                "R is not a rotation matrix (|RᵀR - I| = {err:.2e}, det = {:.6})",
                m.determinant()
            ));
        }
        Ok(Rotation3::from_matrix_unchecked(m))
    }

    /// The translation.
    pub fn translation(&self) -> Vector3<f64> {
        Vector3::from(self.t)
    }
}

/// One camera in a rig file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraFile {
    /// Sensor model (`DVS128`).
    pub model: String,
    /// Serial number, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub serial: Option<String>,
    /// `[width, height]`.
    pub resolution: [u16; 2],
    /// `[fx, fy, cx, cy]`, pixels.
    pub intrinsics: [f64; 4],
    /// `[k1, k2, p1, p2, k3]` (four values: k3 = 0).
    pub distortion: Vec<f64>,
    /// Whether this camera is the timestamp master.
    #[serde(default)]
    pub timestamp_master: bool,
}

impl CameraFile {
    /// From a camera model.
    pub fn from_model(
        model: &str,
        serial: Option<String>,
        cam: &CameraModel,
        master: bool,
    ) -> Self {
        let i = cam.intrinsics;
        CameraFile {
            model: model.into(),
            serial,
            resolution: [cam.width, cam.height],
            intrinsics: [i.fx, i.fy, i.cx, i.cy],
            distortion: cam.distortion.to_array().to_vec(),
            timestamp_master: master,
        }
    }

    fn to_model(&self, key: &str) -> std::result::Result<CameraModel, String> {
        let distortion = Distortion::from_slice(&self.distortion).ok_or_else(|| {
            format!(
                "{key}.distortion: want 4 or 5 coefficients [k1, k2, p1, p2, k3], got {}",
                self.distortion.len()
            )
        })?;
        let [fx, fy, cx, cy] = self.intrinsics;
        let m = CameraModel {
            width: self.resolution[0],
            height: self.resolution[1],
            intrinsics: Intrinsics { fx, fy, cx, cy },
            distortion,
        };
        m.validate().map_err(|e| format!("{key}: {e}"))?;
        Ok(m)
    }
}

/// The cameras of a rig file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CamerasFile {
    /// The left camera (the reference frame).
    pub left: CameraFile,
    /// The right camera.
    pub right: CameraFile,
}

/// The `rig:` section of a rig file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSection {
    /// A name for messages.
    #[serde(default)]
    pub name: String,
    /// Both cameras.
    pub cameras: CamerasFile,
    /// `X_right = R X_left + T`.
    pub extrinsics: TransformFile,
    /// `X_left = R X_body + T`.
    #[serde(default = "identity", skip_serializing_if = "is_identity")]
    pub body_in_left: TransformFile,
    /// Gravity in the left camera frame, m/s².
    #[serde(default = "default_gravity")]
    pub gravity_mps2: [f64; 3],
    /// Radius of the safety sphere around the body origin, metres.
    #[serde(default = "default_safety")]
    pub safety_radius_m: f64,
}

fn identity() -> TransformFile {
    TransformFile::IDENTITY
}
fn is_identity(t: &TransformFile) -> bool {
    *t == TransformFile::IDENTITY
}
fn default_gravity() -> [f64; 3] {
    [0.0, STANDARD_GRAVITY_MPS2, 0.0]
}
fn default_safety() -> f64 {
    DEFAULT_SAFETY_RADIUS_M
}

/// A rig file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigFile {
    /// The rig.
    pub rig: RigSection,
    /// How the rig was calibrated (present in `evade calib`'s `calibration.yaml`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<crate::calibration::evade::CalibrationSection>,
}

/// A validated stereo rig.
#[derive(Clone, Debug, PartialEq)]
pub struct Rig {
    /// Name for messages.
    pub name: String,
    /// The left camera.
    pub left: CameraModel,
    /// The right camera.
    pub right: CameraModel,
    /// Serial numbers, if known.
    pub serials: [Option<String>; 2],
    /// Sensor model names.
    pub models: [String; 2],
    /// `X_right = R X_left + T`.
    pub extrinsics: StereoExtrinsics,
    /// Body frame in the left camera frame: `X_left = R X_body + T`.
    pub body_in_left: (Rotation3<f64>, Vector3<f64>),
    /// Gravity in the left camera frame, m/s².
    pub gravity_left_mps2: Vector3<f64>,
    /// Safety radius, metres.
    pub safety_radius_m: f64,
}

impl Rig {
    /// Parses and validates a rig file's text; `path` names it in errors.
    pub fn from_yaml(text: &str, path: &Path) -> Result<Self> {
        let config = |reason: String| Error::Config {
            path: path.into(),
            reason,
        };
        let file: RigFile = serde_yaml::from_str(text).map_err(|e| config(e.to_string()))?;
        let s = file.rig;
        let left = s
            .cameras
            .left
            .to_model("rig.cameras.left")
            .map_err(config)?;
        let right = s
            .cameras
            .right
            .to_model("rig.cameras.right")
            .map_err(config)?;
        let r = s
            .extrinsics
            .rotation()
            .map_err(|e| config(format!("rig.extrinsics: {e}")))?;
        let t = s.extrinsics.translation();
        if t.norm() < 1e-6 {
            return Err(config("rig.extrinsics.T: the baseline is zero".into()));
        }
        if t.norm().is_nan() || t.norm() > MAX_BASELINE_M {
            return Err(config(format!(
                "rig.extrinsics.T: a baseline of {} m is implausible (at most {MAX_BASELINE_M} m)",
                t.norm()
            )));
        }
        let body_r = s
            .body_in_left
            .rotation()
            .map_err(|e| config(format!("rig.body_in_left: {e}")))?;
        let g = Vector3::from(s.gravity_mps2);
        if !g.iter().all(|v| v.is_finite()) {
            return Err(config("rig.gravity_mps2: must be finite".into()));
        }
        if g.norm() > MAX_GRAVITY_MPS2 {
            return Err(config(format!(
                "rig.gravity_mps2: |g| = {} m/s² is implausible (at most {MAX_GRAVITY_MPS2})",
                g.norm()
            )));
        }
        if let Some(c) = &file.calibration {
            c.validate(&left)
                .map_err(|e| config(format!("calibration.{e}")))?;
        }
        if !(s.safety_radius_m.is_finite()
            && s.safety_radius_m > 0.0
            && s.safety_radius_m <= 1000.0)
        {
            return Err(config(format!(
                "rig.safety_radius_m: must be positive and at most 1000 m, got {}",
                s.safety_radius_m
            )));
        }
        if s.cameras.left.timestamp_master && s.cameras.right.timestamp_master {
            return Err(config(
                "rig.cameras: only one camera can be the timestamp master".into(),
            ));
        }
        Ok(Rig {
            name: s.name,
            left,
            right,
            serials: [
                s.cameras.left.serial.clone(),
                s.cameras.right.serial.clone(),
            ],
            models: [s.cameras.left.model.clone(), s.cameras.right.model.clone()],
            extrinsics: StereoExtrinsics { r, t },
            body_in_left: (body_r, s.body_in_left.translation()),
            gravity_left_mps2: g,
            safety_radius_m: s.safety_radius_m,
        })
    }

    /// Loads a rig file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::yaml::read_text(path)?;
        Self::from_yaml(&text, path)
    }

    /// The file form of this rig.
    pub fn to_file(&self) -> RigFile {
        RigFile {
            rig: RigSection {
                name: self.name.clone(),
                cameras: CamerasFile {
                    left: CameraFile::from_model(
                        &self.models[0],
                        self.serials[0].clone(),
                        &self.left,
                        true,
                    ),
                    right: CameraFile::from_model(
                        &self.models[1],
                        self.serials[1].clone(),
                        &self.right,
                        false,
                    ),
                },
                extrinsics: TransformFile::new(&self.extrinsics.r, &self.extrinsics.t),
                body_in_left: TransformFile::new(&self.body_in_left.0, &self.body_in_left.1),
                gravity_mps2: [
                    self.gravity_left_mps2.x,
                    self.gravity_left_mps2.y,
                    self.gravity_left_mps2.z,
                ],
                safety_radius_m: self.safety_radius_m,
            },
            calibration: None,
        }
    }

    /// The file form as YAML.
    pub fn to_yaml(&self) -> String {
        serde_yaml::to_string(&self.to_file()).unwrap_or_default()
    }

    /// The paper's rig: two DVS128 with f = 129 px (3.1 px of disparity at 5 m), principal
    /// point at the centre, a 12 cm baseline and no distortion.
    pub fn paper() -> Self {
        let cam = CameraModel::ideal(128, 128, 129.0);
        Rig {
            name: "paper".into(),
            left: cam,
            right: cam,
            serials: [None, None],
            models: ["DVS128".into(), "DVS128".into()],
            extrinsics: StereoExtrinsics {
                r: Rotation3::identity(),
                t: Vector3::new(-0.12, 0.0, 0.0),
            },
            body_in_left: (Rotation3::identity(), Vector3::zeros()),
            gravity_left_mps2: Vector3::new(0.0, STANDARD_GRAVITY_MPS2, 0.0),
            safety_radius_m: DEFAULT_SAFETY_RADIUS_M,
        }
    }

    /// A point in the left camera frame expressed in the right camera frame.
    pub fn left_to_right(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.extrinsics.r * p + self.extrinsics.t
    }

    /// A point in the body frame expressed in the left camera frame.
    pub fn body_to_left(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.body_in_left.0 * p + self.body_in_left.1
    }

    /// A point in the left camera frame expressed in the body frame.
    pub fn left_to_body(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.body_in_left.0.inverse() * (p - self.body_in_left.1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER: &str = include_str!("../catalog/paper-rig.yaml");

    #[test]
    fn catalog_paper_rig_loads_and_gives_3_1_px_at_5_m() {
        let rig = Rig::from_yaml(PAPER, Path::new("paper-rig.yaml")).expect("loads");
        let d = rig.left.intrinsics.fx * rig.extrinsics.baseline_m() / 5.0;
        assert!((d - 3.1).abs() < 0.05, "{d}");
        assert_eq!(rig.safety_radius_m, 0.5);
        assert_eq!(rig.gravity_left_mps2, Vector3::new(0.0, 9.81, 0.0));
    }

    #[test]
    fn yaml_round_trip() {
        let rig = Rig::paper();
        let back = Rig::from_yaml(&rig.to_yaml(), Path::new("x")).expect("round trip");
        assert_eq!(back, rig);
    }

    #[test]
    fn rejects_bad_files_with_key_and_reason() {
        let p = Path::new("bad.yaml");
        let e = |t: &str| Rig::from_yaml(t, p).expect_err("rejected").to_string();
        let msg = e(&PAPER.replace(
            "safety_radius_m: 0.5",
            "safety_radius_m: 0.5\n  colour: red",
        ));
        assert!(msg.contains("bad.yaml") && msg.contains("colour"), "{msg}");
        let msg = e(&PAPER.replacen("      intrinsics: [129.0, 129.0, 63.5, 63.5]\n", "", 1));
        assert!(msg.contains("intrinsics"), "{msg}");
        let msg = e(&PAPER.replace(
            "R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]",
            "R: [[1, 0, 0], [0, 2, 0], [0, 0, 1]]",
        ));
        assert!(
            msg.contains("rig.extrinsics") && msg.contains("not a rotation"),
            "{msg}"
        );
        let msg = e(&PAPER.replace("safety_radius_m: 0.5", "safety_radius_m: -1"));
        assert!(msg.contains("safety_radius_m"), "{msg}");
        let msg = e(&PAPER.replacen(
            "[129.0, 129.0, 63.5, 63.5]",
            "[-129.0, 129.0, 63.5, 63.5]",
            1,
        ));
        assert!(
            msg.contains("rig.cameras.left") && msg.contains("focal"),
            "{msg}"
        );
    }
}
