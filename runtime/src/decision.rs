//! Trajectory propagation and the maneuver decision (sections V-E and V-F).
//!
//! The EKF's mixed state is turned into a position and velocity in the rectified frame
//! (eq. 10) with a first-order covariance transform, then into the body frame; the ballistic
//! model (eq. 8) is propagated to the critical time of eq. 14 (the first future minimum of
//! the distance, [`crate::closest::critical_time`]).
//!
//! # The critical point's uncertainty, with `t_crit` uncertain too
//!
//! The paper propagates the covariance to a fixed `t_crit` (eq. 16). But `t_crit` is itself a
//! function of the state: it solves `phi(t, x) = r(t)·r'(t) = 0` (eq. 14) with
//! `r(t) = p + v t + g t²/2`, `r'(t) = v + g t`, `x = [p; v]`. By the implicit function
//! theorem, with `phi_t = |r'|² + r·g > 0` at a minimum,
//!
//! ```text
//! dt_crit/dx = T = -[ r'^T ,  t r'^T + r^T ] / phi_t                  (1 x 6)
//! r_c(x) = r(t_crit(x), x):  J_c = [ I , t I ] + r' T                  (3 x 6)
//! Sigma_c = J_c Sigma J_c^T,      sigma_t² = T Sigma T^T
//! ```
//!
//! `Sigma_c` replaces eq. 16's `Sigma_r(t_crit)`: it holds every first-order uncertainty of
//! *where* the ball is closest, and `sigma_t` that of *when*. An error along the track (the
//! depth noise, dominant at range) shifts `t_crit` and leaves the closest point almost where it
//! is: to first order `r_c` moves in the plane normal to `r'`, which is why the earlier
//! cross-track projection worked; `Sigma_c` is that projection done exactly, including gravity
//! and the rotation of the track by velocity errors. Because `Sigma_c` is (nearly) of rank 2,
//! the probability that the true closest point lies inside the ellipsoid `|r_conf| <= 1` of
//! eq. 17 scaled by `k` is the χ² distribution with 2 degrees of freedom, so for a confidence
//! level `c` (the explicit parameter `confidence`), `k = sqrt(-2 ln(1 - c))` (3.44 at the
//! paper's 99.73 %, where the paper's `3` holds 98.9 % of a 2-D ellipse).
//!
//! # When the ball arrives
//!
//! The linearisation above, and the warning itself, mean something only if the ball is known
//! to be coming: `t_crit` must be in the future with confidence `c`, i.e.
//! `t_crit - k_t sigma_t > 0` with `k_t` the one-sided normal quantile of `c` (2.78 at
//! 99.73 %). A track whose along-track velocity is unknown (right after an initialisation, when
//! `sigma(Zdot)` is of the order of the speed itself) gives `sigma_t` of the order of `t_crit`
//! and fails this test however small its cross-track spread.
//!
//! # The decision
//!
//! A collision is predicted (eqs. 18-19) when the prediction is trusted — the largest
//! eigenvalue of `Sigma_c` at most `sigma_lambda` and the arrival confident as above — and the
//! critical point is inside the safety sphere or the sphere lies within the `k` ellipsoid
//! (`|r_conf| <= 1`, eq. 17 with `Sigma_c`).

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
}

/// The confidence scales of a confidence level (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Confidence {
    /// The level, in (0, 1).
    pub level: f64,
    /// Scale of the critical point's ellipse (eq. 17): `sqrt(-2 ln(1 - level))`, the χ²
    /// quantile of 2 degrees of freedom.
    pub k_position: f64,
    /// One-sided normal quantile of `level`, for the arrival time.
    pub k_time: f64,
}

impl Confidence {
    /// The scales of `level` (in (0, 1)).
    pub fn new(level: f64) -> Self {
        Confidence {
            level,
            k_position: (-2.0 * (1.0 - level).ln()).sqrt(),
            k_time: normal_quantile(level),
        }
    }
}

/// The standard normal distribution's quantile (Acklam's rational approximation, relative
/// error below 1.2e-9).
fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const DD: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((DD[0] * q + DD[1]) * q + DD[2]) * q + DD[3]) * q + 1.0)
    };
    const LOW: f64 = 0.024_25;
    if p < LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p <= 1.0 - LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    }
}

/// The outcome of eqs. 13-19 for one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// Seconds from the state's time to the closest approach.
    pub t_crit_s: f64,
    /// Standard deviation of `t_crit`, s (first order, see the module documentation).
    pub t_crit_sigma_s: f64,
    /// The miss vector: the predicted critical position `r(t_crit)` relative to the vehicle,
    /// m (body frame).
    pub miss_vector_m: Vector3<f64>,
    /// `|r(t_crit)|`, m.
    pub miss_distance_m: f64,
    /// `|r_conf|` of eq. 17 (0 when the critical point is inside the sphere).
    pub confidence_norm: f64,
    /// `max(Lambda)` of the critical point's covariance, m².
    pub max_eigenvalue_m2: f64,
    /// The arrival is confident: `t_crit - k_t sigma_t > 0`.
    pub arrival_confident: bool,
    /// Eq. 18 or eq. 19 holds, the prediction trusted.
    pub collision: bool,
}

/// Eqs. 13-19 for body-frame kinematics `k` under gravity `g`, safety radius `r_safe`, with
/// the critical point's covariance through `t_crit` (module documentation): the critical
/// time (eqs. 13-14, [`critical_time`]), the critical point's covariance
/// (`CriticalSpread`, eq. 16), the distance to the sphere (`to_sphere`, eq. 15), the
/// confidence vector (`confidence_vector`, eq. 17) and the two tests (`eq18`,
/// `eq19`).
pub fn decide(
    k: &Kinematics,
    g: &Vector3<f64>,
    r_safe: f64,
    c: &DecisionConfig,
) -> Option<Decision> {
    let conf = Confidence::new(c.confidence);
    let (t, dist) = critical_time(&k.p, &k.v, g)?;
    if t > c.horizon_s {
        return None;
    }
    let r = k.p + k.v * t + g * (0.5 * t * t);
    let spread = CriticalSpread::new(k, g, t)?;
    let max_eig = spread.lambdas.max();
    if !max_eig.is_finite() || !dist.is_finite() || !spread.sigma_t.is_finite() {
        return None;
    }
    let r_dist = to_sphere(&r, dist, r_safe);
    let kp = conf.k_position;
    let conf_norm = if dist <= r_safe {
        0.0
    } else {
        confidence_vector(&spread, &r_dist, kp).norm()
    };
    let sigma_lambda = c.max_eigenvalue_m2.unwrap_or((r_safe / kp).powi(2));
    let arrival_confident = t - conf.k_time * spread.sigma_t > 0.0;
    let collision = arrival_confident
        && (eq18(max_eig, sigma_lambda, dist, r_safe) || eq19(max_eig, sigma_lambda, conf_norm));
    Some(Decision {
        t_crit_s: t,
        t_crit_sigma_s: spread.sigma_t,
        miss_vector_m: r,
        miss_distance_m: dist,
        confidence_norm: conf_norm,
        max_eigenvalue_m2: max_eig,
        arrival_confident,
        collision,
    })
}

/// Eq. 16 with `t_crit` uncertain too (module documentation): the critical point's
/// covariance `Σ_c = J_c Σ J_cᵀ` in its principal axes, `Σ_c = U Λ Uᵀ`, and the standard
/// deviation `σ_t = √(T Σ Tᵀ)` of `t_crit`, where `T = −[ṙᵀ, t ṙᵀ + rᵀ] / φ_t`,
/// `J_c = [I, t I] + ṙ T` and `φ_t = |ṙ|² + r·g`.
#[derive(Clone, Copy, Debug)]
struct CriticalSpread {
    /// `U`: the principal axes (columns).
    axes: Matrix3<f64>,
    /// `Λ`, each at least 1e-12 m² (the along-track direction keeps a token variance so the
    /// ellipsoid stays regular; `r_dist` has no component along it, `r` being normal to `ṙ`
    /// at `t_crit`).
    lambdas: Vector3<f64>,
    /// `σ_t`, s.
    sigma_t: f64,
}

impl CriticalSpread {
    /// The spread of `k`'s critical point at `t` under `g`; `None` unless `φ_t > 0` (a
    /// minimum of the distance).
    fn new(k: &Kinematics, g: &Vector3<f64>, t: f64) -> Option<Self> {
        let r = k.p + k.v * t + g * (0.5 * t * t);
        let rd = k.v + g * t;
        let phi_t = rd.norm_squared() + r.dot(g);
        if phi_t.is_nan() || phi_t <= 0.0 {
            return None;
        }
        // dt_crit/dx and the critical point's Jacobian J_c = [I, t I] + r' T.
        let mut tx = SMatrix::<f64, 1, 6>::zeros();
        for i in 0..3 {
            tx[i] = -rd[i] / phi_t;
            tx[3 + i] = -(t * rd[i] + r[i]) / phi_t;
        }
        let mut jc = SMatrix::<f64, 3, 6>::zeros();
        for i in 0..3 {
            jc[(i, i)] = 1.0;
            jc[(i, 3 + i)] = t;
        }
        jc += rd * tx;
        let sigma = jc * k.cov * jc.transpose();
        let var_t = (tx * k.cov * tx.transpose())[0];
        let sym = (sigma + sigma.transpose()) * 0.5;
        let eig = sym.symmetric_eigen();
        Some(CriticalSpread {
            axes: eig.eigenvectors,
            lambdas: eig.eigenvalues.map(|l| l.max(1e-12)),
            sigma_t: var_t.max(0.0).sqrt(),
        })
    }
}

/// Eq. 15: from the critical point to the closest point of the sphere,
/// `r_dist = (r_safe / ‖r(t_crit)‖ − 1) · r(t_crit)` (zero at the centre). `dist` is
/// `‖r(t_crit)‖`.
fn to_sphere(r: &Vector3<f64>, dist: f64, r_safe: f64) -> Vector3<f64> {
    if dist > 0.0 {
        r * (r_safe / dist - 1.0)
    } else {
        Vector3::zeros()
    }
}

/// Eq. 17 with `Σ_c`: `r_dist` in the principal axes, scaled by `k` standard deviations,
/// `_U r_conf = (k √Λ)⁻¹ · Uᵀ · r_dist` (the paper's `k` is 3; see [`Confidence`]).
fn confidence_vector(spread: &CriticalSpread, r_dist: &Vector3<f64>, k: f64) -> Vector3<f64> {
    let l = &spread.lambdas;
    let in_axes = spread.axes.transpose() * r_dist;
    Vector3::new(
        in_axes.x / (k * l.x.sqrt()),
        in_axes.y / (k * l.y.sqrt()),
        in_axes.z / (k * l.z.sqrt()),
    )
}

/// Eq. 18: the prediction is trusted and the critical point is inside the safety sphere,
/// `max(Λ) ≤ σ_λ ∧ ‖r(t_crit)‖ ≤ r_safe`.
fn eq18(max_lambda: f64, sigma_lambda: f64, dist: f64, r_safe: f64) -> bool {
    max_lambda <= sigma_lambda && dist <= r_safe
}

/// Eq. 19: the prediction is trusted and the sphere reaches into the confidence ellipsoid,
/// `max(Λ) ≤ σ_λ ∧ ‖_U r_conf(t_crit)‖ ≤ 1`.
fn eq19(max_lambda: f64, sigma_lambda: f64, conf_norm: f64) -> bool {
    max_lambda <= sigma_lambda && conf_norm <= 1.0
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
    fn confidence_scales() {
        let c = Confidence::new(0.9973);
        // χ²(2) quantile: -2 ln(0.0027) = 11.829006; one-sided normal quantile 2.7822.
        assert!((c.k_position - 11.829_006f64.sqrt()).abs() < 1e-5, "{c:?}");
        assert!((c.k_time - 2.782_2).abs() < 1e-3, "{c:?}");
        for (p, z) in [
            (0.5, 0.0),
            (0.975, 1.959_964),
            (0.001, -3.090_232),
            (0.8413, 0.999_815),
        ] {
            assert!(
                (normal_quantile(p) - z).abs() < 1e-5,
                "{p}: {}",
                normal_quantile(p)
            );
        }
    }

    #[test]
    fn hand_computed_decisions() {
        let c = DecisionConfig::default();
        let k_p = Confidence::new(c.confidence).k_position;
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
        // sigma_t² = |dt/dp|² sp² + |dt/dv|² sv² = (0.1² + 0.05²) 0.01².
        assert!(
            (d.t_crit_sigma_s - 0.01 * 0.0125f64.sqrt()).abs() < 1e-9,
            "{d:?}"
        );
        // 0.8 m to the side with tiny uncertainty: no collision; r_dist = (-0.3, 0, 0).
        let k = still(
            Vector3::new(0.8, 0.0, 5.0),
            Vector3::new(0.0, 0.0, -10.0),
            0.01,
            0.01,
        );
        let d = decide(&k, &g, 0.5, &c).expect("approaching");
        assert!(!d.collision && (d.miss_distance_m - 0.8).abs() < 1e-9);
        // By hand: J_c rows x = [1 0 0 | 0.5 0 0], z = [0 0 0 | 0.08 0 0], so in (x, z)
        // Sigma_c = [[a, c], [c, e]] with a = sp² + 0.25 sv², c = 0.04 sv², e = 0.0064 sv².
        let (a, cc, e): (f64, f64, f64) = (1e-4 + 0.25e-4, 0.04e-4, 0.0064e-4);
        let mahalanobis = (0.09 * e / (a * e - cc * cc)).sqrt();
        assert!(
            (d.confidence_norm - mahalanobis / k_p).abs() < 1e-6 * mahalanobis,
            "{} vs {}",
            d.confidence_norm,
            mahalanobis / k_p
        );
        // The same miss with sigma = 0.14 m: k sigma = 0.48 > 0.3 reaches the sphere.
        let k = still(
            Vector3::new(0.8, 0.0, 5.0),
            Vector3::new(0.0, 0.0, -10.0),
            0.14,
            0.0,
        );
        let d = decide(&k, &g, 0.5, &c).expect("approaching");
        assert!(
            d.collision && (d.confidence_norm - 0.3 / (k_p * 0.14)).abs() < 1e-6,
            "{d:?}"
        );
        // Too uncertain to trust (sigma = 0.6 m > r_safe / k): no collision even on course.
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
    fn along_track_uncertainty_sets_when_not_where() {
        let g = Vector3::zeros();
        let c = DecisionConfig::default();
        // On course, certain across the track, 1 m of depth spread: t_crit is known to
        // 0.1 s, the closest point hardly moves: a collision.
        let mut k = still(
            Vector3::new(0.0, 0.0, 5.0),
            Vector3::new(0.0, 0.0, -10.0),
            0.01,
            0.0,
        );
        k.cov[(2, 2)] = 1.0;
        let d = decide(&k, &g, 0.5, &c).expect("approaching");
        assert!(d.collision && d.max_eigenvalue_m2 < 2e-4, "{d:?}");
        assert!(
            (d.t_crit_sigma_s - 0.1).abs() < 1e-6 && d.arrival_confident,
            "{d:?}"
        );
        // The same with the speed along the track unknown to 10 m/s (a fresh track): when the
        // ball arrives is unknown (sigma_t = 0.5 s = t_crit), so no warning.
        k.cov[(5, 5)] = 100.0;
        let d = decide(&k, &g, 0.5, &c).expect("approaching");
        assert!(!d.arrival_confident && !d.collision, "{d:?}");
        // Across the track the spread still counts: 0.8 m off with 0.14 m cross-track sigma.
        let mut k = still(
            Vector3::new(0.8, 0.0, 5.0),
            Vector3::new(0.0, 0.0, -10.0),
            0.0,
            0.0,
        );
        k.cov[(0, 0)] = 0.0196;
        k.cov[(2, 2)] = 1.0;
        let d = decide(&k, &g, 0.5, &c).expect("approaching");
        let k_p = Confidence::new(c.confidence).k_position;
        assert!(
            (d.confidence_norm - 0.3 / (k_p * 0.14)).abs() < 1e-6 && d.collision,
            "{d:?}"
        );
    }

    proptest::proptest! {
        /// The critical point's first-order covariance: its Jacobian through t_crit (implicit
        /// function theorem) against finite differences of eq. 14 solved again.
        #[test]
        fn critical_point_jacobian_matches_finite_differences(
            px in -1.0f64..1.0, py in -1.0f64..1.0, pz in 2.0f64..7.0,
            vx in -1.0f64..1.0, vy in -3.0f64..1.0, vz in -14.0f64..-6.0,
            i in 0usize..6,
        ) {
            let g = Vector3::new(0.0, 9.81, 0.0);
            let x0 = Vector6::new(px, py, pz, vx, vy, vz);
            let solve = |x: &Vector6<f64>| {
                let (p, v) = (x.fixed_rows::<3>(0).into_owned(), x.fixed_rows::<3>(3).into_owned());
                let (t, _) = critical_time(&p, &v, &g).expect("approaching");
                (t, p + v * t + g * (0.5 * t * t))
            };
            let h = 1e-6;
            let mut e = Vector6::zeros();
            e[i] = h;
            let ((tp, rp), (tm, rm)) = (solve(&(x0 + e)), solve(&(x0 - e)));
            // Unit variance on state i only: Sigma_c's column i is J_c[:, i]², sigma_t = |T_i|.
            let mut cov = Matrix6::zeros();
            cov[(i, i)] = 1.0;
            let k = Kinematics { p: Vector3::new(px, py, pz), v: Vector3::new(vx, vy, vz), cov };
            let c = DecisionConfig { horizon_s: 10.0, ..DecisionConfig::default() };
            let d = decide(&k, &g, 0.5, &c).expect("approaching");
            let dt = (tp - tm) / (2.0 * h);
            proptest::prop_assert!((d.t_crit_sigma_s - dt.abs()).abs() < 1e-5 * (1.0 + dt.abs()),
                "sigma_t {} vs {}", d.t_crit_sigma_s, dt.abs());
            let dr = (rp - rm) / (2.0 * h);
            proptest::prop_assert!((d.max_eigenvalue_m2 - dr.norm_squared().max(1e-12)).abs()
                < 1e-5 * (1.0 + dr.norm_squared()), "{} vs {}", d.max_eigenvalue_m2, dr.norm_squared());
        }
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
