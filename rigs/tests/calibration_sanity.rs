//! Issue 18 items 8 and 9: calibrations with implausible values are refused at load, naming
//! the key, in every format: focal lengths of 1e300 or 1e-300 px, a principal point far
//! outside the image, huge distortion, a 1e6 m baseline, gravity of 1e12 m/s², resolutions
//! beyond the limits (refused before anything is allocated for them), a NaN `Q`, a
//! non-rotation `R1`, a Kalibr transform with a broken bottom row.

use std::path::Path;
use std::time::Instant;

use evade_rigs::calibration::{self, RmsPx, StereoCalibrationFile, evade, kalibr, opencv};
use evade_rigs::{Rig, catalog};
use nalgebra::Matrix3;

fn file(rig: Rig) -> StereoCalibrationFile {
    StereoCalibrationFile {
        rig,
        rms_px: RmsPx {
            left: 0.1,
            right: 0.1,
            stereo: 0.1,
        },
        board: "led-board-5x5-marker".into(),
        views_used: 20,
        e: Matrix3::identity(),
        f: Matrix3::identity(),
    }
}

fn base() -> Rig {
    catalog::load_rig("paper").expect("rig")
}

/// Loads `text`: the error message, or "" when it loads.
fn load(text: &str) -> String {
    let started = Instant::now();
    let r = calibration::from_text(text, Path::new("cal.yaml"));
    assert!(started.elapsed().as_secs_f64() < 1.0, "slow to refuse");
    r.err().map_or(String::new(), |e| e.to_string())
}

#[test]
fn the_base_rig_loads_in_every_format() {
    let cal = file(base());
    for text in [evade::write(&cal), opencv::write(&cal), kalibr::write(&cal)] {
        assert_eq!(load(&text), "");
    }
}

#[test]
fn implausible_values_are_refused_in_every_format() {
    type Edit = fn(&mut Rig);
    let cases: [(&str, Edit, &str); 8] = [
        ("fx 1e300", |r| r.left.intrinsics.fx = 1e300, "fx"),
        ("fx 1e-300", |r| r.right.intrinsics.fx = 1e-300, "fx"),
        (
            "cx 5000",
            |r| r.left.intrinsics.cx = 5000.0,
            "principal point",
        ),
        (
            "k1 1e6",
            |r| {
                let mut d = r.left.distortion.to_array();
                d[0] = 1e6;
                r.left.distortion = evade_rigs::camera::Distortion::from_slice(&d[..4]).expect("4");
            },
            "distortion coefficient",
        ),
        (
            "baseline 1e6 m",
            |r| r.extrinsics.t = r.extrinsics.t.normalize() * 1e6,
            "baseline",
        ),
        (
            "65535x65535",
            |r| {
                for c in [&mut r.left, &mut r.right] {
                    c.width = 65535;
                    c.height = 65535;
                }
            },
            "exceeds the limit",
        ),
        (
            "4096x4096",
            |r| {
                for c in [&mut r.left, &mut r.right] {
                    c.width = 4096;
                    c.height = 4096;
                    c.intrinsics.cx = 2047.5;
                    c.intrinsics.cy = 2047.5;
                    c.intrinsics.fx = 4000.0;
                    c.intrinsics.fy = 4000.0;
                }
            },
            "exceeds the limit",
        ),
        (
            "fy 0",
            |r| r.left.intrinsics.fy = 0.0,
            "focal lengths must be positive",
        ),
    ];
    for (what, edit, expect) in cases {
        let mut rig = base();
        edit(&mut rig);
        let cal = file(rig);
        for (format, text) in [
            ("evade", evade::write(&cal)),
            ("opencv", opencv::write(&cal)),
            ("kalibr", kalibr::write(&cal)),
        ] {
            let e = load(&text);
            assert!(
                e.contains("cal.yaml") && e.contains(expect),
                "{what} in {format}: '{e}'"
            );
        }
    }
    // Gravity exists only in evade's format.
    let mut rig = base();
    rig.gravity_left_mps2 *= 1e11;
    let e = load(&evade::write(&file(rig)));
    assert!(
        e.contains("rig.gravity_mps2") && e.contains("implausible"),
        "{e}"
    );
}

#[test]
fn broken_rectification_and_transforms_are_refused() {
    let cal = file(base());
    // evade: a NaN Q, a non-rotation R1.
    let mut v: serde_yaml::Value = serde_yaml::from_str(&evade::write(&cal)).expect("yaml");
    v["calibration"]["rectification"]["Q"][0][0] = serde_yaml::Value::from(f64::NAN);
    let e = load(&serde_yaml::to_string(&v).expect("yaml"));
    assert!(e.contains("calibration.rectification.Q"), "{e}");
    let mut v: serde_yaml::Value = serde_yaml::from_str(&evade::write(&cal)).expect("yaml");
    v["calibration"]["rectification"]["R1"][0][0] = serde_yaml::Value::from(2.0);
    let e = load(&serde_yaml::to_string(&v).expect("yaml"));
    assert!(
        e.contains("calibration.rectification.R1") && e.contains("rotation"),
        "{e}"
    );
    // OpenCV: a non-rotation R1.
    let t = opencv::write(&cal);
    let i = t.find("\nR1: !!opencv-matrix").expect("R1");
    let j = i + t[i..].find("data: [ ").expect("data") + 8;
    let broken = format!("{}2.{}", &t[..j], &t[j + t[j..].find(',').expect(",")..]);
    let e = load(&broken);
    assert!(e.contains("R1:") && e.contains("rotation"), "{e}");
    // Kalibr: a bottom row that is not [0, 0, 0, 1].
    let t = kalibr::write(&cal);
    assert!(t.contains("  - [0.0, 0.0, 0.0, 1.0]"));
    let e = load(&t.replace("  - [0.0, 0.0, 0.0, 1.0]", "  - [0.0, 0.5, 0.0, 1.0]"));
    assert!(e.contains("T_cn_cnm1") && e.contains("bottom row"), "{e}");
}

#[test]
fn boards_beyond_the_limits_are_refused() {
    let board = catalog::load_board("led-board-5x5-marker").expect("board");
    let text = board.to_yaml();
    let p = Path::new("board.yaml");
    let huge = text
        .replace(&format!("rows: {}", board.rows), "rows: 65535")
        .replace(&format!("cols: {}", board.cols), "cols: 65535");
    let e = evade_rigs::Board::from_yaml(&huge, p)
        .expect_err("huge")
        .to_string();
    assert!(e.contains("board.yaml") && e.contains("at most 256"), "{e}");
    let fast = text.replace(
        &format!(
            "blink_hz: {}",
            serde_yaml::to_string(&board.blink_hz).expect("f").trim()
        ),
        "blink_hz: 1e9",
    );
    assert_ne!(fast, text, "the edit applies");
    let e = evade_rigs::Board::from_yaml(&fast, p)
        .expect_err("fast")
        .to_string();
    assert!(e.contains("board.blink_hz"), "{e}");
}
