//! Trajectory propagation and the maneuver decision (sections V-E and V-F).
//!
//! The EKF's mixed state is turned into a position and velocity in the rectified frame
//! (eq. 10) with a first-order covariance transform, then into the body frame; the ballistic
//! model (eq. 8) is propagated to the critical time of eq. 14 (the first future minimum of
//! the distance, [`crate::closest::critical_time`]) with first-order covariance transport
//! `Sigma_p(t) = Sigma_pp + t (Sigma_pv + Sigma_vp) + t^2 Sigma_vv` (the uncertainty of
//! `t_crit` itself is not included). A collision is predicted by eqs. 15-19: the critical
//! point inside the safety sphere, or the sphere within `confidence_sigma` standard deviations
//! of it along the principal axes, provided the largest eigenvalue is at most `sigma_lambda`.

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3, Vector6};

use crate::closest::critical_time;
use crate::config::DecisionConfig;
use crate::ekf::{D, VX, VY, VZ, X, Y};

/// Position and velocity with their joint covariance (`[p; v]`, 6x6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kinematics {
    /// Position, m.
    pub p: Vector3<f64>,
    /// Velocity, m/s.
    pub v: Vector3<f64>,
    /// Covariance of `[p; v]`.
    pub cov: Matrix6<f64>,
}

/// Eq. 10 applied to the EKF state: rectified-frame position and velocity, with the
/// first-order covariance transform. `f` in px, `b` in m.
pub fn kinematics_from_state(x: &Vector6<f64>, p: &Matrix6<f64>, f: f64, b: f64) -> Kinematics {
    let (d, u, v) = (x[D], x[X], x[Y]);
    let pos = Vector3::new(b * u / d, b * v / d, b * f / d);
    let vel = Vector3::new(x[VX], x[VY], x[VZ]);
    // J: d[p; v] / d[state].
    let mut j = SMatrix::<f64, 6, 6>::zeros();
    j[(0, D)] = -b * u / (d * d);
    j[(0, X)] = b / d;
    j[(1, D)] = -b * v / (d * d);
    j[(1, Y)] = b / d;
    j[(2, D)] = -b * f / (d * d);
    j[(3, VX)] = 1.0;
    j[(4, VY)] = 1.0;
    j[(5, VZ)] = 1.0;
    Kinematics {
        p: pos,
        v: vel,
        cov: j * p * j.transpose(),
    }
}

impl Kinematics {
    /// The same in another frame: `p' = R p + t`, `v' = R v`.
    pub fn transformed(&self, r: &Matrix3<f64>, t: &Vector3<f64>) -> Kinematics {
        let mut big = Matrix6::zeros();
        big.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
        big.fixed_view_mut::<3, 3>(3, 3).copy_from(r);
        Kinematics {
            p: r * self.p + t,
            v: r * self.v,
            cov: big * self.cov * big.transpose(),
        }
    }

    /// Position covariance after `t` seconds of ballistic flight (first order).
    pub fn position_covariance_at(&self, t: f64) -> Matrix3<f64> {
        let pp = self.cov.fixed_view::<3, 3>(0, 0).into_owned();
        let pv = self.cov.fixed_view::<3, 3>(0, 3).into_owned();
        let vv = self.cov.fixed_view::<3, 3>(3, 3).into_owned();
        pp + (pv + pv.transpose()) * t + vv * (t * t)
    }
}

/// The outcome of eqs. 13-19 for one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// Seconds from the state's time to the closest approach.
    pub t_crit_s: f64,
    /// The predicted critical position `r(t_crit)`, m (body frame).
    pub critical_point_m: Vector3<f64>,
    /// `|r(t_crit)|`, m.
    pub miss_distance_m: f64,
    /// `|r_conf|` of eq. 17 (0 when the critical point is inside the sphere).
    pub confidence_norm: f64,
    /// `max(Lambda)`, m².
    pub max_eigenvalue_m2: f64,
    /// Eq. 18 or eq. 19 holds.
    pub collision: bool,
}

/// Eqs. 13-19 for body-frame kinematics `k` under gravity `g`, safety radius `r_safe`.
pub fn decide(
    k: &Kinematics,
    g: &Vector3<f64>,
    r_safe: f64,
    c: &DecisionConfig,
) -> Option<Decision> {
    let (t, dist) = critical_time(&k.p, &k.v, g)?;
    if t > c.horizon_s {
        return None;
    }
    let r = k.p + k.v * t + g * (0.5 * t * t);
    let mut sigma = k.position_covariance_at(t);
    if c.cross_track_only {
        let v = k.v + g * t;
        if v.norm() > 1e-9 {
            let n = v.normalize();
            let proj = Matrix3::identity() - n * n.transpose();
            // The along-track direction keeps a token variance so the ellipsoid stays regular;
            // r_dist has no component along it (r is normal to v at t_crit).
            sigma = proj * sigma * proj + n * n.transpose() * 1e-12;
        }
    }
    let sym = (sigma + sigma.transpose()) * 0.5;
    let eig = sym.symmetric_eigen();
    let lambdas = eig.eigenvalues.map(|l| l.max(1e-18));
    let max_eig = lambdas.max();
    if !max_eig.is_finite() || !dist.is_finite() {
        return None;
    }
    // Eq. 15: from the critical point to the closest point of the sphere.
    let r_dist = if dist > 0.0 {
        r * (r_safe / dist - 1.0)
    } else {
        Vector3::zeros()
    };
    // Eq. 17: in the principal axes, scaled by confidence_sigma standard deviations.
    let in_axes = eig.eigenvectors.transpose() * r_dist;
    let conf = Vector3::new(
        in_axes.x / (c.confidence_sigma * lambdas.x.sqrt()),
        in_axes.y / (c.confidence_sigma * lambdas.y.sqrt()),
        in_axes.z / (c.confidence_sigma * lambdas.z.sqrt()),
    );
    let conf_norm = if dist <= r_safe { 0.0 } else { conf.norm() };
    let sigma_lambda = c
        .max_eigenvalue_m2
        .unwrap_or((r_safe / c.confidence_sigma).powi(2));
    let trusted = max_eig <= sigma_lambda;
    let collision = trusted && (dist <= r_safe || conf_norm <= 1.0);
    Some(Decision {
        t_crit_s: t,
        critical_point_m: r,
        miss_distance_m: dist,
        confidence_norm: conf_norm,
        max_eigenvalue_m2: max_eig,
        collision,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn still(p: Vector3<f64>, v: Vector3<f64>, sd_p: f64, sd_v: f64) -> Kinematics {
        let mut cov = Matrix6::zeros();
        for i in 0..3 {
            cov[(i, i)] = sd_p * sd_p;
            cov[(i + 3, i + 3)] = sd_v * sd_v;
        }
        Kinematics { p, v, cov }
    }

    #[test]
    fn hand_computed_decisions() {
        // The paper's test: the full covariance at t_crit.
        let c = DecisionConfig {
            cross_track_only: false,
            ..DecisionConfig::default()
        };
        let g = Vector3::zeros();
        // Straight at the body: inside the sphere, collision.
        let k = still(
            Vector3::new(0.0, 0.0, 5.0),
            Vector3::new(0.0, 0.0, -10.0),
            0.01,
            0.01,
        );
        let d = decide(&k, &g, 0.5, &c).expect("approaching");
        assert!((d.t_crit_s - 0.5).abs() < 1e-9 && d.miss_distance_m < 1e-9 && d.collision);
        // 0.8 m to the side with tiny uncertainty: no collision; |r_dist| = 0.3 m.
        let k = still(
            Vector3::new(0.8, 0.0, 5.0),
            Vector3::new(0.0, 0.0, -10.0),
            0.01,
            0.01,
        );
        let d = decide(&k, &g, 0.5, &c).expect("approaching");
        assert!(!d.collision && (d.miss_distance_m - 0.8).abs() < 1e-9);
        // Isotropic σ at t_crit: sqrt(0.01² + 0.5² 0.01²); |r_conf| = 0.3 / (3 σ).
        let s = (0.01f64.powi(2) + 0.25 * 0.01f64.powi(2)).sqrt();
        assert!(
            (d.confidence_norm - 0.3 / (3.0 * s)).abs() < 1e-6,
            "{}",
            d.confidence_norm
        );
        // The same miss with σ = 0.15 m: 3σ = 0.45 > 0.3 reaches the sphere, collision.
        let k = still(
            Vector3::new(0.8, 0.0, 5.0),
            Vector3::new(0.0, 0.0, -10.0),
            0.15,
            0.0,
        );
        let d = decide(&k, &g, 0.5, &c).expect("approaching");
        assert!(d.collision && (d.confidence_norm - 0.3 / 0.45).abs() < 1e-6);
        // Too uncertain to trust (σ = 0.6 m > r_safe): no collision even when on course.
        let k = still(
            Vector3::new(0.0, 0.0, 5.0),
            Vector3::new(0.0, 0.0, -10.0),
            0.6,
            0.0,
        );
        assert!(!decide(&k, &g, 0.5, &c).expect("approaching").collision);
        // Moving away: nothing to decide.
        let k = still(
            Vector3::new(0.0, 0.0, 5.0),
            Vector3::new(0.0, 0.0, 1.0),
            0.01,
            0.01,
        );
        assert!(decide(&k, &g, 0.5, &c).is_none());
    }

    #[test]
    fn along_track_uncertainty_does_not_count_across_the_track() {
        let g = Vector3::zeros();
        // On course, certain across the track, 1 m of spread along it (the depth noise).
        let mut k = still(
            Vector3::new(0.0, 0.0, 5.0),
            Vector3::new(0.0, 0.0, -10.0),
            0.01,
            0.0,
        );
        k.cov[(2, 2)] = 1.0;
        let paper = DecisionConfig {
            cross_track_only: false,
            ..DecisionConfig::default()
        };
        let d = decide(&k, &g, 0.5, &paper).expect("approaching");
        assert!(
            !d.collision && (d.max_eigenvalue_m2 - 1.0).abs() < 1e-9,
            "not trusted: {d:?}"
        );
        let d = decide(&k, &g, 0.5, &DecisionConfig::default()).expect("approaching");
        assert!(d.collision && d.max_eigenvalue_m2 < 2e-4, "{d:?}");
        // Across the track the spread still counts: 0.8 m off with 0.15 m cross-track σ.
        let mut k = still(
            Vector3::new(0.8, 0.0, 5.0),
            Vector3::new(0.0, 0.0, -10.0),
            0.0,
            0.0,
        );
        k.cov[(0, 0)] = 0.0225;
        k.cov[(2, 2)] = 4.0;
        let d = decide(&k, &g, 0.5, &DecisionConfig::default()).expect("approaching");
        assert!(
            (d.confidence_norm - 0.3 / 0.45).abs() < 1e-6 && d.collision,
            "{d:?}"
        );
    }

    #[test]
    fn eq_10_transform_and_its_jacobian() {
        let (f, b) = (129.0, 0.12);
        let x = Vector6::new(3.096, -10.0, 12.9, 1.0, -25.8, -2.0);
        let mut p = Matrix6::zeros();
        p[(D, D)] = 0.01;
        let k = kinematics_from_state(&x, &p, f, b);
        // Z = f b / d = 5 m, X = b u / d = 0.5 m, Y = -1 m.
        assert!(
            (k.p - Vector3::new(0.5, -1.0, 5.0)).norm() < 1e-3,
            "{:?}",
            k.p
        );
        assert_eq!(k.v, Vector3::new(1.0, -2.0, -10.0));
        // var(Z) = (f b / d²)² var(d).
        let dz = f * b / (3.096f64 * 3.096);
        assert!((k.cov[(2, 2)] - dz * dz * 0.01).abs() < 1e-9);
        let r = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let t = k.transformed(&r, &Vector3::new(0.0, 0.0, -0.1));
        assert!((t.p - Vector3::new(1.0, 0.5, 4.9)).norm() < 1e-3);
        assert!((t.cov[(2, 2)] - k.cov[(2, 2)]).abs() < 1e-12);
    }
}
