//! Issue 18, the latency samples CSV through the binary: reading is bounded (a link to
//! /dev/zero, a line of many megabytes or endless rows fail quickly naming the file and the
//! line), and `latency report` writes its files as one set beside the untouched samples.

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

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

/// The files of folder `d`, by name, with their bytes.
fn snapshot(d: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(d)
        .expect("ls")
        .map(|e| {
            let e = e.expect("entry");
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).expect("read"),
            )
        })
        .collect()
}

/// Names in `d` other than `keep`: leftovers such as temporaries.
fn leftovers(d: &Path, keep: &[&str]) -> Vec<String> {
    std::fs::read_dir(d)
        .expect("ls")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| !keep.contains(&n.as_str()))
        .collect()
}

fn copy_folder(from: &Path, to: &Path) {
    let _ = std::fs::remove_dir_all(to);
    std::fs::create_dir(to).expect("mkdir");
    for (name, bytes) in snapshot(from) {
        std::fs::write(to.join(name), bytes).expect("write");
    }
}

/// `latency report` killed at moments spread over its run, while it overwrites a previous
/// report in the bench folder, leaves either the old report set or the complete new one,
/// the samples untouched and no temporary; SIGKILL's leftovers go with the next run.
#[test]
fn interrupted_report_is_whole_and_keeps_the_samples() {
    let d = tempfile::tempdir().expect("tmp");
    let p = |n: &str| d.path().join(n);
    let s = |n: &str| p(n).to_str().expect("utf8").to_string();
    let (o, _) = evade(&[
        "latency",
        "sim",
        "--sensor",
        "bluefox",
        "--trials",
        "400",
        "--out",
        &s("bench"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let samples = std::fs::read(p("bench/samples.csv")).expect("samples");
    // The old report (20 replicates) and the new one (a longer run with more replicates).
    // The report is labelled with its folder's name: the new reference is made in a folder of
    // the same name.
    let report = |dir: &str, replicates: &str| {
        let (o, took) = evade(&["latency", "report", &s(dir), "--replicates", replicates]);
        assert!(o.status.success(), "{}", stderr(&o));
        took
    };
    report("bench", "20");
    let old = snapshot(&p("bench"));
    std::fs::create_dir(p("ref")).expect("mkdir");
    copy_folder(&p("bench"), &p("ref/bench"));
    let run_ms = report("ref/bench", "600").as_millis() as u64;
    let new = snapshot(&p("ref/bench"));
    assert!(old != new);
    assert_eq!(
        old.keys().collect::<Vec<_>>(),
        new.keys().collect::<Vec<_>>()
    );
    assert_eq!(new["samples.csv"], samples);
    let work = p("work");
    std::fs::create_dir(&work).expect("mkdir");
    let out = work.join("bench");
    let out_s = out.to_str().expect("utf8").to_string();
    let spawn = || {
        Command::new(env!("CARGO_BIN_EXE_evade"))
            .args(["latency", "report", &out_s, "--replicates", "600"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("spawn")
    };
    let kill = |child: &mut std::process::Child, signal: &str| {
        let _ = Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status();
        let _ = child.wait();
    };
    let (mut saw_old, mut saw_new) = (0, 0);
    let mut rng = StdRng::seed_from_u64(4242);
    for i in 0..10 {
        copy_folder(&p("bench"), &out);
        // Moments spread over the whole run and a little beyond.
        let delay_ms = rng.random_range(0..=run_ms * 5 / 4);
        let signal = if i % 2 == 0 { "-TERM" } else { "-INT" };
        let mut child = spawn();
        std::thread::sleep(Duration::from_millis(delay_ms));
        kill(&mut child, signal);
        let now = snapshot(&out);
        if now == old {
            saw_old += 1;
        } else if now == new {
            saw_new += 1;
        } else {
            panic!(
                "{signal} after {delay_ms} ms left a mixed folder: {:?}",
                now.keys()
            );
        }
        assert_eq!(
            leftovers(&work, &["bench"]),
            Vec::<String>::new(),
            "{signal} after {delay_ms} ms"
        );
    }
    eprintln!("report takes {run_ms} ms; SIGTERM/INT: {saw_old} old, {saw_new} new");
    assert_eq!(saw_old + saw_new, 10);
    for delay_ms in [run_ms / 4, run_ms / 2, run_ms * 9 / 10] {
        copy_folder(&p("bench"), &out);
        let mut child = spawn();
        std::thread::sleep(Duration::from_millis(delay_ms));
        kill(&mut child, "-KILL");
        let now = snapshot(&out);
        assert!(now == old || now == new, "SIGKILL left a mixed folder");
        let (o, _) = evade(&["latency", "report", &out_s, "--replicates", "600"]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(snapshot(&out) == new, "the run after SIGKILL");
        assert_eq!(leftovers(&work, &["bench"]), Vec::<String>::new());
    }
    // A failing report (a bad frame period) leaves the folder as it was.
    copy_folder(&p("bench"), &out);
    let (o, _) = evade(&["latency", "report", &out_s, "--frame-period-ms", "-1"]);
    assert!(!o.status.success());
    assert!(snapshot(&out) == old, "a failed report changed the folder");
    assert_eq!(leftovers(&work, &["bench"]), Vec::<String>::new());
}
