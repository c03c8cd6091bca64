//! The camera model: pinhole projection with radial-tangential ("radtan", OpenCV's
//! `[k1, k2, p1, p2, k3]`) distortion, its iterative inverse, and stereo rectification.
//! Shared by the simulator and the runtime; no OpenCV. The formulas are OpenCV's, and the
//! calib crate tests that the numbers agree with `projectPoints`, `undistortPoints` and
//! `stereoRectify`.
//!
//! Pixel coordinates: origin at the centre of the top-left pixel, x right, y down (pixel
//! `(i, j)` covers `[i - 0.5, i + 0.5)`), as in OpenCV.

use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Focal lengths and principal point, in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x.
    pub fx: f64,
    /// Focal length along y.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
}

impl Intrinsics {
    /// The camera matrix `K = [fx 0 cx; 0 fy cy; 0 0 1]`.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }
}

/// Radial-tangential distortion coefficients in OpenCV's order.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Distortion {
    /// Radial r².
    pub k1: f64,
    /// Radial r⁴.
    pub k2: f64,
    /// Tangential.
    pub p1: f64,
    /// Tangential.
    pub p2: f64,
    /// Radial r⁶.
    pub k3: f64,
}

impl Distortion {
    /// `[k1, k2, p1, p2, k3]`.
    pub fn to_array(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// From `[k1, k2, p1, p2]` or `[k1, k2, p1, p2, k3]`.
    pub fn from_slice(d: &[f64]) -> Option<Self> {
        match d.len() {
            4 | 5 => Some(Distortion {
                k1: d[0],
                k2: d[1],
                p1: d[2],
                p2: d[3],
                k3: d.get(4).copied().unwrap_or(0.0),
            }),
            _ => None,
        }
    }

    /// Whether every coefficient is zero.
    pub fn is_zero(&self) -> bool {
        self.to_array().iter().all(|&c| c == 0.0)
    }

    /// Distorts normalised coordinates `(x, y) = (X/Z, Y/Z)`:
    /// `x' = x·(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)`, likewise for y.
    #[inline]
    pub fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// The distortion and its Jacobian `∂(x', y')/∂(x, y)`.
    #[inline]
    fn apply_with_jacobian(&self, x: f64, y: f64) -> ((f64, f64), [[f64; 2]; 2]) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let dradial_dr2 = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2);
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        let dxdx = radial + x * dradial_dr2 * 2.0 * x + 2.0 * self.p1 * y + 6.0 * self.p2 * x;
        let dxdy = x * dradial_dr2 * 2.0 * y + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        let dydx = y * dradial_dr2 * 2.0 * x + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        let dydy = radial + y * dradial_dr2 * 2.0 * y + 6.0 * self.p1 * y + 2.0 * self.p2 * x;
        ((xd, yd), [[dxdx, dxdy], [dydx, dydy]])
    }
}

/// One calibrated camera: image size, intrinsics and distortion.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraModel {
    /// Columns.
    pub width: u16,
    /// Rows.
    pub height: u16,
    /// Focal lengths and principal point.
    pub intrinsics: Intrinsics,
    /// Lens distortion.
    pub distortion: Distortion,
}

/// How close [`CameraModel::undistort`] gets, in pixels.
pub const UNDISTORT_TOLERANCE_PX: f64 = 1e-9;

/// The longest image side a camera model may have, px.
pub const MAX_IMAGE_SIDE_PX: u16 = 4096;
/// The most pixels a camera model may have (per-pixel tables stay below ~100 MB).
pub const MAX_IMAGE_PIXELS: u64 = 2_000_000;
/// The largest distortion coefficient magnitude accepted.
pub const MAX_DISTORTION_COEFFICIENT: f64 = 100.0;

impl CameraModel {
    /// A distortion-free camera with square pixels of focal length `f_px` and the principal
    /// point at the image centre.
    pub fn ideal(width: u16, height: u16, f_px: f64) -> Self {
        CameraModel {
            width,
            height,
            intrinsics: Intrinsics {
                fx: f_px,
                fy: f_px,
                cx: (width as f64 - 1.0) / 2.0,
                cy: (height as f64 - 1.0) / 2.0,
            },
            distortion: Distortion::default(),
        }
    }

    /// Checks that the model is usable: finite values, positive focal lengths, a non-empty image.
    pub fn validate(&self) -> Result<(), String> {
        let i = &self.intrinsics;
        let all = [i.fx, i.fy, i.cx, i.cy]
            .into_iter()
            .chain(self.distortion.to_array());
        if all.into_iter().any(|v| !v.is_finite()) {
            return Err("intrinsics and distortion must be finite numbers".into());
        }
        if i.fx <= 0.0 || i.fy <= 0.0 {
            return Err(format!(
                "focal lengths must be positive (fx {}, fy {})",
                i.fx, i.fy
            ));
        }
        if self.width == 0 || self.height == 0 {
            return Err("image size must be positive".into());
        }
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        if self.width > MAX_IMAGE_SIDE_PX
            || self.height > MAX_IMAGE_SIDE_PX
            || u64::from(self.width) * u64::from(self.height) > MAX_IMAGE_PIXELS
        {
            return Err(format!(
                "resolution {}x{} exceeds the limit ({MAX_IMAGE_SIDE_PX} px a side, \
                 {MAX_IMAGE_PIXELS} pixels; event cameras have at most about 1 megapixel)",
                self.width, self.height
            ));
        }
        // Physically meaningful ranges: a field of view between about 0.6 and 170 degrees,
        // the principal point near the image, distortion coefficients of a real lens.
        let side = w.max(h);
        for (name, f) in [("fx", i.fx), ("fy", i.fy)] {
            if !(f >= 0.05 * side && f <= 100.0 * side) {
                return Err(format!(
                    "{name} {f} px is implausible for a {}x{} image (want {}-{} px)",
                    self.width,
                    self.height,
                    0.05 * side,
                    100.0 * side
                ));
            }
        }
        if !(i.cx >= -0.5 * w && i.cx <= 1.5 * w && i.cy >= -0.5 * h && i.cy <= 1.5 * h) {
            return Err(format!(
                "principal point ({}, {}) lies far outside the {}x{} image",
                i.cx, i.cy, self.width, self.height
            ));
        }
        if let Some(k) = self
            .distortion
            .to_array()
            .into_iter()
            .find(|k| k.abs() > MAX_DISTORTION_COEFFICIENT)
        {
            return Err(format!(
                "distortion coefficient {k} is implausible (|k| <= {MAX_DISTORTION_COEFFICIENT})"
            ));
        }
        Ok(())
    }

    /// Projects a point in the camera frame (`Z > 0`) to distorted pixel coordinates.
    #[inline]
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        if p.z <= 0.0 {
            return None;
        }
        Some(self.project_normalized(p.x / p.z, p.y / p.z))
    }

    /// Distorts and scales normalised coordinates to pixels.
    #[inline]
    pub fn project_normalized(&self, x: f64, y: f64) -> Vector2<f64> {
        let (xd, yd) = self.distortion.apply(x, y);
        let i = &self.intrinsics;
        Vector2::new(i.fx * xd + i.cx, i.fy * yd + i.cy)
    }

    /// Inverts [`Self::project_normalized`]: the normalised coordinates whose projection is
    /// pixel `(u, v)`, by Gauss-Newton to [`UNDISTORT_TOLERANCE_PX`] (at most 50 iterations).
    pub fn undistort(&self, u: f64, v: f64) -> Vector2<f64> {
        let i = &self.intrinsics;
        let (xd, yd) = ((u - i.cx) / i.fx, (v - i.cy) / i.fy);
        if self.distortion.is_zero() {
            return Vector2::new(xd, yd);
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let ((fx, fy), j) = self.distortion.apply_with_jacobian(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if (ex * i.fx).abs() < UNDISTORT_TOLERANCE_PX
                && (ey * i.fy).abs() < UNDISTORT_TOLERANCE_PX
            {
                break;
            }
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if det.abs() < 1e-12 {
                break;
            }
            x -= (j[1][1] * ex - j[0][1] * ey) / det;
            y -= (-j[1][0] * ex + j[0][0] * ey) / det;
        }
        Vector2::new(x, y)
    }

    /// OpenCV's default `undistortPoints`: five fixed-point iterations
    /// `x ← (x_d − Δ_tangential(x)) / radial(x)`, not converged under strong distortion. Used
    /// only where evade must reproduce OpenCV's numbers ([`stereo_rectify`]).
    pub fn undistort_five_iterations(&self, u: f64, v: f64) -> Vector2<f64> {
        let i = &self.intrinsics;
        let d = &self.distortion;
        let (x0, y0) = ((u - i.cx) / i.fx, (v - i.cy) / i.fy);
        let (mut x, mut y) = (x0, y0);
        for _ in 0..5 {
            let r2 = x * x + y * y;
            let icdist = 1.0 / (1.0 + ((d.k3 * r2 + d.k2) * r2 + d.k1) * r2);
            if icdist < 0.0 {
                return Vector2::new(x0, y0);
            }
            let dx = 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x);
            let dy = d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y;
            x = (x0 - dx) * icdist;
            y = (y0 - dy) * icdist;
        }
        Vector2::new(x, y)
    }

    /// The viewing ray through pixel `(u, v)`, with `Z = 1`.
    #[inline]
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        let n = self.undistort(u, v);
        Vector3::new(n.x, n.y, 1.0)
    }

    /// Whether pixel coordinates lie on the sensor.
    #[inline]
    pub fn contains(&self, p: &Vector2<f64>) -> bool {
        p.x >= -0.5
            && p.y >= -0.5
            && p.x < self.width as f64 - 0.5
            && p.y < self.height as f64 - 0.5
    }
}

/// The rigid transform of a stereo pair in OpenCV's convention: `X_right = R · X_left + T`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StereoExtrinsics {
    /// Rotation from the left to the right camera frame.
    pub r: Rotation3<f64>,
    /// Translation, metres.
    pub t: Vector3<f64>,
}

impl StereoExtrinsics {
    /// The baseline, metres.
    pub fn baseline_m(&self) -> f64 {
        self.t.norm()
    }
}

/// The result of [`stereo_rectify`], as OpenCV's `stereoRectify` returns it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rectification {
    /// Rotation of the left camera frame into the rectified frame.
    pub r1: Matrix3<f64>,
    /// Rotation of the right camera frame into the rectified frame.
    pub r2: Matrix3<f64>,
    /// Rectified focal length (both cameras), pixels.
    pub f_px: f64,
    /// Rectified principal point of the left camera.
    pub c1: Vector2<f64>,
    /// Rectified principal point of the right camera (equal to `c1` with zero disparity).
    pub c2: Vector2<f64>,
    /// Baseline along the rectified x axis, metres (positive: right camera to the right).
    pub baseline_m: f64,
}

impl Rectification {
    /// `P1 = [f 0 cx1 0; 0 f cy 0; 0 0 1 0]`.
    pub fn p1(&self) -> [[f64; 4]; 3] {
        [
            [self.f_px, 0.0, self.c1.x, 0.0],
            [0.0, self.f_px, self.c1.y, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]
    }

    /// `P2 = [f 0 cx2 -f·b; 0 f cy 0; 0 0 1 0]` (OpenCV's `Tx = -fx'·baseline`).
    pub fn p2(&self) -> [[f64; 4]; 3] {
        [
            [self.f_px, 0.0, self.c2.x, -self.f_px * self.baseline_m],
            [0.0, self.f_px, self.c2.y, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ]
    }

    /// The disparity-to-depth matrix `Q` of OpenCV.
    pub fn q(&self) -> [[f64; 4]; 4] {
        let tx = -self.baseline_m;
        [
            [1.0, 0.0, 0.0, -self.c1.x],
            [0.0, 1.0, 0.0, -self.c1.y],
            [0.0, 0.0, 0.0, self.f_px],
            [0.0, 0.0, -1.0 / tx, (self.c1.x - self.c2.x) / tx],
        ]
    }
}

/// Rodrigues vector to rotation.
fn rodrigues(w: &Vector3<f64>) -> Rotation3<f64> {
    Rotation3::new(*w)
}

/// OpenCV's `stereoRectify` with `CALIB_ZERO_DISPARITY` and `alpha = -1` (Bouguet's method):
/// each camera is rotated half-way to the other, then both so that the baseline lies along the
/// rectified x (or y) axis; the new focal length is the mean of the two `fy` (`fx` for a
/// vertical pair), as OpenCV 4 computes it, and the common principal point puts the mean of
/// each image's four corners at the image centre. Like OpenCV, the corners are undistorted
/// with five fixed-point iterations and kept in single precision, so the principal point agrees
/// with OpenCV's to about 1e-5 px.
pub fn stereo_rectify(
    left: &CameraModel,
    right: &CameraModel,
    ext: &StereoExtrinsics,
) -> Rectification {
    let om = ext.r.scaled_axis();
    let r_half = rodrigues(&(-0.5 * om));
    let t = r_half * ext.t;
    let idx = if t.x.abs() > t.y.abs() { 0 } else { 1 };
    let c = t[idx];
    let nt = t.norm();
    let mut uu = Vector3::zeros();
    uu[idx] = if c > 0.0 { 1.0 } else { -1.0 };
    let ww = t.cross(&uu);
    let nw = ww.norm();
    let w_r = if nw > 0.0 {
        rodrigues(&(ww * ((c.abs() / nt).clamp(-1.0, 1.0).acos() / nw)))
    } else {
        Rotation3::identity()
    };
    let r1 = (w_r * r_half.transpose()).into_inner();
    let r2 = (w_r * r_half).into_inner();
    let t_new = r2 * ext.t;

    // New focal length: OpenCV 4 takes the mean of A(idx^1, idx^1) of both cameras.
    let f_of = |m: &CameraModel| {
        if idx == 0 {
            m.intrinsics.fy
        } else {
            m.intrinsics.fx
        }
    };
    let f_new = (f_of(left) + f_of(right)) / 2.0;

    // Principal points: the mean of the four rectified corners goes to the image centre.
    let centre = |m: &CameraModel, r: &Matrix3<f64>| -> Vector2<f64> {
        let (w, h) = (m.width as f64, m.height as f64);
        let corners = [
            (0.0, 0.0),
            (w - 1.0, 0.0),
            (0.0, h - 1.0),
            (w - 1.0, h - 1.0),
        ];
        let mut acc = Vector2::zeros();
        for (u, v) in corners {
            let n = m.undistort_five_iterations(u, v);
            let (x, y) = (n.x as f32 as f64, n.y as f32 as f64);
            let p = r * Vector3::new(x, y, 1.0);
            acc += Vector2::new(
                (f_new * p.x / p.z) as f32 as f64,
                (f_new * p.y / p.z) as f32 as f64,
            );
        }
        acc / 4.0
    };
    let m1 = centre(left, &r1);
    let m2 = centre(right, &r2);
    let (w1, h1) = (
        (left.width as f64 - 1.0) / 2.0,
        (left.height as f64 - 1.0) / 2.0,
    );
    let (w2, h2) = (
        (right.width as f64 - 1.0) / 2.0,
        (right.height as f64 - 1.0) / 2.0,
    );
    let c1 = Vector2::new(w1 - m1.x, h1 - m1.y);
    let c2 = Vector2::new(w2 - m2.x, h2 - m2.y);
    // CALIB_ZERO_DISPARITY: one principal point for both.
    let cc = (c1 + c2) / 2.0;
    Rectification {
        r1,
        r2,
        f_px: f_new,
        c1: cc,
        c2: cc,
        baseline_m: -t_new[idx],
    }
}

/// A per-pixel lookup table from raw sensor pixels to rectified, undistorted coordinates,
/// computed once; the runtime's per-event path is one indexed load.
#[derive(Clone, Debug)]
pub struct RectifyMap {
    width: u16,
    height: u16,
    map: Vec<[f32; 2]>,
}

impl RectifyMap {
    /// The map of `camera` under rectifying rotation `r` and new intrinsics `(f, c)`.
    pub fn new(camera: &CameraModel, r: &Matrix3<f64>, f_px: f64, c: Vector2<f64>) -> Self {
        let mut map = Vec::with_capacity(camera.width as usize * camera.height as usize);
        for y in 0..camera.height {
            for x in 0..camera.width {
                let n = camera.undistort(x as f64, y as f64);
                let p = r * Vector3::new(n.x, n.y, 1.0);
                let (u, v) = if p.z > 1e-9 {
                    (f_px * p.x / p.z + c.x, f_px * p.y / p.z + c.y)
                } else {
                    (f64::NAN, f64::NAN)
                };
                map.push([u as f32, v as f32]);
            }
        }
        RectifyMap {
            width: camera.width,
            height: camera.height,
            map,
        }
    }

    /// Rectified coordinates of raw pixel `(x, y)`; `None` outside the sensor.
    #[inline]
    pub fn get(&self, x: u16, y: u16) -> Option<[f32; 2]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        self.map
            .get(y as usize * self.width as usize + x as usize)
            .copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dvs(d: Distortion) -> CameraModel {
        CameraModel {
            width: 128,
            height: 128,
            intrinsics: Intrinsics {
                fx: 129.0,
                fy: 130.5,
                cx: 63.2,
                cy: 64.1,
            },
            distortion: d,
        }
    }

    #[test]
    fn undistort_inverts_projection() {
        let d = Distortion {
            k1: -0.3,
            k2: 0.12,
            p1: 0.002,
            p2: -0.003,
            k3: -0.01,
        };
        let cam = dvs(d);
        for &(x, y) in &[(0.0, 0.0), (0.3, -0.2), (-0.45, 0.4), (0.49, 0.49)] {
            let px = cam.project_normalized(x, y);
            let back = cam.undistort(px.x, px.y);
            let again = cam.project_normalized(back.x, back.y);
            assert!(
                (again - px).norm() < 1e-6,
                "{x} {y}: {}",
                (again - px).norm()
            );
            assert!((back.x - x).abs() < 1e-8 && (back.y - y).abs() < 1e-8);
        }
    }

    #[test]
    fn projection_by_hand() {
        let cam = dvs(Distortion {
            k1: 0.1,
            ..Distortion::default()
        });
        // x = 0.2, y = 0: r² = 0.04, radial = 1.004 → u = 129·0.2008 + 63.2.
        let p = cam.project(&Vector3::new(0.4, 0.0, 2.0)).expect("in front");
        assert!((p.x - (129.0 * 0.2008 + 63.2)).abs() < 1e-12);
        assert!((p.y - 64.1).abs() < 1e-12);
        assert!(cam.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn rectifying_an_ideal_pair_changes_nothing() {
        let cam = dvs(Distortion::default());
        let ext = StereoExtrinsics {
            r: Rotation3::identity(),
            t: Vector3::new(-0.12, 0.0, 0.0),
        };
        let rect = stereo_rectify(&cam, &cam, &ext);
        assert!((rect.r1 - Matrix3::identity()).norm() < 1e-12);
        assert!((rect.baseline_m - 0.12).abs() < 1e-12);
        assert!((rect.f_px - 130.5).abs() < 1e-12);
        // Rows line up: a point projects to the same rectified v in both cameras.
        let p = Vector3::new(0.3, -0.2, 4.0);
        let pl = rect.r1 * p;
        let pr = rect.r2 * (ext.r * p + ext.t);
        assert!((pl.y / pl.z - pr.y / pr.z).abs() < 1e-12);
        let d = rect.f_px * (pl.x / pl.z - pr.x / pr.z);
        assert!((d - rect.f_px * 0.12 / 4.0).abs() < 1e-9);
    }

    #[test]
    fn rectified_rows_align_for_a_rotated_pair() {
        let left = dvs(Distortion {
            k1: -0.2,
            ..Distortion::default()
        });
        let right = dvs(Distortion {
            k1: -0.15,
            p1: 0.001,
            ..Distortion::default()
        });
        let ext = StereoExtrinsics {
            r: Rotation3::from_euler_angles(0.01, -0.02, 0.005),
            t: Vector3::new(-0.118, 0.003, 0.002),
        };
        let rect = stereo_rectify(&left, &right, &ext);
        for p in [
            Vector3::new(0.3, -0.2, 4.0),
            Vector3::new(-0.5, 0.4, 2.0),
            Vector3::new(0.0, 0.0, 6.0),
        ] {
            let pl = rect.r1 * p;
            let pr = rect.r2 * (ext.r * p + ext.t);
            assert!((pl.y / pl.z - pr.y / pr.z).abs() < 1e-9);
            let d = rect.f_px * (pl.x / pl.z - pr.x / pr.z);
            assert!((d - rect.f_px * rect.baseline_m / pl.z).abs() < 1e-6);
        }
        // The lookup table agrees with the direct computation.
        let map = RectifyMap::new(&left, &rect.r1, rect.f_px, rect.c1);
        let n = left.undistort(20.0, 100.0);
        let p = rect.r1 * Vector3::new(n.x, n.y, 1.0);
        let want = [
            rect.f_px * p.x / p.z + rect.c1.x,
            rect.f_px * p.y / p.z + rect.c1.y,
        ];
        let got = map.get(20, 100).expect("inside");
        assert!((got[0] as f64 - want[0]).abs() < 1e-4 && (got[1] as f64 - want[1]).abs() < 1e-4);
        assert!(map.get(128, 0).is_none());
    }
}
