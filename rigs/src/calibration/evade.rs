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
