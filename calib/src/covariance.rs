//! The covariance of a stereo rig's joint fit: both cameras' intrinsics and distortion, the
//! extrinsics and one board pose per view pair, refined by Gauss-Newton from the fit's result
//! (numerical Jacobian, central differences) with optional zero-mean Gaussian priors on
//! coefficients, then `σ² (JᵀJ + σ² Λ)⁻¹` with `σ²` the residual variance per image
//! coordinate and `Λ` the priors' inverse variances (`σ² (JᵀJ)⁻¹` without priors).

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

/// The joint fit refined from a start: both cameras, the extrinsics, the left board poses,
/// the RMS error (per point, over both cameras, as OpenCV's `stereoCalibrate` gives it) and
/// the standard deviations at the optimum.
#[derive(Clone, Debug)]
pub struct JointFit {
    /// Left and right camera.
    pub cameras: [CameraModel; 2],
    /// `X_right = R X_left + T`.
    pub extrinsics: StereoExtrinsics,
    /// Per pair, the board pose in the left camera.
    pub poses: Vec<BoardPose>,
    /// RMS reprojection error per point, px.
    pub rms_px: f64,
    /// Standard deviations.
    pub sigma: StereoSigma,
}

/// Zero-mean Gaussian priors on the nine camera coefficients (fx, fy, cx, cy, k1, k2, p1, p2,
/// k3) of each camera, as standard deviations (`f64::INFINITY`: none).
pub type Priors = [[f64; 9]; 2];

/// No prior on any coefficient.
pub const NO_PRIORS: Priors = [[f64::INFINITY; 9]; 2];

/// Refines the joint fit by Gauss-Newton from `cameras`, `extrinsics` and the left board
/// poses, and returns the standard deviations at the optimum (`None` if `JᵀJ` is singular).
pub fn joint_sigma(
    p: &JointProblem<'_>,
    cameras: [&CameraModel; 2],
    extrinsics: &StereoExtrinsics,
    poses: &[BoardPose],
    free: [FreeMask; 2],
) -> Option<StereoSigma> {
    joint_refine(p, cameras, extrinsics, poses, free, &NO_PRIORS).map(|f| f.sigma)
}

/// The image residuals at `s` and their Jacobian (central differences) with respect to the
/// free parameters, then with respect to each coefficient in `extra` (camera, coefficient).
fn jacobian(
    p: &JointProblem<'_>,
    base: &[CameraModel; 2],
    s: &mut State,
    layout: &Layout,
    extra: &[(usize, usize)],
) -> (Vec<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (mut r0, mut rp, mut rm) = (Vec::new(), Vec::new(), Vec::new());
    residuals(p, base, s, &mut r0);
    let n_res = r0.len();
    let x = s.vector(layout);
    let mut j = DMatrix::<f64>::zeros(n_res, x.len());
    for c in 0..x.len() {
        let h = 1e-6 * x[c].abs().max(1e-2);
        let mut xp = x.clone();
        xp[c] += h;
        s.set(layout, &xp);
        residuals(p, base, s, &mut rp);
        xp[c] -= 2.0 * h;
        s.set(layout, &xp);
        residuals(p, base, s, &mut rm);
        for k in 0..n_res {
            j[(k, c)] = (rp[k] - rm[k]) / (2.0 * h);
        }
    }
    s.set(layout, &x);
    let mut je = DMatrix::<f64>::zeros(n_res, extra.len());
    for (c, &(cam, coef)) in extra.iter().enumerate() {
        let v = s.cams[cam][coef];
        let h = 1e-6 * v.abs().max(1e-2);
        s.cams[cam][coef] = v + h;
        residuals(p, base, s, &mut rp);
        s.cams[cam][coef] = v - h;
        residuals(p, base, s, &mut rm);
        s.cams[cam][coef] = v;
        for k in 0..n_res {
            je[(k, c)] = (rp[k] - rm[k]) / (2.0 * h);
        }
    }
    (r0, j, je)
}

/// Minimises `Σ r² / s² + Σ (θ / σ_prior)²` over the free parameters by Gauss-Newton (with
/// step halving) from `cameras`, `extrinsics` and the left board `poses`: `r` the image
/// residuals, `s²` their variance per coordinate (`RSS / (n - parameters)`), `θ` a free
/// coefficient with a finite entry in `priors`. The covariance at the optimum is
/// `s² (JᵀJ + s² Λ)⁻¹`, `Λ` the priors' inverse variances, so a coefficient the data hardly
/// constrain is kept near zero and its trade-off with the others (p1, p2 with the principal
/// point) counted in their standard deviations.
///
/// A finite entry in `priors` for a coefficient that is held fixed (not free) is the size of a
/// term the model leaves out but the lens may have (p1, p2 after the F-test dropped them):
/// the fit moves by `A δ` when the term is `δ`, `A = (JᵀJ + s² Λ)⁻¹ Jᵀ J_δ`, and with `δ` of
/// standard deviation `σ_δ` the covariance gains `σ_δ² A Aᵀ`. `None` if the normal matrix is
/// singular or there are no more residuals than parameters.
pub fn joint_refine(
    p: &JointProblem<'_>,
    cameras: [&CameraModel; 2],
    extrinsics: &StereoExtrinsics,
    poses: &[BoardPose],
    free: [FreeMask; 2],
    priors: &Priors,
) -> Option<JointFit> {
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
    let finite = |sd: f64| sd.is_finite() && sd > 0.0;
    // Inverse prior variances of the free parameters, in the layout's order, and the fixed
    // coefficients with a size.
    let mut lambda = DVector::<f64>::zeros(n_par);
    let mut omitted = Vec::new();
    let mut omitted_sd = Vec::new();
    let mut n = 0;
    for k in 0..2 {
        for j in 0..9 {
            let sd = priors[k][j];
            if free[k][j] {
                if finite(sd) {
                    lambda[n] = 1.0 / (sd * sd);
                }
                n += 1;
            } else if finite(sd) {
                omitted.push((k, j));
                omitted_sd.push(sd);
            }
        }
    }
    let mut rp = Vec::new();
    let rss_of = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>();
    let objective = |rss: f64, x: &DVector<f64>, s2: f64| {
        rss + s2
            * x.iter()
                .zip(lambda.iter())
                .map(|(a, l)| a * a * l)
                .sum::<f64>()
    };
    // Gauss-Newton steps, then the covariance at the last point; the start (OpenCV's joint
    // fit, the mono fit's poses) is close, so a few steps converge.
    let mut steps = 0;
    let (cov, r0) = loop {
        let x = s.vector(&layout);
        let last = steps == 8;
        let (r0, j, je) = jacobian(p, &base, &mut s, &layout, if last { &omitted } else { &[] });
        let n_res = r0.len();
        if n_res <= n_par {
            return None;
        }
        let rss = rss_of(&r0);
        let s2 = rss / (n_res - n_par) as f64;
        let mut normal = j.transpose() * &j;
        for c in 0..n_par {
            normal[(c, c)] += s2 * lambda[c];
        }
        let inv = normal.try_inverse()?;
        if last {
            let mut cov = &inv * s2;
            if !omitted.is_empty() {
                let a = &inv * (j.transpose() * &je);
                for (c, sd) in omitted_sd.iter().enumerate() {
                    let col = a.column(c);
                    cov += col * col.transpose() * (sd * sd);
                }
            }
            break (cov, r0);
        }
        let r = DVector::from_column_slice(&r0);
        let gradient = j.transpose() * &r + x.component_mul(&lambda) * s2;
        let step = &inv * gradient;
        // Halve the step while it makes the objective worse.
        let before = objective(rss, &x, s2);
        let mut t = 1.0;
        let mut improved = false;
        for _ in 0..6 {
            let xn = &x - &step * t;
            s.set(&layout, &xn);
            residuals(p, &base, &s, &mut rp);
            if objective(rss_of(&rp), &xn, s2) <= before {
                improved = true;
                break;
            }
            t *= 0.5;
        }
        if !improved {
            s.set(&layout, &x);
        }
        // Converged when no parameter moved by more than a thousandth of its σ: one more
        // Jacobian at the final point for the covariance.
        let small =
            (0..n_par).all(|i| (t * step[i]).abs() <= 1e-3 * (s2 * inv[(i, i)]).max(0.0).sqrt());
        steps = if small || !improved { 8 } else { steps + 1 };
    };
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
    let points = (r0.len() / 2).max(1);
    Some(JointFit {
        cameras: [
            camera_from(&base[0], &s.cams[0]),
            camera_from(&base[1], &s.cams[1]),
        ],
        extrinsics: StereoExtrinsics {
            r: Rotation3::new(s.extr_r),
            t: s.extr_t,
        },
        poses: s
            .poses
            .iter()
            .map(|(r, t)| (Rotation3::new(*r), *t))
            .collect(),
        rms_px: (rss_of(&r0) / points as f64).sqrt(),
        sigma: StereoSigma {
            left: sigma(&cams[0]),
            right: sigma(&cams[1]),
            rotation_rad: [sd(n), sd(n + 1), sd(n + 2)],
            translation_m: [sd(n + 3), sd(n + 4), sd(n + 5)],
            baseline_m: var_b.max(0.0).sqrt(),
        },
    })
}
