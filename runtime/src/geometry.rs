//! The rectified stereo geometry the predictor works in (the paper's eq. 10 assumes a
//! rectified pair with focal length `f` and baseline `b`): per-pixel lookup tables from raw
//! sensor pixels to rectified, undistorted coordinates, computed once from the calibration,
//! and the conversions between rectified `(u, v, d)` and 3D points in the body frame.

use evade_rigs::Rig;
use evade_rigs::camera::{Rectification, RectifyMap, stereo_rectify};
use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};

/// One camera of the stereo pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    /// The left camera (the reference of the rectified frame and of the disparity).
    Left,
    /// The right camera.
    Right,
}

impl Side {
    /// Both, left first (the order of per-camera arrays such as [`crate::Stats::events`]).
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    /// The index of per-camera arrays: 0 left, 1 right.
    pub const fn index(self) -> usize {
        match self {
            Side::Left => 0,
            Side::Right => 1,
        }
    }
}

/// Why a calibration cannot drive the predictor.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GeometryError {
    /// The cameras are stacked vertically: the predictor needs a horizontal baseline.
    #[error("the baseline is vertical (T = {0:?}); the predictor needs a left-right pair")]
    VerticalBaseline([f64; 3]),
    /// The right camera is to the left of the left camera.
    #[error(
        "the right camera is left of the left one (rectified baseline {0:.4} m): swap --left and --right"
    )]
    SwappedCameras(f64),
    /// Something is not finite.
    #[error("the rectification is not finite: {0}")]
    NotFinite(&'static str),
    /// The two sensors differ in size.
    #[error("the calibration's cameras differ in size ({0:?} vs {1:?})")]
    SizeMismatch((u16, u16), (u16, u16)),
}

/// A calibrated, rectified stereo rig.
#[derive(Clone, Debug)]
pub struct RectifiedRig {
    rig: Rig,
    rect: Rectification,
    maps: [RectifyMap; 2],
    /// Rectified frame → body frame.
    rect_to_body: (Rotation3<f64>, Vector3<f64>),
}

impl RectifiedRig {
    /// Rectifies `rig` (Bouguet, as OpenCV's stereoRectify) and builds both lookup tables.
    pub fn new(rig: &Rig) -> Result<Self, GeometryError> {
        let (l, r) = (&rig.left, &rig.right);
        if (l.width, l.height) != (r.width, r.height) {
            return Err(GeometryError::SizeMismatch(
                (l.width, l.height),
                (r.width, r.height),
            ));
        }
        let t = rig.extrinsics.t;
        if t.y.abs() >= t.x.abs() {
            return Err(GeometryError::VerticalBaseline([t.x, t.y, t.z]));
        }
        let rect = stereo_rectify(l, r, &rig.extrinsics);
        if !(rect.f_px.is_finite() && rect.baseline_m.is_finite()) {
            return Err(GeometryError::NotFinite("focal length or baseline"));
        }
        if rect.baseline_m <= 0.0 {
            return Err(GeometryError::SwappedCameras(rect.baseline_m));
        }
        let maps = [
            RectifyMap::new(l, &rect.r1, rect.f_px, rect.c1),
            RectifyMap::new(r, &rect.r2, rect.f_px, rect.c2),
        ];
        // X_rect = R1 X_left, X_left = R_b X_body + T_b.
        let r1 = Rotation3::from_matrix_unchecked(rect.r1);
        let (rb, tb) = rig.body_in_left;
        let body_from_left = (rb.inverse(), -(rb.inverse() * tb));
        let rect_to_body = (body_from_left.0 * r1.inverse(), body_from_left.1);
        Ok(RectifiedRig {
            rig: rig.clone(),
            rect,
            maps,
            rect_to_body,
        })
    }

    /// The rig.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// Sensor size (both cameras).
    pub fn size(&self) -> (u16, u16) {
        (self.rig.left.width, self.rig.left.height)
    }

    /// Rectified focal length `f`, pixels.
    pub fn f_px(&self) -> f64 {
        self.rect.f_px
    }

    /// Rectified baseline `b`, metres.
    pub fn baseline_m(&self) -> f64 {
        self.rect.baseline_m
    }

    /// Rectified principal point of the left camera.
    pub fn centre(&self) -> Vector2<f64> {
        self.rect.c1
    }

    /// Rectified coordinates of the `side` camera's raw pixel: one table load.
    #[inline]
    pub fn rectify(&self, side: Side, x: u16, y: u16) -> Option<[f32; 2]> {
        self.maps[side.index()]
            .get(x, y)
            .filter(|p| p[0].is_finite())
    }

    /// The `side` camera's raw (distorted) position of rectified point `(u, v)`: the inverse
    /// of [`RectifiedRig::rectify_point`], as an image's rectification map samples it.
    pub fn unrectify_point(&self, side: Side, u: f64, v: f64) -> Option<Vector2<f64>> {
        let (cam, r, c) = match side {
            Side::Left => (&self.rig.left, &self.rect.r1, self.rect.c1),
            Side::Right => (&self.rig.right, &self.rect.r2, self.rect.c2),
        };
        let ray = Vector3::new((u - c.x) / self.rect.f_px, (v - c.y) / self.rect.f_px, 1.0);
        let p = r.transpose() * ray;
        (p.z > 1e-9).then(|| cam.project_normalized(p.x / p.z, p.y / p.z))
    }

    /// Rectified coordinates of a sub-pixel raw point of the `side` camera (the tables'
    /// function).
    pub fn rectify_point(&self, side: Side, u: f64, v: f64) -> Option<Vector2<f64>> {
        let (cam, r, c) = match side {
            Side::Left => (&self.rig.left, &self.rect.r1, self.rect.c1),
            Side::Right => (&self.rig.right, &self.rect.r2, self.rect.c2),
        };
        let n = cam.undistort(u, v);
        let p = r * Vector3::new(n.x, n.y, 1.0);
        (p.z > 1e-9).then(|| {
            Vector2::new(
                self.rect.f_px * p.x / p.z + c.x,
                self.rect.f_px * p.y / p.z + c.y,
            )
        })
    }

    /// The largest disparity of a point in view at least `r_m` from the left camera: the
    /// disparity `f b / Z` of the point at distance `r_m` on the ray through the rectified
    /// image's corner pixel farthest from the principal point (half-angle `θ`), whose depth
    /// `Z = r_m cos θ` is the least of any visible point at that distance.
    pub fn disparity_at_radius(&self, r_m: f64) -> f64 {
        let (w, h) = self.size();
        let c = self.rect.c1;
        let far = |n: u16, c: f64| c.abs().max((f64::from(n) - 1.0 - c).abs());
        let tan = far(w, c.x).hypot(far(h, c.y)) / self.rect.f_px;
        self.rect.f_px * self.rect.baseline_m * (1.0 + tan * tan).sqrt() / r_m
    }

    /// Disparity of a left point `ul` and a right point `ur` on the same rectified row.
    pub fn disparity(&self, ul: f64, ur: f64) -> f64 {
        ul - ur - self.principal_offset_px()
    }

    /// `c_left.x - c_right.x` of the rectified pair (zero with OpenCV's zero-disparity flag,
    /// which evade's rectification uses).
    pub fn principal_offset_px(&self) -> f64 {
        self.rect.c1.x - self.rect.c2.x
    }

    /// Eq. 10 inverted: the rectified-frame point of left pixel `(u, v)` at disparity `d`
    /// (`Z = f b / d`, `X = (u - cx) Z / f`, `Y = (v - cy) Z / f`); `None` for `d <= 0`.
    pub fn triangulate(&self, u: f64, v: f64, d: f64) -> Option<Vector3<f64>> {
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let f = self.rect.f_px;
        let z = f * self.rect.baseline_m / d;
        Some(Vector3::new(
            (u - self.rect.c1.x) * z / f,
            (v - self.rect.c1.y) * z / f,
            z,
        ))
    }

    /// Eq. 10 inverted: rectified `(u, v, d)` of a rectified-frame point `(X, Y, Z)`,
    /// `u = f X/Z + c_x`, `v = f Y/Z + c_y`, `d = f b/Z` (the paper's `X = b u/d`, `Y = b v/d`,
    /// `Z = b f/d` with `u`, `v` from the principal point).
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector3<f64>> {
        (p.z > 0.0).then(|| {
            let f = self.rect.f_px;
            Vector3::new(
                f * p.x / p.z + self.rect.c1.x,
                f * p.y / p.z + self.rect.c1.y,
                f * self.rect.baseline_m / p.z,
            )
        })
    }

    /// Rotation of rectified-frame vectors into the body frame.
    pub fn rect_to_body_rotation(&self) -> Matrix3<f64> {
        *self.rect_to_body.0.matrix()
    }

    /// A rectified-frame point in the body frame.
    pub fn rect_to_body(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rect_to_body.0 * p + self.rect_to_body.1
    }

    /// Gravity in the rectified frame, m/s².
    pub fn gravity_rect_mps2(&self) -> Vector3<f64> {
        Rotation3::from_matrix_unchecked(self.rect.r1) * self.rig.gravity_left_mps2
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use evade_rigs::catalog;

    #[test]
    fn triangulation_inverts_both_cameras_projections() {
        for name in ["paper", "dvs128-4mm"] {
            let rig = catalog::load_rig(name).expect("rig");
            let g = RectifiedRig::new(&rig).expect("rectifies");
            for p in [
                Vector3::new(0.1, -0.05, 2.0),
                Vector3::new(-0.3, 0.2, 4.0),
                Vector3::new(0.05, 0.1, 0.8),
            ] {
                let pl = rig.left.project(&p).expect("left");
                let pr = rig.right.project(&rig.left_to_right(&p)).expect("right");
                let l = g.rectify_point(Side::Left, pl.x, pl.y).expect("l");
                let r = g.rectify_point(Side::Right, pr.x, pr.y).expect("r");
                assert!((l.y - r.y).abs() < 1e-6, "{name}: rows {} vs {}", l.y, r.y);
                let d = g.disparity(l.x, r.x);
                let q = g.triangulate(l.x, l.y, d).expect("d > 0");
                // Back in the left camera frame and the body frame (= left here).
                let back = g.rect_to_body(&q);
                assert!((back - p).norm() < 1e-6, "{name}: {back:?} vs {p:?}");
                let uvd = g.project(&q).expect("in front");
                assert!((uvd - Vector3::new(l.x, l.y, d)).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn tables_equal_the_continuous_map_at_pixels() {
        let rig = catalog::load_rig("dvs128-4mm").expect("rig");
        let g = RectifiedRig::new(&rig).expect("rectifies");
        for (x, y) in [(0u16, 0u16), (64, 64), (127, 3), (100, 127)] {
            for side in Side::BOTH {
                let t = g.rectify(side, x, y).expect("inside");
                let c = g.rectify_point(side, x as f64, y as f64).expect("inside");
                assert!((t[0] as f64 - c.x).abs() < 1e-3 && (t[1] as f64 - c.y).abs() < 1e-3);
            }
        }
        assert_eq!(g.rectify(Side::Left, 128, 0), None);
    }

    #[test]
    fn bad_rigs_are_refused() {
        let mut rig = Rig::paper();
        rig.extrinsics.t = Vector3::new(0.0, -0.12, 0.0);
        assert!(matches!(
            RectifiedRig::new(&rig),
            Err(GeometryError::VerticalBaseline(_))
        ));
        let mut rig = Rig::paper();
        rig.extrinsics.t = Vector3::new(0.12, 0.0, 0.0);
        assert!(matches!(
            RectifiedRig::new(&rig),
            Err(GeometryError::SwappedCameras(_))
        ));
        let mut rig = Rig::paper();
        rig.right.width = 64;
        assert!(matches!(
            RectifiedRig::new(&rig),
            Err(GeometryError::SizeMismatch(..))
        ));
    }

    /// The default stereo search (`stereo.max_disparity_px` unset) reaches the disparity of
    /// every point in view at the safety radius: the largest is the corner ray's, 37.7 px on
    /// the paper's rig (f = 129 px, b = 0.12 m, r = 0.5 m), and the predictor uses it unless
    /// the key is set.
    #[test]
    fn the_default_search_reaches_every_point_in_view_at_the_safety_radius() {
        let rig = Rig::paper();
        let g = RectifiedRig::new(&rig).expect("rectifies");
        let r = rig.safety_radius_m;
        let reach = g.disparity_at_radius(r);
        assert!((reach - 37.7).abs() < 0.05, "{reach}");
        let mut most = 0.0f64;
        for (x, y) in [
            (0.0, 0.0),
            (127.0, 127.0),
            (63.5, 63.5),
            (0.0, 63.5),
            (100.0, 20.0),
        ] {
            let c = g.centre();
            let ray = Vector3::new((x - c.x) / g.f_px(), (y - c.y) / g.f_px(), 1.0);
            let d = g.project(&(ray.normalize() * r)).expect("in front").z;
            assert!(d <= reach + 1e-9, "({x}, {y}): {d} > {reach}");
            most = most.max(d);
        }
        assert!(
            (most - reach).abs() < 1e-9,
            "the corner's {most} vs {reach}"
        );
        // Beyond the optical axis's `f b / r` (31.0 px): the corner ray's depth is less.
        assert!(reach > g.f_px() * g.baseline_m() / r + 6.0, "{reach}");
        let config = crate::PredictorConfig::default();
        assert_eq!(config.stereo.max_disparity_px, None);
        let p = crate::Predictor::new(g.clone(), &config).expect("predictor");
        assert_eq!(p.max_disparity_px(), reach);
        let set =
            crate::PredictorConfig::from_yaml("stereo:\n  max_disparity_px: 60\n").expect("loads");
        let p = crate::Predictor::new(g.clone(), &set).expect("predictor");
        assert_eq!(p.max_disparity_px(), 60.0);
        // A smaller safety radius searches nearer, in proportion.
        let near = crate::PredictorConfig::from_yaml("decision:\n  safety_radius_m: 0.25\n")
            .expect("loads");
        let p = crate::Predictor::new(g, &near).expect("predictor");
        assert!((p.max_disparity_px() - 2.0 * reach).abs() < 1e-9);
    }

    #[test]
    fn body_frame_and_gravity_follow_the_rig() {
        let mut rig = Rig::paper();
        // Body 10 cm behind the left camera, same orientation.
        rig.body_in_left = (Rotation3::identity(), Vector3::new(0.0, 0.0, 0.1));
        let g = RectifiedRig::new(&rig).expect("rectifies");
        let p = g.rect_to_body(&Vector3::new(0.0, 0.0, 2.0));
        assert!((p - Vector3::new(0.0, 0.0, 1.9)).norm() < 1e-9, "{p:?}");
        assert!((g.gravity_rect_mps2() - Vector3::new(0.0, 9.81, 0.0)).norm() < 1e-9);
    }
}
