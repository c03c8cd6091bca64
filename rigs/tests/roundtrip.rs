//! Every writable format read back gives identical events (property tests).

mod common;

use std::path::Path;

use common::read_all;
use evade_rigs::recording::aedat4::{self, Compression};
use evade_rigs::recording::{self, AtomicFile, EventWriter, Format, Geometry, WriteOptions};
use evade_rigs::{Event, EventBatch, Polarity, SpecialEvent, SpecialKind};
use proptest::prelude::*;

fn event(
    t: impl Strategy<Value = i64> + Clone,
    w: u16,
    h: u16,
) -> impl Strategy<Value = Event> + Clone {
    (t, 0..w, 0..h, any::<bool>())
        .prop_map(|(t, x, y, on)| Event::new(t, x, y, Polarity::from_on(on)))
}

/// Writes `batches` and reads the file back, concatenated.
fn round_trip(
    path: &Path,
    format: Format,
    opts: &WriteOptions,
    batches: &[EventBatch],
) -> EventBatch {
    let mut w = recording::create(path, format, opts).expect("create");
    for b in batches {
        w.write_batch(b).expect("write");
    }
    w.finish().expect("finish");
    let mut r = recording::open(path).expect("open");
    assert_eq!(r.info().format, format);
    read_all(r.as_mut()).expect("read back")
}

fn concat(batches: &[EventBatch]) -> EventBatch {
    let mut all = EventBatch::default();
    for b in batches {
        all.events.extend_from_slice(&b.events);
        all.specials.extend_from_slice(&b.specials);
    }
    all
}

fn batches(
    ev: impl Strategy<Value = Event> + Clone,
    sp: impl Strategy<Value = SpecialEvent> + Clone,
    max_specials: usize,
) -> impl Strategy<Value = Vec<EventBatch>> {
    prop::collection::vec(
        (
            prop::collection::vec(ev, 0..400),
            prop::collection::vec(sp, 0..=max_specials),
        )
            .prop_map(|(events, specials)| EventBatch { events, specials }),
        0..5,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn aedat2_round_trip(
        bs in batches(
            event(i32::MIN as i64..=i32::MAX as i64, 128, 128),
            (i32::MIN as i64..=i32::MAX as i64)
                .prop_map(|t| SpecialEvent { t_us: t, kind: SpecialKind::ExternalInput }),
            3,
        )
    ) {
        // AEDAT 2.0 interleaves specials with events by time; a special placed before an event
        // with a smaller timestamp keeps its list order, which is what the reader returns.
        let dir = tempfile::tempdir().expect("tempdir");
        let back = round_trip(&dir.path().join("a.aedat"), Format::Aedat2, &WriteOptions::default(), &bs);
        let want = concat(&bs);
        prop_assert_eq!(back.events, want.events);
        prop_assert_eq!(back.specials, want.specials);
    }

    #[test]
    fn text_round_trip(
        bs in batches(
            event(-1_000_000_000_000i64..1_000_000_000_000, 1024, 1024),
            Just(SpecialEvent { t_us: 0, kind: SpecialKind::ExternalInput }),
            0,
        )
    ) {
        let dir = tempfile::tempdir().expect("tempdir");
        let back = round_trip(&dir.path().join("e.txt"), Format::Text, &WriteOptions::default(), &bs);
        prop_assert_eq!(back.events, concat(&bs).events);
    }

    /// ROS 2 time holds int32 seconds, negative ones too; the messages keep the events' order
    /// whatever their times (special events have no EventArray form).
    #[test]
    fn mcap_round_trip(
        bs in batches(
            event(i64::from(i32::MIN) * 1_000_000..=i64::from(i32::MAX) * 1_000_000 + 999_999, 346, 260),
            Just(SpecialEvent { t_us: 0, kind: SpecialKind::ExternalInput }),
            0,
        )
    ) {
        let dir = tempfile::tempdir().expect("tempdir");
        let opts = WriteOptions { source: None, geometry: Some(Geometry { width: 346, height: 260 }) };
        let back = round_trip(&dir.path().join("e.mcap"), Format::Mcap, &opts, &bs);
        prop_assert_eq!(back.events, concat(&bs).events);
    }

    #[test]
    fn aedat4_round_trip(
        compression in prop_oneof![Just(Compression::None), Just(Compression::Lz4), Just(Compression::Zstd)],
        bs in batches(
            event(any::<i64>(), 346, 260),
            (any::<i64>(), prop_oneof![
                Just(SpecialKind::TimestampReset),
                Just(SpecialKind::ExternalInput),
                (2i8..=9).prop_map(|source| SpecialKind::Trigger { source }),
            ]).prop_map(|(t_us, kind)| SpecialEvent { t_us, kind }),
            3,
        )
    ) {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("e.aedat4");
        let opts = WriteOptions {
            source: Some("DAVIS346_test".into()),
            geometry: Some(Geometry { width: 346, height: 260 }),
        };
        let mut w = aedat4::Writer::new(AtomicFile::create(&path).expect("create"), &path, &opts, compression)
            .expect("writer");
        for b in &bs {
            w.write_batch(b).expect("write");
        }
        Box::new(w).finish().expect("finish");
        let mut r = recording::open(&path).expect("open");
        prop_assert_eq!(r.info().geometry, opts.geometry);
        prop_assert_eq!(r.info().source.as_deref(), Some("DAVIS346_test"));
        let back = read_all(r.as_mut()).expect("read back");
        let want = concat(&bs);
        prop_assert_eq!(back.events, want.events);
        prop_assert_eq!(back.specials, want.specials);
    }
}

#[test]
fn real_recordings_survive_conversion_to_every_format() {
    for name in [
        "ouyang_alex_walking_again.aedat",
        "redpob_dvSave-2024_06_13_16_16_25.aedat4",
    ] {
        let src = common::realdata(name);
        let mut r = recording::open(&src).expect("open");
        let info = r.info().clone();
        let mut original = read_all(r.as_mut()).expect("read");
        // AEDAT 2.0 holds int32 timestamps: rebase DV's Unix times first.
        let t0 = original.events[0].t_us;
        original.events.iter_mut().for_each(|e| e.t_us -= t0);
        let dir = tempfile::tempdir().expect("tempdir");
        for (format, file) in [
            (Format::Aedat2, "x.aedat"),
            (Format::Aedat4, "x.aedat4"),
            (Format::Text, "x.txt"),
            (Format::Mcap, "x.mcap"),
        ] {
            let opts = WriteOptions {
                source: info.source.clone(),
                geometry: info.geometry,
            };
            let back = round_trip(
                &dir.path().join(file),
                format,
                &opts,
                std::slice::from_ref(&original),
            );
            assert_eq!(back.events, original.events, "{name} via {format}");
        }
    }
}

/// Regression: the LZ4 decoder was reused across frames whose block sizes differ (lz4_flex
/// sizes its buffers by the first frame), which tripped an internal assertion.
#[test]
fn r_lz4_frames_with_different_block_sizes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("mixed.aedat4");
    let mut all = EventBatch::default();
    // Packets of 16384 events (256 KiB, 4 MiB blocks) and a few (one small block).
    for n in [16384usize, 3, 16384, 10] {
        let mut b = EventBatch::default();
        for i in 0..n {
            b.events
                .push(Event::new(i as i64, (i % 128) as u16, 5, Polarity::On));
        }
        all.events.extend_from_slice(&b.events);
        let back = {
            let mut w =
                recording::create(&path, Format::Aedat4, &WriteOptions::default()).expect("w");
            w.write_batch(&all).expect("write");
            w.finish().expect("finish");
            let mut r = recording::open(&path).expect("open");
            read_all(r.as_mut()).expect("read")
        };
        assert_eq!(back.events, all.events);
    }
}
