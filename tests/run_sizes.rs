//! `evade run` refuses events that do not fit the calibration's pixel array: a text recording
//! (which does not state its size) of a 320x240 sensor against a 128x128 calibration is an
//! error naming the file, the size and the first bad event, never silent noise; and
//! `--sensor-size` declares a text file's size.

use std::path::Path;
use std::process::{Command, Output};

fn evade(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_evade"))
        .args(args)
        .output()
        .expect("evade runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A text recording (`t_s x y p` lines) of `n` events spread over a `w` x `h` array.
fn write_text(path: &Path, w: u32, h: u32, n: u32) {
    let mut s = String::new();
    for i in 0..n {
        let (x, y) = ((i * 37) % w, (i * 11) % h);
        s.push_str(&format!("{:.6} {x} {y} {}\n", f64::from(i) * 1e-4, i % 2));
    }
    std::fs::write(path, s).expect("write");
}

#[test]
fn events_outside_the_calibration_are_an_error_naming_file_size_and_event() {
    let dir = tempfile::tempdir().expect("tempdir");
    let big = dir.path().join("qvga.txt");
    write_text(&big, 320, 240, 5_000);
    let big_s = big.to_str().expect("utf8");
    let o = evade(&[
        "run",
        "--calibration",
        "paper",
        "--left",
        big_s,
        "--right",
        big_s,
    ]);
    let err = stderr(&o);
    assert!(!o.status.success(), "accepted: {err}");
    assert!(!err.contains("panicked"), "{err}");
    // The first event outside 128x128 is event 4 (x = 148, y = 44).
    for want in ["qvga.txt", "128x128", "event 4 ", "x = 148", "y = 44"] {
        assert!(err.contains(want), "message lacks '{want}': {err}");
    }
    // Declared: refused up front, naming both sizes.
    let o = evade(&[
        "run",
        "--calibration",
        "paper",
        "--left",
        big_s,
        "--right",
        big_s,
        "--sensor-size",
        "320x240",
    ]);
    let err = stderr(&o);
    assert!(!o.status.success(), "accepted: {err}");
    for want in ["qvga.txt", "320x240", "128x128", "--sensor-size"] {
        assert!(err.contains(want), "message lacks '{want}': {err}");
    }
    let o = evade(&[
        "run",
        "--calibration",
        "paper",
        "--left",
        big_s,
        "--right",
        big_s,
        "--sensor-size",
        "320by240",
    ]);
    assert!(!o.status.success() && stderr(&o).contains("WIDTHxHEIGHT"));
    // A text recording that fits runs, with or without the flag.
    let small = dir.path().join("dvs.txt");
    write_text(&small, 128, 128, 5_000);
    let small_s = small.to_str().expect("utf8");
    for extra in [&[][..], &["--sensor-size", "128x128"][..]] {
        let mut args = vec![
            "run",
            "--calibration",
            "paper",
            "--left",
            small_s,
            "--right",
            small_s,
        ];
        args.extend_from_slice(extra);
        let o = evade(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    }
}
