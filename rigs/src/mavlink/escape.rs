//! The escape maneuver: which way and how hard, as a pure function of the prediction and the
//! vehicle's limits.
//!
//! With `m` the ball's position relative to the vehicle at the predicted closest approach
//! (`t_crit`, the critical point of eqs. 13-15) and `v` the ball's velocity, the vehicle
//! accelerates away from the closest point and across the ball's path: along
//! `-(m - (m·v̂)v̂)`, the part of `-m` perpendicular to `v`. A ball aimed straight at the
//! vehicle (that part near zero) is dodged sideways: horizontally across its path when it has
//! a horizontal component, else along the body's first horizontal axis. Starting after the
//! reaction time `t_r`, a constant acceleration `a` (at most `--max-accel-mps2`) moves the
//! vehicle `s = a (t_crit - t_r)² / 2` by `t_crit`, so the predicted clearance there is
//! `|m - s d̂|`.

use nalgebra::Vector3;

/// The vehicle's limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EscapeLimits {
    /// The largest acceleration the escape asks for, m/s².
    pub max_accel_mps2: f64,
    /// From the warning to the vehicle accelerating (link, mode switch, attitude change), s.
    pub reaction_s: f64,
    /// The longest the escape holds before handing back, s.
    pub max_hold_s: f64,
}

impl Default for EscapeLimits {
    fn default() -> Self {
        EscapeLimits {
            max_accel_mps2: 5.0,
            reaction_s: 0.1,
            max_hold_s: 1.0,
        }
    }
}

/// An escape, in the frame of its inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Escape {
    /// Unit direction.
    pub direction: Vector3<f64>,
    /// The acceleration to command (direction × size), m/s².
    pub accel_mps2: Vector3<f64>,
    /// How long to hold it, s.
    pub hold_s: f64,
    /// The distance covered by `t_crit`, m.
    pub displacement_m: f64,
    /// The predicted distance to the ball at `t_crit` with the escape, m.
    pub clearance_m: f64,
    /// The same without it, m.
    pub clearance_without_m: f64,
}

/// The escape for a ball at `miss_m` (relative to the vehicle at `t_crit`) moving at
/// `velocity_mps`, `t_crit_s` seconds from now; `down` is gravity's direction (any length).
/// All vectors in one frame (body or NED). `None` when an input is not finite, the limits are
/// not positive, or the closest approach has passed.
pub fn escape(
    miss_m: Vector3<f64>,
    velocity_mps: Vector3<f64>,
    down: Vector3<f64>,
    t_crit_s: f64,
    limits: &EscapeLimits,
) -> Option<Escape> {
    let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
    let ok = finite(&miss_m)
        && finite(&velocity_mps)
        && finite(&down)
        && t_crit_s.is_finite()
        && t_crit_s >= 0.0
        && limits.max_accel_mps2.is_finite()
        && limits.max_accel_mps2 > 0.0
        && limits.reaction_s.is_finite()
        && limits.reaction_s >= 0.0
        && limits.max_hold_s.is_finite()
        && limits.max_hold_s > 0.0;
    if !ok {
        return None;
    }
    let v_hat = velocity_mps.try_normalize(1e-9);
    let across = match v_hat {
        Some(v) => -(miss_m - miss_m.dot(&v) * v),
        None => -miss_m,
    };
    let direction = match across.try_normalize(1e-3) {
        Some(d) => d,
        None => sideways(v_hat, down)?,
    };
    let t_move = (t_crit_s - limits.reaction_s).max(0.0);
    let displacement_m = 0.5 * limits.max_accel_mps2 * t_move * t_move;
    Some(Escape {
        direction,
        accel_mps2: direction * limits.max_accel_mps2,
        hold_s: (t_crit_s + 0.2).min(limits.max_hold_s),
        displacement_m,
        clearance_m: (miss_m - displacement_m * direction).norm(),
        clearance_without_m: miss_m.norm(),
    })
}

/// A direction perpendicular to the ball's path, horizontal when possible.
fn sideways(v_hat: Option<Vector3<f64>>, down: Vector3<f64>) -> Option<Vector3<f64>> {
    let down = down.try_normalize(1e-9)?;
    let Some(v) = v_hat else {
        // No path: any horizontal direction.
        return horizontal_axis(down);
    };
    v.cross(&down)
        .try_normalize(1e-3)
        .or_else(|| horizontal_axis(down))
}

/// The body's first axis made horizontal (its second when the first is vertical).
fn horizontal_axis(down: Vector3<f64>) -> Option<Vector3<f64>> {
    [Vector3::x(), Vector3::y(), Vector3::z()]
        .into_iter()
        .find_map(|a| (a - a.dot(&down) * down).try_normalize(1e-3))
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOWN: Vector3<f64> = Vector3::new(0.0, 0.0, 1.0);

    fn limits() -> EscapeLimits {
        EscapeLimits {
            max_accel_mps2: 4.0,
            reaction_s: 0.1,
            max_hold_s: 1.0,
        }
    }

    #[test]
    fn away_from_the_closest_point_and_across_the_path() {
        // Ball flies along -x (towards us), passing 0.2 m to our +y at t_crit = 0.6 s.
        let e = escape(
            Vector3::new(0.0, 0.2, 0.0),
            Vector3::new(-8.0, 0.0, 0.0),
            DOWN,
            0.6,
            &limits(),
        )
        .expect("escape");
        assert!((e.direction - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        // s = 4 * 0.5^2 / 2 = 0.5 m: clearance 0.2 + 0.5.
        assert!((e.displacement_m - 0.5).abs() < 1e-12);
        assert!((e.clearance_m - 0.7).abs() < 1e-12);
        assert!((e.clearance_without_m - 0.2).abs() < 1e-12);
        assert!((e.accel_mps2.norm() - 4.0).abs() < 1e-12);
        assert!(e.hold_s <= 1.0);
    }

    #[test]
    fn the_along_track_part_of_the_miss_is_ignored() {
        // The closest point has a component along the path (numerical): only the
        // perpendicular part sets the direction.
        let e = escape(
            Vector3::new(0.05, 0.0, -0.3),
            Vector3::new(-8.0, 0.0, 0.0),
            DOWN,
            0.5,
            &limits(),
        )
        .expect("escape");
        assert!((e.direction - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
        assert!(e.direction.dot(&Vector3::x()).abs() < 1e-12);
    }

    #[test]
    fn a_dead_centre_hit_is_dodged_horizontally_across_the_path() {
        let e = escape(
            Vector3::zeros(),
            Vector3::new(-6.0, 0.0, 1.0),
            DOWN,
            0.5,
            &limits(),
        )
        .expect("escape");
        assert!(e.direction.dot(&DOWN).abs() < 1e-12, "{:?}", e.direction);
        assert!(e.direction.dot(&Vector3::new(-6.0, 0.0, 1.0)).abs() < 1e-9);
        assert!((e.clearance_m - e.displacement_m).abs() < 1e-12);
        // Falling straight down on us: still horizontal.
        let f = escape(
            Vector3::zeros(),
            Vector3::new(0.0, 0.0, 5.0),
            DOWN,
            0.5,
            &limits(),
        )
        .expect("escape");
        assert!(f.direction.dot(&DOWN).abs() < 1e-12);
    }

    #[test]
    fn no_time_no_displacement_and_bad_inputs_refused() {
        let e = escape(
            Vector3::new(0.0, 0.1, 0.0),
            Vector3::new(-8.0, 0.0, 0.0),
            DOWN,
            0.05,
            &limits(),
        )
        .expect("escape");
        assert_eq!(e.displacement_m, 0.0);
        assert!((e.clearance_m - 0.1).abs() < 1e-12);
        let v = Vector3::new(-8.0, 0.0, 0.0);
        assert!(escape(Vector3::x(), v, DOWN, -0.1, &limits()).is_none());
        assert!(escape(Vector3::x(), v, DOWN, f64::NAN, &limits()).is_none());
        let no_accel = EscapeLimits {
            max_accel_mps2: 0.0,
            ..limits()
        };
        assert!(escape(Vector3::x(), v, DOWN, 0.5, &no_accel).is_none());
    }

    #[test]
    fn clearance_grows_with_the_allowed_acceleration() {
        let m = Vector3::new(0.0, 0.15, 0.05);
        let v = Vector3::new(-7.0, 0.5, -1.0);
        let mut last = 0.0;
        for a in [1.0, 2.0, 4.0, 8.0] {
            let l = EscapeLimits {
                max_accel_mps2: a,
                ..limits()
            };
            let e = escape(m, v, DOWN, 0.7, &l).expect("escape");
            assert!(e.clearance_m > last && e.clearance_m >= e.clearance_without_m);
            last = e.clearance_m;
        }
    }
}
