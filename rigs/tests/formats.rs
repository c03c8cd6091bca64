//! The recordings users already have (Prophesee EVT 2.0 / 3.0 and DAT, ROS 1 bags, ROS 2
//! MCAP files) decode to
//! the independently checked counts in `../shared/realdata/SOURCES.md` (`formats/`), and every
//! new writable format round-trips.

mod common;

use std::path::{Path, PathBuf};

use common::read_all;
use evade_rigs::recording::{self, EventReader, Format, Geometry, WriteOptions, bag, mcap};
use evade_rigs::{Event, EventBatch, Polarity, SpecialEvent, SpecialKind};

/// `../shared/realdata/formats/NAME`; a missing file fails the test.
fn formats(name: &str) -> PathBuf {
    common::realdata(&format!("formats/{name}"))
}

fn on_off(b: &EventBatch) -> (usize, usize) {
    let on = b.events.iter().filter(|e| e.polarity.is_on()).count();
    (on, b.events.len() - on)
}

fn edges(b: &EventBatch) -> (usize, usize) {
    let n = |source| {
        b.specials
            .iter()
            .filter(|s| s.kind == SpecialKind::Trigger { source })
            .count()
    };
    (n(1), n(2))
}

fn monotonic(b: &EventBatch) -> bool {
    b.events.windows(2).all(|w| w[0].t_us <= w[1].t_us)
}

#[test]
fn prophesee_evt2_raw() {
    let p = formats("prophesee_evt2.raw");
    assert_eq!(recording::detect(&p).expect("detects"), Format::Evt2);
    let mut r = recording::open(&p).expect("opens");
    assert_eq!(
        r.info().geometry,
        Some(Geometry {
            width: 640,
            height: 480
        })
    );
    let b = read_all(r.as_mut()).expect("reads");
    assert_eq!(b.events.len(), 539_481);
    assert_eq!(on_off(&b), (367_855, 171_626));
    assert!(b.specials.is_empty());
    assert_eq!(b.events.first().map(|e| e.t_us), Some(1_317_888));
    assert_eq!(b.events.last().map(|e| e.t_us), Some(1_367_888));
    assert!(monotonic(&b));
    assert!(b.events.iter().all(|e| e.x < 640 && e.y < 480));
}

#[test]
fn prophesee_evt3_raw() {
    let p = formats("prophesee_evt3.raw");
    assert_eq!(recording::detect(&p).expect("detects"), Format::Evt3);
    let mut r = recording::open(&p).expect("opens");
    assert_eq!(
        r.info().geometry,
        Some(Geometry {
            width: 1280,
            height: 720
        })
    );
    let b = read_all(r.as_mut()).expect("reads");
    assert_eq!(b.events.len(), 219_596);
    assert_eq!(on_off(&b), (115_532, 104_064));
    let first = b.events.first().map_or(0, |e| e.t_us);
    let last = b.events.last().map_or(0, |e| e.t_us);
    assert!((last - first - 8_800).abs() < 100, "{first}..{last}");
}

#[test]
fn prophesee_dat() {
    let p = formats("ncars_atis.dat");
    assert_eq!(recording::detect(&p).expect("detects"), Format::Dat);
    let mut r = recording::open(&p).expect("opens");
    let b = read_all(r.as_mut()).expect("reads");
    assert_eq!(b.events.len(), 2_009);
    assert_eq!(b.events.first().map(|e| e.t_us), Some(0));
    assert_eq!(b.events.last().map(|e| e.t_us), Some(99_952));
    assert_eq!(b.events.iter().map(|e| e.x).max(), Some(77));
    assert_eq!(b.events.iter().map(|e| e.y).max(), Some(41));
    assert!(monotonic(&b));
}

#[test]
fn event_camera_msgs_evt3_bag() {
    let p = formats("event_camera_msgs_evt3.bag");
    assert_eq!(recording::detect(&p).expect("detects"), Format::Bag);
    let topics = bag::topics(&p).expect("index");
    assert_eq!(topics.len(), 1);
    assert_eq!(topics[0].name, "/event_camera/events");
    assert_eq!(topics[0].msg_type, "event_camera_msgs/EventPacket");
    assert_eq!(topics[0].messages, 517);
    let span_s = (topics[0].end_ns - topics[0].start_ns) as f64 * 1e-9;
    assert!((span_s - 2.08).abs() < 0.01, "{span_s}");
    for path in [
        p.clone(),
        PathBuf::from(format!("{}#/event_camera/events", p.display())),
    ] {
        let mut r = recording::open(&path).expect("opens");
        assert_eq!(
            r.info().geometry,
            Some(Geometry {
                width: 640,
                height: 480
            })
        );
        let b = read_all(r.as_mut()).expect("reads");
        assert_eq!(on_off(&b), (125_183, 218_291));
        let (rising, falling) = edges(&b);
        assert!(rising == 2_078 || rising == 2_079, "{rising}");
        assert_eq!(falling, 2_078);
        // About a 1 kHz pulse train.
        let first = b.specials.first().map_or(0, |s| s.t_us);
        let last = b.specials.last().map_or(0, |s| s.t_us);
        let hz = (rising - 1) as f64 / ((last - first) as f64 * 1e-6);
        assert!((hz - 1000.0).abs() < 20.0, "{hz}");
        assert!(monotonic(&b));
    }
}

#[test]
fn bag_topic_errors_name_the_topics() {
    let p = formats("event_camera_msgs_evt3.bag");
    let msg = recording::open(Path::new(&format!("{}#/dvs/left/events", p.display())))
        .err()
        .expect("no such topic")
        .to_string();
    assert!(
        msg.contains("/dvs/left/events") && msg.contains("/event_camera/events"),
        "{msg}"
    );
}

/// Bags written by evade on a named topic read back exactly, at a size other than 128x128.
#[test]
fn bag_round_trip_on_a_named_topic() {
    let dir = tempfile::tempdir().expect("tempdir");
    let g = Geometry {
        width: 346,
        height: 260,
    };
    let mut sides = Vec::new();
    for (k, name) in ["left", "right"].iter().enumerate() {
        let mut b = EventBatch::default();
        for i in 0..30_000i64 {
            b.events.push(Event::new(
                1_000_000 + i * 3 + k as i64,
                (i % 346) as u16,
                (i * 7 % 260) as u16,
                Polarity::from_on(i % 3 == k as i64),
            ));
        }
        let out = dir.path().join(format!("{name}.bag"));
        let mut w = recording::create(
            Path::new(&format!("{}#/dvs/{name}/events", out.display())),
            Format::Bag,
            &WriteOptions {
                source: None,
                geometry: Some(g),
            },
        )
        .expect("create");
        w.write_batch(&b).expect("write");
        w.finish().expect("finish");
        let mut r = recording::open(&out).expect("reopen");
        assert_eq!(r.info().geometry, Some(g));
        let back = read_all(r.as_mut()).expect("read back");
        assert_eq!(back.events, b.events);
        assert_eq!(
            bag::topics(&out).expect("index")[0].name,
            format!("/dvs/{name}/events")
        );
        sides.push(b);
    }
    assert_eq!(sides.len(), 2);
}

#[test]
fn new_formats_round_trip() {
    let dir = tempfile::tempdir().expect("tempdir");
    let g = Geometry {
        width: 640,
        height: 480,
    };
    let mut b = EventBatch::default();
    for i in 0..200_000i64 {
        // A long gap in the middle tests the time-high steps.
        let t = if i < 100_000 {
            i * 5
        } else {
            60_000_000 + i * 5
        };
        b.events.push(Event::new(
            t,
            (i * 13 % 640) as u16,
            (i * 7 % 480) as u16,
            Polarity::from_on(i % 5 < 2),
        ));
    }
    b.specials.push(SpecialEvent {
        t_us: 1_000,
        kind: SpecialKind::Trigger { source: 1 },
    });
    b.specials.push(SpecialEvent {
        t_us: 60_700_000,
        kind: SpecialKind::Trigger { source: 2 },
    });
    for (format, keeps_triggers) in [
        (Format::Evt2, true),
        (Format::Evt3, true),
        (Format::Dat, false),
        (Format::Bag, false),
        (Format::Mcap, false),
    ] {
        let path = dir.path().join(format!("rt.{}", format.name()));
        let mut w = recording::create(
            &path,
            format,
            &WriteOptions {
                source: Some("evade test".into()),
                geometry: Some(g),
            },
        )
        .expect("create");
        let mut prev_hi = i64::MIN;
        for chunk in b.events.chunks(70_000) {
            let mut part = EventBatch::default();
            part.events.extend_from_slice(chunk);
            let hi = chunk[chunk.len() - 1].t_us;
            part.specials.extend(
                b.specials
                    .iter()
                    .filter(|s| s.t_us > prev_hi && s.t_us <= hi)
                    .copied(),
            );
            prev_hi = hi;
            w.write_batch(&part).expect("write");
        }
        w.finish().expect("finish");
        let mut r: Box<dyn EventReader> = recording::open(&path).expect("reopen");
        assert_eq!(r.info().format, format);
        assert_eq!(r.info().geometry, Some(g), "{format}");
        let back = read_all(r.as_mut()).expect("read back");
        assert_eq!(back.events.len(), b.events.len(), "{format}");
        assert!(back.events == b.events, "{format}: events differ");
        if keeps_triggers {
            assert_eq!(back.specials, b.specials, "{format}");
        }
    }
}

/// The real EVT 3.0 bag, converted to a dvs_msgs bag, to EVT 2.0 and to DAT, reads back the
/// same events (and EVT keeps its trigger edges).
#[test]
fn real_bag_converts_losslessly() {
    let src = formats("event_camera_msgs_evt3.bag");
    let orig = read_all(recording::open(&src).expect("opens").as_mut()).expect("reads");
    let dir = tempfile::tempdir().expect("tempdir");
    for format in [
        Format::Bag,
        Format::Mcap,
        Format::Evt2,
        Format::Evt3,
        Format::Dat,
    ] {
        let out = dir.path().join(format!("c.{}", format.name()));
        let mut r = recording::open(&src).expect("opens");
        let opts = WriteOptions {
            source: None,
            geometry: r.info().geometry,
        };
        let mut w = recording::create(&out, format, &opts).expect("create");
        let mut batch = EventBatch::default();
        while r.read_batch(&mut batch).expect("reads") {
            w.write_batch(&batch).expect("writes");
        }
        w.finish().expect("finish");
        let back = read_all(recording::open(&out).expect("reopen").as_mut()).expect("reads");
        assert!(back.events == orig.events, "{format}");
        if matches!(format, Format::Evt2 | Format::Evt3) {
            assert_eq!(back.specials, orig.specials, "{format}");
        }
    }
}

/// A stereo bag as the paper's stack records it: two event topics in one bag. A bare path is
/// an error naming both; `#topic` reads each camera's own events.
#[test]
fn stereo_bag_topics() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("stereo.bag");
    let topics = ["/dvs/left/events", "/dvs/right/events"];
    let mut w = bag::Writer::new(
        recording::AtomicFile::create(&path).expect("create"),
        &path,
        &topics,
        &WriteOptions {
            source: None,
            geometry: Some(Geometry::DVS128),
        },
    )
    .expect("writer");
    let mut sides = [EventBatch::default(), EventBatch::default()];
    for step in 0..50i64 {
        for (k, side) in sides.iter_mut().enumerate() {
            let mut b = EventBatch::default();
            for i in 0..2_000i64 {
                let t = 5_000_000 + (step * 2_000 + i) * 4 + k as i64;
                b.events.push(Event::new(
                    t,
                    (i % 128) as u16,
                    ((i + k as i64 * 9) % 128) as u16,
                    Polarity::from_on(i % 2 == 0),
                ));
            }
            w.write_topic(k, &b).expect("write");
            side.events.extend_from_slice(&b.events);
        }
    }
    w.finish_bag().expect("finish");
    let msg = recording::open(&path)
        .err()
        .expect("two topics")
        .to_string();
    assert!(
        msg.contains(topics[0]) && msg.contains(topics[1]) && msg.contains("--topic"),
        "{msg}"
    );
    for (k, t) in topics.iter().enumerate() {
        let p = PathBuf::from(format!("{}#{t}", path.display()));
        let back = read_all(recording::open(&p).expect("opens").as_mut()).expect("reads");
        assert!(back.events == sides[k].events, "{t}");
    }
    let listed = bag::topics(&path).expect("index");
    assert_eq!(listed.len(), 2);
    assert!(
        listed
            .iter()
            .all(|t| t.msg_type == "dvs_msgs/EventArray" && t.messages > 0)
    );
}

#[path = "support/mcap.rs"]
mod mcap_support;

use mcap_support::{Channel, chunk};

/// The real EVT 3.0 bag's 517 `event_camera_msgs/EventPacket` messages, written again as ROS 2
/// CDR `event_camera_msgs/msg/EventPacket` into MCAP files (stored, zstd and LZ4 chunks of 100
/// messages, no summary) by the test's own writer, decode to exactly the bag's events and
/// trigger edges.
#[test]
fn event_camera_msgs_evt3_mcap() {
    let src = formats("event_camera_msgs_evt3.bag");
    let want = read_all(recording::open(&src).expect("opens").as_mut()).expect("reads");
    let packets = mcap_support::bag_packets_as_cdr(&src);
    assert_eq!(packets.len(), 517);
    let ch = [Channel {
        id: 1,
        topic: "/event_camera/events",
        schema: "event_camera_msgs/msg/EventPacket",
        encoding: "cdr",
    }];
    let dir = tempfile::tempdir().expect("tempdir");
    for compression in ["", "zstd", "lz4"] {
        let chunks: Vec<_> = packets
            .chunks(100)
            .enumerate()
            .map(|(k, part)| {
                let msgs: Vec<_> = part.iter().map(|(t, m)| (1, *t, m.clone())).collect();
                // The channel is defined in the first chunk only.
                let chans = if k == 0 { &ch[..] } else { &[] };
                chunk(&mcap_support::records(chans, &msgs), compression)
            })
            .collect();
        let p = dir.path().join(format!("evt3{compression}.mcap"));
        std::fs::write(&p, mcap_support::file(&chunks)).expect("write");
        assert_eq!(recording::detect(&p).expect("detects"), Format::Mcap);
        let topics = mcap::topics(&p).expect("topics");
        assert_eq!(topics.len(), 1);
        assert_eq!(topics[0].msg_type, "event_camera_msgs/msg/EventPacket");
        assert_eq!(topics[0].messages, 517);
        let span_s = (topics[0].end_ns - topics[0].start_ns) as f64 * 1e-9;
        assert!((span_s - 2.08).abs() < 0.01, "{span_s}");
        let mut r = recording::open(&p).expect("opens");
        assert_eq!(r.info().format, Format::Mcap);
        assert_eq!(
            r.info().geometry,
            Some(Geometry {
                width: 640,
                height: 480
            })
        );
        let b = read_all(r.as_mut()).expect("reads");
        assert_eq!(on_off(&b), (125_183, 218_291), "{compression}");
        assert!(b.events == want.events, "{compression}: events differ");
        assert_eq!(b.specials, want.specials, "{compression}");
    }
}

/// `mono` and `trigger` packets (hand-built CDR) on two topics: each topic reads by name, with
/// sensor time `time_base + dt`; a bare path names both topics.
#[test]
fn mono_and_trigger_mcap_topics() {
    let g = (346, 260);
    let words = |w: &[u64]| w.iter().flat_map(|w| w.to_le_bytes()).collect::<Vec<u8>>();
    let m1 = mcap_support::packet(
        5_000_000_000,
        g,
        0,
        5_000_000_000,
        "mono",
        &words(&[
            mcap_support::mono(true, 10, 20, 1_500),
            mcap_support::mono(false, 259, 345, 2_999),
        ]),
    );
    let m2 = mcap_support::packet(
        5_001_000_000,
        g,
        1,
        5_001_000_000,
        "mono",
        &words(&[mcap_support::mono(true, 0, 0, 0)]),
    );
    let t1 = mcap_support::packet(
        5_000_000_000,
        g,
        0,
        5_000_000_000,
        "trigger",
        &words(&[1 << 63 | 7_000, 9_000]),
    );
    let chans = [
        Channel {
            id: 1,
            topic: "/dvs/events",
            schema: "event_camera_msgs/msg/EventPacket",
            encoding: "cdr",
        },
        Channel {
            id: 2,
            topic: "/dvs/triggers",
            schema: "event_camera_msgs/msg/EventPacket",
            encoding: "cdr",
        },
    ];
    let msgs = vec![
        (1, 5_000_000_000, m1),
        (2, 5_000_000_000, t1),
        (1, 5_001_000_000, m2),
    ];
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("mono.mcap");
    std::fs::write(
        &p,
        mcap_support::file(&[chunk(&mcap_support::records(&chans, &msgs), "zstd")]),
    )
    .expect("write");
    let msg = recording::open(&p).err().expect("two topics").to_string();
    assert!(
        msg.contains("/dvs/events") && msg.contains("/dvs/triggers") && msg.contains("--topic"),
        "{msg}"
    );
    let open = |t: &str| {
        let path = PathBuf::from(format!("{}#{t}", p.display()));
        let mut r = recording::open(&path).expect("opens");
        assert_eq!(
            r.info().geometry,
            Some(Geometry {
                width: 346,
                height: 260
            })
        );
        read_all(r.as_mut()).expect("reads")
    };
    let b = open("/dvs/events");
    assert_eq!(
        b.events,
        vec![
            Event::new(5_000_001, 20, 10, Polarity::On),
            Event::new(5_000_002, 345, 259, Polarity::Off),
            Event::new(5_001_000, 0, 0, Polarity::On),
        ]
    );
    let t = open("/dvs/triggers");
    assert!(t.events.is_empty());
    assert_eq!(
        t.specials,
        vec![
            SpecialEvent {
                t_us: 5_000_007,
                kind: SpecialKind::Trigger { source: 1 }
            },
            SpecialEvent {
                t_us: 5_000_009,
                kind: SpecialKind::Trigger { source: 2 }
            },
        ]
    );
    let topics = mcap::topics(&p).expect("topics");
    assert_eq!(
        topics.iter().map(|t| t.messages).collect::<Vec<_>>(),
        [2, 1]
    );
    assert_eq!(
        (topics[0].start_ns, topics[0].end_ns),
        (5_000_000_000, 5_001_000_000)
    );
    // A topic that is not there, and one that holds no events, are named.
    let e = recording::open(&PathBuf::from(format!("{}#/imu", p.display())))
        .err()
        .expect("no such topic")
        .to_string();
    assert!(e.contains("/imu") && e.contains("/dvs/triggers"), "{e}");
}

/// An MCAP converted from a ROS 1 bag keeps ROS 1 serialisation (message encoding `ros1`):
/// read with the same decoder; an encoding evade does not read is named.
#[test]
fn ros1_encoded_mcap_channels_read() {
    let b = mcap_support::events(500);
    let g = Some(Geometry::DVS128);
    let mut m = Vec::new();
    evade_rigs::recording::rosmsg::encode_event_array(0, g, &b.events, &mut m).expect("encodes");
    let dir = tempfile::tempdir().expect("tempdir");
    for (encoding, ok) in [("ros1", true), ("json", false)] {
        let chans = [Channel {
            id: 3,
            topic: "/dvs/events",
            schema: "dvs_msgs/EventArray",
            encoding,
        }];
        let recs = mcap_support::records(&chans, &[(3, 1, m.clone())]);
        let p = dir.path().join(format!("{encoding}.mcap"));
        std::fs::write(&p, mcap_support::file(&[chunk(&recs, "lz4")])).expect("write");
        let got = recording::open(&p).and_then(|mut r| read_all(r.as_mut()));
        if ok {
            let got = got.expect("reads");
            assert_eq!(got.events, b.events);
        } else {
            let e = got.expect_err("json").to_string();
            assert!(e.contains("'json'") && e.contains("json.mcap"), "{e}");
        }
    }
}

/// Stereo in one MCAP file, as evade's writer makes it (with a summary): a bare path names
/// both topics; `#topic` reads each camera's own events; the summary lists both.
#[test]
fn stereo_mcap_topics() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("stereo.mcap");
    let topics = ["/dvs/left/events", "/dvs/right/events"];
    let mut w = mcap::Writer::new(
        recording::AtomicFile::create(&path).expect("create"),
        &path,
        &topics,
        &WriteOptions {
            source: None,
            geometry: Some(Geometry::DVS128),
        },
    )
    .expect("writer");
    let mut sides = [EventBatch::default(), EventBatch::default()];
    for step in 0..50i64 {
        for (k, side) in sides.iter_mut().enumerate() {
            let mut b = EventBatch::default();
            for i in 0..2_000i64 {
                let t = 5_000_000 + (step * 2_000 + i) * 4 + k as i64;
                b.events.push(Event::new(
                    t,
                    (i % 128) as u16,
                    ((i + k as i64 * 9) % 128) as u16,
                    Polarity::from_on(i % 2 == 0),
                ));
            }
            w.write_topic(k, &b).expect("write");
            side.events.extend_from_slice(&b.events);
        }
    }
    w.finish_mcap().expect("finish");
    let msg = recording::open(&path)
        .err()
        .expect("two topics")
        .to_string();
    assert!(
        msg.contains(topics[0]) && msg.contains(topics[1]) && msg.contains("--topic"),
        "{msg}"
    );
    for (k, t) in topics.iter().enumerate() {
        let p = PathBuf::from(format!("{}#{t}", path.display()));
        let back = read_all(recording::open(&p).expect("opens").as_mut()).expect("reads");
        assert!(back.events == sides[k].events, "{t}");
    }
    let listed = mcap::topics(&path).expect("summary");
    assert_eq!(listed.len(), 2);
    for t in &listed {
        assert_eq!(t.msg_type, "dvs_msgs/msg/EventArray");
        // 100,000 events in messages of at most 10 ms (2,500 events) each.
        assert_eq!(t.messages, 40, "{}", t.name);
        assert!(
            t.start_ns >= 5_000_000_000 && t.end_ns < 6_000_000_000,
            "{t:?}"
        );
    }
}
