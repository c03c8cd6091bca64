//! Frames: the calibration's body frame, PX4's body frame (FRD: x forward, y right, z down)
//! and PX4's local NED frame (x north, y east, z down), related by the autopilot's ATTITUDE.

use nalgebra::{Rotation3, Vector3};

/// How the calibration's body frame is oriented.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyAxes {
    /// The left camera's axes (x right, y down, z forward): the body frame of a rig file whose
    /// `body_in_left` is a pure translation, looking forward.
    Camera,
    /// Already PX4's FRD.
    Frd,
}

impl BodyAxes {
    /// Parses `camera` or `frd`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "camera" => Some(BodyAxes::Camera),
            "frd" => Some(BodyAxes::Frd),
            _ => None,
        }
    }

    /// The rotation from this body frame to FRD.
    pub fn to_frd(self) -> Rotation3<f64> {
        match self {
            BodyAxes::Frd => Rotation3::identity(),
            // FRD x = camera z (forward), FRD y = camera x (right), FRD z = camera y (down).
            BodyAxes::Camera => Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
                0.0, 0.0, 1.0, //
                1.0, 0.0, 0.0, //
                0.0, 1.0, 0.0,
            )),
        }
    }
}

/// FRD → local NED from ATTITUDE's roll, pitch and yaw (rad; ZYX order, as PX4 defines them):
/// `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn frd_to_ned(roll: f64, pitch: f64, yaw: f64) -> Rotation3<f64> {
    Rotation3::from_euler_angles(roll, pitch, yaw)
}

/// A vector of the calibration's body frame in local NED.
pub fn body_to_ned(
    v: Vector3<f64>,
    axes: BodyAxes,
    roll: f64,
    pitch: f64,
    yaw: f64,
) -> Vector3<f64> {
    frd_to_ned(roll, pitch, yaw) * (axes.to_frd() * v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn close(a: Vector3<f64>, b: [f64; 3]) {
        assert!((a - Vector3::from(b)).norm() < 1e-12, "{a:?} vs {b:?}");
    }

    #[test]
    fn known_rotations() {
        let fwd = Vector3::x();
        let right = Vector3::y();
        // Level, heading north: FRD is NED.
        close(
            body_to_ned(fwd, BodyAxes::Frd, 0.0, 0.0, 0.0),
            [1.0, 0.0, 0.0],
        );
        // Heading east (yaw +90°): forward is east, right is south.
        close(
            body_to_ned(fwd, BodyAxes::Frd, 0.0, 0.0, FRAC_PI_2),
            [0.0, 1.0, 0.0],
        );
        close(
            body_to_ned(right, BodyAxes::Frd, 0.0, 0.0, FRAC_PI_2),
            [-1.0, 0.0, 0.0],
        );
        // Nose up 30°: forward points north and up (negative down).
        let p = 30f64.to_radians();
        close(
            body_to_ned(fwd, BodyAxes::Frd, 0.0, p, 0.0),
            [p.cos(), 0.0, -p.sin()],
        );
        // Rolled right 90°: the right wing points down.
        close(
            body_to_ned(right, BodyAxes::Frd, FRAC_PI_2, 0.0, 0.0),
            [0.0, 0.0, 1.0],
        );
        // The camera's axes: its z (optical axis) is forward, its y (image down) is down.
        close(
            body_to_ned(Vector3::z(), BodyAxes::Camera, 0.0, 0.0, 0.0),
            [1.0, 0.0, 0.0],
        );
        close(
            body_to_ned(Vector3::y(), BodyAxes::Camera, 0.0, 0.0, 0.0),
            [0.0, 0.0, 1.0],
        );
        close(
            body_to_ned(Vector3::x(), BodyAxes::Camera, 0.0, 0.0, FRAC_PI_2),
            [-1.0, 0.0, 0.0],
        );
        // Rotations keep lengths.
        let v = Vector3::new(0.3, -1.2, 2.0);
        assert!((body_to_ned(v, BodyAxes::Camera, 0.4, -0.2, 2.5).norm() - v.norm()).abs() < 1e-12);
    }
}
