//! Issue 18 through the binary: `evade run` survives timing faults (one bad timestamp costs
//! that event only) and gives explicit hints, in the summary JSON, about wrong stereo inputs
//! (swapped, identical, empty, non-overlapping or offset clocks).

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

/// The summary line of `evade run --json --calibration paper --left L --right R`.
fn summary(left: &Path, right: &Path) -> serde_json::Value {
    let o = evade(&[
        "run",
        "--json",
        "--calibration",
        "paper",
        "--left",
        left.to_str().expect("utf8"),
        "--right",
        right.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let last: serde_json::Value =
        serde_json::from_str(out.lines().last().expect("a line")).expect("json");
    assert_eq!(last["type"], "summary", "{last}");
    last
}

fn hints(s: &serde_json::Value) -> Vec<String> {
    s["input_hints"]
        .as_array()
        .expect("input_hints")
        .iter()
        .map(|h| h.as_str().expect("text").to_string())
        .collect()
}

/// Rewrites a text recording's timestamps (seconds) with `f`; `None` drops the line.
fn retime(text: &str, mut f: impl FnMut(usize, f64) -> Option<f64>) -> String {
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        let mut parts = line.split_whitespace();
        let t: f64 = parts.next().expect("t").parse().expect("seconds");
        let rest: Vec<&str> = parts.collect();
        if let Some(t) = f(i, t) {
            out.push_str(&format!("{t:.6} {}\n", rest.join(" ")));
        }
    }
    out
}

#[test]
fn run_survives_timing_faults_and_hints_at_wrong_inputs() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = |n: &str| dir.path().join(n);
    let o = evade(&[
        "sim",
        "throw",
        "--hit",
        "--seed",
        "31",
        "--format",
        "txt",
        "--out",
        p("t").to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (left, right) = (p("t/left.txt"), p("t/right.txt"));
    let base = summary(&left, &right);
    assert_eq!(base["warning"], true, "{base}");
    let base_m = base["measurements"].as_u64().expect("n");
    assert!(base_m > 20, "{base}");
    assert_eq!(base["inputs"]["left"]["clock_outliers_dropped"], 0);
    assert!(hints(&base).is_empty(), "{base}");

    // Item 4: one left timestamp 268 s in the future (a flipped bit 28) in the middle of the
    // throw. It costs that event: the warning stays, and the summary says what was dropped.
    let text = std::fs::read_to_string(&left).expect("left");
    let n = text.lines().count();
    let bad = retime(&text, |i, t| {
        Some(if i == n / 2 {
            t + (1u64 << 28) as f64 * 1e-6
        } else {
            t
        })
    });
    std::fs::write(p("left_future.txt"), bad).expect("write");
    let s = summary(&p("left_future.txt"), &right);
    assert_eq!(s["warning"], true, "{s}");
    assert_eq!(s["inputs"]["left"]["clock_outliers_dropped"], 1, "{s}");
    let m = s["measurements"].as_u64().expect("n");
    assert!(m + 2 >= base_m && m <= base_m + 2, "{m} vs {base_m}");
    assert!(s["dropped_backwards"][0].as_u64().expect("n") < 10, "{s}");
    assert!(
        hints(&s).iter().any(|h| h.contains("far out of line")),
        "{s}"
    );
    // ... and one in the past.
    let bad = retime(&text, |i, t| Some(if i == n / 3 { 0.0 } else { t }));
    std::fs::write(p("left_past.txt"), bad).expect("write");
    let s = summary(&p("left_past.txt"), &right);
    assert_eq!(s["warning"], true, "{s}");
    assert_eq!(s["inputs"]["left"]["clock_outliers_dropped"], 1, "{s}");

    // Item 10: swapped inputs.
    let s = summary(&right, &left);
    assert!(hints(&s).iter().any(|h| h.contains("look swapped")), "{s}");
    // The same file twice, and a copy of it.
    let s = summary(&left, &left);
    assert!(
        hints(&s).iter().any(|h| h.contains("same recording")),
        "{s}"
    );
    std::fs::copy(&left, p("copy.txt")).expect("copy");
    let s = summary(&left, &p("copy.txt"));
    assert!(
        hints(&s).iter().any(|h| h.contains("same recording")),
        "{s}"
    );
    // An empty camera.
    std::fs::write(p("empty.txt"), "").expect("write");
    let s = summary(&left, &p("empty.txt"));
    assert_eq!(s["inputs"]["right"]["events"], 0, "{s}");
    assert!(
        hints(&s)
            .iter()
            .any(|h| h.contains("right recording has no events")),
        "{s}"
    );
    // Clocks that do not overlap.
    let rtext = std::fs::read_to_string(&right).expect("right");
    std::fs::write(p("right_later.txt"), retime(&rtext, |_, t| Some(t + 100.0))).expect("w");
    let s = summary(&left, &p("right_later.txt"));
    assert!(
        hints(&s).iter().any(|h| h.contains("do not overlap")),
        "{s}"
    );
    // A right camera clock offset by 0.4 s (the throw lasts 0.75 s): both the late start and
    // the early stop of the other.
    std::fs::write(p("right_offset.txt"), retime(&rtext, |_, t| Some(t + 0.4))).expect("w");
    let s = summary(&left, &p("right_offset.txt"));
    let h = hints(&s);
    assert!(
        h.iter().any(|h| h.contains("right camera starts 0.39")),
        "{s}"
    );
    assert!(
        h.iter().any(|h| h.contains("left camera stops 0.39")),
        "{s}"
    );
    assert!(s["inputs"]["right"]["first_t_us"].as_i64().expect("t") > 400_000);
}
