//! The covariance of a stereo rig's joint fit: both cameras' intrinsics and distortion, the
//! extrinsics and one board pose per view pair, refined by a few Gauss-Newton steps from the
//! fit's result (numerical Jacobian, central differences), then `σ² (JᵀJ)⁻¹` with `σ²` the
//! residual variance per image coordinate.

use evade_rigs::camera::{CameraModel, Distortion, Intrinsics, StereoExtrinsics};
use nalgebra::{DMatrix, DVector, Rotation3, Vector2, Vector3};

use crate::calibrate::{BoardPose, IntrinsicSigma};

/// Standard deviations of a joint stereo fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StereoSigma {
    /// Left camera.
    pub left: IntrinsicSigma,
    /// Right camera.
    pub right: IntrinsicSigma,
    /// Of the rotation vector of `R` (left → right), radians.
    pub rotation_rad: [f64; 3],
    /// Of `T`, metres.
    pub translation_m: [f64; 3],
    /// Of the baseline `|T|`, metres.
    pub baseline_m: f64,
}

/// Which of the nine camera coefficients (fx, fy, cx, cy, k1, k2, p1, p2, k3) are free.
pub type FreeMask = [bool; 9];

fn camera_params(c: &CameraModel) -> [f64; 9] {
    let (i, d) = (c.intrinsics, c.distortion);
    [i.fx, i.fy, i.cx, i.cy, d.k1, d.k2, d.p1, d.p2, d.k3]
}

fn camera_from(base: &CameraModel, p: &[f64; 9]) -> CameraModel {
    CameraModel {
        intrinsics: Intrinsics {
            fx: p[0],
            fy: p[1],
            cx: p[2],
            cy: p[3],
        },
        distortion: Distortion::from_slice(&p[4..9]).unwrap_or_default(),
        ..*base
    }
}

struct Layout {
    free: [FreeMask; 2],
    pairs: usize,
}

impl Layout {
    fn len(&self) -> usize {
        self.free.iter().flatten().filter(|f| **f).count() + 6 + 6 * self.pairs
    }
}

struct State {
    cams: [[f64; 9]; 2],
    extr_r: Vector3<f64>,
    extr_t: Vector3<f64>,
    poses: Vec<(Vector3<f64>, Vector3<f64>)>,
}

impl State {
    fn vector(&self, l: &Layout) -> DVector<f64> {
        let mut v = Vec::with_capacity(l.len());
        for k in 0..2 {
            for j in 0..9 {
                if l.free[k][j] {
                    v.push(self.cams[k][j]);
                }
            }
        }
        v.extend(self.extr_r.iter().chain(self.extr_t.iter()));
        for (r, t) in &self.poses {
            v.extend(r.iter().chain(t.iter()));
        }
        DVector::from_vec(v)
    }

    fn set(&mut self, l: &Layout, v: &DVector<f64>) {
        let mut n = 0;
        for k in 0..2 {
            for j in 0..9 {
                if l.free[k][j] {
                    self.cams[k][j] = v[n];
                    n += 1;
                }
            }
        }
        self.extr_r = Vector3::new(v[n], v[n + 1], v[n + 2]);
        self.extr_t = Vector3::new(v[n + 3], v[n + 4], v[n + 5]);
        n += 6;
        for p in &mut self.poses {
            p.0 = Vector3::new(v[n], v[n + 1], v[n + 2]);
            p.1 = Vector3::new(v[n + 3], v[n + 4], v[n + 5]);
            n += 6;
        }
    }
}

/// One view pair's image points: left, right (board order).
pub type PairPoints<'a> = (&'a [Vector2<f64>], &'a [Vector2<f64>]);

/// The joint fit's problem: board points, each pair's left and right image points.
pub struct JointProblem<'a> {
    /// Board points (board frame).
    pub object: &'a [Vector3<f64>],
    /// Per pair: left image points, right image points.
    pub views: Vec<PairPoints<'a>>,
}

fn residuals(p: &JointProblem<'_>, base: &[CameraModel; 2], s: &State, out: &mut Vec<f64>) {
    out.clear();
    let cams = [
        camera_from(&base[0], &s.cams[0]),
        camera_from(&base[1], &s.cams[1]),
    ];
    let re = Rotation3::new(s.extr_r);
    for ((l, r), (pr, pt)) in p.views.iter().zip(&s.poses) {
        let rot = Rotation3::new(*pr);
        for ((x, ul), ur) in p.object.iter().zip(l.iter()).zip(r.iter()) {
            let xl = rot * x + pt;
            let xr = re * xl + s.extr_t;
            for (cam, pc, u) in [(&cams[0], xl, ul), (&cams[1], xr, ur)] {
                let q = cam.project(&pc).unwrap_or(Vector2::new(1e6, 1e6));
                out.push(q.x - u.x);
                out.push(q.y - u.y);
            }
        }
    }
}

/// Refines the joint fit by Gauss-Newton from `cameras`, `extrinsics` and the left board
/// poses, and returns the standard deviations at the optimum (`None` if `JᵀJ` is singular).
pub fn joint_sigma(
    p: &JointProblem<'_>,
    cameras: [&CameraModel; 2],
    extrinsics: &StereoExtrinsics,
    poses: &[BoardPose],
    free: [FreeMask; 2],
) -> Option<StereoSigma> {
    let base = [*cameras[0], *cameras[1]];
    let layout = Layout {
        free,
        pairs: poses.len(),
    };
    let mut s = State {
        cams: [camera_params(cameras[0]), camera_params(cameras[1])],
        extr_r: extrinsics.r.scaled_axis(),
        extr_t: extrinsics.t,
        poses: poses.iter().map(|(r, t)| (r.scaled_axis(), *t)).collect(),
    };
    let n_par = layout.len();
    let (mut r0, mut rp, mut rm) = (Vec::new(), Vec::new(), Vec::new());
    let mut cov = None;
    // Three steps: the start (the joint fit's cameras, the mono fit's poses) is close.
    for _ in 0..3 {
        let x = s.vector(&layout);
        residuals(p, &base, &s, &mut r0);
        let n_res = r0.len();
        if n_res <= n_par {
            return None;
        }
        let mut j = DMatrix::<f64>::zeros(n_res, n_par);
        for c in 0..n_par {
            let h = 1e-6 * x[c].abs().max(1e-2);
            let mut xp = x.clone();
            xp[c] += h;
            s.set(&layout, &xp);
            residuals(p, &base, &s, &mut rp);
            xp[c] -= 2.0 * h;
            s.set(&layout, &xp);
            residuals(p, &base, &s, &mut rm);
            for k in 0..n_res {
                j[(k, c)] = (rp[k] - rm[k]) / (2.0 * h);
            }
        }
        s.set(&layout, &x);
        let jtj = j.transpose() * &j;
        let r = DVector::from_column_slice(&r0);
        let inv = jtj.clone().try_inverse()?;
        let step = &inv * (j.transpose() * &r);
        let rss: f64 = r0.iter().map(|v| v * v).sum();
        cov = Some(inv * (rss / (n_res - n_par) as f64));
        s.set(&layout, &(x - step));
    }
    let cov = cov?;
    let sd = |i: usize| cov[(i, i)].max(0.0).sqrt();
    let mut n = 0;
    let mut cams = [[0.0; 9]; 2];
    for k in 0..2 {
        for jj in 0..9 {
            if free[k][jj] {
                cams[k][jj] = sd(n);
                n += 1;
            }
        }
    }
    let sigma = |c: &[f64; 9]| IntrinsicSigma {
        fx: c[0],
        fy: c[1],
        cx: c[2],
        cy: c[3],
        distortion: [c[4], c[5], c[6], c[7], c[8]],
    };
    let t = s.extr_t;
    let u = t / t.norm().max(1e-12);
    let mut var_b = 0.0;
    for a in 0..3 {
        for b in 0..3 {
            var_b += u[a] * u[b] * cov[(n + 3 + a, n + 3 + b)];
        }
    }
    Some(StereoSigma {
        left: sigma(&cams[0]),
        right: sigma(&cams[1]),
        rotation_rad: [sd(n), sd(n + 1), sd(n + 2)],
        translation_m: [sd(n + 3), sd(n + 4), sd(n + 5)],
        baseline_m: var_b.max(0.0).sqrt(),
    })
}
