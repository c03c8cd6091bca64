//! evade's OpenCV stereo YAML is readable by cv::FileStorage itself, with the same numbers.

use evade_rigs::calibration::{RmsPx, StereoCalibrationFile, opencv as cvfile};
use evade_rigs::catalog;
use nalgebra::Matrix3;
use opencv::core::{FileStorage, FileStorage_Mode, Mat};
use opencv::prelude::*;

#[test]
fn filestorage_reads_every_matrix() {
    let rig = catalog::load_rig("dvs128-4mm").expect("rig");
    let cal = StereoCalibrationFile {
        rig,
        rms_px: RmsPx {
            left: 0.08,
            right: 0.09,
            stereo: 0.1,
        },
        board: "led-board-5x5".into(),
        views_used: 12,
        e: Matrix3::from_fn(|i, j| (i * 3 + j) as f64 - 4.0),
        f: Matrix3::from_fn(|i, j| (i + 2 * j) as f64 * 1e-5),
    };
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("stereo.yaml");
    std::fs::write(&path, cvfile::write(&cal)).expect("write");
    let fs = FileStorage::new(
        path.to_str().expect("utf8"),
        FileStorage_Mode::READ as i32,
        "",
    )
    .expect("opens");
    assert!(fs.is_opened().expect("is_opened"));
    let mat = |k: &str| -> Mat { fs.get(k).expect(k).mat().expect(k) };
    let at = |m: &Mat, i: i32, j: i32| *m.at_2d::<f64>(i, j).expect("at");
    assert_eq!(
        fs.get("image_width").expect("w").to_i32().expect("int"),
        128
    );
    assert_eq!(
        fs.get("image_height").expect("h").to_i32().expect("int"),
        128
    );
    let k1 = mat("K1");
    let i = cal.rig.left.intrinsics;
    assert_eq!(
        (at(&k1, 0, 0), at(&k1, 1, 1), at(&k1, 0, 2), at(&k1, 1, 2)),
        (i.fx, i.fy, i.cx, i.cy)
    );
    let d2 = mat("D2");
    assert_eq!(d2.cols(), 5);
    for (k, v) in cal.rig.right.distortion.to_array().iter().enumerate() {
        assert_eq!(at(&d2, 0, k as i32), *v);
    }
    let r = mat("R");
    let t = mat("T");
    for a in 0..3 {
        assert_eq!(at(&t, a, 0), cal.rig.extrinsics.t[a as usize]);
        for b in 0..3 {
            assert_eq!(
                at(&r, a, b),
                cal.rig.extrinsics.r.matrix()[(a as usize, b as usize)]
            );
        }
    }
    let e = mat("E");
    assert_eq!(at(&e, 2, 1), cal.e[(2, 1)]);
    let rect = cal.rectification();
    let p2 = mat("P2");
    assert_eq!((p2.rows(), p2.cols()), (3, 4));
    assert!((at(&p2, 0, 3) + rect.f_px * rect.baseline_m).abs() < 1e-12);
    let q = mat("Q");
    assert_eq!((q.rows(), q.cols()), (4, 4));
    for k in ["F", "R1", "R2", "P1"] {
        assert!(!mat(k).empty(), "{k}");
    }
    assert_eq!(fs.get("rms").expect("rms").real().expect("real"), 0.1);
}
