//! End-to-end: the formats users already have, through the binary. Detection reads a stream
//! once, so `-` (standard input), pipes and FIFOs work; bags are named by `file.bag#/topic`
//! (and ROS 2 MCAP files by `file.mcap#/topic`);
//! `calib` and `run` work on sensors larger than the DVS128 (a simulated DAVIS346 and a
//! 640x480 Prophesee-sized rig).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_evade"))
}

fn evade(args: &[&str]) -> Output {
    bin().args(args).output().expect("evade runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn formats(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/realdata/formats")
        .join(name);
    assert!(p.exists(), "{} is missing (needs ../shared)", p.display());
    p
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8")
}

fn info_json(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["info", "--json"];
    all.extend_from_slice(args);
    let o = evade(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("json")
}

/// `info` of `file` given as standard input (`-`, from a pipe).
fn info_through_pipe(file: &Path) -> serde_json::Value {
    let mut child = bin()
        .args(["info", "--json", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let bytes = std::fs::read(file).expect("read");
    let mut stdin = child.stdin.take().expect("stdin");
    let writer = std::thread::spawn(move || {
        // Small writes, so the reader sees a slow pipe, not one full buffer.
        for c in bytes.chunks(4093) {
            if stdin.write_all(c).is_err() {
                break;
            }
        }
    });
    let o = child.wait_with_output().expect("wait");
    writer.join().expect("writer");
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("json")
}

fn same_counts(a: &serde_json::Value, b: &serde_json::Value) {
    for k in [
        "format",
        "events",
        "on",
        "off",
        "special",
        "t_first_us",
        "t_last_us",
    ] {
        assert_eq!(a[k], b[k], "{k}: {a} vs {b}");
    }
}

#[test]
fn every_stream_format_reads_from_a_pipe_and_a_fifo() {
    let dir = tempfile::tempdir().expect("tempdir");
    let real = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/realdata");
    let files = [
        formats("prophesee_evt2.raw"),
        formats("prophesee_evt3.raw"),
        formats("ncars_atis.dat"),
        real.join("eber_pendulo2.aedat"),
        real.join("tonic_sample.aedat4"),
        real.join("stereo-edvs-pendulum/left.txt"),
    ];
    for (i, f) in files.iter().enumerate() {
        assert!(f.exists(), "{} missing", f.display());
        let direct = info_json(&[s(f)]);
        same_counts(&direct, &info_through_pipe(f));
        // A named pipe: its writer blocks until evade opens it.
        let fifo = dir.path().join(format!("fifo{i}"));
        let st = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
        assert!(st.success());
        let (src, dst) = (f.clone(), fifo.clone());
        let writer = std::thread::spawn(move || {
            let bytes = std::fs::read(src).expect("read");
            // A reader may stop before the end (AEDAT 4 at its data table) and close the
            // FIFO while this still writes: a broken pipe then is not an error.
            match std::fs::write(dst, bytes) {
                Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => panic!("write fifo: {e}"),
                _ => {}
            }
        });
        same_counts(&direct, &info_json(&[s(&fifo)]));
        writer.join().expect("writer");
    }
    assert_eq!(info_json(&[s(&files[1])])["events"], 219_596);
}

#[test]
fn convert_from_stdin_and_bags_from_a_pipe_are_refused_cleanly() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("out.aedat4");
    let mut child = bin()
        .args(["convert", "-", s(&out)])
        .stdin(std::fs::File::open(formats("prophesee_evt3.raw")).expect("open"))
        .output()
        .expect("convert");
    assert!(child.status.success(), "{}", stderr(&child));
    assert_eq!(info_json(&[s(&out)])["events"], 219_596);
    child = bin()
        .args(["info", "-"])
        .stdin(std::fs::File::open(formats("event_camera_msgs_evt3.bag")).expect("open"))
        .output()
        .expect("info");
    let err = stderr(&child);
    assert!(
        !child.status.success() && !err.contains("panicked"),
        "{err}"
    );
    assert!(
        err.contains("bag") && err.contains("standard input"),
        "{err}"
    );
}

/// `--packet-time ros` on the real evt3 bag: the sensor clock anchored at the first packet's
/// header stamp, 1675956550318678998 ns (read from the bag's first message with the rosbags
/// Python package), its first trigger or event there; the span, the counts and the order are the
/// sensor clock's.
#[test]
fn packet_time_ros_anchors_the_sensor_clock_at_the_first_stamp() {
    let bag = formats("event_camera_msgs_evt3.bag");
    let sensor = info_json(&[s(&bag)]);
    let ros = info_json(&["--packet-time", "ros", s(&bag)]);
    let first_stamp_us = 1_675_956_550_318_678;
    let t_first = ros["t_first_us"].as_i64().expect("t_first_us");
    assert!(
        (first_stamp_us..first_stamp_us + 1000).contains(&t_first),
        "{t_first}"
    );
    let span = |v: &serde_json::Value| {
        v["t_last_us"].as_i64().expect("last") - v["t_first_us"].as_i64().expect("first")
    };
    assert_eq!(span(&ros), span(&sensor));
    for key in ["events", "on", "off", "special", "backward_jumps"] {
        assert_eq!(ros[key], sensor[key], "{key}");
    }
    assert_eq!(ros["backward_jumps"], 0);
}

#[test]
fn bag_info_convert_and_topics() {
    let bag = formats("event_camera_msgs_evt3.bag");
    let v = info_json(&[s(&bag)]);
    assert_eq!(v["format"], "bag");
    assert_eq!(
        (v["width"].as_u64(), v["height"].as_u64()),
        (Some(640), Some(480))
    );
    assert_eq!(
        (v["on"].as_u64(), v["off"].as_u64()),
        (Some(125_183), Some(218_291))
    );
    let t = &v["topics"][0];
    assert_eq!(t["topic"], "/event_camera/events");
    assert_eq!(t["type"], "event_camera_msgs/EventPacket");
    assert_eq!(t["messages"], 517);
    let with_topic = info_json(&[s(&bag), "--topic", "/event_camera/events"]);
    same_counts(&v, &with_topic);
    let o = evade(&["info", s(&bag), "--topic", "/dvs/events"]);
    assert!(!o.status.success() && stderr(&o).contains("/event_camera/events"));
    // To a dvs_msgs bag on a chosen topic, and back: the same events.
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("dvs.bag");
    let o = evade(&["convert", s(&bag), &format!("{}#/dvs/left/events", s(&out))]);
    assert!(o.status.success(), "{}", stderr(&o));
    let back = info_json(&[&format!("{}#/dvs/left/events", s(&out))]);
    assert_eq!(back["topics"][0]["topic"], "/dvs/left/events");
    assert_eq!(back["topics"][0]["type"], "dvs_msgs/EventArray");
    assert_eq!(back["events"], v["events"]);
    assert_eq!(back["t_first_us"], v["t_first_us"]);
    for (to, ext) in [("evt2", "raw"), ("evt3", "raw"), ("dat", "dat")] {
        let p = dir.path().join(format!("c_{to}.{ext}"));
        let o = evade(&["convert", s(&bag), s(&p), "--to", to]);
        assert!(o.status.success(), "{to}: {}", stderr(&o));
        same_counts(&with_topic_free(&info_json(&[s(&p)])), &with_topic_free(&v));
    }
}

/// The statistics without the format name (which differs after a conversion).
fn with_topic_free(v: &serde_json::Value) -> serde_json::Value {
    let mut v = v.clone();
    v["format"] = serde_json::Value::Null;
    v["special"] = serde_json::Value::Null;
    v
}

/// A rig file like the paper's with another sensor size and focal length.
fn rig_file(dir: &Path, width: u16, height: u16, f_px: f64, model: &str) -> PathBuf {
    let mut rig = evade_rigs::Rig::paper();
    rig.name = format!("sim-{width}x{height}");
    for cam in [&mut rig.left, &mut rig.right] {
        *cam = evade_rigs::CameraModel::ideal(width, height, f_px);
    }
    rig.models = [model.into(), model.into()];
    let p = dir.join(format!("rig{width}.yaml"));
    std::fs::write(&p, rig.to_yaml()).expect("write rig");
    p
}

/// `evade sim board --seed 5` into `dir/board` with the other options `extra`; the folder.
fn sim_board(dir: &Path, extra: &[&str]) -> PathBuf {
    let sim = dir.join("board");
    let mut args = vec!["sim", "board", "--seed", "5", "--out", s(&sim)];
    args.extend_from_slice(extra);
    let o = evade(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    sim
}

#[test]
fn calib_on_a_simulated_davis346_rig() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rig = rig_file(dir.path(), 346, 260, 280.0, "DAVIS346");
    let sim = sim_board(
        dir.path(),
        &[
            "--rig",
            s(&rig),
            "--poses",
            "14",
            "--hold",
            "0.3",
            "--move",
            "0.2",
            "--format",
            "aedat4",
        ],
    );
    let v = info_json(&[s(&sim.join("left.aedat4"))]);
    assert_eq!(
        (v["width"].as_u64(), v["height"].as_u64()),
        (Some(346), Some(260))
    );
    let out = dir.path().join("cal");
    let o = evade(&[
        "calib",
        "--board",
        "led-board-5x5-marker",
        "--left",
        s(&sim.join("left.aedat4")),
        "--right",
        s(&sim.join("right.aedat4")),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The camera_info pair calib wrote is itself a stereo calibration.
    let pair = format!(
        "{},{}",
        s(&out.join("left.yaml")),
        s(&out.join("right.yaml"))
    );
    for spec in [s(&out.join("calibration.yaml")).to_string(), pair] {
        let (got, _) = evade_rigs::calibration::load_spec(&spec).expect("loads");
        for cam in [got.left, got.right] {
            assert_eq!((cam.width, cam.height), (346, 260), "{spec}");
            assert!(
                (cam.intrinsics.fx / 280.0 - 1.0).abs() < 0.01,
                "{spec}: {cam:?}"
            );
            assert!((cam.intrinsics.cx - 172.5).abs() < 2.5, "{spec}: {cam:?}");
            assert!((cam.intrinsics.cy - 129.5).abs() < 2.5, "{spec}: {cam:?}");
        }
        let b = got.extrinsics.baseline_m() / 0.12;
        assert!((b - 1.0).abs() < 0.02, "{spec}: baseline ratio {b}");
    }
}

#[test]
fn run_on_a_simulated_640x480_rig_from_bags() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rig = rig_file(dir.path(), 640, 480, 500.0, "Prophesee");
    for (aim, seed, want) in [("--hit", "3", true), ("--miss", "4", false)] {
        let out = dir.path().join(format!("throw{seed}"));
        let o = evade(&[
            "sim",
            "throw",
            aim,
            "--rig",
            s(&rig),
            "--seed",
            seed,
            "--format",
            "bag",
            "--out",
            s(&out),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let o = evade(&[
            "run",
            "--json",
            "--calibration",
            s(&rig),
            "--left",
            &format!("{}#/dvs/events", s(&out.join("left.bag"))),
            "--right",
            s(&out.join("right.bag")),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        let last: serde_json::Value =
            serde_json::from_str(text.lines().last().expect("summary")).expect("json");
        assert_eq!(last["type"], "summary", "{last}");
        // The formats' part: both cameras' events decoded at 640x480 and the ball measured
        // in stereo; a miss never warned. Whether a hit is warned at this size is the
        // predictor's figure, asserted over 40 throws by `tests/acceptance_settings.rs`,
        // `a_640x480_rig_meets_the_acceptance`, not on this one throw here.
        if !want {
            assert_eq!(last["warning"], false, "{aim}: {last}");
        }
        assert!(last["events_left"].as_u64().expect("n") > 10_000, "{last}");
        assert!(last["events_right"].as_u64().expect("n") > 10_000, "{last}");
        assert!(last["measurements"].as_u64().expect("n") > 10, "{last}");
    }
}

/// ROS 2 MCAP through the binary: the real bag to an MCAP file on a chosen topic and back,
/// `info`'s topic list, AEDAT to MCAP and back, and MCAP from standard input refused cleanly.
#[test]
fn mcap_info_convert_and_topics() {
    let bag = formats("event_camera_msgs_evt3.bag");
    let v = info_json(&[s(&bag)]);
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("dvs.mcap");
    let o = evade(&["convert", s(&bag), &format!("{}#/dvs/left/events", s(&out))]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m = info_json(&[s(&out)]);
    assert_eq!(m["format"], "mcap");
    assert_eq!(
        (m["width"].as_u64(), m["height"].as_u64()),
        (Some(640), Some(480))
    );
    let t = &m["topics"][0];
    assert_eq!(t["topic"], "/dvs/left/events");
    assert_eq!(t["type"], "dvs_msgs/msg/EventArray");
    assert!(t["messages"].as_u64().expect("n") > 100, "{t}");
    assert!(t["duration_s"].as_f64().expect("s") > 2.0, "{t}");
    same_counts(&with_topic_free(&m), &with_topic_free(&v));
    let named = info_json(&[&format!("{}#/dvs/left/events", s(&out))]);
    same_counts(&m, &named);
    let o = evade(&["info", s(&out), "--topic", "/dvs/right/events"]);
    assert!(!o.status.success() && stderr(&o).contains("/dvs/left/events"));
    // AEDAT 4 -> MCAP -> AEDAT 4: the same events.
    let a = dir.path().join("a.aedat4");
    let o = evade(&["convert", s(&out), s(&a)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let b = dir.path().join("b.mcap");
    let o = evade(&["convert", s(&a), s(&b)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c = dir.path().join("c.aedat4");
    let o = evade(&["convert", s(&b), s(&c), "--to", "aedat4"]);
    assert!(o.status.success(), "{}", stderr(&o));
    same_counts(&info_json(&[s(&a)]), &info_json(&[s(&c)]));
    let child = bin()
        .args(["info", "-"])
        .stdin(std::fs::File::open(&b).expect("open"))
        .output()
        .expect("info");
    let err = stderr(&child);
    assert!(
        !child.status.success() && !err.contains("panicked"),
        "{err}"
    );
    assert!(
        err.contains("MCAP") && err.contains("standard input"),
        "{err}"
    );
    // The message reads as one sentence (it once carried a run of spaces from a broken line).
    assert!(err.contains("listed first; give a file"), "{err}");
}

/// `run` on a simulated 640x480 rig recorded as MCAP files.
#[test]
fn run_on_a_simulated_640x480_rig_from_mcap() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rig = rig_file(dir.path(), 640, 480, 500.0, "Prophesee");
    let out = dir.path().join("throw3");
    let o = evade(&[
        "sim",
        "throw",
        "--hit",
        "--rig",
        s(&rig),
        "--seed",
        "3",
        "--format",
        "mcap",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = evade(&[
        "run",
        "--json",
        "--calibration",
        s(&rig),
        "--left",
        &format!("{}#/dvs/events", s(&out.join("left.mcap"))),
        "--right",
        s(&out.join("right.mcap")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let last: serde_json::Value =
        serde_json::from_str(text.lines().last().expect("summary")).expect("json");
    assert_eq!(last["type"], "summary", "{last}");
    // As for bags: decoded and measured at 640x480 (a hit's warning at this size is the
    // predictor's figure, see `run_on_a_simulated_640x480_rig_from_bags`).
    assert!(last["events_left"].as_u64().expect("n") > 10_000, "{last}");
    assert!(last["events_right"].as_u64().expect("n") > 10_000, "{last}");
    assert!(last["measurements"].as_u64().expect("n") > 10, "{last}");
}

/// `rec.bag#/topic` names one camera of a stereo bag wherever a recording is read: `calib`
/// (stereo `--left/--right` and mono `--events`; it used to take the file size of the unsplit
/// path, "cannot read ...#/dvs/left/events") and `convert`'s input.
#[test]
fn calib_and_convert_read_the_topics_of_one_stereo_bag() {
    use evade_rigs::recording::{self, AtomicFile, WriteOptions, bag};
    let dir = tempfile::tempdir().expect("tempdir");
    let sim = sim_board(
        dir.path(),
        &["--poses", "6", "--hold", "0.3", "--move", "0.2"],
    );
    // Both cameras into one bag, on the topics of the paper's ROS stack, batch by batch.
    let path = dir.path().join("stereo.bag");
    let topics = ["/dvs/left/events", "/dvs/right/events"];
    let mut readers = [sim.join("left.aedat"), sim.join("right.aedat")]
        .map(|p| recording::open(&p).expect("opens"));
    let mut w = bag::Writer::new(
        AtomicFile::create(&path).expect("create"),
        &path,
        &topics,
        &WriteOptions {
            source: None,
            geometry: readers[0].info().geometry,
        },
    )
    .expect("writer");
    let mut counts = [0u64; 2];
    let mut batch = evade_rigs::EventBatch::default();
    let mut open = [true, true];
    while open.iter().any(|&o| o) {
        for (k, r) in readers.iter_mut().enumerate() {
            if open[k] {
                open[k] = r.read_batch(&mut batch).expect("reads");
                w.write_topic(k, &batch).expect("writes");
                counts[k] += batch.events.len() as u64;
            }
        }
    }
    w.finish_bag().expect("finish");
    let topic = |t: &str| format!("{}#{t}", s(&path));
    let out = dir.path().join("cal");
    let o = evade(&[
        "calib",
        "--board",
        "led-board-5x5-marker",
        "--left",
        &topic(topics[0]),
        "--right",
        &topic(topics[1]),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (got, _) =
        evade_rigs::calibration::load_spec(s(&out.join("calibration.yaml"))).expect("loads");
    for cam in [got.left, got.right] {
        assert_eq!((cam.width, cam.height), (128, 128));
        assert!((cam.intrinsics.fx / 129.0 - 1.0).abs() < 0.02, "{cam:?}");
    }
    let o = evade(&[
        "calib",
        "--board",
        "led-board-5x5-marker",
        "--events",
        &topic(topics[0]),
        "--out",
        s(&dir.path().join("cal-left")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // convert reads one topic of the bag: the right camera's events, all of them.
    let a = dir.path().join("right.aedat4");
    let o = evade(&["convert", &topic(topics[1]), s(&a)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = info_json(&[s(&a)]);
    assert_eq!(v["events"].as_u64(), Some(counts[1]));
    assert_eq!(
        (v["width"].as_u64(), v["height"].as_u64()),
        (Some(128), Some(128))
    );
}

/// `t x y p` lines (t in seconds) of `events`.
fn write_text(path: &Path, events: &[(i64, u16, u16, bool)]) {
    let mut text = String::new();
    for &(t, x, y, on) in events {
        text.push_str(&format!(
            "{:.6} {x} {y} {}\n",
            t as f64 * 1e-6,
            u8::from(on)
        ));
    }
    std::fs::write(path, text).expect("write text");
}

/// A text file does not state its size: converting it to AEDAT 4 (which must) takes
/// `--sensor-size` and reads back at that size with every event; without it the command
/// refuses up front, naming the input and the option (it used to write 128x128 and fail at
/// the first pixel beyond). A declared size the events leave, or one that contradicts the
/// input's own, is an error too.
#[test]
fn convert_text_to_aedat4_takes_a_declared_sensor_size() {
    let dir = tempfile::tempdir().expect("tempdir");
    let txt = dir.path().join("davis240.txt");
    let events: Vec<(i64, u16, u16, bool)> = (0..5_000i64)
        .map(|i| {
            (
                1_000 + 7 * i,
                (i * 37 % 240) as u16,
                (i * 11 % 180) as u16,
                i % 3 == 0,
            )
        })
        .collect();
    assert!(events.iter().any(|e| e.1 == 239) && events.iter().any(|e| e.2 == 179));
    write_text(&txt, &events);
    let out = dir.path().join("davis240.aedat4");
    let o = evade(&["convert", s(&txt), s(&out), "--sensor-size", "240x180"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = info_json(&[s(&out)]);
    assert_eq!(
        (v["width"].as_u64(), v["height"].as_u64()),
        (Some(240), Some(180))
    );
    assert!(v.get("size_inferred").is_none_or(|b| b == false), "{v}");
    let mut r = evade_rigs::recording::open(&out).expect("opens");
    let mut back = evade_rigs::EventBatch::default();
    r.read_all(&mut back).expect("reads");
    let got: Vec<_> = back
        .events
        .iter()
        .map(|e| (e.t_us, e.x, e.y, e.polarity.is_on()))
        .collect();
    assert_eq!(got, events);
    // Without the size: refused up front, no output.
    let none = dir.path().join("none.aedat4");
    for input in [&txt, &dir.path().join("dvs128.txt")] {
        if !input.exists() {
            write_text(input, &[(0, 3, 4, true), (10, 127, 127, false)]);
        }
        let o = evade(&["convert", s(input), s(&none)]);
        let err = stderr(&o);
        assert!(!o.status.success(), "accepted: {err}");
        assert!(!err.contains("panicked"), "{err}");
        for want in [s(input), "--sensor-size", "does not state its sensor size"] {
            assert!(err.contains(want), "message lacks '{want}': {err}");
        }
        assert!(!none.exists(), "a refused conversion left a file");
    }
    // Events outside the declared size, for a format whose writer would not check them.
    let raw = dir.path().join("small.raw");
    let o = evade(&["convert", s(&txt), s(&raw), "--sensor-size", "128x128"]);
    let err = stderr(&o);
    assert!(!o.status.success(), "accepted: {err}");
    for want in [s(&txt), "outside the 128x128 array", "--sensor-size"] {
        assert!(err.contains(want), "message lacks '{want}': {err}");
    }
    assert!(!raw.exists(), "a refused conversion left a file");
    // A size contradicting the one the input states.
    let o = evade(&["convert", s(&out), s(&raw), "--sensor-size", "346x260"]);
    let err = stderr(&o);
    assert!(!o.status.success(), "accepted: {err}");
    for want in ["240x180", "346x260", "--sensor-size"] {
        assert!(err.contains(want), "message lacks '{want}': {err}");
    }
}

/// `calib` on a 346x260 text sweep: a text file does not state its size, so without `--rig`
/// or `--sensor-size` it is refused up front, naming the file and both options (it used to be
/// read as 128x128 and fail with "the board in no still view"); with `--sensor-size 346x260`
/// it calibrates at that size.
#[test]
fn calib_on_a_346x260_text_sweep_needs_its_size() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rig = rig_file(dir.path(), 346, 260, 280.0, "DAVIS346");
    let sim = sim_board(
        dir.path(),
        &[
            "--rig",
            s(&rig),
            "--poses",
            "5",
            "--hold",
            "0.2",
            "--move",
            "0.15",
            "--format",
            "txt",
        ],
    );
    let (left, right) = (sim.join("left.txt"), sim.join("right.txt"));
    let out = dir.path().join("cal");
    let stereo = [
        "calib",
        "--board",
        "led-board-5x5-marker",
        "--left",
        s(&left),
        "--right",
        s(&right),
        "--out",
        s(&out),
    ];
    let mono = [
        "calib",
        "--board",
        "led-board-5x5-marker",
        "--events",
        s(&left),
        "--out",
        s(&out),
    ];
    for args in [&stereo[..], &mono[..]] {
        let o = evade(args);
        let err = stderr(&o);
        assert!(!o.status.success(), "accepted: {err}");
        assert!(!err.contains("panicked"), "{err}");
        for want in [
            s(&left),
            "does not state its sensor size",
            "--sensor-size",
            "--rig",
        ] {
            assert!(err.contains(want), "message lacks '{want}': {err}");
        }
        assert!(
            !out.exists(),
            "a refused calibration wrote {}",
            out.display()
        );
    }
    // A declared size that contradicts the --rig cameras' is refused too.
    let mut args = stereo.to_vec();
    args.extend(["--rig", "paper", "--sensor-size", "346x260"]);
    let o = evade(&args);
    let err = stderr(&o);
    assert!(!o.status.success() && err.contains("128x128"), "{err}");
    let mut args = stereo.to_vec();
    args.extend(["--sensor-size", "346x260"]);
    let o = evade(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let (got, _) =
        evade_rigs::calibration::load_spec(s(&out.join("calibration.yaml"))).expect("loads");
    for cam in [got.left, got.right] {
        assert_eq!((cam.width, cam.height), (346, 260));
        assert!((cam.intrinsics.fx / 280.0 - 1.0).abs() < 0.01, "{cam:?}");
        assert!((cam.intrinsics.cx - 172.5).abs() < 3.0, "{cam:?}");
    }
}
