//! End-to-end tests of the `evade` binary: real recordings through `info` and `convert`, and
//! every error path a user can hit exits non-zero with a message and no panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use evade_rigs::EventBatch;
use evade_rigs::recording;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::Distribution;

fn evade(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_evade"))
        .args(args)
        .output()
        .expect("evade runs")
}

/// `../shared/realdata/NAME`; panics when it is absent (CI has `../shared`: a test must not
/// pass by skipping).
fn realdata(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/realdata")
        .join(name);
    assert!(
        p.exists(),
        "{} is missing: this test needs the shared real recordings",
        p.display()
    );
    p
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Fails unless the command failed cleanly: non-zero exit, a message, no panic.
fn assert_clean_failure(o: &Output, expect_in_message: &str) {
    let err = stderr(o);
    assert!(!o.status.success(), "succeeded: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    assert!(
        err.contains(expect_in_message),
        "message lacks '{expect_in_message}': {err}"
    );
}

fn info_json(path: &Path) -> serde_json::Value {
    let o = evade(&["info", "--json", path.to_str().expect("utf8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("json")
}

fn events_of(path: &Path) -> EventBatch {
    let mut r = recording::open(path).expect("open");
    let mut all = EventBatch::default();
    let mut b = EventBatch::default();
    while r.read_batch(&mut b).expect("read") {
        all.events.extend_from_slice(&b.events);
        all.specials.extend_from_slice(&b.specials);
    }
    all
}

#[test]
fn info_json_on_real_recordings() {
    {
        let p = realdata("ouyang_alex_walking_again.aedat");
        let v = info_json(&p);
        assert_eq!(v["format"], "aedat2");
        assert_eq!(
            (v["width"].as_u64(), v["height"].as_u64()),
            (Some(128), Some(128))
        );
        assert_eq!(v["events"], 19_182);
        assert_eq!(
            v["on"].as_u64().expect("on") + v["off"].as_u64().expect("off"),
            19_182
        );
        assert_eq!(v["special"], 0);
        assert_eq!(v["monotonic"], true);
        let d = v["duration_s"].as_f64().expect("duration");
        assert!((d - 6.89).abs() < 0.01, "{d}");
        let span = v["t_last_us"].as_i64().expect("t") - v["t_first_us"].as_i64().expect("t");
        assert!((span as f64 * 1e-6 - d).abs() < 1e-9);
    }
    {
        let p = realdata("eber_Lapiseira.aedat");
        let v = info_json(&p);
        assert_eq!(v["events"], 126_164);
        assert!(v["t_first_us"].as_i64().expect("t") < 0);
        assert_eq!(v["monotonic"], true);
    }
    {
        let p = realdata("redpob_dvSave-2024_06_13_16_16_25.aedat4");
        let v = info_json(&p);
        assert_eq!(v["format"], "aedat4");
        assert_eq!(v["events"], 18_342);
        assert!((v["duration_s"].as_f64().expect("d") - 5.46).abs() < 0.01);
    }
    {
        let p = realdata("tonic_sample.aedat4");
        let v = info_json(&p);
        assert_eq!(
            (v["width"].as_u64(), v["height"].as_u64()),
            (Some(320), Some(240))
        );
        assert_eq!(v["source"], "DVXplorer_DXB00010");
    }
}

#[test]
fn info_text_output() {
    let p = realdata("ouyang_alex_walking_again.aedat");
    let o = evade(&["info", p.to_str().expect("utf8")]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    assert!(out.contains("events     19182"), "{out}");
    assert!(out.contains("size       128 x 128"), "{out}");
    assert!(out.contains("monotonic  yes"), "{out}");
}

#[test]
fn convert_chain_preserves_every_event() {
    let src = realdata("eber_pendulo2.aedat");
    let dir = tempfile::tempdir().expect("tempdir");
    let txt = dir.path().join("p.txt");
    let a4 = dir.path().join("p.aedat4");
    let a2 = dir.path().join("p.aedat");
    // A text file does not state its size, which an AEDAT 4 file must: it is declared.
    for (from, to, extra) in [
        (&src, &txt, &[][..]),
        (&txt, &a4, &["--sensor-size", "128x128"][..]),
        (&a4, &a2, &[][..]),
    ] {
        let mut args = vec![
            "convert",
            from.to_str().expect("utf8"),
            to.to_str().expect("utf8"),
        ];
        args.extend_from_slice(extra);
        let o = evade(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let original = events_of(&src);
    assert_eq!(original.events.len(), 160_245);
    assert_eq!(events_of(&a2).events, original.events);
    assert_eq!(info_json(&a4)["format"], "aedat4");
}

#[test]
fn convert_rebase_makes_dv_times_fit_aedat2() {
    let src = realdata("redpob_dvSave-2024_06_13_16_16_25.aedat4");
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("r.aedat");
    let s = src.to_str().expect("utf8");
    let o = evade(&["convert", s, out.to_str().expect("utf8")]);
    assert_clean_failure(&o, "--rebase");
    assert!(!out.exists(), "a failed conversion left a file");
    let o = evade(&["convert", "--rebase", s, out.to_str().expect("utf8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = events_of(&src);
    let b = events_of(&out);
    assert_eq!(b.events[0].t_us, 0);
    let t0 = a.events[0].t_us;
    assert!(
        a.events
            .iter()
            .zip(&b.events)
            .all(|(x, y)| x.t_us - t0 == y.t_us && (x.x, x.y, x.polarity) == (y.x, y.y, y.polarity))
    );
}

#[test]
fn error_paths_exit_nonzero_without_panics() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = |n: &str| dir.path().join(n);
    let s = |p: &Path| p.to_str().expect("utf8").to_string();

    assert_clean_failure(
        &evade(&["info", "/no/such/file.aedat"]),
        "/no/such/file.aedat",
    );

    std::fs::write(d("junk.bin"), [0x17u8; 100]).expect("write");
    assert_clean_failure(
        &evade(&["info", &s(&d("junk.bin"))]),
        "unrecognised recording format",
    );

    std::fs::write(d("empty.aedat"), b"").expect("write");
    assert_clean_failure(&evade(&["info", &s(&d("empty.aedat"))]), "empty.aedat");

    let mut trunc = b"#!AER-DAT2.0\r\n".to_vec();
    trunc.extend_from_slice(&[0, 0, 0, 2, 0, 0, 0, 1, 0, 0]);
    std::fs::write(d("trunc.aedat"), &trunc).expect("write");
    assert_clean_failure(&evade(&["info", &s(&d("trunc.aedat"))]), "at byte 22");

    std::fs::write(d("bad.txt"), b"0.1 1 2 1\n0.2 1 2 7\n").expect("write");
    assert_clean_failure(&evade(&["info", &s(&d("bad.txt"))]), "line 2");

    std::fs::write(d("ok.txt"), b"0.1 1 2 1\n").expect("write");
    assert_clean_failure(
        &evade(&["convert", &s(&d("ok.txt")), &s(&d("out.xyz"))]),
        "--to",
    );
    assert_clean_failure(
        &evade(&[
            "convert",
            &s(&d("ok.txt")),
            &s(&d("out.bin")),
            "--to",
            "mp4",
        ]),
        "unknown output format",
    );
    assert_clean_failure(
        &evade(&["info", "--stream", "3", &s(&d("ok.txt"))]),
        "only AEDAT 4 has streams",
    );

    std::fs::write(d("biases.yaml"), b"biases:\n  cas: [1, 2]\n").expect("write");
    assert_clean_failure(
        &evade(&[
            "record",
            "--mono",
            "0001",
            "--out",
            &s(&d("rec")),
            "--biases",
            &s(&d("biases.yaml")),
        ]),
        "biases.yaml",
    );
    assert_clean_failure(
        &evade(&[
            "record",
            "--left",
            "1",
            "--right",
            "1",
            "--out",
            &s(&d("rec")),
        ]),
        "same camera",
    );
    // No camera is attached here: a clear error, not a panic.
    let o = evade(&[
        "record",
        "--mono",
        "0001",
        "--out",
        &s(&d("rec")),
        "--duration",
        "1",
    ]);
    assert_clean_failure(&o, "error:");
}

#[test]
fn devices_without_cameras_says_none_found() {
    let o = evade(&["devices"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        out.contains("none found") || out.contains("serial"),
        "{out}"
    );
    if out.contains("none found") {
        assert!(
            out.contains("udev") || out.contains("USB is unavailable"),
            "{out}"
        );
    }
}

#[test]
fn sim_is_deterministic_and_writes_truth() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = |name: &str, args: &[&str]| {
        let out = dir.path().join(name);
        let mut all = args.to_vec();
        let o = out.to_str().expect("utf8").to_string();
        all.extend_from_slice(&["--out", &o]);
        let r = evade(&all);
        assert!(r.status.success(), "{}", stderr(&r));
        assert!(
            String::from_utf8_lossy(&r.stdout).contains("simulated"),
            "summary line"
        );
        out
    };
    let a = run("a", &["sim", "throw", "--hit", "--seed", "7"]);
    let b = run("b", &["sim", "throw", "--hit", "--seed", "7"]);
    let c = run("c", &["sim", "throw", "--hit", "--seed", "8"]);
    for f in ["left.aedat", "right.aedat", "truth.yaml"] {
        let fa = std::fs::read(a.join(f)).expect("read");
        assert_eq!(
            fa,
            std::fs::read(b.join(f)).expect("read"),
            "{f} differs for one seed"
        );
        assert_ne!(
            fa,
            std::fs::read(c.join(f)).expect("read"),
            "{f} same for two seeds"
        );
    }
    let truth = std::fs::read_to_string(a.join("truth.yaml")).expect("truth");
    assert!(truth.contains("enters_safety_sphere: true"), "{truth}");
    let v = info_json(&a.join("left.aedat"));
    assert_eq!(v["width"], 128);
    assert!(v["events"].as_u64().expect("n") > 1000);
    assert_eq!(v["monotonic"], true);

    let m = run(
        "m",
        &[
            "sim",
            "throw",
            "--miss-distance",
            "1.5",
            "--seed",
            "3",
            "--format",
            "txt",
        ],
    );
    let truth = std::fs::read_to_string(m.join("truth.yaml")).expect("truth");
    assert!(truth.contains("enters_safety_sphere: false"), "{truth}");
    assert!(m.join("left.txt").exists());

    let bd = run(
        "board",
        &[
            "sim", "board", "--poses", "2", "--hold", "0.2", "--move", "0.1", "--seed", "2",
        ],
    );
    let truth = std::fs::read_to_string(bd.join("truth.yaml")).expect("truth");
    assert_eq!(truth.matches("start_us").count(), 2, "{truth}");
    assert!(
        info_json(&bd.join("right.aedat"))["events"]
            .as_u64()
            .expect("n")
            > 10_000
    );
}

#[test]
fn sim_rejects_bad_rig_and_board_files() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rig = dir.path().join("rig.yaml");
    std::fs::write(&rig, "rig:\n  cameras: {}\n").expect("write");
    let out = dir.path().join("o");
    let o = evade(&[
        "sim",
        "throw",
        "--hit",
        "--rig",
        rig.to_str().expect("utf8"),
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert_clean_failure(&o, "rig.yaml");
    let board = dir.path().join("b.yaml");
    std::fs::write(
        &board,
        "board: {rows: 5, cols: 5, spacing_m: -1, blink_hz: 1000}\n",
    )
    .expect("write");
    let o = evade(&[
        "sim",
        "board",
        "--board",
        board.to_str().expect("utf8"),
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert_clean_failure(&o, "spacing_m");
    let o = evade(&["sim", "throw", "--out", out.to_str().expect("utf8")]);
    assert!(!o.status.success());
}

#[test]
fn latency_fit_json_has_the_documented_keys_and_rejects_bad_rows() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("s.csv");
    // A deterministic BlueFOX-like sample: N(14.5, 0.5) + U(0, 25) on, +3.5 ms off.
    let mut text = String::from("trial,latency_ms,direction\n");
    let mut rng = StdRng::seed_from_u64(12345);
    let gauss = rand_distr::Normal::new(0.0, 0.5).expect("normal");
    for i in 0..600 {
        let on = i % 2 == 0;
        let y = if on { 14.5 } else { 18.0 } + gauss.sample(&mut rng) + 25.0 * rng.random::<f64>();
        text.push_str(&format!("{i},{y:.4},{}\n", if on { "on" } else { "off" }));
    }
    std::fs::write(&csv, &text).expect("write");
    let o = evade(&[
        "latency",
        "fit",
        csv.to_str().expect("utf8"),
        "--frame-period-ms",
        "25",
        "--json",
        "--replicates",
        "60",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    for part in ["on", "off", "all"] {
        let p = &v[part];
        for key in [
            "n",
            "mu_ms",
            "sigma_ms",
            "mu_ci95_ms",
            "sigma_ci95_ms",
            "dt_ms",
            "method",
            "gof",
            "mom",
        ] {
            assert!(
                !p[key].is_null() || key == "mom",
                "{part}.{key} missing: {p}"
            );
        }
        assert_eq!(p["method"], "mle");
        assert!(p["gof"]["ks"].is_number() && p["gof"]["p_value"].is_number());
        assert!(p["mom"]["mu_ms"].is_number());
        assert!(
            p["mom"].get("sigma_ms").is_some(),
            "MoM sigma key present (number or null)"
        );
    }
    let on_mu = v["on"]["mu_ms"].as_f64().expect("mu");
    assert!((on_mu - 14.5).abs() < 0.5, "{on_mu}");
    assert_eq!(v["on"]["n"], 300);

    std::fs::write(&csv, "latency_ms\n1.0\n2.0\nNaN\n").expect("write");
    assert_clean_failure(
        &evade(&["latency", "fit", csv.to_str().expect("utf8")]),
        "line 4",
    );
    std::fs::write(&csv, "latency_ms\n1.0\n-3\n").expect("write");
    assert_clean_failure(
        &evade(&["latency", "fit", csv.to_str().expect("utf8")]),
        "negative",
    );
}

#[test]
fn latency_sim_runs_the_bench_through_the_emulator_and_reports() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("xtion");
    let o = evade(&[
        "latency",
        "sim",
        "--sensor",
        "xtion",
        "--platform",
        "laptop",
        "--trials",
        "2000",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "samples.csv",
        "report.md",
        "report.json",
        "histogram.svg",
        "histogram.png",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("json"))
            .expect("parse");
    let run = &v[0];
    assert_eq!(run["detected"], 2000);
    assert_eq!(run["dt_source"], "measured");
    for (dir, mu, sigma) in [("on", 28.0, 2.7), ("off", 50.3, 2.8)] {
        let ci = |k: &str| {
            (
                run[dir][k][0].as_f64().expect("lo"),
                run[dir][k][1].as_f64().expect("hi"),
            )
        };
        let (lo, hi) = ci("mu_ci95_ms");
        let w = hi - lo;
        // The truth within the interval widened to three standard errors.
        assert!(
            lo - 0.27 * w <= mu && mu <= hi + 0.27 * w,
            "{dir}: mu {mu} vs [{lo}, {hi}]"
        );
        let (lo, hi) = ci("sigma_ci95_ms");
        let w = hi - lo;
        assert!(
            lo - 0.27 * w <= sigma && sigma <= hi + 0.27 * w,
            "{dir}: sigma {sigma} vs [{lo}, {hi}]"
        );
    }
    let md = std::fs::read_to_string(out.join("report.md")).expect("md");
    assert!(
        md.contains("| Sensor | mu_on | sigma_on | mu_off | sigma_off | dt | Unit |"),
        "{md}"
    );
    let rep = evade(&[
        "latency",
        "report",
        out.to_str().expect("utf8"),
        "--replicates",
        "50",
    ]);
    assert!(rep.status.success(), "{}", stderr(&rep));
    assert_clean_failure(
        &evade(&[
            "latency",
            "sim",
            "--sensor",
            "webcam",
            "--out",
            out.to_str().expect("utf8"),
        ]),
        "no simulated sensor",
    );
    // No DVS128 here: a clear error before anything moves.
    assert_clean_failure(
        &evade(&[
            "latency",
            "bench",
            "--trigger",
            "rts:/dev/null",
            "--sensor",
            "dvs128",
            "--out",
            out.to_str().expect("utf8"),
        ]),
        "error:",
    );
    assert_clean_failure(
        &evade(&[
            "latency",
            "bench",
            "--trigger",
            "rts:/dev/null",
            "--sensor",
            "webcam:0",
            "--out",
            out.to_str().expect("utf8"),
        ]),
        "unknown --sensor",
    );
}

#[test]
fn sim_board_then_calib_recovers_the_rig() {
    let dir = tempfile::tempdir().expect("tempdir");
    let sim = dir.path().join("sim");
    let out = dir.path().join("cal");
    let o = evade(&[
        "sim",
        "board",
        "--rig",
        "paper",
        "--poses",
        "14",
        "--hold",
        "0.3",
        "--move",
        "0.2",
        "--noise-hz",
        "1",
        "--seed",
        "5",
        "--out",
        sim.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = evade(&[
        "calib",
        "--board",
        "led-board-5x5-marker",
        "--left",
        sim.join("left.aedat").to_str().expect("utf8"),
        "--right",
        sim.join("right.aedat").to_str().expect("utf8"),
        "--out",
        out.to_str().expect("utf8"),
    ]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{}{text}", stderr(&o));
    assert!(text.contains("baseline") && text.contains("RMS"), "{text}");
    for f in [
        "calibration.yaml",
        "left.yaml",
        "right.yaml",
        "stereo.yaml",
        "camchain.yaml",
        "report.json",
        "views_left.png",
        "views_right.svg",
        "reprojection.png",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // The calibration agrees with the simulator's true rig, in every format written.
    let truth = evade_rigs::Rig::paper();
    for f in ["calibration.yaml", "stereo.yaml", "camchain.yaml"] {
        let (rig, _) = evade_rigs::calibration::load(&out.join(f)).expect(f);
        for cam in [rig.left, rig.right] {
            assert!(
                (cam.intrinsics.fx / truth.left.intrinsics.fx - 1.0).abs() < 0.01,
                "{f}: {cam:?}"
            );
            assert!(
                (cam.intrinsics.cx - truth.left.intrinsics.cx).abs() < 2.0,
                "{f}: {cam:?}"
            );
        }
        let b = rig.extrinsics.baseline_m() / truth.extrinsics.baseline_m();
        assert!((b - 1.0).abs() < 0.02, "{f}: baseline ratio {b}");
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).expect("report"))
            .expect("json");
    let used = report["views_used"].as_u64().expect("views_used");
    assert!(
        used >= 10 && used <= report["views_found"].as_u64().expect("found"),
        "{report}"
    );
    assert!(report["views_rejected"].is_array());
    assert!(report["rms_px"]["stereo"].as_f64().expect("rms") < 0.2);
    // The paper rig's lenses have no decentering: the joint test leaves p1, p2 out, and the
    // calibration files carry zeros.
    let tangential = &report["tangential"];
    assert_eq!(tangential["fitted"], false, "{tangential}");
    assert!(tangential["prior_sd"].is_null(), "{tangential}");
    let p = tangential["test"]["p_value"].as_f64().expect("p value");
    assert!((1e-6..=1.0).contains(&p), "{tangential}");
    assert_eq!(tangential["test"]["coefficients"], 4);
    assert!(
        report["per_view"]["left"]
            .as_array()
            .expect("per view")
            .len() as u64
            >= used
    );
    // Mono on the left recording alone.
    let mono = dir.path().join("mono");
    let o = evade(&[
        "calib",
        "--board",
        "led-board-5x5-marker",
        "--events",
        sim.join("left.aedat").to_str().expect("utf8"),
        "--out",
        mono.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info = evade_rigs::calibration::ros::read(
        &std::fs::read_to_string(mono.join("camera.yaml")).expect("camera.yaml"),
        Path::new("camera.yaml"),
    )
    .expect("ros");
    assert!(
        (info.camera.intrinsics.fx / 129.0 - 1.0).abs() < 0.01,
        "{info:?}"
    );
    assert_eq!(info.projection[0][3], 0.0);
}

#[test]
fn calib_errors_are_clean() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("o");
    let out = out.to_str().expect("utf8");
    let missing = dir.path().join("nope.aedat");
    let missing = missing.to_str().expect("utf8");
    // A recording without a board: too few views, said plainly.
    let noise = dir.path().join("noise.txt");
    std::fs::write(&noise, "0.000001 3 4 1\n0.5 5 6 0\n").expect("write");
    let noise = noise.to_str().expect("utf8");
    let cases: [(&[&str], &str); 4] = [
        (
            &[
                "--board",
                "led-board-5x5",
                "--left",
                missing,
                "--right",
                missing,
            ],
            "nope.aedat",
        ),
        (
            &["--board", "no-such-board", "--events", missing],
            "no-such-board",
        ),
        (
            &[
                "--board",
                "led-board-5x5",
                "--events",
                noise,
                "--sensor-size",
                "128x128",
            ],
            "usable views",
        ),
        (&["--board", "led-board-5x5", "--left", missing], "--right"),
    ];
    for (args, message) in cases {
        let mut all = vec!["calib", "--out", out];
        all.extend_from_slice(args);
        assert_clean_failure(&evade(&all), message);
    }
}

/// JSON lines of `evade run --json`.
fn run_json(args: &[&str]) -> (Vec<serde_json::Value>, String) {
    let mut all = vec!["run", "--json"];
    all.extend_from_slice(args);
    let o = evade(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    (lines, stderr(&o))
}

#[test]
fn sim_board_calib_then_throws_warn_for_a_hit_only() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = |n: &str| dir.path().join(n).to_str().expect("utf8").to_string();
    // Calibrate the paper's rig from a simulated sweep, then predict with what calib wrote.
    let o = evade(&[
        "sim",
        "board",
        "--poses",
        "14",
        "--hold",
        "0.3",
        "--move",
        "0.2",
        "--seed",
        "9",
        "--out",
        &p("board"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = evade(&[
        "calib",
        "--board",
        "led-board-5x5-marker",
        "--left",
        &p("board/left.aedat"),
        "--right",
        &p("board/right.aedat"),
        "--out",
        &p("cal"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for (aim, seed, want) in [("--hit", "21", true), ("--miss", "22", false)] {
        let out = p(&format!("throw{seed}"));
        let o = evade(&["sim", "throw", aim, "--seed", seed, "--out", &out]);
        assert!(o.status.success(), "{}", stderr(&o));
        for cal in [
            "cal/calibration.yaml",
            "cal/stereo.yaml",
            "cal/camchain.yaml",
        ] {
            let (lines, _) = run_json(&[
                "--calibration",
                &p(cal),
                "--left",
                &format!("{out}/left.aedat"),
                "--right",
                &format!("{out}/right.aedat"),
            ]);
            let last = lines.last().expect("summary");
            assert_eq!(last["type"], "summary", "{last}");
            assert_eq!(last["warning"], want, "{aim} with {cal}: {last}");
            assert!(last["events_left"].as_u64().expect("count") > 1000);
            let kinds = |k: &str| lines.iter().filter(|l| l["type"] == k).count();
            assert!(kinds("measurement") > 10 && kinds("state") > 5, "{aim}");
            assert_eq!(kinds("summary"), 1);
            // Every measurement line carries its keys, the tracker's radius among them.
            for m in lines.iter().filter(|l| l["type"] == "measurement") {
                for key in ["t_us", "u_px", "v_px", "d_px", "r_px"] {
                    assert!(m[key].is_number(), "{key} in {m}");
                }
                assert!(m["r_px"].as_f64().expect("radius") > 0.0, "{m}");
            }
            if want {
                // The first warning comes before the ball enters the safety sphere.
                let truth: serde_yaml::Value = serde_yaml::from_str(
                    &std::fs::read_to_string(format!("{out}/truth.yaml")).expect("truth"),
                )
                .expect("yaml");
                let entry = truth["safety_entry_us"].as_i64().expect("entry");
                let first = last["first_warning_t_us"].as_i64().expect("warned");
                assert!(entry - first > 100_000, "margin {} µs", entry - first);
                let w = lines
                    .iter()
                    .find(|l| l["type"] == "warning")
                    .expect("warning");
                for k in [
                    "t_us",
                    "t_crit_us",
                    "miss_distance_m",
                    "confidence_norm",
                    "max_eigenvalue_m2",
                ] {
                    assert!(w[k].is_number(), "{k}: {w}");
                }
            }
        }
    }
    // Plots against the truth.
    let o = evade(&[
        "run",
        "--calibration",
        &p("cal/calibration.yaml"),
        "--left",
        &p("throw21/left.aedat"),
        "--right",
        &p("throw21/right.aedat"),
        "--plot",
        &p("plots"),
        "--truth",
        &p("throw21/truth.yaml"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "fig9_uvd.svg",
        "fig9_uvd.png",
        "fig10_trajectory.svg",
        "fig10_trajectory.png",
    ] {
        assert!(dir.path().join("plots").join(f).is_file(), "{f}");
    }
}

#[test]
fn run_survives_bad_streams_and_refuses_bad_calibrations() {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = |n: &str| dir.path().join(n).to_str().expect("utf8").to_string();
    let o = evade(&[
        "sim",
        "throw",
        "--hit",
        "--seed",
        "23",
        "--format",
        "txt",
        "--out",
        &p("t"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let left = std::fs::read_to_string(p("t/left.txt")).expect("left");
    let right = std::fs::read_to_string(p("t/right.txt")).expect("right");
    // The right camera stops after 0.2 s: the predictor carries on and says so.
    let cut: String = right
        .lines()
        .filter(|l| {
            l.split_whitespace()
                .next()
                .and_then(|t| t.parse::<f64>().ok())
                .is_none_or(|t| t < 0.2)
        })
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(p("right_cut.txt"), cut).expect("write");
    let (lines, err) = run_json(&[
        "--calibration",
        "paper",
        "--left",
        &p("t/left.txt"),
        "--right",
        &p("right_cut.txt"),
    ]);
    assert!(err.contains("right stream ended"), "{err}");
    assert_eq!(lines.last().expect("summary")["type"], "summary");
    // Time going backwards in the left stream: dropped and counted, no panic.
    let mut l: Vec<&str> = left.lines().collect();
    let n = l.len();
    l.swap(n / 2, n / 2 + 200);
    std::fs::write(p("left_back.txt"), l.join("\n") + "\n").expect("write");
    let o = evade(&[
        "run",
        "--json",
        "--calibration",
        "paper",
        "--left",
        &p("left_back.txt"),
        "--right",
        &p("t/right.txt"),
    ]);
    let e = stderr(&o);
    if o.status.success() {
        let out = String::from_utf8_lossy(&o.stdout);
        let last: serde_json::Value =
            serde_json::from_str(out.lines().last().expect("line")).expect("json");
        assert!(
            last["dropped_backwards"][0].as_u64().expect("n") > 0,
            "{last}"
        );
    } else {
        // The text reader itself may refuse a non-monotonic file: then with a clean message.
        assert!(
            !e.contains("panicked") && e.contains("left_back.txt"),
            "{e}"
        );
    }
    // Bad calibrations: missing values, non-finite numbers, a resolution the recording lacks.
    let rig = evade_rigs::catalog::load_rig("paper").expect("rig");
    let good = rig.to_yaml();
    let bad_nan = good.replacen("129.0", ".nan", 1);
    let bad_missing = good.replace("extrinsics:", "extrinsic:");
    for (name, text, message) in [
        ("nan.yaml", bad_nan.as_str(), "nan.yaml"),
        ("missing.yaml", bad_missing.as_str(), "extrinsic"),
    ] {
        std::fs::write(p(name), text).expect("write");
        let o = evade(&[
            "run",
            "--calibration",
            &p(name),
            "--left",
            &p("t/left.txt"),
            "--right",
            &p("t/right.txt"),
        ]);
        assert_clean_failure(&o, message);
    }
    // A 64x64 calibration for 128x128 recordings.
    let mut small = rig.clone();
    for cam in [&mut small.left, &mut small.right] {
        cam.width = 64;
        cam.height = 64;
        cam.intrinsics.cx = 31.5;
        cam.intrinsics.cy = 31.5;
    }
    std::fs::write(p("small.yaml"), small.to_yaml()).expect("write");
    let o = evade(&["sim", "throw", "--hit", "--seed", "23", "--out", &p("a")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = evade(&[
        "run",
        "--calibration",
        &p("small.yaml"),
        "--left",
        &p("a/left.aedat"),
        "--right",
        &p("a/right.aedat"),
    ]);
    assert_clean_failure(&o, "128x128 but the calibration is 64x64");
    assert_clean_failure(
        &evade(&[
            "run",
            "--calibration",
            &p("nope.yaml"),
            "--left",
            "a",
            "--right",
            "b",
        ]),
        "nope.yaml",
    );
    assert_clean_failure(
        &evade(&[
            "run",
            "--calibration",
            "paper",
            "--left",
            &p("t/left.txt"),
            "--right",
            &p("t/right.txt"),
            "--trigger",
            "serial:x",
        ]),
        "mavlink:PORT",
    );
}

#[test]
fn eval_throws_writes_the_table_and_histogram() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("eval");
    let o = evade(&[
        "eval",
        "throws",
        "--n",
        "8",
        "--seed",
        "40",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("hits predicted") && table.contains("12/15 (80 %)"),
        "{table}"
    );
    for f in [
        "throws.csv",
        "summary.md",
        "summary.json",
        "margins.svg",
        "margins.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(out.join("throws.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 9, "{csv}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("json"))
            .expect("json");
    assert_eq!(
        s["hits"].as_u64().expect("n") + s["misses"].as_u64().expect("n"),
        8
    );
}

/// A closed standard output (`evade sim board ... | head -0`) ends a command quietly: its
/// summary line met a broken pipe, which used to panic in `println!` (exit 101, "failed
/// printing to stdout").
#[test]
fn a_closed_stdout_is_not_a_panic() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("board");
    let mut child = Command::new(env!("CARGO_BIN_EXE_evade"))
        .args([
            "sim", "board", "--poses", "2", "--hold", "0.1", "--move", "0.1", "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    drop(child.stdout.take());
    let o = child.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(o.status.success(), "{:?}: {err}", o.status);
    assert!(out.join("left.aedat").is_file(), "the sweep is written");
}
