//! evade's `calibration.yaml`: a rig file (see [`crate::rig`]) with a `calibration:` section
//! saying how it was obtained: the board, the views used, the reprojection errors, the image
//! size, `E`, `F` and the rectification (`R1`, `R2`, `P1`, `P2`, `Q`). Anything that reads a
//! rig file reads it; `evade run` takes it as `--calibration`.

use serde::{Deserialize, Serialize};

use super::{RmsPx, StereoCalibrationFile};
use crate::rig::RigFile;

/// The rectification as stored: OpenCV's `stereoRectify` outputs, row-major.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RectificationSection {
    /// Left rectifying rotation.
    #[serde(rename = "R1")]
    pub r1: [[f64; 3]; 3],
    /// Right rectifying rotation.
    #[serde(rename = "R2")]
    pub r2: [[f64; 3]; 3],
    /// Left projection.
    #[serde(rename = "P1")]
    pub p1: [[f64; 4]; 3],
    /// Right projection (`P2[0][3] = -f·b`).
    #[serde(rename = "P2")]
    pub p2: [[f64; 4]; 3],
    /// Disparity-to-depth matrix.
    #[serde(rename = "Q")]
    pub q: [[f64; 4]; 4],
}

/// How a calibration was obtained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSection {
    /// The board's name.
    pub board: String,
    /// View pairs used.
    pub views_used: usize,
    /// Reprojection errors, pixels.
    pub rms_px: RmsPx,
    /// `[width, height]`.
    pub image_size: [u16; 2],
    /// Essential matrix.
    #[serde(rename = "E")]
    pub e: [[f64; 3]; 3],
    /// Fundamental matrix.
    #[serde(rename = "F")]
    pub f: [[f64; 3]; 3],
    /// The rectification.
    pub rectification: RectificationSection,
}

impl CalibrationSection {
    /// Checks the stored values: all finite, `R1` and `R2` rotations, the image size the
    /// left camera's; the message starts with the key.
    pub fn validate(&self, left: &crate::camera::CameraModel) -> Result<(), String> {
        let r = &self.rectification;
        let finite = |name: &str, rows: &[&[f64]]| {
            if rows.iter().all(|row| row.iter().all(|v| v.is_finite())) {
                Ok(())
            } else {
                Err(format!("{name}: every value must be a finite number"))
            }
        };
        finite("E", &self.e.each_ref().map(|x| x.as_slice()))?;
        finite("F", &self.f.each_ref().map(|x| x.as_slice()))?;
        finite("rectification.P1", &r.p1.each_ref().map(|x| x.as_slice()))?;
        finite("rectification.P2", &r.p2.each_ref().map(|x| x.as_slice()))?;
        finite("rectification.Q", &r.q.each_ref().map(|x| x.as_slice()))?;
        for (name, m) in [("rectification.R1", r.r1), ("rectification.R2", r.r2)] {
            crate::rig::TransformFile { r: m, t: [0.0; 3] }
                .rotation()
                .map_err(|e| format!("{name}: {e}"))?;
        }
        if self.image_size != [left.width, left.height] {
            return Err(format!(
                "image_size: {}x{} but the cameras are {}x{}",
                self.image_size[0], self.image_size[1], left.width, left.height
            ));
        }
        Ok(())
    }
}

fn rows3(m: &nalgebra::Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|i| [m[(i, 0)], m[(i, 1)], m[(i, 2)]])
}

/// The file's text.
pub fn write(cal: &StereoCalibrationFile) -> String {
    let rect = cal.rectification();
    let mut file: RigFile = cal.rig.to_file();
    file.calibration = Some(CalibrationSection {
        board: cal.board.clone(),
        views_used: cal.views_used,
        rms_px: cal.rms_px,
        image_size: [cal.rig.left.width, cal.rig.left.height],
        e: rows3(&cal.e),
        f: rows3(&cal.f),
        rectification: RectificationSection {
            r1: rows3(&rect.r1),
            r2: rows3(&rect.r2),
            p1: rect.p1(),
            p2: rect.p2(),
            q: rect.q(),
        },
    });
    let body = serde_yaml::to_string(&file).unwrap_or_default();
    format!(
        "# evade stereo calibration: X_right = R X_left + T (metres); image origin top left.\n{body}"
    )
}
