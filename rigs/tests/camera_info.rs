//! A pair of ROS camera_info files is a stereo calibration: the real ESVO (rpg DAVIS240C) pair
//! reads with its T_right_left, the extrinsics implied by R and P agree with it, evade's own
//! camera_info output reads back to the rig it came from, and MVSEC's equidistant pair is
//! refused by name.

use std::path::{Path, PathBuf};

use evade_rigs::calibration::{self, CalibrationFormat, ros};
use evade_rigs::camera::{Distortion, stereo_rectify};
use evade_rigs::catalog;

fn formats(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/realdata/formats")
        .join(name);
    assert!(p.exists(), "{} is missing (needs ../shared)", p.display());
    p
}

#[test]
fn rpg_davis240c_pair() {
    let (l, r) = (
        formats("ros_camera_info_rpg_left.yaml"),
        formats("ros_camera_info_rpg_right.yaml"),
    );
    let spec = format!("{},{}", l.display(), r.display());
    let (rig, format) = calibration::load_spec(&spec).expect("loads");
    assert_eq!(format, CalibrationFormat::RosCameraInfo);
    assert_eq!((rig.left.width, rig.left.height), (240, 180));
    assert_eq!((rig.right.width, rig.right.height), (240, 180));
    assert_eq!(rig.left.intrinsics.fx, 196.639);
    assert_eq!(rig.right.intrinsics.cy, 88.1131);
    // Four plumb_bob coefficients: k3 = 0.
    assert_eq!(rig.left.distortion.to_array()[0], -0.336733);
    assert_eq!(rig.left.distortion.to_array()[4], 0.0);
    // T_right_left as the file has it.
    assert!((rig.extrinsics.t.x + 0.1479883582369969).abs() < 1e-12);
    assert!((rig.extrinsics.baseline_m() - 0.148).abs() < 0.001);
    // The rectification the files ship implies nearly the same extrinsics (their R and P
    // came from this T_right_left; both are printed to 6 digits).
    let text = |p: &Path| std::fs::read_to_string(p).expect("read");
    let li = ros::read(&text(&l), &l).expect("left");
    let ri = ros::read(&text(&r), &r).expect("right");
    let from_rp = ros::extrinsics_from_rectification(&li, &ri, &r).expect("R, P");
    let dr = (from_rp.r.inverse() * rig.extrinsics.r).angle();
    assert!(dr < 2e-3, "rotation differs by {dr} rad");
    assert!(
        (from_rp.t - rig.extrinsics.t).norm() < 2e-3 * rig.extrinsics.baseline_m(),
        "{:?} vs {:?}",
        from_rp.t,
        rig.extrinsics.t
    );
}

#[test]
fn mvsec_equidistant_is_refused_by_name() {
    let spec = format!(
        "{},{}",
        formats("ros_camera_info_upenn_left.yaml").display(),
        formats("ros_camera_info_upenn_right.yaml").display()
    );
    let msg = calibration::load_spec(&spec)
        .expect_err("fisheye")
        .to_string();
    assert!(
        msg.contains("equidistant") && msg.contains("ros_camera_info_upenn_left.yaml"),
        "{msg}"
    );
}

#[test]
fn one_camera_info_file_asks_for_the_pair() {
    let msg = calibration::load(&formats("ros_camera_info_rpg_left.yaml"))
        .expect_err("one camera")
        .to_string();
    assert!(msg.contains("left.yaml,right.yaml"), "{msg}");
}

/// What `evade calib` writes (R and P from the rectification, no T_right_left) reads back to
/// the rig it came from, at a size other than 128x128.
#[test]
fn evade_written_pair_reads_back() {
    let mut rig = catalog::load_rig("dvs128-4mm").expect("rig");
    for cam in [&mut rig.left, &mut rig.right] {
        cam.width = 346;
        cam.height = 260;
        cam.intrinsics.cx = 173.0;
        cam.intrinsics.cy = 130.0;
        cam.distortion = Distortion::from_slice(&[-0.1, 0.02, 1e-4, -2e-4, 0.0]).expect("5");
    }
    let rect = stereo_rectify(&rig.left, &rig.right, &rig.extrinsics);
    let dir = tempfile::tempdir().expect("tempdir");
    let mut paths = Vec::new();
    for (name, cam, r, p) in [
        ("left", &rig.left, rect.r1, rect.p1()),
        ("right", &rig.right, rect.r2, rect.p2()),
    ] {
        let info = ros::CameraInfo {
            name: format!("dvs_{name}"),
            camera: *cam,
            rectification: r,
            projection: p,
        };
        let path = dir.path().join(format!("{name}.yaml"));
        std::fs::write(&path, ros::write(&info)).expect("write");
        paths.push(path);
    }
    let back = ros::read_pair(&paths[0], &paths[1]).expect("reads");
    assert_eq!(back.left, rig.left);
    assert_eq!(back.right, rig.right);
    let dr = (back.extrinsics.r.inverse() * rig.extrinsics.r).angle();
    assert!(dr < 1e-6, "{dr}");
    assert!((back.extrinsics.t - rig.extrinsics.t).norm() < 1e-7);
}
