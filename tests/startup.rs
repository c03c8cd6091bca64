//! What the `evade` binary loads at every start: the shared libraries it names (its ELF
//! `NEEDED` entries, read with binutils' `readelf`).
//!
//! OpenCV's videoio (the latency bench's frame cameras) pulls in some 240 shared libraries
//! (FFmpeg, GStreamer, ...) whose loading and symbol binding took 0.2-0.3 s of every command,
//! `evade info` included; it is linked only with the `frame-camera` feature. The calibrator's
//! core, imgproc and calib3d (about 25 libraries in all) come with the default `opencv`
//! feature, and the onboard build (`--no-default-features`) names no OpenCV library.

use std::process::Command;

/// The `NEEDED` entries of the `evade` binary under test.
fn needed() -> Vec<String> {
    let exe = env!("CARGO_BIN_EXE_evade");
    let out = Command::new("readelf")
        .args(["-d", "--wide", exe])
        .output()
        .expect("readelf (binutils) runs: this test needs it");
    assert!(
        out.status.success(),
        "readelf -d {exe}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| l.contains("(NEEDED)"))
        .filter_map(|l| {
            let start = l.find('[')? + 1;
            let end = l.rfind(']')?;
            Some(l[start..end].to_string())
        })
        .collect()
}

#[test]
fn frame_camera_libraries_are_linked_only_with_their_feature() {
    let libs = needed();
    assert!(
        libs.iter().any(|l| l.starts_with("libc.so")),
        "not a dynamic executable naming libc? {libs:?}"
    );
    let has = |name: &str| libs.iter().any(|l| l.starts_with(&format!("lib{name}.so")));
    assert_eq!(
        has("opencv_videoio"),
        cfg!(feature = "frame-camera"),
        "videoio linked without the frame-camera feature, or missing with it: {libs:?}"
    );
    assert_eq!(
        has("opencv_calib3d"),
        cfg!(feature = "opencv"),
        "calib3d and the opencv feature disagree: {libs:?}"
    );
    if !cfg!(feature = "opencv") && !cfg!(feature = "frame-camera") {
        assert!(
            !libs.iter().any(|l| l.contains("opencv")),
            "the onboard build names OpenCV libraries: {libs:?}"
        );
    }
}
