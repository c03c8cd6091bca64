//! Bad input to the Prophesee, ROS bag and MCAP readers never panics: every truncation and
//! random mutation of a valid file gives events or an error naming the file and a byte offset
//! (or, in a bag or MCAP file, the message; see `common::locates`).

mod common;

use std::path::{Path, PathBuf};

use common::locates;

use evade_rigs::recording::{self, EventReader, Format, Geometry, WriteOptions, dat, raw};
use evade_rigs::{Event, EventBatch, Polarity};
use proptest::prelude::*;

fn sample_batch(n: usize) -> EventBatch {
    let mut b = EventBatch::default();
    for i in 0..n {
        b.events.push(Event::new(
            i as i64 * 37,
            (i * 5 % 640) as u16,
            (i * 3 % 480) as u16,
            Polarity::from_on(i % 3 == 0),
        ));
    }
    b
}

const N: usize = 3000;

fn valid_file(dir: &Path, format: Format) -> PathBuf {
    let path = dir.join(format!("valid.{}", format.name()));
    let mut w = recording::create(
        &path,
        format,
        &WriteOptions {
            source: None,
            geometry: Some(Geometry {
                width: 640,
                height: 480,
            }),
        },
    )
    .expect("create");
    w.write_batch(&sample_batch(N)).expect("write");
    w.finish().expect("finish");
    path
}

/// Reads a stream format from bytes: `Ok(events)` or the error's message.
fn read_stream(format: Format, bytes: &[u8]) -> Result<usize, String> {
    let path = Path::new("fuzz.raw");
    let mut r: Box<dyn EventReader> = match format {
        Format::Evt2 | Format::Evt3 => {
            Box::new(raw::Reader::new(bytes, path, None).map_err(|e| e.to_string())?)
        }
        Format::Dat => Box::new(dat::Reader::new(bytes, path).map_err(|e| e.to_string())?),
        other => panic!("{other} is not a stream format"),
    };
    count(r.as_mut())
}

fn count(r: &mut dyn EventReader) -> Result<usize, String> {
    let mut b = EventBatch::default();
    let mut n = 0;
    loop {
        match r.read_batch(&mut b) {
            Ok(true) => n += b.events.len(),
            Ok(false) => return Ok(n),
            Err(e) => return Err(e.to_string()),
        }
    }
}

/// Reads a bag (or, by its extension, MCAP) file with its reader: `Ok(events)` or the
/// error's message. The reader is chosen here, not by `recording::open`'s detection, so that
/// a damaged magic reaches the reader's own checks.
fn read_bag(path: &Path) -> Result<usize, String> {
    let mut r: Box<dyn EventReader> = if path.extension().is_some_and(|e| e == "mcap") {
        Box::new(recording::mcap::Reader::open(path, None).map_err(|e| e.to_string())?)
    } else {
        Box::new(recording::bag::Reader::open(path, None).map_err(|e| e.to_string())?)
    };
    count(r.as_mut())
}

const STREAMS: [Format; 3] = [Format::Evt2, Format::Evt3, Format::Dat];

#[test]
fn valid_files_read_fully() {
    let dir = tempfile::tempdir().expect("tempdir");
    for f in STREAMS {
        let bytes = std::fs::read(valid_file(dir.path(), f)).expect("read");
        assert_eq!(read_stream(f, &bytes), Ok(N), "{f}");
    }
    assert_eq!(read_bag(&valid_file(dir.path(), Format::Bag)), Ok(N));
    assert_eq!(read_bag(&valid_file(dir.path(), Format::Mcap)), Ok(N));
}

#[test]
fn truncated_mcap_files_are_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = std::fs::read(valid_file(dir.path(), Format::Mcap)).expect("read");
    let p = dir.path().join("cut.mcap");
    let step = (bytes.len() / 200).max(1);
    for cut in (0..bytes.len()).step_by(step).chain([bytes.len() - 1]) {
        std::fs::write(&p, &bytes[..cut]).expect("write");
        match read_bag(&p) {
            Ok(n) => assert!(n < N, "cut {cut} read everything"),
            Err(msg) => assert!(locates(&msg, "cut.mcap"), "cut {cut}: {msg}"),
        }
    }
    // Cut inside a record (as a recording killed mid-write): named, with the record's offset.
    std::fs::write(&p, &bytes[..bytes.len() / 2]).expect("write");
    let msg = read_bag(&p).expect_err("cut");
    assert!(msg.contains("cut off") && msg.contains("at byte"), "{msg}");
}

#[path = "support/mcap.rs"]
mod mcap_support;

/// A bad message inside an MCAP chunk is named by its index on the topic, the event and the
/// chunk's byte offset.
#[test]
fn a_bad_mcap_message_is_named() {
    let b = sample_batch(900);
    let mut msgs = Vec::new();
    for part in b.events.chunks(300) {
        let mut m = Vec::new();
        recording::rosmsg::encode_event_array_cdr(None, part, &mut m).expect("encodes");
        msgs.push((1, 0, m));
    }
    // The second message's first event gets polarity byte 2 (at byte 44, as the
    // frame_id is empty).
    assert_eq!(msgs[1].2[44], 1, "event 0 is ON");
    msgs[1].2[44] = 2;
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("bad.mcap");
    let bytes = mcap_support::one_topic_unchecked("dvs_msgs/msg/EventArray", &msgs);
    std::fs::write(&p, bytes).expect("write");
    let msg = read_bag(&p).expect_err("bad polarity");
    assert!(
        msg.contains("bad.mcap")
            && msg.contains(&format!("byte {}", mcap_support::first_chunk_at()))
            && msg.contains("message 1 of /dvs/events")
            && msg.contains("event 0"),
        "{msg}"
    );
}

#[path = "support/bag.rs"]
mod bag_support;

/// The bag version of `a_bad_mcap_message_is_named`: a bad message inside a bag's chunk is
/// named by its index on the topic, the event and the chunk's byte offset.
#[test]
fn a_bad_bag_message_is_named() {
    let b = sample_batch(900);
    let mut msgs = Vec::new();
    for (k, part) in b.events.chunks(300).enumerate() {
        let mut m = Vec::new();
        recording::rosmsg::encode_event_array(k as u32, None, part, &mut m).expect("encodes");
        msgs.push((3, 1_000_000_000 + k as u64, m));
    }
    // ROS 1: seq, stamp (8), frame_id "" (4), height, width, count: the first event starts at
    // byte 28 and its polarity is its 13th byte, byte 40.
    assert_eq!(msgs[1].2[40], 1, "event 0 is ON");
    msgs[1].2[40] = 2;
    let conns = [bag_support::Conn {
        id: 3,
        topic: "/dvs/events",
        msg_type: "dvs_msgs/EventArray",
    }];
    let bytes = bag_support::build(&conns, &msgs);
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("bad.bag");
    std::fs::write(&p, &bytes).expect("write");
    let msg = read_bag(&p).expect_err("bad polarity");
    assert!(
        msg.contains("bad.bag")
            && msg.contains(&format!("at byte {}", bag_support::chunk_pos(&bytes)))
            && msg.contains("message 1 of /dvs/events")
            && msg.contains("event 0")
            && msg.contains("polarity byte 2"),
        "{msg}"
    );
    // Undamaged, the same bag reads whole.
    msgs[1].2[40] = 1;
    std::fs::write(&p, bag_support::build(&conns, &msgs)).expect("write");
    assert_eq!(read_bag(&p), Ok(900));
}

#[test]
fn truncations_give_fewer_events_or_an_error_with_an_offset() {
    let dir = tempfile::tempdir().expect("tempdir");
    for f in STREAMS {
        let bytes = std::fs::read(valid_file(dir.path(), f)).expect("read");
        let word = if f == Format::Evt3 {
            2
        } else if f == Format::Evt2 {
            4
        } else {
            8
        };
        let step = (bytes.len() / 300).max(1);
        for cut in (1..bytes.len()).step_by(step) {
            match read_stream(f, &bytes[..cut]) {
                Ok(n) => assert!(n < N, "{f} cut {cut} read everything"),
                Err(msg) => assert!(
                    msg.contains("fuzz.raw") && msg.contains("byte"),
                    "{f} cut {cut}: {msg}"
                ),
            }
        }
        // A cut inside the last word names that word's offset.
        let cut = bytes.len() - word / 2;
        let msg = read_stream(f, &bytes[..cut]).expect_err("mid-word");
        assert!(
            msg.contains(&format!("at byte {}", bytes.len() - word)),
            "{f}: {msg}"
        );
    }
}

#[test]
fn truncated_bags_are_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bytes = std::fs::read(valid_file(dir.path(), Format::Bag)).expect("read");
    let p = dir.path().join("cut.bag");
    let step = (bytes.len() / 200).max(1);
    for cut in (0..bytes.len()).step_by(step) {
        std::fs::write(&p, &bytes[..cut]).expect("write");
        match read_bag(&p) {
            Ok(n) => assert!(n < N, "cut {cut} read everything"),
            Err(msg) => assert!(locates(&msg, "cut.bag"), "cut {cut}: {msg}"),
        }
    }
}

#[test]
fn unknown_word_types_name_their_offset() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut bytes = std::fs::read(valid_file(dir.path(), Format::Evt3)).expect("read");
    let n = bytes.len();
    bytes[n - 1] = 0x90; // type 9 in the last word
    let msg = read_stream(Format::Evt3, &bytes).expect_err("type 9");
    assert!(msg.contains(&format!("at byte {}", n - 2)), "{msg}");
}

/// A `.raw` header that names no encoding, or EVT 2.1, is refused naming the header's bytes.
#[test]
fn raw_headers_without_a_readable_encoding_name_their_bytes() {
    for (header, what) in [
        (&b"% date 2024-01-01\n% end\n"[..], "no '% evt'"),
        (&b"% evt 2.1\n% end\n"[..], "EVT 2.1"),
    ] {
        let mut bytes = header.to_vec();
        bytes.extend_from_slice(&[0; 8]);
        let msg = read_stream(Format::Evt3, &bytes).expect_err(what);
        assert!(
            locates(&msg, "fuzz.raw")
                && msg.contains(&format!("bytes 0..{}", header.len()))
                && msg.contains(what),
            "{msg}"
        );
    }
}

#[test]
fn real_bag_mutations_never_panic() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/realdata/formats/event_camera_msgs_evt3.bag");
    let bytes = std::fs::read(&src).expect("the real bag (../shared) is needed");
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("m.bag");
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    for _ in 0..40 {
        let mut b = bytes.clone();
        for _ in 0..8 {
            let at = (next() % b.len() as u64) as usize;
            b[at] = next() as u8;
        }
        std::fs::write(&p, &b).expect("write");
        if let Err(msg) = read_bag(&p) {
            assert!(locates(&msg, "m.bag"), "{msg}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn random_bytes_never_panic(
        case in 0..3usize,
        header in prop_oneof![
            Just(&b"% evt 3.0\n"[..]),
            Just(&b"% evt 2.0\n% end\n"[..]),
            Just(&b"% Version 2\n"[..]),
        ],
        body in proptest::collection::vec(any::<u8>(), 0..4000),
    ) {
        let mut bytes = header.to_vec();
        if case == 2 {
            bytes.extend_from_slice(&[0x0C, 8]);
        }
        bytes.extend_from_slice(&body);
        if let Err(msg) = read_stream(STREAMS[case], &bytes) {
            prop_assert!(locates(&msg, "fuzz.raw"), "{}", msg);
        }
    }

    #[test]
    fn mutated_files_never_panic(
        case in 0..3usize,
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..16),
    ) {
        let dir = tempfile::tempdir().expect("tempdir");
        let f = STREAMS[case];
        let mut bytes = std::fs::read(valid_file(dir.path(), f)).expect("read");
        for (i, v) in flips {
            let at = i.index(bytes.len());
            bytes[at] = v;
        }
        if let Err(msg) = read_stream(f, &bytes) {
            prop_assert!(locates(&msg, "fuzz.raw"), "{}", msg);
        }
    }

    #[test]
    fn mutated_mcap_files_never_panic(
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..16),
    ) {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = valid_file(dir.path(), Format::Mcap);
        let mut bytes = std::fs::read(&path).expect("read");
        for (i, v) in flips {
            let at = i.index(bytes.len());
            bytes[at] = v;
        }
        std::fs::write(&path, &bytes).expect("write");
        if let Err(msg) = read_bag(&path) {
            prop_assert!(locates(&msg, "valid.mcap"), "{}", msg);
        }
    }

    #[test]
    fn mutated_bags_never_panic(
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..16),
    ) {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = valid_file(dir.path(), Format::Bag);
        let mut bytes = std::fs::read(&path).expect("read");
        for (i, v) in flips {
            let at = i.index(bytes.len());
            bytes[at] = v;
        }
        std::fs::write(&path, &bytes).expect("write");
        if let Err(msg) = read_bag(&path) {
            prop_assert!(locates(&msg, "valid.bag"), "{}", msg);
        }
    }
}
