//! evade's own camera model (rigs, no OpenCV) agrees with OpenCV's projectPoints,
//! undistortPoints and stereoRectify.

use evade_rigs::camera::{CameraModel, Distortion, Intrinsics, StereoExtrinsics, stereo_rectify};
use nalgebra::{Rotation3, Vector3};
use opencv::core::{Mat, Point2d, Point3d, Rect, Size, TermCriteria, TermCriteria_Type, Vector};
use opencv::prelude::*;
use opencv::{calib3d, core};

fn k_mat(c: &CameraModel) -> Mat {
    let i = c.intrinsics;
    Mat::from_slice_2d(&[[i.fx, 0.0, i.cx], [0.0, i.fy, i.cy], [0.0, 0.0, 1.0]]).expect("K")
}

fn d_mat(c: &CameraModel) -> Mat {
    Mat::from_slice(&c.distortion.to_array())
        .expect("D")
        .try_clone()
        .expect("clone")
}

fn models() -> Vec<CameraModel> {
    let mk = |f: f64, fy: f64, cx: f64, cy: f64, d: [f64; 5]| CameraModel {
        width: 128,
        height: 128,
        intrinsics: Intrinsics { fx: f, fy, cx, cy },
        distortion: Distortion::from_slice(&d).expect("5"),
    };
    vec![
        mk(129.0, 129.0, 63.5, 63.5, [0.0; 5]),
        mk(
            101.2,
            100.6,
            64.8,
            62.1,
            [-0.28, 0.09, 0.0012, -0.0008, 0.0],
        ),
        mk(150.0, 152.0, 60.0, 66.0, [0.12, -0.3, -0.002, 0.003, 0.25]),
        // Strong barrel distortion that stays invertible over the whole sensor.
        mk(90.0, 90.0, 63.0, 64.0, [-0.3, 0.1, 0.0, 0.0, 0.0]),
    ]
}

#[test]
fn projection_matches_project_points() {
    for cam in models() {
        let mut pts = Vector::<Point3d>::new();
        let mut ours = Vec::new();
        for i in -4..=4 {
            for j in -4..=4 {
                let p = Vector3::new(
                    i as f64 * 0.11,
                    j as f64 * 0.09,
                    1.3 + 0.05 * (i * j) as f64,
                );
                pts.push(Point3d::new(p.x, p.y, p.z));
                ours.push(cam.project(&p).expect("in front"));
            }
        }
        let rvec = Mat::from_slice(&[0.0f64; 3])
            .expect("r")
            .try_clone()
            .expect("c");
        let tvec = Mat::from_slice(&[0.0f64; 3])
            .expect("t")
            .try_clone()
            .expect("c");
        let mut out = Vector::<Point2d>::new();
        calib3d::project_points_def(&pts, &rvec, &tvec, &k_mat(&cam), &d_mat(&cam), &mut out)
            .expect("projectPoints");
        for (o, p) in out.iter().zip(&ours) {
            let err = ((o.x - p.x).powi(2) + (o.y - p.y).powi(2)).sqrt();
            assert!(err < 1e-6, "{cam:?}: {err:e} px");
        }
    }
}

#[test]
fn undistortion_matches_undistort_points_iter() {
    for cam in models() {
        let mut px = Vector::<Point2d>::new();
        for u in (0..128).step_by(9) {
            for v in (0..128).step_by(9) {
                px.push(Point2d::new(u as f64, v as f64));
            }
        }
        let mut out = Vector::<Point2d>::new();
        let crit = TermCriteria::new(
            TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
            200,
            1e-14,
        )
        .expect("crit");
        calib3d::undistort_points_iter(
            &px,
            &mut out,
            &k_mat(&cam),
            &d_mat(&cam),
            &core::no_array(),
            &core::no_array(),
            crit,
        )
        .expect("undistortPoints");
        for (p, o) in px.iter().zip(out.iter()) {
            let n = cam.undistort(p.x, p.y);
            // Compare in pixels: both normalised points scaled by the focal length.
            let err = ((n.x - o.x) * cam.intrinsics.fx).hypot((n.y - o.y) * cam.intrinsics.fy);
            assert!(err < 1e-6, "{cam:?} at ({}, {}): {err:e} px", p.x, p.y);
        }
    }
}

#[test]
fn rectification_matches_stereo_rectify() {
    let ms = models();
    for (left, right, ext) in [
        (
            ms[0],
            ms[0],
            StereoExtrinsics {
                r: Rotation3::identity(),
                t: Vector3::new(-0.12, 0.0, 0.0),
            },
        ),
        (
            ms[1],
            ms[3],
            StereoExtrinsics {
                r: Rotation3::from_euler_angles(0.01, -0.02, 0.005),
                t: Vector3::new(-0.118, 0.003, 0.002),
            },
        ),
        (
            ms[2],
            ms[1],
            StereoExtrinsics {
                r: Rotation3::from_euler_angles(-0.004, 0.03, -0.01),
                t: Vector3::new(-0.15, -0.004, 0.006),
            },
        ),
    ] {
        let ours = stereo_rectify(&left, &right, &ext);
        let r = ext.r.matrix();
        let r_cv = Mat::from_slice_2d(&[
            [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
            [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
            [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
        ])
        .expect("R");
        let t_cv = Mat::from_slice_2d(&[[ext.t.x], [ext.t.y], [ext.t.z]]).expect("T");
        let (mut r1, mut r2, mut p1, mut p2, mut q) = (
            Mat::default(),
            Mat::default(),
            Mat::default(),
            Mat::default(),
            Mat::default(),
        );
        let (mut roi1, mut roi2) = (Rect::default(), Rect::default());
        calib3d::stereo_rectify(
            &k_mat(&left),
            &d_mat(&left),
            &k_mat(&right),
            &d_mat(&right),
            Size::new(128, 128),
            &r_cv,
            &t_cv,
            &mut r1,
            &mut r2,
            &mut p1,
            &mut p2,
            &mut q,
            calib3d::CALIB_ZERO_DISPARITY,
            -1.0,
            Size::new(0, 0),
            Some(&mut roi1),
            Some(&mut roi2),
        )
        .expect("stereoRectify");
        let at = |m: &Mat, i: i32, j: i32| *m.at_2d::<f64>(i, j).expect("elem");
        for i in 0..3 {
            for j in 0..3 {
                assert!(
                    (at(&r1, i, j) - ours.r1[(i as usize, j as usize)]).abs() < 1e-9,
                    "R1"
                );
                assert!(
                    (at(&r2, i, j) - ours.r2[(i as usize, j as usize)]).abs() < 1e-9,
                    "R2"
                );
            }
        }
        let (op1, op2) = (ours.p1(), ours.p2());
        for i in 0..3 {
            for j in 0..4 {
                // OpenCV keeps the corner points it averages in single precision.
                let tol = if j == 2 { 1e-4 } else { 1e-9 };
                assert!(
                    (at(&p1, i, j) - op1[i as usize][j as usize]).abs() < tol,
                    "P1[{i}][{j}]: {} vs {}",
                    at(&p1, i, j),
                    op1[i as usize][j as usize]
                );
                assert!(
                    (at(&p2, i, j) - op2[i as usize][j as usize]).abs() < tol,
                    "P2[{i}][{j}]: {} vs {}",
                    at(&p2, i, j),
                    op2[i as usize][j as usize]
                );
            }
        }
    }
}
