//! The recordings users already have (Prophesee EVT 2.0 / 3.0 and DAT, ROS bags) decode to
//! the independently checked counts in `../shared/realdata/SOURCES.md` (`formats/`), and every
//! new writable format round-trips.

mod common;

use std::path::{Path, PathBuf};

use common::read_all;
use evade_rigs::recording::{self, EventReader, Format, Geometry, WriteOptions, bag};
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
    for format in [Format::Bag, Format::Evt2, Format::Evt3, Format::Dat] {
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
