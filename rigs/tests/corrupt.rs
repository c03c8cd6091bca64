//! Bad input never panics: truncated files, garbage, wrong magic, corrupt packets and lying
//! headers give errors naming the file and the byte offset (fuzz-style property tests feed
//! random and mutated bytes to every reader).

mod common;

use std::path::Path;

use evade_rigs::recording::aedat4::{self, Compression};
use evade_rigs::recording::{self, AtomicFile, EventReader, EventWriter, Format, WriteOptions};
use evade_rigs::{Event, EventBatch, Polarity};
use proptest::prelude::*;

fn sample_batch(n: usize) -> EventBatch {
    let mut b = EventBatch::default();
    for i in 0..n {
        b.events.push(Event::new(
            i as i64 * 7,
            (i % 128) as u16,
            (i * 3 % 128) as u16,
            Polarity::from_on(i % 3 == 0),
        ));
    }
    b
}

fn valid_file(format: Format, compression: Compression) -> Vec<u8> {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("f");
    let b = sample_batch(3000);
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
    w.write_batch(&b).expect("write");
    w.finish().expect("finish");
    std::fs::read(&path).expect("read")
}

/// Reads `bytes` as `format` to the end: `Ok(events)` or the error's message. Never panics.
fn read_bytes(format: Format, bytes: &[u8]) -> Result<usize, String> {
    let path = Path::new("fuzz.bin");
    let mut r: Box<dyn EventReader> = match format {
        Format::Aedat2 => {
            Box::new(recording::aedat2::Reader::new(bytes, path).map_err(|e| e.to_string())?)
        }
        Format::Aedat4 => {
            Box::new(recording::aedat4::Reader::new(bytes, path, None).map_err(|e| e.to_string())?)
        }
        Format::Text => {
            Box::new(recording::text::Reader::new(bytes, path).map_err(|e| e.to_string())?)
        }
        other => return Err(format!("{other} is fuzzed in corrupt_formats.rs")),
    };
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

const CASES: [(Format, Compression); 5] = [
    (Format::Aedat2, Compression::None),
    (Format::Text, Compression::None),
    (Format::Aedat4, Compression::None),
    (Format::Aedat4, Compression::Lz4),
    (Format::Aedat4, Compression::Zstd),
];

#[test]
fn valid_files_read_fully() {
    for (f, c) in CASES {
        assert_eq!(read_bytes(f, &valid_file(f, c)), Ok(6000), "{f} {c:?}");
    }
}

#[test]
fn every_truncation_of_aedat_is_an_error_with_an_offset() {
    for (f, c) in CASES {
        if f == Format::Text {
            continue;
        }
        let bytes = valid_file(f, c);
        // Every cut that is not at a record/packet boundary must fail, naming a byte offset.
        let step = (bytes.len() / 400).max(1);
        for cut in (1..bytes.len()).step_by(step) {
            match read_bytes(f, &bytes[..cut]) {
                Ok(n) => assert!(n < 6000, "{f} {c:?} cut {cut} read everything"),
                Err(msg) => assert!(
                    msg.contains("fuzz.bin")
                        && (msg.contains("byte")
                            || msg.contains("magic")
                            || msg.contains("header")),
                    "{f} {c:?} cut {cut}: {msg}"
                ),
            }
        }
    }
}

#[test]
fn aedat2_truncated_mid_record_names_its_offset() {
    let bytes = valid_file(Format::Aedat2, Compression::None);
    let cut = bytes.len() - 5;
    let msg = read_bytes(Format::Aedat2, &bytes[..cut]).expect_err("truncated");
    assert!(
        msg.contains(&format!("at byte {}", bytes.len() - 8)),
        "{msg}"
    );
}

#[test]
fn garbage_after_a_valid_aedat2_header() {
    let mut bytes = valid_file(Format::Aedat2, Compression::None);
    let at = bytes.len();
    bytes.extend_from_slice(&[0xde, 0xad, 0xbe, 0xef, 1, 2, 3, 4]);
    let msg = read_bytes(Format::Aedat2, &bytes).expect_err("garbage");
    assert!(msg.contains(&format!("at byte {at}")), "{msg}");
}

#[test]
fn wrong_magic() {
    let mut bytes = valid_file(Format::Aedat4, Compression::Lz4);
    bytes[10] = b'9';
    let msg = read_bytes(Format::Aedat4, &bytes).expect_err("magic");
    assert!(msg.contains("magic"), "{msg}");
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("x.aedat4");
    std::fs::write(&p, b"#!AER-DAT3.1\r\n#Format: RAW\r\n").expect("write");
    let msg = recording::open(&p)
        .err()
        .expect("3.1 unsupported")
        .to_string();
    assert!(
        msg.contains("AER-DAT3.1") && msg.contains("not supported"),
        "{msg}"
    );
    let p = dir.path().join("x.bin");
    std::fs::write(&p, [7u8; 64]).expect("write");
    let msg = recording::open(&p).err().expect("unknown").to_string();
    assert!(msg.contains("unrecognised"), "{msg}");
}

/// The offset of the first packet of an AEDAT 4 file written by evade.
fn first_packet(bytes: &[u8]) -> usize {
    18 + u32::from_le_bytes([bytes[14], bytes[15], bytes[16], bytes[17]]) as usize
}

#[test]
fn corrupt_compressed_packets() {
    for c in [Compression::Lz4, Compression::Zstd] {
        let mut bytes = valid_file(Format::Aedat4, c);
        let p = first_packet(&bytes);
        // Flip bytes in the middle of the first packet's compressed body.
        let size =
            i32::from_le_bytes([bytes[p + 4], bytes[p + 5], bytes[p + 6], bytes[p + 7]]) as usize;
        for i in 0..8 {
            bytes[p + 8 + size / 2 + i] ^= 0x5a;
        }
        let msg = read_bytes(Format::Aedat4, &bytes).expect_err("corrupt");
        assert!(msg.contains(&format!("at byte {p}")), "{c:?}: {msg}");
    }
}

#[test]
fn aedat4_lying_sizes() {
    let bytes = valid_file(Format::Aedat4, Compression::Lz4);
    // Header length larger than the file.
    let mut b = bytes.clone();
    b[14..18].copy_from_slice(&(bytes.len() as u32 * 2).to_le_bytes());
    let msg = read_bytes(Format::Aedat4, &b).expect_err("header size");
    assert!(msg.contains("header declares"), "{msg}");
    // A packet size larger than what follows.
    let p = first_packet(&bytes);
    let mut b = bytes.clone();
    b[p + 4..p + 8].copy_from_slice(&(bytes.len() as i32).to_le_bytes());
    let msg = read_bytes(Format::Aedat4, &b).expect_err("packet size");
    assert!(
        msg.contains(&format!("at byte {p}")) && msg.contains("declares"),
        "{msg}"
    );
    // A negative packet size.
    let mut b = bytes.clone();
    b[p + 4..p + 8].copy_from_slice(&(-5i32).to_le_bytes());
    let msg = read_bytes(Format::Aedat4, &b).expect_err("negative");
    assert!(msg.contains("impossible size"), "{msg}");
    // An undeclared stream id.
    let mut b = bytes;
    b[p..p + 4].copy_from_slice(&77i32.to_le_bytes());
    let msg = read_bytes(Format::Aedat4, &b).expect_err("stream");
    assert!(msg.contains("stream 77"), "{msg}");
}

#[test]
fn text_garbage_names_the_line() {
    let mut bytes = valid_file(Format::Text, Compression::None);
    bytes.extend_from_slice(b"12.5 3 oops 1\n");
    let msg = read_bytes(Format::Text, &bytes).expect_err("garbage");
    assert!(msg.contains("line 6001"), "{msg}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn random_bytes_never_panic(format in prop_oneof![Just(Format::Aedat2), Just(Format::Aedat4), Just(Format::Text)],
                                bytes in prop::collection::vec(any::<u8>(), 0..2000),
                                magic in any::<bool>()) {
        let mut b = Vec::new();
        if magic {
            b.extend_from_slice(match format {
                Format::Aedat2 => b"#!AER-DAT2.0\r\n".as_slice(),
                Format::Aedat4 => b"#!AER-DAT4.0\r\n".as_slice(),
                Format::Text => b"0.1 2 3 1\n".as_slice(),
                _ => b"".as_slice(),
            });
        }
        b.extend_from_slice(&bytes);
        let _ = read_bytes(format, &b);
    }

    #[test]
    fn mutated_files_never_panic(case in 0..CASES.len(),
                                 flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..12),
                                 cut in any::<prop::sample::Index>()) {
        let (f, c) = CASES[case];
        let mut bytes = valid_file(f, c);
        for (i, v) in flips {
            let at = i.index(bytes.len());
            bytes[at] ^= v | 1;
        }
        let keep = cut.index(bytes.len() + 1);
        let _ = read_bytes(f, &bytes[..keep]);
        let _ = read_bytes(f, &bytes);
    }
}
