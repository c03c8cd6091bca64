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
    // The ON/OFF split comes from an independent decode (a few lines of Python written from
    // the DAT v2 layout, not evade): skip the three '%' lines (91 bytes), read the event type
    // (0) and size (8) bytes, then each 8-byte little-endian record as u32 t, u32 a with
    // x = a & 0x3fff, y = (a >> 14) & 0x3fff, p = a >> 28: 1,350 records have p = 1, 659
    // have p = 0, none any other value (and t runs 0..99,952, x to 77, y to 41).
    assert_eq!(on_off(&b), (1_350, 659));
    assert_eq!(b.events.first().map(|e| e.t_us), Some(0));
    assert_eq!(b.events.last().map(|e| e.t_us), Some(99_952));
    assert_eq!(b.events.iter().map(|e| e.x).max(), Some(77));
    assert_eq!(b.events.iter().map(|e| e.y).max(), Some(41));
    assert!(monotonic(&b));
}

/// A DAT header whose event-type byte is not 0 (Event2d) or 12 (EventCD), or whose size byte
/// is not 8, is refused, naming the file and the byte. The real file's header is three '%'
/// lines of 91 bytes, so the type is byte 91 and the size byte 92 (from the Python decode).
#[test]
fn dat_header_type_and_size_are_checked() {
    let real = std::fs::read(formats("ncars_atis.dat")).expect("reads");
    assert_eq!((real[90], real[91], real[92]), (b'\n', 0, 8));
    let p = Path::new("ncars_bad.dat");
    let read = |bytes: &[u8]| {
        let mut r = recording::dat::Reader::new(bytes, p).map_err(|e| e.to_string())?;
        read_all(&mut r).map_err(|e| e.to_string())
    };
    // EventCD (12) reads as Event2d does.
    let mut cd = real.clone();
    cd[91] = 12;
    assert_eq!(read(&cd).expect("type 12").events.len(), 2_009);
    for kind in [1u8, 5, 11, 13, 255] {
        let mut b = real.clone();
        b[91] = kind;
        let e = read(&b).expect_err("bad type");
        assert!(
            e.contains("ncars_bad.dat") && e.contains("at byte 91") && e.contains("type"),
            "{kind}: {e}"
        );
    }
    for size in [0u8, 4, 7, 9, 16, 255] {
        let mut b = real.clone();
        b[92] = size;
        let e = read(&b).expect_err("bad size");
        assert!(
            e.contains("ncars_bad.dat")
                && e.contains("at byte 92")
                && e.contains(&format!("size {size}")),
            "{size}: {e}"
        );
    }
    // A header with nothing after it names where the bytes are missing.
    let e = read(&real[..92]).expect_err("no size byte");
    assert!(
        e.contains("ncars_bad.dat") && e.contains("at byte 91"),
        "{e}"
    );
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

#[path = "support/bag.rs"]
mod bag_support;

/// The EVT 2.0 words of three `event_camera_msgs/EventPacket` messages, encoded by hand from
/// the format's table (type in bits 31..28; CD_OFF 0 / CD_ON 1: time bits 5..0 in 27..22, x in
/// 21..11, y in 10..0; TIME_HIGH 8: time bits 33..6 in 27..0; EXT_TRIGGER 10: time bits 5..0
/// in 27..22, id in 12..8, edge in bit 0; OTHERS 14), each with its `time_base` (ns), which
/// EVT 2.0 packets leave unused: sensor time comes from the words alone.
const EVT2_PACKETS: [(u64, &[u32]); 3] = [
    (
        7_000_000_000,
        &[
            0x10c0_2806, // CD_ON t+3 x 5 y 6 before any TIME_HIGH: no time yet, dropped
            0x8000_03e8, // TIME_HIGH 1000: 1000 << 6 = 64,000 us
            0x0149_6011, // CD_OFF t+5 x 300 y 17: 64,005 us
            0xaa00_0001, // EXT_TRIGGER t+40 id 0 rising: 64,040 us
            0x1fd3_f9df, // CD_ON t+63 x 639 y 479: 64,063 us
            0x11d5_e001, // CD_ON t+7 x 700 y 1: outside 640x480, dropped
            0xe000_0123, // OTHERS: skipped
        ],
    ),
    (
        123_456_789,
        &[
            0x8000_03e9, // TIME_HIGH 1001: 64,064 us
            0x1080_0802, // CD_ON t+2 x 1 y 2: 64,066 us
            0xa1c0_0100, // EXT_TRIGGER t+7 id 1 falling: 64,071 us
        ],
    ),
    // No TIME_HIGH: the decoder's state runs on from the previous packet.
    (0, &[0x0240_1804]), // CD_OFF t+9 x 3 y 4: 64,073 us
];

/// What [`EVT2_PACKETS`] hold, worked out by hand in their comments.
fn evt2_packet_events() -> EventBatch {
    let trigger = |t_us, source| SpecialEvent {
        t_us,
        kind: SpecialKind::Trigger { source },
    };
    EventBatch {
        events: vec![
            Event::new(64_005, 300, 17, Polarity::Off),
            Event::new(64_063, 639, 479, Polarity::On),
            Event::new(64_066, 1, 2, Polarity::On),
            Event::new(64_073, 3, 4, Polarity::Off),
        ],
        specials: vec![trigger(64_040, 1), trigger(64_071, 2)],
    }
}

/// `event_camera_msgs/EventPacket` with encoding `evt2`, in a ROS 1 bag and (as ROS 2 CDR) in
/// an MCAP file, both built here: every CD event and trigger edge at its hand-computed time.
#[test]
fn evt2_event_packets_in_a_bag_and_an_mcap_file() {
    let g = (640, 480);
    let bytes = |w: &[u32]| w.iter().flat_map(|w| w.to_le_bytes()).collect::<Vec<u8>>();
    let t0 = 1_700_000_000_000_000_000u64;
    let dir = tempfile::tempdir().expect("tempdir");
    let bag_msgs: Vec<_> = EVT2_PACKETS
        .iter()
        .enumerate()
        .map(|(k, (time_base, w))| {
            let t = t0 + k as u64 * 1_000_000;
            let m = bag_support::ros1_packet(t, g, k as u64, *time_base, "evt2", &bytes(w));
            (0, t, m)
        })
        .collect();
    let conn = [bag_support::Conn {
        id: 0,
        topic: "/event_camera/events",
        msg_type: "event_camera_msgs/EventPacket",
    }];
    let bag_path = dir.path().join("evt2.bag");
    std::fs::write(&bag_path, bag_support::build(&conn, &bag_msgs)).expect("write");
    assert_eq!(bag::topics(&bag_path).expect("index")[0].messages, 3);
    let mcap_msgs: Vec<_> = EVT2_PACKETS
        .iter()
        .enumerate()
        .map(|(k, (time_base, w))| {
            let t = t0 + k as u64 * 1_000_000;
            let m = mcap_support::packet(t, g, k as u64, *time_base, "evt2", &bytes(w));
            (1, t, m)
        })
        .collect();
    let ch = [Channel {
        id: 1,
        topic: "/event_camera/events",
        schema: "event_camera_msgs/msg/EventPacket",
        encoding: "cdr",
    }];
    let mcap_path = dir.path().join("evt2.mcap");
    std::fs::write(
        &mcap_path,
        mcap_support::file(&[chunk(&mcap_support::records(&ch, &mcap_msgs), "")]),
    )
    .expect("write");
    let want = evt2_packet_events();
    for (p, format) in [(&bag_path, Format::Bag), (&mcap_path, Format::Mcap)] {
        let mut r = recording::open(p).expect("opens");
        assert_eq!(r.info().format, format);
        assert_eq!(
            r.info().geometry,
            Some(Geometry {
                width: 640,
                height: 480
            }),
            "{format}"
        );
        let b = read_all(r.as_mut()).expect("reads");
        assert_eq!(b.events, want.events, "{format}");
        assert_eq!(b.specials, want.specials, "{format}");
    }
}

/// The connection records of evade's bags give `dvs_msgs/EventArray` the md5 ROS's genmsg
/// computes, and the message definition that md5 is of.
///
/// The md5 was recomputed independently in Python (hashlib) by ROS's rule: a message's md5
/// text is its constants, then one line per field, `type name`, with a nested message's type
/// replaced by that message's md5 (and its array brackets dropped), lines joined by '\n':
///
/// - std_msgs/Header: md5("uint32 seq\ntime stamp\nstring frame_id")
///   = 2176decaecbce78abc3b96ef049fabed (the well-known Header md5)
/// - dvs_msgs/Event: md5("uint16 x\nuint16 y\ntime ts\nbool polarity")
///   = 40d339b261445b8ce9a6fef01267cd5d
/// - dvs_msgs/EventArray: md5("2176decaecbce78abc3b96ef049fabed header\nuint32 height\n
///   uint32 width\n40d339b261445b8ce9a6fef01267cd5d events") = 5e8beee5a6c107e504c2e78903c224b8
///
/// The same rule gives event_camera_msgs/EventPacket (Header header, uint32 height, uint32
/// width, uint64 seq, uint64 time_base, string encoding, bool is_bigendian, uint8[] events)
/// 8a6101b351a64529ac77bd8b71074e52, the md5 ROS wrote into the real
/// `formats/event_camera_msgs_evt3.bag`: a check of the rule itself.
#[test]
fn bag_writer_pins_the_dvs_msgs_md5() {
    const MD5: &str = "5e8beee5a6c107e504c2e78903c224b8";
    let want: Vec<u8> = (0..16)
        .map(|i| u8::from_str_radix(&MD5[2 * i..2 * i + 2], 16).expect("hex"))
        .collect();
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("md5.bag");
    let mut w = recording::create(&path, Format::Bag, &WriteOptions::default()).expect("create");
    let mut b = EventBatch::default();
    b.events.push(Event::new(1_000, 1, 2, Polarity::On));
    w.write_batch(&b).expect("write");
    w.finish().expect("finish");
    let bag = rosbag::RosBag::new(&path).expect("rosbag reads it");
    let mut conns = Vec::new();
    for rec in bag.index_records() {
        if let rosbag::IndexRecord::Connection(c) = rec.expect("index record") {
            conns.push((c.tp.to_string(), c.md5sum, c.message_definition.to_string()));
        }
    }
    for rec in bag.chunk_records() {
        if let rosbag::ChunkRecord::Chunk(chunk) = rec.expect("chunk record") {
            for m in chunk.messages() {
                if let rosbag::MessageRecord::Connection(c) = m.expect("chunk message") {
                    conns.push((c.tp.to_string(), c.md5sum, c.message_definition.to_string()));
                }
            }
        }
    }
    // One in the chunk, one in the index.
    assert_eq!(conns.len(), 2);
    // The fields of each section of a definition, comments and blank lines left out.
    let fields = |def: &str| -> Vec<(String, Vec<String>)> {
        let mut out = vec![(String::new(), Vec::new())];
        for line in def.lines() {
            let line = line.split('#').next().unwrap_or_default().trim();
            if line.starts_with("===") {
                out.push((String::new(), Vec::new()));
            } else if let Some(name) = line.strip_prefix("MSG: ") {
                out.last_mut().expect("a section").0 = name.to_string();
            } else if !line.is_empty() {
                out.last_mut().expect("a section").1.push(line.to_string());
            }
        }
        out
    };
    let section =
        |name: &str, f: &[&str]| (name.to_string(), f.iter().map(|s| s.to_string()).collect());
    for (tp, md5, def) in conns {
        assert_eq!(tp, "dvs_msgs/EventArray");
        assert_eq!(md5.to_vec(), want);
        assert_eq!(
            fields(&def),
            vec![
                section(
                    "",
                    &[
                        "Header header",
                        "uint32 height",
                        "uint32 width",
                        "Event[] events"
                    ]
                ),
                section(
                    "std_msgs/Header",
                    &["uint32 seq", "time stamp", "string frame_id"]
                ),
                section(
                    "dvs_msgs/Event",
                    &["uint16 x", "uint16 y", "time ts", "bool polarity"]
                ),
            ],
            "{def}"
        );
    }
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

/// A file's `read_all` (which reserves room for the rest of the file up front and puts it on
/// huge pages, `recording::bulk`) gives the events `read_batch` gives, for files big enough
/// for the reservation in every format, whole and after a first batch.
#[test]
fn big_files_read_whole_as_batch_by_batch() {
    let events: Vec<Event> = (0..700_000u32)
        .map(|i| {
            let r = i.wrapping_mul(2_654_435_761);
            Event::new(
                1_000 + i64::from(i / 3),
                (r % 128) as u16,
                (r >> 8) as u16 % 128,
                Polarity::from_on(r >> 20 & 1 == 1),
            )
        })
        .collect();
    let dir = tempfile::tempdir().expect("tempdir");
    let opts = WriteOptions {
        source: Some("DVS128".into()),
        geometry: Some(Geometry::DVS128),
    };
    for (name, format) in [
        ("e.aedat", Format::Aedat2),
        ("e.aedat4", Format::Aedat4),
        ("e.txt", Format::Text),
        ("e_evt2.raw", Format::Evt2),
        ("e_evt3.raw", Format::Evt3),
        ("e.dat", Format::Dat),
        ("e.bag", Format::Bag),
        ("e.mcap", Format::Mcap),
    ] {
        let path = dir.path().join(name);
        let mut w = recording::create(&path, format, &opts).expect("create");
        for c in events.chunks(EventBatch::DEFAULT_CAPACITY) {
            let mut b = EventBatch::default();
            b.events.extend_from_slice(c);
            w.write_batch(&b).expect("write");
        }
        w.finish().expect("finish");
        let batches = read_all(recording::open(&path).expect("opens").as_mut()).expect("reads");
        assert_eq!(batches.events, events, "{name}: read batch by batch");
        let mut whole = EventBatch::default();
        let mut r = recording::open(&path).expect("opens");
        r.read_all(&mut whole).expect("read_all");
        assert!(whole.events == events, "{name}: read_all differs");
        assert!(
            whole.events.capacity() < 2 * events.len(),
            "{name}: {} events kept room for {}",
            events.len(),
            whole.events.capacity()
        );
        // After a first batch, the rest.
        let mut r = recording::open(&path).expect("opens");
        let mut first = EventBatch::default();
        assert!(r.read_batch(&mut first).expect("reads"));
        let mut rest = EventBatch::default();
        r.read_all(&mut rest).expect("read_all");
        first.events.extend_from_slice(&rest.events);
        assert!(
            first.events == events,
            "{name}: first batch and the rest differ"
        );
        // Cut short, the file read whole (through a mapping for the byte formats) fails or
        // ends as it does batch by batch.
        let len = std::fs::metadata(&path).expect("stat").len();
        std::fs::OpenOptions::new()
            .write(true)
            .open(&path)
            .and_then(|f| f.set_len(len * 2 / 3 + 3))
            .expect("truncate");
        let batches = recording::open(&path).and_then(|mut r| read_all(r.as_mut()));
        let mut whole = EventBatch::default();
        let r = recording::open(&path).and_then(|mut r| r.read_all(&mut whole));
        match (batches, r) {
            (Ok(b), Ok(())) => assert!(b.events == whole.events, "{name}: cut short, differ"),
            (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string(), "{name}: cut short"),
            (a, b) => panic!("{name}: cut short, batch by batch {a:?}, whole {b:?}"),
        }
    }
}
