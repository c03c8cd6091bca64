//! The fuzzing harness (issue 18): every reader (the ROS bag one with plain and LZ4 chunks, the
//! MCAP one with stored, LZ4 and zstd chunks, with and without a summary),
//! the calibration and board loaders and the bounded YAML check get mutated valid inputs and random bytes, many cases, and must return
//! (an error or data), never panic, hang or allocate without bound. The bag, MCAP, EVT and
//! DAT readers' errors must also name the file and the place in it (`common::locates`); so
//! must those from `event_camera_msgs/EventPacket` bags and MCAP files of `mono` and
//! `trigger` packets. The case count is bounded
//! for CI (`EVADE_FUZZ_CASES`, default 1500 per target); proptest keeps each failing input it
//! finds as a regression file in `proptest-regressions/fuzz.txt`, replayed first on every run.

use std::path::Path;

use common::locates;

use evade_rigs::calibration::{self, RmsPx, StereoCalibrationFile, evade, kalibr, opencv};
use evade_rigs::recording::aedat4::{self, Compression};
use evade_rigs::recording::{self, AtomicFile, EventReader, EventWriter, Format, WriteOptions};
use evade_rigs::{Event, EventBatch, Polarity, catalog};
use nalgebra::Matrix3;
use proptest::prelude::*;

fn cases() -> u32 {
    std::env::var("EVADE_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1500)
}

mod common;

#[path = "support/bag.rs"]
mod bag_support;

#[path = "support/mcap.rs"]
mod mcap_support;

/// An MCAP file of 700 events: evade's own (zstd, with a summary) or, stored or LZ4, one the
/// tests build (no summary).
fn mcap_bytes(compression: Compression) -> Vec<u8> {
    if compression == Compression::Zstd {
        return mcap_support::evade_mcap(700);
    }
    let b = mcap_support::events(700);
    let msgs: Vec<_> = b
        .events
        .chunks(200)
        .map(|part| {
            let mut m = Vec::new();
            recording::rosmsg::encode_event_array_cdr(None, part, &mut m).expect("encodes");
            (1, part[0].t_us as u64 * 1000, m)
        })
        .collect();
    if compression != Compression::Lz4 {
        return mcap_support::one_topic_unchecked("dvs_msgs/msg/EventArray", &msgs);
    }
    let ch = [mcap_support::Channel {
        id: 1,
        topic: "/dvs/events",
        schema: "dvs_msgs/msg/EventArray",
        encoding: "cdr",
    }];
    mcap_support::file(&[mcap_support::chunk(
        &mcap_support::records(&ch, &msgs),
        "lz4",
    )])
}

fn recording_bytes(format: Format, compression: Compression) -> Vec<u8> {
    if format == Format::Mcap {
        return mcap_bytes(compression);
    }
    if format == Format::Bag {
        // evade writes uncompressed chunks; the LZ4 one is rosbag's usual compressed form.
        let plain = bag_support::plain_bag(700);
        let data = bag_support::chunk_data(&plain);
        return match compression {
            Compression::Lz4 => {
                bag_support::with_chunk(&plain, "lz4", data.len() as u32, &bag_support::lz4(&data))
            }
            _ => plain,
        };
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("f");
    let mut b = EventBatch::default();
    for i in 0..700 {
        b.events.push(Event::new(
            i * 13,
            (i % 128) as u16,
            (i * 7 % 128) as u16,
            Polarity::from_on(i % 2 == 0),
        ));
    }
    let opts = WriteOptions::default();
    let mut w: Box<dyn EventWriter> = match format {
        Format::Aedat4 => Box::new(
            aedat4::Writer::new(
                AtomicFile::create(&path).expect("c"),
                &path,
                &opts,
                compression,
            )
            .expect("w"),
        ),
        f => recording::create(&path, f, &opts).expect("w"),
    };
    w.write_batch(&b).expect("write");
    w.finish().expect("finish");
    std::fs::read(&path).expect("read")
}

/// Reads `bytes` as `format` to the end; the events read, or the error's message. Never
/// panics.
fn read_all(format: Format, bytes: &[u8]) -> Result<usize, String> {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut r = open_reader(format, bytes, dir.path()).map_err(|e| e.to_string())?;
    let mut b = EventBatch::default();
    let mut n = 0;
    while r.read_batch(&mut b).map_err(|e| e.to_string())? {
        n += b.events.len();
        // Bounded: no reader yields more events than its input could hold (EVT 3.0's
        // VECT_12 word holds 12 events in 2 bytes).
        assert!(
            n <= 8 * bytes.len() + 64,
            "{n} events from {} bytes",
            bytes.len()
        );
    }
    Ok(n)
}

/// The file name [`open_reader`] gives `format` (errors must name it).
fn file_name(format: Format) -> &'static str {
    match format {
        Format::Bag => "fuzz.bag",
        Format::Mcap => "fuzz.mcap",
        _ => "fuzz.bin",
    }
}

/// Whether errors of `format` must say where they are (the bag, MCAP and Prophesee readers').
fn locating(format: Format) -> bool {
    matches!(
        format,
        Format::Bag | Format::Mcap | Format::Evt2 | Format::Evt3 | Format::Dat
    )
}

/// Reads `bytes` as `format`; an error of a [`locating`] reader must name the file and the
/// place.
fn check_read(format: Format, bytes: &[u8]) -> Result<usize, TestCaseError> {
    match read_all(format, bytes) {
        Err(msg) if locating(format) => {
            prop_assert!(locates(&msg, file_name(format)), "{}: {}", format, msg);
            Ok(0)
        }
        r => Ok(r.unwrap_or(0)),
    }
}

/// A reader of `format` over `bytes` (a bag through a file in `dir`, as bags are indexed).
fn open_reader<'a>(
    format: Format,
    bytes: &'a [u8],
    dir: &Path,
) -> evade_rigs::Result<Box<dyn EventReader + 'a>> {
    let path = Path::new("fuzz.bin");
    match format {
        Format::Aedat2 => recording::aedat2::Reader::new(bytes, path).map(|r| Box::new(r) as _),
        Format::Aedat4 => {
            recording::aedat4::Reader::new(bytes, path, None).map(|r| Box::new(r) as _)
        }
        Format::Text => recording::text::Reader::new(bytes, path).map(|r| Box::new(r) as _),
        Format::Evt2 | Format::Evt3 => {
            let encoding = if format == Format::Evt2 {
                recording::prophesee::Encoding::Evt2
            } else {
                recording::prophesee::Encoding::Evt3
            };
            recording::raw::Reader::new(bytes, path, Some(encoding)).map(|r| Box::new(r) as _)
        }
        Format::Dat => recording::dat::Reader::new(bytes, path).map(|r| Box::new(r) as _),
        Format::Bag => {
            // A bag is indexed: it is read from a file.
            let file = dir.join("fuzz.bag");
            std::fs::write(&file, bytes).expect("write");
            recording::bag::Reader::open(&file, None).map(|r| Box::new(r) as _)
        }
        Format::Mcap => {
            let file = dir.join("fuzz.mcap");
            std::fs::write(&file, bytes).expect("write");
            recording::mcap::Reader::open(&file, None).map(|r| Box::new(r) as _)
        }
    }
}

/// Every event and special event of `bytes` read batch by batch, or the first error's message.
fn batches(format: Format, bytes: &[u8], dir: &Path) -> Result<EventBatch, String> {
    let mut r = open_reader(format, bytes, dir).map_err(|e| e.to_string())?;
    let (mut all, mut b) = (EventBatch::default(), EventBatch::default());
    while r.read_batch(&mut b).map_err(|e| e.to_string())? {
        all.events.extend_from_slice(&b.events);
        all.specials.extend_from_slice(&b.specials);
    }
    Ok(all)
}

/// The same through `EventReader::read_all`.
fn whole(format: Format, bytes: &[u8], dir: &Path) -> Result<EventBatch, String> {
    let mut r = open_reader(format, bytes, dir).map_err(|e| e.to_string())?;
    let mut all = EventBatch::default();
    r.read_all(&mut all).map_err(|e| e.to_string())?;
    assert!(
        all.events.len() <= 8 * bytes.len() + 64,
        "{} events from {} bytes",
        all.events.len(),
        bytes.len()
    );
    Ok(all)
}

/// The `mono` and `trigger` words of `event_camera_msgs/EventPacket` message `k` (with its
/// `time_base`, ns): mono messages (even `k`) hold three events, trigger ones two edges.
fn packet_words(k: u64) -> (&'static str, u64, Vec<u8>) {
    let time_base = 5_000_000_000 + k * 1_000_000;
    let words: Vec<u64> = if k % 2 == 0 {
        (0..3)
            .map(|i| {
                mcap_support::mono(
                    i % 2 == 0,
                    (k + i) as u16,
                    (3 * k + i) as u16,
                    i as u32 * 1_000,
                )
            })
            .collect()
    } else {
        vec![1 << 63 | 7_000, 9_000]
    };
    let encoding = if k % 2 == 0 { "mono" } else { "trigger" };
    (
        encoding,
        time_base,
        words.iter().flat_map(|w| w.to_le_bytes()).collect(),
    )
}

const PACKETS: u64 = 24;

/// A bag (ROS 1 messages) or, with `mcap`, an MCAP file (CDR, one stored chunk without a
/// CRC, so that mutations reach the messages) of [`PACKETS`] mono and trigger packets on one
/// topic, both built by the test's own writers: 36 events and 24 trigger edges.
fn packet_recording(mcap: bool) -> Vec<u8> {
    let g = (346, 260);
    if mcap {
        let msgs: Vec<_> = (0..PACKETS)
            .map(|k| {
                let (enc, tb, w) = packet_words(k);
                (1, tb, mcap_support::packet(tb, g, k, tb, enc, &w))
            })
            .collect();
        return mcap_support::one_topic_unchecked("event_camera_msgs/msg/EventPacket", &msgs);
    }
    let msgs: Vec<_> = (0..PACKETS)
        .map(|k| {
            let (enc, tb, w) = packet_words(k);
            (0, tb, bag_support::ros1_packet(tb, g, k, tb, enc, &w))
        })
        .collect();
    let conns = [bag_support::Conn {
        id: 0,
        topic: "/dvs/events",
        msg_type: "event_camera_msgs/EventPacket",
    }];
    bag_support::build(&conns, &msgs)
}

/// The packet recordings read whole to the events and edges they were built from; every cut
/// of them, and a packet whose payload is not whole words, is an error naming the file and
/// the place (the byte, or the message on the topic).
#[test]
fn event_packet_recordings_read_whole_and_cuts_are_located() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (mcap, format) in [(false, Format::Bag), (true, Format::Mcap)] {
        let bytes = packet_recording(mcap);
        let b = batches(format, &bytes, dir.path()).expect("reads");
        assert_eq!((b.events.len(), b.specials.len()), (36, 24), "{format}");
        // Message 2 (the second mono one, events 3..6; time_base 5.002 s): its second event
        // is OFF, y 3, x 7, dt 1,000 ns.
        assert_eq!(
            b.events[4],
            Event::new(5_002_001, 7, 3, Polarity::Off),
            "{format}"
        );
        // Message 1 (trigger, time_base 5.001 s): rising at 7 us, falling at 9 us.
        assert_eq!(
            (b.specials[0].t_us, b.specials[1].t_us),
            (5_001_007, 5_001_009),
            "{format}"
        );
        for cut in (0..bytes.len()).step_by(5) {
            match read_all(format, &bytes[..cut]) {
                Ok(n) => assert!(n < 36, "{format} cut {cut} read everything"),
                Err(msg) => assert!(
                    locates(&msg, file_name(format)),
                    "{format} cut {cut}: {msg}"
                ),
            }
        }
    }
    // A mono payload of 7 bytes in message 4.
    let g = (346, 260);
    let msgs: Vec<_> = (0..6u64)
        .map(|k| {
            let (enc, tb, mut w) = packet_words(k);
            if k == 4 {
                w.truncate(7);
            }
            (0, tb, bag_support::ros1_packet(tb, g, k, tb, enc, &w))
        })
        .collect();
    let conns = [bag_support::Conn {
        id: 0,
        topic: "/dvs/events",
        msg_type: "event_camera_msgs/EventPacket",
    }];
    let msg = read_all(Format::Bag, &bag_support::build(&conns, &msgs)).expect_err("7 bytes");
    assert!(
        locates(&msg, "fuzz.bag")
            && msg.contains("message 4 of /dvs/events")
            && msg.contains("7 bytes"),
        "{msg}"
    );
}

fn calibration_texts() -> Vec<String> {
    let cal = StereoCalibrationFile {
        rig: catalog::load_rig("paper").expect("rig"),
        rms_px: RmsPx {
            left: 0.1,
            right: 0.1,
            stereo: 0.1,
        },
        board: "led-board-5x5-marker".into(),
        views_used: 20,
        e: Matrix3::identity(),
        f: Matrix3::identity(),
    };
    vec![evade::write(&cal), opencv::write(&cal), kalibr::write(&cal)]
}

/// Flips, inserts or deletes bytes of `base` at the given places.
fn mutate(base: &[u8], edits: &[(prop::sample::Index, u8, u8)]) -> Vec<u8> {
    let mut b = base.to_vec();
    for (at, kind, v) in edits {
        if b.is_empty() {
            b.push(*v);
            continue;
        }
        let i = at.index(b.len());
        match kind % 4 {
            0 => b[i] ^= v | 1,
            1 => b.insert(i, *v),
            2 => {
                b.remove(i);
            }
            _ => b[i] = *v,
        }
    }
    b
}

const READERS: [(Format, Compression); 13] = [
    (Format::Aedat2, Compression::None),
    (Format::Text, Compression::None),
    (Format::Evt2, Compression::None),
    (Format::Evt3, Compression::None),
    (Format::Dat, Compression::None),
    (Format::Aedat4, Compression::None),
    (Format::Aedat4, Compression::Lz4),
    (Format::Aedat4, Compression::Zstd),
    (Format::Bag, Compression::None),
    (Format::Bag, Compression::Lz4),
    (Format::Mcap, Compression::None),
    (Format::Mcap, Compression::Lz4),
    (Format::Mcap, Compression::Zstd),
];

fn edits() -> impl Strategy<Value = Vec<(prop::sample::Index, u8, u8)>> {
    prop::collection::vec(
        (any::<prop::sample::Index>(), any::<u8>(), any::<u8>()),
        1..16,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn readers_survive_mutated_recordings(which in 0..READERS.len(), e in edits(),
                                          cut in any::<prop::sample::Index>()) {
        let (f, c) = READERS[which];
        let bytes = mutate(&recording_bytes(f, c), &e);
        let keep = cut.index(bytes.len() + 1);
        check_read(f, &bytes[..keep])?;
        check_read(f, &bytes)?;
        // Detection on the same bytes never panics either.
        let _ = recording::detect_bytes(&bytes);
    }

    /// `read_all` (which the byte readers implement apart, decoding straight into the caller's
    /// batch) gives the events and special events `read_batch` gives, and on a damaged file
    /// the same error, naming the same file and byte offset.
    #[test]
    fn read_all_agrees_with_read_batch(which in 0..READERS.len(), e in edits(),
                                       damage in any::<bool>()) {
        let (f, c) = READERS[which];
        let base = recording_bytes(f, c);
        let bytes = if damage { mutate(&base, &e) } else { base };
        let dir = tempfile::tempdir().expect("tempdir");
        prop_assert_eq!(whole(f, &bytes, dir.path()), batches(f, &bytes, dir.path()));
    }

    #[test]
    fn readers_survive_random_bytes(which in 0..8usize,
                                    bytes in prop::collection::vec(any::<u8>(), 0..4096)) {
        let f = [Format::Aedat2, Format::Aedat4, Format::Text, Format::Evt2, Format::Evt3,
                 Format::Dat, Format::Bag, Format::Mcap][which];
        if f == Format::Bag {
            // Past the magic, so that the header and index parsing get the random bytes.
            let mut b = b"#ROSBAG V2.0\n".to_vec();
            b.extend_from_slice(&bytes);
            check_read(f, &b)?;
        } else if f == Format::Mcap {
            let mut b = mcap_support::MAGIC.to_vec();
            b.extend_from_slice(&bytes);
            check_read(f, &b)?;
        } else {
            check_read(f, &bytes)?;
        }
    }

    /// Mutated and cut bags and MCAP files of mono and trigger packets: events or an error
    /// naming the file and the place.
    #[test]
    fn event_packet_recordings_survive_mutations(mcap in any::<bool>(), e in edits(),
                                                 cut in any::<prop::sample::Index>()) {
        let format = if mcap { Format::Mcap } else { Format::Bag };
        let bytes = mutate(&packet_recording(mcap), &e);
        let keep = cut.index(bytes.len() + 1);
        check_read(format, &bytes[..keep])?;
        check_read(format, &bytes)?;
    }

    #[test]
    fn calibration_loaders_survive_mutated_files(which in 0..3usize, e in edits()) {
        let base = &calibration_texts()[which];
        let bytes = mutate(base.as_bytes(), &e);
        let text = String::from_utf8_lossy(&bytes);
        if let Ok((rig, _)) = calibration::from_text(&text, Path::new("cal.yaml")) {
            // Whatever loads is within the documented limits.
            for c in [&rig.left, &rig.right] {
                prop_assert!(c.validate().is_ok());
            }
        }
        let _ = evade_rigs::yaml::check(&text);
    }

    #[test]
    fn board_loader_survives_mutated_files(e in edits()) {
        let base = catalog::load_board("led-board-5x5-marker").expect("board").to_yaml();
        let bytes = mutate(base.as_bytes(), &e);
        let text = String::from_utf8_lossy(&bytes);
        if let Ok(b) = evade_rigs::Board::from_yaml(&text, Path::new("board.yaml")) {
            prop_assert!(b.validate().is_ok());
        }
    }
}
