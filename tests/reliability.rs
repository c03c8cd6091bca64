//! Issue 18 through the binary: `evade run` survives timing faults (one bad timestamp costs
//! that event only) and gives explicit hints, in the summary JSON, about wrong stereo inputs
//! (swapped, identical, empty, non-overlapping or offset clocks).

use std::path::Path;
use std::process::{Command, Output};

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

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
    // The offset less the time to each camera's first (last) event: 0.39-0.40 s.
    let seconds_after = |h: &str, what: &str| -> Option<f64> {
        h.split_once(what)?
            .1
            .split_whitespace()
            .next()?
            .parse()
            .ok()
    };
    let near = |v: Option<f64>| v.is_some_and(|v| (0.385..=0.4005).contains(&v));
    assert!(
        h.iter()
            .any(|h| near(seconds_after(h, "right camera starts "))),
        "{s}"
    );
    assert!(
        h.iter()
            .any(|h| near(seconds_after(h, "left camera stops "))),
        "{s}"
    );
    assert!(s["inputs"]["right"]["first_t_us"].as_i64().expect("t") > 400_000);
}

/// A folder's files, by name, with their bytes.
type Snapshot = std::collections::BTreeMap<String, Vec<u8>>;

/// The files of folder `d`, by name, with their bytes.
fn snapshot(d: &Path) -> Snapshot {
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

fn spawn(args: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_evade"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn")
}

fn kill(child: &mut std::process::Child, signal: &str) {
    let _ = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status();
    let _ = child.wait();
}

/// Items 5 and 6: `sim` killed at moments spread over its run, while it overwrites a previous
/// output, leaves either the old set or the complete new one and no temporary; SIGKILL's
/// leftovers are cleaned by the next run; `convert` interrupted leaves no temporary.
#[test]
fn interrupted_outputs_are_whole_and_leave_no_temporaries() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = |n: &str| dir.path().join(n);
    let s = |n: &str| p(n).to_str().expect("utf8").to_string();
    for (seed, out) in [("7", "ref7"), ("8", "ref8")] {
        let o = evade(&["sim", "throw", "--hit", "--seed", seed, "--out", &s(out)]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let (old, new) = (snapshot(&p("ref7")), snapshot(&p("ref8")));
    assert_ne!(old, new);
    let work = p("work");
    std::fs::create_dir(&work).expect("mkdir");
    let reset = || {
        let _ = std::fs::remove_dir_all(work.join("out"));
        std::fs::create_dir(work.join("out")).expect("mkdir");
        for (name, bytes) in &old {
            std::fs::write(work.join("out").join(name), bytes).expect("write");
        }
    };
    let out = work.join("out");
    let out_s = out.to_str().expect("utf8").to_string();
    let (mut saw_old, mut saw_new) = (0, 0);
    // Moments spread over the run (it takes about 0.1-0.5 s), by a seeded generator.
    let mut rng = StdRng::seed_from_u64(12345);
    for i in 0..16 {
        reset();
        let delay_ms = rng.random_range(0..400);
        let signal = if i % 2 == 0 { "-TERM" } else { "-INT" };
        let mut child = spawn(&["sim", "throw", "--hit", "--seed", "8", "--out", &out_s]);
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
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
            leftovers(&work, &["out"]),
            Vec::<String>::new(),
            "{signal} after {delay_ms} ms"
        );
    }
    assert!(saw_old + saw_new == 16, "{saw_old} {saw_new}");
    // SIGKILL cannot be caught: its temporaries stay until the next run for the same output,
    // which removes them (the process is gone) and writes the whole set.
    let mut killed_with_leftovers = 0;
    for delay_ms in [30, 60, 90, 120, 150] {
        reset();
        let mut child = spawn(&["sim", "throw", "--hit", "--seed", "8", "--out", &out_s]);
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        kill(&mut child, "-KILL");
        let now = snapshot(&out);
        assert!(now == old || now == new, "SIGKILL left a mixed folder");
        if !leftovers(&work, &["out"]).is_empty() {
            killed_with_leftovers += 1;
        }
        let o = evade(&["sim", "throw", "--hit", "--seed", "8", "--out", &out_s]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(snapshot(&out), new);
        assert_eq!(leftovers(&work, &["out"]), Vec::<String>::new());
    }
    eprintln!(
        "SIGTERM/INT: {saw_old} old, {saw_new} new; SIGKILL left temporaries {killed_with_leftovers} of 5 times"
    );
    // convert: interrupted, no temporary beside the output.
    let big = s("ref8/right.aedat");
    for delay_ms in [0, 5, 10, 20, 40] {
        let target = work.join("conv.txt");
        let mut child = spawn(&["convert", &big, target.to_str().expect("utf8")]);
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        kill(&mut child, "-TERM");
        let left = leftovers(&work, &["out", "conv.txt"]);
        assert!(left.is_empty(), "after {delay_ms} ms: {left:?}");
    }
}

/// Runs `args` (which write the folder `out`, inside `work`) `n` times, each over a copy of
/// the `old` set, interrupting it with SIGTERM or SIGINT at a moment drawn below
/// `max_delay_ms`; then twice with SIGKILL, each followed by a whole run. After every signal
/// the folder must be the old set or the complete `new` one, with no temporary beside it, and
/// the run after SIGKILL must clean up and write `new`. Returns how often each set was seen.
fn kill_loop(
    work: &Path,
    out: &Path,
    args: &[&str],
    (old, new): (&Snapshot, &Snapshot),
    max_delay_ms: u64,
    n: usize,
    seed: u64,
) -> (usize, usize) {
    let name = out
        .file_name()
        .expect("name")
        .to_string_lossy()
        .into_owned();
    let reset = || {
        let _ = std::fs::remove_dir_all(out);
        std::fs::create_dir(out).expect("mkdir");
        for (file, bytes) in old {
            std::fs::write(out.join(file), bytes).expect("write");
        }
    };
    let (mut saw_old, mut saw_new) = (0, 0);
    let mut rng = StdRng::seed_from_u64(seed);
    for i in 0..n {
        reset();
        let delay_ms = rng.random_range(0..max_delay_ms);
        let signal = if i % 2 == 0 { "-TERM" } else { "-INT" };
        let mut child = spawn(args);
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        kill(&mut child, signal);
        let now = snapshot(out);
        if &now == old {
            saw_old += 1;
        } else if &now == new {
            saw_new += 1;
        } else {
            panic!(
                "{args:?}: {signal} after {delay_ms} ms left a mixed folder: {:?}",
                now.keys()
            );
        }
        assert_eq!(
            leftovers(work, &[name.as_str()]),
            Vec::<String>::new(),
            "{args:?}: {signal} after {delay_ms} ms"
        );
    }
    for _ in 0..2 {
        reset();
        let delay_ms = rng.random_range(0..max_delay_ms);
        let mut child = spawn(args);
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        kill(&mut child, "-KILL");
        let now = snapshot(out);
        assert!(
            &now == old || &now == new,
            "{args:?}: SIGKILL left a mixed folder"
        );
        let o = evade(args);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(&snapshot(out), new, "{args:?}: the run after SIGKILL");
        assert_eq!(leftovers(work, &[name.as_str()]), Vec::<String>::new());
    }
    (saw_old, saw_new)
}

/// Item 6 for `calib` and `eval`: interrupted at random moments while they overwrite a
/// previous output, they leave the old set or the whole new one, and no temporary.
#[test]
fn interrupted_calib_and_eval_leave_the_old_or_the_new_set() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = |n: &str| dir.path().join(n);
    let s = |n: &str| p(n).to_str().expect("utf8").to_string();
    let sweep = |seed: &str, out: &str| {
        let o = evade(&[
            "sim",
            "board",
            "--poses",
            "6",
            "--hold",
            "0.3",
            "--move",
            "0.2",
            "--seed",
            seed,
            "--out",
            &s(out),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    sweep("7", "sweep7");
    sweep("8", "sweep8");
    let calib = |sweep: &str, out: &str| -> Vec<String> {
        [
            "calib",
            "--board",
            "led-board-5x5-marker",
            "--left",
            &s(&format!("{sweep}/left.aedat")),
            "--right",
            &s(&format!("{sweep}/right.aedat")),
            "--out",
            out,
        ]
        .map(str::to_string)
        .to_vec()
    };
    let eval = |seed: &str, out: &str| -> Vec<String> {
        [
            "eval", "throws", "--n", "40", "--jobs", "1", "--seed", seed, "--out", out,
        ]
        .map(str::to_string)
        .to_vec()
    };
    type Make<'a> = &'a dyn Fn(&str, &str) -> Vec<String>;
    let cases: [(&str, Make, [&str; 2]); 2] = [
        ("calib", &calib, ["sweep7", "sweep8"]),
        ("eval", &eval, ["1", "2"]),
    ];
    for (what, make, [a, b]) in cases {
        let run_to = |input: &str, out: &str| {
            let args = make(input, out);
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            let start = std::time::Instant::now();
            let o = evade(&args);
            assert!(o.status.success(), "{what}: {}", stderr(&o));
            start.elapsed()
        };
        run_to(a, &s(&format!("{what}-old")));
        // The moments are drawn over the measured length of a whole run (and a little after).
        let took = run_to(b, &s(&format!("{what}-new")));
        let max_delay_ms = (took.as_millis() as u64 * 11 / 10).max(20);
        let (old, new) = (
            snapshot(&p(&format!("{what}-old"))),
            snapshot(&p(&format!("{what}-new"))),
        );
        assert_ne!(old, new, "{what}: the two references must differ");
        let work = p(&format!("{what}-work"));
        std::fs::create_dir(&work).expect("mkdir");
        let out = work.join("out");
        let args = make(b, out.to_str().expect("utf8"));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (o, n) = kill_loop(&work, &out, &args, (&old, &new), max_delay_ms, 8, 99);
        eprintln!(
            "{what} ({} ms a run): SIGTERM/INT left the old set {o} times, the new one {n} times",
            took.as_millis()
        );
        assert_eq!(o + n, 8);
    }
}

/// Fails unless the command failed cleanly: non-zero exit, the message, no panic.
fn assert_clean_failure(o: &Output, expect: &str) {
    let err = stderr(o);
    assert!(!o.status.success(), "succeeded: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    assert!(err.contains(expect), "message lacks '{expect}': {err}");
}

/// Items 8 and 9: nonsense or unbounded simulator options fail at once, naming the option,
/// and write nothing.
#[test]
fn sim_refuses_nonsense_and_unbounded_options() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out");
    let out_s = out.to_str().expect("utf8");
    let cases: &[(&[&str], &str)] = &[
        (&["board", "--hold=-1"], "hold (s) must be positive"),
        (&["board", "--hold", "nan"], "hold (s) must be positive"),
        (&["board", "--hold", "inf"], "hold (s) must be positive"),
        (&["board", "--move=-1"], "move (s)"),
        (&["board", "--move", "nan"], "move (s)"),
        (&["board", "--poses", "4294967296"], "poses must be 1-10000"),
        (&["board", "--noise-hz", "1e9"], "noise_hz must be at most"),
        (&["throw", "--hit", "--drag", "nan"], "drag (1/m)"),
        (&["throw", "--hit", "--drag=-1"], "drag (1/m)"),
        (
            &["throw", "--hit", "--noise-hz", "1e9"],
            "noise_hz must be at most",
        ),
    ];
    for (args, expect) in cases {
        let mut all = vec!["sim"];
        all.extend_from_slice(args);
        all.extend_from_slice(&["--out", out_s]);
        let started = std::time::Instant::now();
        assert_clean_failure(&evade(&all), expect);
        assert!(started.elapsed().as_secs() < 10, "{args:?} took long");
        assert!(!out.exists(), "{args:?} wrote {out_s}");
    }
}

/// Item 11: a configuration or calibration from /dev/zero, or nested 100 000 deep, is refused
/// quickly in bounded memory, naming the file.
#[test]
fn endless_or_deep_yaml_is_refused_quickly() {
    let dir = tempfile::tempdir().expect("tempdir");
    let zero = dir.path().join("zero.yaml");
    std::os::unix::fs::symlink("/dev/zero", &zero).expect("symlink");
    let deep = dir.path().join("deep.yaml");
    std::fs::write(&deep, "[".repeat(100_000)).expect("write");
    for (flag, file, expect) in [
        ("--calibration", &zero, "larger than"),
        ("--calibration", &deep, "nested more than"),
        ("--config", &zero, "larger than"),
        ("--config", &deep, "nested more than"),
    ] {
        let f = file.to_str().expect("utf8");
        let mut args = vec!["run", "--left", "a.txt", "--right", "b.txt"];
        if flag == "--config" {
            args.extend_from_slice(&["--calibration", "paper"]);
        }
        args.extend_from_slice(&[flag, f]);
        let started = std::time::Instant::now();
        let o = evade(&args);
        assert_clean_failure(&o, expect);
        assert!(stderr(&o).contains(f), "{}", stderr(&o));
        assert!(started.elapsed().as_secs() < 5, "{flag} {f}");
    }
}

/// Items 14 and 15: `latency sim --resume` refuses a samples file it did not write (new rows
/// never go under a foreign header); `latency fit` refuses samples without spread and
/// unbounded replicate or trial counts.
#[test]
fn latency_resume_and_fit_refuse_what_they_cannot_do() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("l");
    let out_s = out.to_str().expect("utf8");
    let sim = |trials: &str, resume: bool| {
        let mut a = vec![
            "latency", "sim", "--sensor", "dvs", "--trials", trials, "--out", out_s,
        ];
        if resume {
            a.push("--resume");
        }
        evade(&a)
    };
    let o = sim("10", false);
    assert!(o.status.success(), "{}", stderr(&o));
    let samples = out.join("samples.csv");
    let good = std::fs::read_to_string(&samples).expect("samples");
    assert_eq!(good.lines().count(), 11);
    let o = sim("14", true);
    assert!(o.status.success(), "{}", stderr(&o));
    let resumed = std::fs::read_to_string(&samples).expect("samples");
    assert_eq!(resumed.lines().count(), 15);
    assert!(resumed.starts_with(&good));
    // A 4-column header, a garbled row, a partial last row.
    let header = good.lines().next().expect("header").to_string();
    for (name, text, expect) in [
        (
            "header",
            resumed.replacen(&header, "trial,direction,status,latency_ms", 1),
            "line 1: header",
        ),
        ("garbled", resumed.replacen("\n3,", "\n3;", 1), "line 5"),
        (
            "partial",
            resumed[..resumed.len() - 7].to_string(),
            "partial write",
        ),
    ] {
        std::fs::write(&samples, &text).expect("write");
        let o = sim("20", true);
        assert_clean_failure(&o, expect);
        assert!(stderr(&o).contains("cannot resume"), "{name}");
        assert_eq!(
            std::fs::read_to_string(&samples).expect("read"),
            text,
            "{name}: the file is untouched"
        );
    }
    // fit: all-equal samples with a frame period, absurd replicate and trial counts.
    let zeros = dir.path().join("zeros.csv");
    std::fs::write(&zeros, format!("latency_ms\n{}", "0\n".repeat(100))).expect("write");
    let z = zeros.to_str().expect("utf8");
    assert_clean_failure(
        &evade(&["latency", "fit", z, "--frame-period-ms", "25"]),
        "without spread",
    );
    assert_clean_failure(
        &evade(&["latency", "fit", z, "--replicates", "18446744073709551615"]),
        "--replicates must be",
    );
    assert_clean_failure(&sim("18446744073709551615", false), "--trials must be");
}

/// Item 16: `eval --n 0`, and `calib --rig` with a rig of another size than the recordings.
#[test]
fn small_nonsense_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("e");
    assert_clean_failure(
        &evade(&[
            "eval",
            "throws",
            "--n",
            "0",
            "--out",
            out.to_str().expect("utf8"),
        ]),
        "--n must be 1-100000",
    );
    assert!(!out.exists());
    // A 240x180 rig for 128x128 recordings.
    let o = evade(&[
        "sim",
        "board",
        "--poses",
        "2",
        "--hold",
        "0.2",
        "--move",
        "0.1",
        "--out",
        dir.path().join("b").to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut rig = evade_rigs::catalog::load_rig("paper").expect("rig");
    for c in [&mut rig.left, &mut rig.right] {
        c.width = 240;
        c.height = 180;
        c.intrinsics.cx = 119.5;
        c.intrinsics.cy = 89.5;
    }
    let rig_file = dir.path().join("davis.yaml");
    std::fs::write(&rig_file, rig.to_yaml()).expect("write");
    let b = |n: &str| {
        dir.path()
            .join("b")
            .join(n)
            .to_str()
            .expect("utf8")
            .to_string()
    };
    assert_clean_failure(
        &evade(&[
            "calib",
            "--board",
            "led-board-5x5-marker",
            "--rig",
            rig_file.to_str().expect("utf8"),
            "--left",
            &b("left.aedat"),
            "--right",
            &b("right.aedat"),
            "--out",
            dir.path().join("cal").to_str().expect("utf8"),
        ]),
        "the recording is 128x128 but the --rig cameras are 240x180",
    );
}

/// Item 10 in `calib`: swapped recordings get an explicit hint; the right order gets none.
#[test]
fn calib_hints_at_swapped_recordings() {
    let dir = tempfile::tempdir().expect("tempdir");
    let s = |n: &str| dir.path().join(n).to_str().expect("utf8").to_string();
    let o = evade(&[
        "sim",
        "board",
        "--poses",
        "10",
        "--hold",
        "0.3",
        "--move",
        "0.2",
        "--seed",
        "9",
        "--out",
        &s("b"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let calib = |left: &str, right: &str, out: &str| {
        let o = evade(&[
            "calib",
            "--board",
            "led-board-5x5-marker",
            "--left",
            &s(left),
            "--right",
            &s(right),
            "--out",
            &s(out),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let err = calib("b/right.aedat", "b/left.aedat", "swapped");
    assert!(err.contains("are --left and --right swapped?"), "{err}");
    let err = calib("b/left.aedat", "b/right.aedat", "right");
    assert!(!err.contains("swapped") && !err.contains("hint"), "{err}");
    // The same recording twice, and a right camera whose clock starts 1000 s late: explicit
    // hints, and no calibration written.
    let shifted = dir.path().join("b/late.aedat");
    {
        use evade_rigs::recording;
        let mut r = recording::open(&dir.path().join("b/right.aedat")).expect("open");
        let info = r.info().clone();
        let opts = recording::WriteOptions {
            source: info.source,
            geometry: info.geometry,
        };
        let mut w = recording::create(&shifted, recording::Format::Aedat2, &opts).expect("w");
        let mut b = evade_rigs::EventBatch::default();
        while r.read_batch(&mut b).expect("read") {
            for e in &mut b.events {
                e.t_us += 1_000_000_000;
            }
            b.specials.clear();
            w.write_batch(&b).expect("write");
        }
        w.finish().expect("finish");
    }
    for (right, out, expect) in [
        ("b/left.aedat", "same", "identical board views"),
        ("b/late.aedat", "late", "clocks do not overlap"),
    ] {
        let o = evade(&[
            "calib",
            "--board",
            "led-board-5x5-marker",
            "--left",
            &s("b/left.aedat"),
            "--right",
            &s(right),
            "--out",
            &s(out),
        ]);
        assert_clean_failure(&o, expect);
        assert!(!dir.path().join(out).exists(), "{out} written");
    }
}

/// Item 16: on a non-terminal stderr (as here, and in CI logs) long jobs print plain progress
/// lines instead of nothing.
#[test]
fn progress_shows_as_plain_lines_off_a_terminal() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = evade(&[
        "eval",
        "throws",
        "--n",
        "2",
        "--seed",
        "40",
        "--out",
        dir.path().join("e").to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.lines()
            .any(|l| l.starts_with("throws [") && l.contains("/2")),
        "{err}"
    );
    assert!(!err.contains('\r') && !err.contains('\u{1b}'), "{err:?}");
    // `latency fit` on a large input (100 000 samples x 200 replicates: a bar's worth).
    let csv = dir.path().join("samples.csv");
    let mut text = String::from("latency_ms\n");
    for i in 0..100_000u32 {
        // A spread of values (no fit is judged here, only the progress lines).
        text.push_str(&format!("{}\n", 5.0 + f64::from(i % 997) * 0.01));
    }
    std::fs::write(&csv, text).expect("write");
    let o = evade(&[
        "latency",
        "fit",
        csv.to_str().expect("utf8"),
        "--replicates",
        "200",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.lines()
            .any(|l| l.starts_with("bootstrap replicates [") && l.contains("/200")),
        "{err}"
    );
    assert!(!err.contains('\r') && !err.contains('\u{1b}'), "{err:?}");
}

#[path = "../rigs/tests/support/bag.rs"]
mod bag_support;

/// Runs `evade ARGS` with its address space limited to `mib` MiB (`ulimit -v`), so that an
/// unbounded allocation aborts instead of succeeding on a large machine. (evade with OpenCV
/// needs 300-500 MiB of address space to start.)
fn evade_within(mib: u64, args: &[&str]) -> Output {
    let mut script = format!("ulimit -v {} && exec \"$0\"", mib << 10);
    for i in 0..args.len() {
        script.push_str(&format!(" \"${}\"", i + 1));
    }
    Command::new("sh")
        .arg("-c")
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_evade"))
        .args(args)
        .output()
        .expect("sh runs")
}

/// Item 1 and the limits' override: a ROS bag LZ4 bomb fails fast within bounded memory, and
/// `--max-unpacked-mib` (global, range-checked at parse time) sets the limit on a decompressed
/// AEDAT 4 packet or bag chunk for every command that reads recordings.
#[test]
fn bag_bombs_fail_in_bounded_memory_and_the_unpacked_limit_is_an_option() {
    let dir = tempfile::tempdir().expect("tempdir");
    let plain = bag_support::plain_bag(55_000);
    let data = bag_support::chunk_data(&plain);
    // 4 MiB of LZ4 inflating to 1 GiB, in a chunk that declares the plain chunk's size.
    let bomb = dir.path().join("bomb.bag");
    let zeros = bag_support::lz4_zeros(256);
    std::fs::write(
        &bomb,
        bag_support::with_chunk(&plain, "lz4", data.len() as u32, &zeros),
    )
    .expect("write");
    let t = std::time::Instant::now();
    // 1000 MiB: room to start, not for inflating the bomb (rosbag did, doubling a buffer).
    let o = evade_within(1000, &["info", bomb.to_str().expect("utf8")]);
    assert_clean_failure(&o, "bomb.bag: at byte");
    assert_clean_failure(&o, "inflates to more than");
    assert!(t.elapsed().as_secs_f64() < 10.0, "{:?}", t.elapsed());
    // A 2.1 MiB chunk (the plain one three times over, LZ4): over a 1 MiB limit, within 4.
    let mut big = data.clone();
    big.extend_from_slice(&data);
    big.extend_from_slice(&data);
    assert!(big.len() > 2 << 20 && big.len() < 4 << 20, "{}", big.len());
    let file = dir.path().join("big.bag");
    std::fs::write(
        &file,
        bag_support::with_chunk(&plain, "lz4", big.len() as u32, &bag_support::lz4(&big)),
    )
    .expect("write");
    let f = file.to_str().expect("utf8");
    let o = evade(&["info", "--max-unpacked-mib", "1", f]);
    assert_clean_failure(&o, "over the 1048576-byte limit on a chunk");
    for args in [
        &["info", "--json", "--max-unpacked-mib", "4", f][..],
        &["--max-unpacked-mib", "4", "info", "--json", f][..],
    ] {
        let o = evade(args);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
        assert_eq!(v["events"], 165_000, "{v}");
    }
    for bad in ["0", "4097", "-1", "1e3", "nan"] {
        let o = evade(&["info", &format!("--max-unpacked-mib={bad}"), f]);
        assert_clean_failure(&o, "--max-unpacked-mib");
    }
}
