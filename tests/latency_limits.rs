//! Issue 18, the latency samples CSV through the binary: reading is bounded (a link to
//! /dev/zero, a line of many megabytes or endless rows fail quickly naming the file and the
//! line), and `latency report` writes its files as one set beside the untouched samples.

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn evade(args: &[&str]) -> (Output, Duration) {
    let t = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_evade"))
        .args(args)
        .output()
        .expect("evade runs");
    (o, t.elapsed())
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Fails with a message naming `file` and `line`, quickly.
fn assert_refused(args: &[&str], file: &Path, line: &str, what: &str) {
    let (o, took) = evade(args);
    let err = stderr(&o);
    assert!(!o.status.success(), "{args:?} succeeded: {err}");
    assert!(
        err.contains(&file.display().to_string()) && err.contains(line) && err.contains(what),
        "{args:?}: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(took < Duration::from_secs(10), "{args:?} took {took:?}");
}

#[test]
fn endless_and_huge_samples_are_refused_quickly() {
    let d = tempfile::tempdir().expect("tmp");
    // A link to /dev/zero: one endless line.
    let zero_dir = d.path().join("zero");
    std::fs::create_dir(&zero_dir).expect("dir");
    let zero = zero_dir.join("samples.csv");
    std::os::unix::fs::symlink("/dev/zero", &zero).expect("link");
    let z = zero.to_str().expect("utf8");
    assert_refused(
        &["latency", "fit", z],
        &zero,
        "line 1:",
        "longer than 65536 bytes",
    );
    assert_refused(
        &["latency", "report", zero_dir.to_str().expect("utf8")],
        &zero,
        "line 1:",
        "longer than 65536 bytes",
    );
    assert_refused(
        &[
            "latency",
            "sim",
            "--sensor",
            "dvs",
            "--resume",
            "--trials",
            "10",
            "--out",
            zero_dir.to_str().expect("utf8"),
        ],
        &zero,
        "line 1:",
        "longer than 65536 bytes",
    );
    // A line of 8 MiB after two good rows.
    let long = d.path().join("long.csv");
    let mut text = String::from("latency_ms\n1.5\n2.5\n");
    text.push_str(&"9".repeat(8 << 20));
    std::fs::write(&long, text).expect("write");
    assert_refused(
        &["latency", "fit", long.to_str().expect("utf8")],
        &long,
        "line 4:",
        "longer than",
    );
    // More rows than --max-rows, which raises the limit.
    let many = d.path().join("many.csv");
    let rows: String = (0..2000)
        .map(|i| format!("{}\n", 10.0 + (i % 7) as f64))
        .collect();
    std::fs::write(&many, format!("latency_ms\n{rows}")).expect("write");
    let m = many.to_str().expect("utf8");
    assert_refused(
        &[
            "latency",
            "fit",
            m,
            "--max-rows",
            "1000",
            "--replicates",
            "20",
        ],
        &many,
        "line 1002:",
        "more than 1000 rows",
    );
    let (o, _) = evade(&[
        "latency",
        "fit",
        m,
        "--max-rows",
        "2000",
        "--replicates",
        "20",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (o, _) = evade(&["latency", "fit", m, "--max-rows", "0"]);
    assert!(!o.status.success() && stderr(&o).contains("--max-rows"));
}
