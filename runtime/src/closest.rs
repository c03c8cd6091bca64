//! The critical time of the paper's eq. 14: when a ballistic object `p(t) = p0 + v t + a t²`
//! (`a = g/2`) is closest to the body origin. `d|p|²/dt = 0` is the cubic
//! `2|a|² t³ + 3 (a·v) t² + (|v|² + 2 a·p0) t + p0·v = 0`, solved here in closed form
//! (Cardano, or the trigonometric form when it has three real roots), falling back to the
//! quadratic or linear case when `|a|` vanishes.

use nalgebra::Vector3;

/// Up to three real roots, without allocating.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Roots {
    n: usize,
    r: [f64; 3],
}

impl Roots {
    fn of(values: &[f64]) -> Self {
        let mut out = Roots::default();
        for &v in values {
            if v.is_finite() && out.n < 3 {
                out.r[out.n] = v;
                out.n += 1;
            }
        }
        out.r[..out.n].sort_by(f64::total_cmp);
        out
    }

    /// The roots, ascending.
    pub fn as_slice(&self) -> &[f64] {
        &self.r[..self.n]
    }
}

/// Real roots of `c3 t³ + c2 t² + c1 t + c0 = 0`, ascending (degenerate leading coefficients
/// fall back to the quadratic and linear cases; an identically zero polynomial has none).
pub fn real_roots(c3: f64, c2: f64, c1: f64, c0: f64) -> Roots {
    let scale = c3.abs().max(c2.abs()).max(c1.abs()).max(c0.abs());
    if scale == 0.0 || !scale.is_finite() {
        return Roots::default();
    }
    let eps = 1e-12 * scale;
    if c3.abs() > eps {
        cubic(c2 / c3, c1 / c3, c0 / c3)
    } else if c2.abs() > eps {
        let disc = c1 * c1 - 4.0 * c2 * c0;
        if disc < 0.0 {
            Roots::default()
        } else {
            // The numerically stable pair.
            let q = -0.5 * (c1 + c1.signum() * disc.sqrt());
            if q != 0.0 {
                Roots::of(&[q / c2, c0 / q])
            } else {
                Roots::of(&[q / c2])
            }
        }
    } else if c1.abs() > eps {
        Roots::of(&[-c0 / c1])
    } else {
        Roots::default()
    }
}

/// Roots of the monic cubic `t³ + a t² + b t + c`.
fn cubic(a: f64, b: f64, c: f64) -> Roots {
    // Depressed cubic t = x - a/3: x³ + p x + q = 0.
    let shift = a / 3.0;
    let p = b - a * a / 3.0;
    let q = 2.0 * a * a * a / 27.0 - a * b / 3.0 + c;
    let disc = (q / 2.0).powi(2) + (p / 3.0).powi(3);
    let mut buf = [0.0; 3];
    let n = if disc > 0.0 {
        // One real root (Cardano).
        let s = disc.sqrt();
        buf[0] = (-q / 2.0 + s).cbrt() + (-q / 2.0 - s).cbrt();
        1
    } else if p == 0.0 {
        1
    } else {
        // Three real roots (trigonometric form).
        let m = 2.0 * (-p / 3.0).sqrt();
        let arg = (3.0 * q / (p * m)).clamp(-1.0, 1.0);
        let theta = arg.acos() / 3.0;
        for (k, x) in buf.iter_mut().enumerate() {
            *x = m * (theta - 2.0 * std::f64::consts::PI * k as f64 / 3.0).cos();
        }
        3
    };
    for x in &mut buf[..n] {
        *x -= shift;
        // One Newton step on the original cubic polishes cancellation error.
        let t = *x;
        let f = ((t + a) * t + b) * t + c;
        let df = (3.0 * t + 2.0 * a) * t + b;
        if df != 0.0 {
            *x = t - f / df;
        }
    }
    Roots::of(&buf[..n])
}

/// Eqs. 13-14: the first future time `t_crit > 0` (seconds) at which
/// `r(t) = p0 + v t + g t²/2` has a local minimum of its distance to the origin,
/// `r(t_crit) · ṙ(t_crit) = 0`, and that distance `‖r(t_crit)‖`; `None` when the distance
/// only grows from now on.
pub fn critical_time(p0: &Vector3<f64>, v: &Vector3<f64>, g: &Vector3<f64>) -> Option<(f64, f64)> {
    let a = g / 2.0;
    let (c3, c2, c1, c0) = (
        2.0 * a.norm_squared(),
        3.0 * a.dot(v),
        v.norm_squared() + 2.0 * a.dot(p0),
        p0.dot(v),
    );
    let at = |t: f64| p0 + v * t + a * (t * t);
    real_roots(c3, c2, c1, c0)
        .as_slice()
        .iter()
        .copied()
        .filter(|&t| t > 0.0)
        // A minimum: the derivative of the cubic (half the second derivative of |p|²) > 0.
        .find(|&t| 3.0 * c3 * t * t + 2.0 * c2 * t + c1 > 0.0)
        .map(|t| (t, at(t).norm()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn hand_computed_cases() {
        // Straight at the origin at 5 m/s from 5 m, no gravity: closest at 1 s, distance 0.
        let (t, d) = critical_time(
            &Vector3::new(0.0, 0.0, 5.0),
            &Vector3::new(0.0, 0.0, -5.0),
            &Vector3::zeros(),
        )
        .expect("approaching");
        assert!((t - 1.0).abs() < 1e-12 && d < 1e-12, "{t} {d}");
        // Passing 1 m to the side: closest at 1 s, 1 m away.
        let (t, d) = critical_time(
            &Vector3::new(1.0, 0.0, 5.0),
            &Vector3::new(0.0, 0.0, -5.0),
            &Vector3::zeros(),
        )
        .expect("approaching");
        assert!((t - 1.0).abs() < 1e-12 && (d - 1.0).abs() < 1e-12);
        // Moving away: none.
        assert!(
            critical_time(
                &Vector3::new(0.0, 0.0, 5.0),
                &Vector3::new(0.0, 0.0, 1.0),
                &Vector3::zeros()
            )
            .is_none()
        );
        // Dropped from 1 m above (y down): falls through the origin at sqrt(2/9.81) s.
        let (t, d) = critical_time(
            &Vector3::new(0.0, -1.0, 0.0),
            &Vector3::zeros(),
            &Vector3::new(0.0, 9.81, 0.0),
        )
        .expect("falls");
        assert!(
            (t - (2.0f64 / 9.81).sqrt()).abs() < 1e-9 && d < 1e-9,
            "{t} {d}"
        );
    }

    #[test]
    fn roots_of_known_cubics() {
        // (t - 1)(t - 2)(t - 3) = t³ - 6t² + 11t - 6.
        let r = real_roots(1.0, -6.0, 11.0, -6.0);
        let r = r.as_slice();
        assert_eq!(r.len(), 3);
        for (x, y) in r.iter().zip([1.0, 2.0, 3.0]) {
            assert!((x - y).abs() < 1e-12, "{r:?}");
        }
        // t³ + t + 1: one real root.
        let r = real_roots(1.0, 0.0, 1.0, 1.0);
        let r = r.as_slice();
        assert_eq!(r.len(), 1);
        assert!((r[0] + 0.682_327_803_828_019_3).abs() < 1e-12);
        assert_eq!(real_roots(0.0, 1.0, 0.0, -4.0).as_slice(), &[-2.0, 2.0]);
        assert_eq!(real_roots(0.0, 0.0, 2.0, -1.0).as_slice(), &[0.5]);
        assert!(real_roots(0.0, 0.0, 0.0, 0.0).as_slice().is_empty());
    }

    proptest! {
        /// Against brute force: no sampled time before t_crit is a local minimum that is
        /// closer, and the distance at t_crit is a minimum of the sampled neighbourhood.
        #[test]
        fn matches_brute_force(
            px in -5.0f64..5.0, py in -5.0f64..5.0, pz in 0.5f64..8.0,
            vx in -3.0f64..3.0, vy in -6.0f64..3.0, vz in -12.0f64..1.0,
            gy in prop_oneof![Just(0.0), Just(9.81)],
        ) {
            let (p0, v, g) = (Vector3::new(px, py, pz), Vector3::new(vx, vy, vz), Vector3::new(0.0, gy, 0.0));
            let dist = |t: f64| (p0 + v * t + g * (t * t / 2.0)).norm();
            let horizon = 5.0;
            let n = 50_000;
            let step = horizon / n as f64;
            // First sampled local minimum in (0, horizon).
            let first = (1..n).map(|k| k as f64 * step).find(|&t| dist(t) <= dist(t - step) && dist(t) <= dist(t + step));
            match (critical_time(&p0, &v, &g), first) {
                (Some((t, d)), Some(b)) if t < horizon - step => {
                    prop_assert!((t - b).abs() <= 2.0 * step, "t_crit {} vs brute force {}", t, b);
                    prop_assert!((d - dist(t)).abs() < 1e-9);
                }
                (None, Some(b)) => prop_assert!(b >= horizon - 2.0 * step, "missed a minimum at {}", b),
                _ => {}
            }
        }
    }
}
