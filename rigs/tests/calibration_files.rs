//! Calibration files: every format evade writes reads back to the same rig, recognised by
//! content; bad files are errors naming the key.

use std::path::Path;

use evade_rigs::calibration::{
    self, CalibrationFormat, RmsPx, StereoCalibrationFile, evade, kalibr, opencv, ros,
};
use evade_rigs::camera::Distortion;
use evade_rigs::{Rig, catalog};
use nalgebra::Matrix3;

fn sample() -> StereoCalibrationFile {
    let mut rig = catalog::load_rig("dvs128-4mm").expect("rig");
    // k3 = 0 so that Kalibr's four coefficients hold the whole model.
    for cam in [&mut rig.left, &mut rig.right] {
        let mut d = cam.distortion.to_array();
        d[4] = 0.0;
        cam.distortion = Distortion::from_slice(&d).expect("5");
    }
    StereoCalibrationFile {
        rig,
        rms_px: RmsPx {
            left: 0.08,
            right: 0.09,
            stereo: 0.1,
        },
        board: "led-board-5x5-marker".into(),
        views_used: 20,
        e: Matrix3::from_fn(|i, j| (i * 3 + j) as f64 * 0.1),
        f: Matrix3::from_fn(|i, j| (i + j) as f64 * 1e-4),
    }
}

fn assert_same(a: &Rig, b: &Rig, tol: f64, what: &str) {
    for (x, y) in [(&a.left, &b.left), (&a.right, &b.right)] {
        assert_eq!((x.width, x.height), (y.width, y.height), "{what}");
        let (i, j) = (x.intrinsics, y.intrinsics);
        for (u, v) in [(i.fx, j.fx), (i.fy, j.fy), (i.cx, j.cx), (i.cy, j.cy)] {
            assert!(
                (u - v).abs() <= tol * u.abs().max(1.0),
                "{what}: {u} vs {v}"
            );
        }
        for (u, v) in x.distortion.to_array().iter().zip(y.distortion.to_array()) {
            assert!((u - v).abs() <= tol, "{what}: distortion {u} vs {v}");
        }
    }
    assert!(
        (a.extrinsics.r.matrix() - b.extrinsics.r.matrix())
            .abs()
            .max()
            <= tol,
        "{what}"
    );
    assert!(
        (a.extrinsics.t - b.extrinsics.t).abs().max() <= tol,
        "{what}"
    );
}

#[test]
fn every_format_reads_back_by_content() {
    let cal = sample();
    let p = Path::new("mem.yaml");
    for (text, format, tol) in [
        (evade::write(&cal), CalibrationFormat::Evade, 1e-12),
        (opencv::write(&cal), CalibrationFormat::OpenCv, 1e-14),
        (kalibr::write(&cal), CalibrationFormat::Kalibr, 1e-12),
    ] {
        let (rig, got) = calibration::from_text(&text, p).unwrap_or_else(|e| panic!("{e}\n{text}"));
        assert_eq!(got, format);
        assert_same(&cal.rig, &rig, tol, &format!("{format:?}"));
    }
}

#[test]
fn evade_file_is_a_rig_file_with_rectification() {
    let cal = sample();
    let text = evade::write(&cal);
    let file: evade_rigs::rig::RigFile = serde_yaml::from_str(&text).expect("yaml");
    let c = file.calibration.expect("calibration section");
    let rect = cal.rectification();
    assert_eq!(c.rectification.p2[0][3], -rect.f_px * rect.baseline_m);
    assert!(
        rect.baseline_m > 0.0 && c.rectification.p2[0][3] < 0.0,
        "Tx = -f·b < 0"
    );
    assert_eq!(c.rms_px.stereo, 0.1);
    assert_eq!(c.image_size, [128, 128]);
}

#[test]
fn opencv_text_looks_like_filestorage() {
    let text = opencv::write(&sample());
    assert!(text.starts_with("%YAML:1.0\n---\n"));
    assert!(text.contains("K1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ "));
    for k in [
        "D1", "K2", "D2", "R", "T", "E", "F", "R1", "R2", "P1", "P2", "Q",
    ] {
        assert!(text.contains(&format!("\n{k}: !!opencv-matrix")), "{k}");
    }
    assert!(
        text.contains("rms: 1.0000000000000001e-01")
            || text.contains("rms: 1.0000000000000000e-01")
    );
}

#[test]
fn kalibr_has_four_float_coefficients_and_the_chain_transform() {
    let cal = sample();
    let text = kalibr::write(&cal);
    let doc: serde_yaml::Value = serde_yaml::from_str(&text).expect("yaml");
    let d = doc["cam0"]["distortion_coeffs"].as_sequence().expect("seq");
    assert_eq!(d.len(), 4);
    // Floats, as Kalibr's reader insists (129.0, not 129).
    for v in doc["cam1"]["intrinsics"].as_sequence().expect("seq") {
        assert!(v.is_f64(), "{v:?}");
    }
    let t = &doc["cam1"]["T_cn_cnm1"];
    assert_eq!(t[0][3].as_f64(), Some(cal.rig.extrinsics.t.x));
    assert_eq!(t[3][3].as_f64(), Some(1.0));
    assert_eq!(doc["cam1"]["resolution"][0].as_u64(), Some(128));
}

/// Regression: the camera name was written unquoted, so `left: cam #1` broke the file.
#[test]
fn ros_camera_names_that_need_quoting_round_trip() {
    let cal = sample();
    for name in [
        "left: cam #1",
        "yes",
        "1.5",
        " padded",
        "dvs_left",
        "it's \"quoted\"",
    ] {
        let info = ros::CameraInfo::mono(name, &cal.rig.left);
        let text = ros::write(&info);
        let back = ros::read(&text, Path::new("mono.yaml")).expect(&text);
        assert_eq!(back.name, name, "{text}");
    }
}

#[test]
fn ros_camera_info_round_trips() {
    let cal = sample();
    let rect = cal.rectification();
    let info = ros::CameraInfo {
        name: "dvs_right".into(),
        camera: cal.rig.right,
        rectification: rect.r2,
        projection: rect.p2(),
    };
    let text = ros::write(&info);
    assert!(text.contains("distortion_model: plumb_bob"));
    assert!(!text.contains("dt:"));
    let back = ros::read(&text, Path::new("right.yaml")).expect("reads");
    assert_eq!(back.name, "dvs_right");
    assert!((back.projection[0][3] + rect.f_px * rect.baseline_m).abs() < 1e-9);
    assert!((back.rectification - rect.r2).abs().max() < 1e-12);
    let mono = ros::CameraInfo::mono("dvs", &cal.rig.left);
    let m = ros::read(&ros::write(&mono), Path::new("mono.yaml")).expect("reads");
    assert_eq!(m.rectification, Matrix3::identity());
    assert_eq!(m.projection[0][0], cal.rig.left.intrinsics.fx);
    assert_eq!(m.projection[0][3], 0.0);
}

#[test]
fn bad_files_name_the_key() {
    let cal = sample();
    let p = Path::new("bad.yaml");
    let cases = [
        (
            opencv::write(&cal).replace("\nT: !!opencv", "\nTT: !!opencv"),
            "T",
        ),
        (
            opencv::write(&cal).replace("image_width: 128", "image_width: -3"),
            "image_width",
        ),
        (
            kalibr::write(&cal).replace("intrinsics: [", "intrinsics: [.nan, "),
            "cam0.intrinsics",
        ),
        (
            kalibr::write(&cal).replace("pinhole", "omni"),
            "camera_model",
        ),
        (
            evade::write(&cal).replace("intrinsics:", "intrinsic:"),
            "intrinsic",
        ),
        ("hello: 1\n".to_string(), "not a calibration"),
    ];
    for (text, key) in cases {
        let e = calibration::from_text(&text, p).expect_err(key).to_string();
        assert!(e.contains("bad.yaml") && e.contains(key), "{key}: {e}");
    }
    // A rotation that is not one.
    let t = opencv::write(&cal);
    let i = t.find("\nR: !!opencv-matrix").expect("R");
    let j = i + t[i..].find("data: [ ").expect("data") + 8;
    let broken = format!("{}2.{}", &t[..j], &t[j + t[j..].find(',').expect(",")..]);
    let e = calibration::from_text(&broken, p)
        .expect_err("R")
        .to_string();
    assert!(e.contains("R:") && e.contains("rotation"), "{e}");
}

/// Kalibr's other distortion models are refused by name, not read as radtan: `equidistant`
/// (Kalibr's fisheye) and `fov`, on either camera, through the content-sniffing loader and the
/// Kalibr reader alike.
#[test]
fn kalibr_refuses_equidistant_and_fov_by_name() {
    let text = kalibr::write(&sample());
    assert_eq!(text.matches("distortion_model: radtan").count(), 2);
    let p = Path::new("camchain.yaml");
    for model in ["equidistant", "fov"] {
        let both = text.replace(
            "distortion_model: radtan",
            &format!("distortion_model: {model}"),
        );
        // Only cam1's (the second) model changed.
        let i = text.rfind("distortion_model: radtan").expect("cam1");
        let right = format!(
            "{}distortion_model: {model}{}",
            &text[..i],
            &text[i + "distortion_model: radtan".len()..]
        );
        for (t, cam) in [(&both, "cam0"), (&right, "cam1")] {
            for e in [
                calibration::from_text(t, p).expect_err(model).to_string(),
                kalibr::read(t, p).expect_err(model).to_string(),
            ] {
                assert!(
                    e.contains("camchain.yaml")
                        && e.contains(&format!("{cam}.distortion_model"))
                        && e.contains(&format!("\"{model}\"")),
                    "{model} {cam}: {e}"
                );
            }
        }
    }
}
