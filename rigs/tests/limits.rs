//! Every reader is bounded whatever the input (issue 18, items 1, 2, 12 and 13): decompression
//! bombs, lines that never end and endless headers are errors naming the file, the byte offset
//! and the limit, instead of memory that grows with the lie; valid files that used to be
//! rejected (a DAVIS record starting with `#`, AEDAT 4 arrays of 32768 columns or more) read.

use std::io::{self, Read, Write};
use std::path::Path;

use evade_rigs::recording::aedat4::{self, Compression};
use evade_rigs::recording::{self, AtomicFile, EventReader, EventWriter, Geometry, WriteOptions};
use evade_rigs::{Event, EventBatch, Polarity};

/// Reads every batch of `r`: the pixel events, or the error's message.
fn drain(r: &mut dyn EventReader) -> Result<Vec<Event>, String> {
    let mut b = EventBatch::default();
    let mut out = Vec::new();
    loop {
        match r.read_batch(&mut b) {
            Ok(true) => out.extend_from_slice(&b.events),
            Ok(false) => return Ok(out),
            Err(e) => return Err(e.to_string()),
        }
    }
}

/// An AEDAT 4 file's header (magic, length, IOHeader) as evade's writer makes it, no packets.
fn aedat4_header(compression: Compression, geometry: Option<Geometry>) -> Vec<u8> {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("h.aedat4");
    let opts = WriteOptions {
        geometry,
        ..WriteOptions::default()
    };
    let w = aedat4::Writer::new(
        AtomicFile::create(&path).expect("create"),
        &path,
        &opts,
        compression,
    )
    .expect("writer");
    Box::new(w).finish().expect("finish");
    std::fs::read(&path).expect("read")
}

/// `header` followed by one packet of stream 0 holding `body`.
fn with_packet(mut header: Vec<u8>, body: &[u8]) -> Vec<u8> {
    header.extend_from_slice(&0i32.to_le_bytes());
    header.extend_from_slice(&(body.len() as i32).to_le_bytes());
    header.extend_from_slice(body);
    header
}

fn zstd_frame(plain: &[u8], declare_size: bool) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = zstd::stream::write::Encoder::new(&mut out, 1).expect("encoder");
    enc.include_contentsize(declare_size).expect("flag");
    if declare_size {
        enc.set_pledged_src_size(Some(plain.len() as u64))
            .expect("pledge");
    }
    enc.write_all(plain).expect("compress");
    enc.finish().expect("finish");
    out
}

fn lz4_frame(plain: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = lz4_flex::frame::FrameEncoder::new(&mut out);
    enc.write_all(plain).expect("compress");
    enc.finish().expect("finish");
    out
}

fn read_aedat4(bytes: &[u8], limit: Option<usize>) -> Result<Vec<Event>, String> {
    let mut r =
        aedat4::Reader::new(bytes, Path::new("bomb.aedat4"), None).map_err(|e| e.to_string())?;
    if let Some(l) = limit {
        r.set_max_unpacked(l);
    }
    drain(&mut r)
}

#[test]
fn decompression_bombs_stop_at_the_unpacked_limit() {
    // 2 MiB of zeros packs into a few hundred bytes; with a 1 MiB limit each codec refuses it,
    // whether or not the ZSTD frame declares its size.
    let plain = vec![0u8; 2 << 20];
    let cases = [
        ("ZSTD", Compression::Zstd, zstd_frame(&plain, true)),
        ("ZSTD", Compression::Zstd, zstd_frame(&plain, false)),
        ("LZ4", Compression::Lz4, lz4_frame(&plain)),
        ("stored", Compression::None, plain.clone()),
    ];
    for (name, c, body) in cases {
        let bytes = with_packet(aedat4_header(c, None), &body);
        let at = aedat4_header(c, None).len();
        let msg = read_aedat4(&bytes, Some(1 << 20)).expect_err(name);
        assert!(
            msg.contains("bomb.aedat4")
                && msg.contains(&format!("at byte {at}"))
                && msg.contains("1048576-byte limit")
                && msg.contains(name),
            "{name}: {msg}"
        );
    }
}

#[test]
fn the_default_limit_refuses_a_gigabyte_zstd_packet_without_allocating_it() {
    // A tiny frame that declares 1 GiB of content: refused from its header, before any
    // allocation (the old reader reserved the declared size).
    let plain = vec![0u8; aedat4::DEFAULT_MAX_UNPACKED + 1];
    let bytes = with_packet(
        aedat4_header(Compression::Zstd, None),
        &zstd_frame(&plain, true),
    );
    let msg = read_aedat4(&bytes, None).expect_err("bomb");
    assert!(msg.contains("limit on a packet"), "{msg}");
    let lz = with_packet(aedat4_header(Compression::Lz4, None), &lz4_frame(&plain));
    let msg = read_aedat4(&lz, None).expect_err("bomb");
    assert!(msg.contains("limit on a packet"), "{msg}");
}

#[test]
fn a_packet_below_the_limit_still_reads() {
    // The limit is exclusive of valid data: evade's own files read with a limit just above
    // their largest packet.
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("ok.aedat4");
    let mut w = recording::create(&path, recording::Format::Aedat4, &WriteOptions::default())
        .expect("create");
    let mut b = EventBatch::default();
    for i in 0..5000 {
        b.events
            .push(Event::new(i, (i % 128) as u16, 3, Polarity::On));
    }
    w.write_batch(&b).expect("write");
    w.finish().expect("finish");
    let bytes = std::fs::read(&path).expect("read");
    // 5000 events of 16 bytes plus the FlatBuffer's framing.
    assert_eq!(
        read_aedat4(&bytes, Some(100_000)).expect("reads").len(),
        5000
    );
    let msg = read_aedat4(&bytes, Some(50_000)).expect_err("over the limit");
    assert!(msg.contains("50000-byte limit"), "{msg}");
}

/// A reader that never ends.
fn endless(pattern: &'static [u8]) -> impl Read + Send {
    struct Cycle(&'static [u8], usize);
    impl Read for Cycle {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            for b in buf.iter_mut() {
                *b = self.0[self.1 % self.0.len()];
                self.1 += 1;
            }
            Ok(buf.len())
        }
    }
    Cycle(pattern, 0)
}

#[test]
fn a_text_line_that_never_ends_is_an_error() {
    let path = Path::new("zero.txt");
    let mut r = recording::text::Reader::new(endless(b"\0"), path).expect("reader");
    let msg = drain(&mut r).expect_err("endless line");
    assert!(
        msg.contains("zero.txt") && msg.contains("line 1") && msg.contains("longer than 65536"),
        "{msg}"
    );
    // After valid lines, the long one is named by its number.
    let mut text = b"0.000001 1 2 1\n0.000002 3 4 0\n".to_vec();
    text.extend(std::iter::repeat_n(b'7', recording::text::MAX_LINE + 10));
    let mut r = recording::text::Reader::new(&text[..], path).expect("reader");
    let msg = drain(&mut r).expect_err("long line");
    assert!(msg.contains("line 3") && msg.contains("byte 30"), "{msg}");
}

#[test]
fn a_text_link_to_dev_zero_is_an_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let link = dir.path().join("zero.txt");
    std::os::unix::fs::symlink("/dev/zero", &link).expect("symlink");
    let mut r = recording::open(&link).expect("opens as text by its extension");
    let msg = drain(r.as_mut()).expect_err("endless");
    assert!(msg.contains("longer than"), "{msg}");
}

#[test]
fn aedat2_headers_are_bounded() {
    let path = Path::new("h.aedat");
    // One header line that never ends.
    let head: &'static [u8] = b"#!AER-DAT2.0\r\n# x";
    let endless_line = head.chain(endless(b"x"));
    let msg = recording::aedat2::Reader::new(endless_line, path)
        .err()
        .expect("endless line")
        .to_string();
    assert!(
        msg.contains("h.aedat") && msg.contains("at byte 14") && msg.contains("header line"),
        "{msg}"
    );
    // Header lines that never stop coming.
    let endless_lines = b"#!AER-DAT2.0\r\n".as_slice().chain(endless(b"# more\r\n"));
    let msg = recording::aedat2::Reader::new(endless_lines, path)
        .err()
        .expect("endless header")
        .to_string();
    assert!(msg.contains("ASCII header runs past"), "{msg}");
}

#[test]
fn a_davis_record_starting_with_hash_after_the_end_line_is_an_event() {
    // jAER DAVIS address: y (from the bottom) in bits 30..22, x (from the right) in bits 21..12,
    // polarity bit 11. First byte 0x23 is '#': raw y = 0x8C = 140.
    let raw_x = 17u32;
    let addr = 0x2300_0000 | (raw_x << 12) | (1 << 11);
    assert_eq!(addr.to_be_bytes()[0], b'#');
    let mut bytes = b"#!AER-DAT2.0\r\n# AEChip: eu.seebetter.ini.chips.davis.DAVIS240C\r\n\
        #End Of ASCII Header\r\n"
        .to_vec();
    let header_len = bytes.len() as u64;
    for (a, t) in [(addr, 100i32), (addr & !(1 << 11), 250)] {
        bytes.extend_from_slice(&a.to_be_bytes());
        bytes.extend_from_slice(&t.to_be_bytes());
    }
    let mut r = recording::aedat2::Reader::new(&bytes[..], Path::new("d.aedat")).expect("reads");
    assert_eq!(r.header().len, header_len);
    assert!(r.header().has_end_line);
    let events = drain(&mut r).expect("events");
    let y = (180 - 1 - 140) as u16;
    let x = (240 - 1 - raw_x) as u16;
    assert_eq!(
        events,
        vec![
            Event::new(100, x, y, Polarity::On),
            Event::new(250, x, y, Polarity::Off)
        ]
    );
}

#[test]
fn aedat4_arrays_of_32768_columns_or_more_read() {
    let geometry = Geometry {
        width: 40_000,
        height: 33_000,
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("wide.aedat4");
    let opts = WriteOptions {
        geometry: Some(geometry),
        ..WriteOptions::default()
    };
    let mut w = recording::create(&path, recording::Format::Aedat4, &opts).expect("create");
    let mut b = EventBatch::default();
    b.events.push(Event::new(5, 30_000, 32_000, Polarity::On));
    b.events.push(Event::new(6, 0, 0, Polarity::Off));
    w.write_batch(&b).expect("write");
    w.finish().expect("finish");
    let mut r = recording::open(&path).expect("open");
    assert_eq!(r.info().geometry, Some(geometry));
    assert_eq!(drain(r.as_mut()).expect("reads"), b.events);
}

#[path = "support/bag.rs"]
mod bag_support;

/// Reads the bag `bytes` (written to a file: a bag is indexed) with chunk limit `limit`.
fn read_bag(bytes: &[u8], limit: usize) -> Result<Vec<Event>, String> {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("crafted.bag");
    std::fs::write(&path, bytes).expect("write");
    let mut r =
        recording::bag::Reader::open_limited(&path, None, limit).map_err(|e| e.to_string())?;
    drain(&mut r)
}

#[test]
fn bag_chunks_compressed_with_lz4_or_bz2_read_like_the_plain_bag() {
    let plain = bag_support::plain_bag(3000);
    let data = bag_support::chunk_data(&plain);
    let want = read_bag(&plain, aedat4::DEFAULT_MAX_UNPACKED).expect("plain bag");
    assert_eq!(want.len(), 3000);
    for (name, packed) in [
        ("lz4", bag_support::lz4(&data)),
        ("bz2", bag_support::bz2(&data)),
    ] {
        let bag = bag_support::with_chunk(&plain, name, data.len() as u32, &packed);
        assert_eq!(
            read_bag(&bag, aedat4::DEFAULT_MAX_UNPACKED).as_ref(),
            Ok(&want),
            "{name}"
        );
        // A limit just at the chunk's size still reads; one byte less refuses it.
        assert_eq!(read_bag(&bag, data.len()).as_ref(), Ok(&want), "{name}");
        let e = read_bag(&bag, data.len() - 1).expect_err("over the limit");
        assert!(
            e.contains(&format!("over the {}-byte limit", data.len() - 1)),
            "{e}"
        );
    }
}

#[test]
fn an_lz4_bag_bomb_stops_at_the_declared_size() {
    // 2 MiB of LZ4 that inflates to 512 MiB, in a chunk declaring the plain chunk's size.
    let plain = bag_support::plain_bag(3000);
    let data = bag_support::chunk_data(&plain);
    let pos = bag_support::chunk_pos(&plain);
    let bomb = bag_support::lz4_zeros(128);
    assert!(bomb.len() < 4 << 20, "{}", bomb.len());
    let bag = bag_support::with_chunk(&plain, "lz4", data.len() as u32, &bomb);
    let t = std::time::Instant::now();
    let e = read_bag(&bag, aedat4::DEFAULT_MAX_UNPACKED).expect_err("a bomb");
    // Stopped after the declared size: far quicker than inflating 512 MiB into memory.
    assert!(t.elapsed().as_secs_f64() < 2.0, "{:?}", t.elapsed());
    assert!(e.contains("crafted.bag"), "{e}");
    assert!(e.contains(&format!("at byte {pos}")), "{e}");
    assert!(
        e.contains(&format!(
            "inflates to more than the {} bytes it declares",
            data.len()
        )),
        "{e}"
    );
    // The same bytes declaring 512 MiB are over the limit.
    let bag = bag_support::with_chunk(&plain, "lz4", 512 << 20, &bomb);
    let e = read_bag(&bag, aedat4::DEFAULT_MAX_UNPACKED).expect_err("over the limit");
    assert!(
        e.contains(&format!(
            "declares {} bytes unpacked, over the {}-byte limit",
            512 << 20,
            64 << 20
        )),
        "{e}"
    );
    // A bz2 chunk that inflates to more than it declares is refused the same way.
    let zeros = bag_support::bz2(&vec![0u8; 16 << 20]);
    let bag = bag_support::with_chunk(&plain, "bz2", data.len() as u32, &zeros);
    let e = read_bag(&bag, aedat4::DEFAULT_MAX_UNPACKED).expect_err("a bz2 bomb");
    assert!(e.contains("bz2 data inflates to more than"), "{e}");
}

#[test]
fn a_bag_chunk_declaring_a_huge_size_fails_before_decompressing() {
    let plain = bag_support::plain_bag(3000);
    let data = bag_support::chunk_data(&plain);
    let pos = bag_support::chunk_pos(&plain);
    let packed = bag_support::lz4(&data);
    // 4 GiB - 1 declared: over the limit, and far more than the LZ4 bytes could hold.
    let bag = bag_support::with_chunk(&plain, "lz4", u32::MAX, &packed);
    let e = read_bag(&bag, usize::MAX).expect_err("impossible size");
    assert!(e.contains(&format!("at byte {pos}")), "{e}");
    assert!(
        e.contains(&format!(
            "declares {} bytes unpacked, more than its {} bytes of LZ4 could hold",
            u32::MAX,
            packed.len()
        )),
        "{e}"
    );
    let e = read_bag(&bag, aedat4::DEFAULT_MAX_UNPACKED).expect_err("over the limit");
    assert!(e.contains("over the 67108864-byte limit on a chunk"), "{e}");
    // An uncompressed chunk must hold what it declares.
    let bag = bag_support::with_chunk(&plain, "none", data.len() as u32 + 1, &data);
    let e = read_bag(&bag, aedat4::DEFAULT_MAX_UNPACKED).expect_err("wrong size");
    assert!(e.contains("uncompressed, it declares"), "{e}");
    // An unknown codec is named.
    let bag = bag_support::with_chunk(&plain, "zstd", data.len() as u32, &data);
    let e = read_bag(&bag, aedat4::DEFAULT_MAX_UNPACKED).expect_err("codec");
    assert!(e.contains("the chunk compression 'zstd'"), "{e}");
}

#[test]
fn the_process_wide_limit_reaches_bags_and_aedat4_opened_by_path() {
    // recording::open takes the limit set with set_max_unpacked (evade's --max-unpacked-mib);
    // OpenOptions::max_unpacked overrides it for one file.
    let plain = bag_support::plain_bag(3000);
    let data = bag_support::chunk_data(&plain);
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("b.bag");
    std::fs::write(&path, &plain).expect("write");
    let limited = recording::OpenOptions {
        max_unpacked: Some(data.len() - 1),
        ..recording::OpenOptions::default()
    };
    let e = recording::open_with(&path, &limited)
        .err()
        .expect("limited");
    assert!(e.to_string().contains("limit on a chunk"), "{e}");
    assert!(recording::open(&path).is_ok());
    assert_eq!(recording::max_unpacked(), recording::DEFAULT_MAX_UNPACKED);
}

#[path = "support/mcap.rs"]
mod mcap_support;

/// The records of one chunk: a `/dvs/events` channel and `n` events in CDR EventArrays of 500.
fn mcap_records(n: u32) -> (Vec<u8>, Vec<Event>) {
    let b = mcap_support::events(n);
    let msgs: Vec<_> = b
        .events
        .chunks(500)
        .map(|part| {
            let mut m = Vec::new();
            recording::rosmsg::encode_event_array_cdr(Some(Geometry::DVS128), part, &mut m)
                .expect("encodes");
            (1, part[0].t_us as u64 * 1000, m)
        })
        .collect();
    let ch = [mcap_support::Channel {
        id: 1,
        topic: "/dvs/events",
        schema: "dvs_msgs/msg/EventArray",
        encoding: "cdr",
    }];
    (mcap_support::records(&ch, &msgs), b.events)
}

/// Reads the MCAP `bytes` (written to a file) with limit `limit`.
fn read_mcap(bytes: &[u8], limit: usize) -> Result<Vec<Event>, String> {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("crafted.mcap");
    std::fs::write(&path, bytes).expect("write");
    let mut r =
        recording::mcap::Reader::open_limited(&path, None, limit).map_err(|e| e.to_string())?;
    drain(&mut r)
}

#[test]
fn mcap_chunks_stored_zstd_or_lz4_read_up_to_the_limit() {
    let (plain, want) = mcap_records(3000);
    for compression in ["", "zstd", "lz4"] {
        let f = mcap_support::file(&[mcap_support::chunk(&plain, compression)]);
        let got = read_mcap(&f, aedat4::DEFAULT_MAX_UNPACKED);
        assert_eq!(got.as_ref(), Ok(&want), "'{compression}'");
        // A limit just at the chunk's unpacked size still reads; one byte less refuses it.
        assert_eq!(
            read_mcap(&f, plain.len()).as_ref(),
            Ok(&want),
            "'{compression}'"
        );
        let e = read_mcap(&f, plain.len() - 1).expect_err("over the limit");
        assert!(
            e.contains(&format!("over the {}-byte limit", plain.len() - 1))
                && e.contains("crafted.mcap")
                && e.contains(&format!("at byte {}", mcap_support::first_chunk_at())),
            "'{compression}': {e}"
        );
    }
}

/// A zstd chunk of two frames (as a streaming compressor may write) reads whole.
#[test]
fn mcap_zstd_chunks_of_several_frames_read() {
    let (plain, want) = mcap_records(3000);
    let mut c = mcap_support::chunk(&plain, "zstd");
    let half = plain.len() / 2;
    c.packed = mcap_support::zstd(&plain[..half]);
    c.packed
        .extend_from_slice(&mcap_support::zstd(&plain[half..]));
    let got = read_mcap(&mcap_support::file(&[c]), aedat4::DEFAULT_MAX_UNPACKED);
    assert_eq!(got.as_ref(), Ok(&want));
}

#[test]
fn mcap_bombs_stop_at_the_declared_size() {
    let (plain, _) = mcap_records(3000);
    let at = mcap_support::first_chunk_at();
    for (name, bomb) in [
        // 512 MiB of zeros in a few KiB of zstd, without a declared content size.
        ("zstd", mcap_support::zstd_zeros(512)),
        // 64 MiB of zeros in LZ4.
        ("LZ4", mcap_support::lz4(&vec![0u8; 64 << 20])),
    ] {
        assert!(bomb.len() < 1 << 20, "{name}: {}", bomb.len());
        let chunk = |declared: u64| mcap_support::Chunk {
            compression: name.to_ascii_lowercase(),
            declared,
            crc: 0,
            packed: bomb.clone(),
        };
        let t = std::time::Instant::now();
        let e = read_mcap(
            &mcap_support::file(&[chunk(plain.len() as u64)]),
            aedat4::DEFAULT_MAX_UNPACKED,
        )
        .expect_err("a bomb");
        // Stopped after the declared size: far quicker than inflating it all into memory.
        assert!(t.elapsed().as_secs_f64() < 2.0, "{:?}", t.elapsed());
        assert!(
            e.contains("crafted.mcap") && e.contains(&format!("at byte {at}")),
            "{e}"
        );
        assert!(
            e.contains(&format!(
                "its {name} data inflates to more than the {} bytes it declares",
                plain.len()
            )),
            "{e}"
        );
        // The same bytes declaring their true size are over the limit, before unpacking.
        let e = read_mcap(
            &mcap_support::file(&[chunk(512 << 20)]),
            aedat4::DEFAULT_MAX_UNPACKED,
        )
        .expect_err("over the limit");
        assert!(e.contains("over the 67108864-byte limit on a chunk"), "{e}");
        // Declaring 2^64 - 1 bytes: refused, no overflow.
        let e = read_mcap(&mcap_support::file(&[chunk(u64::MAX)]), 256 << 20)
            .expect_err("impossible size");
        assert!(
            e.contains(&format!("declares {} bytes unpacked", u64::MAX)),
            "{e}"
        );
    }
}

#[test]
fn mcap_chunks_that_lie_are_named() {
    let (plain, _) = mcap_records(3000);
    let read = |c: mcap_support::Chunk| {
        read_mcap(&mcap_support::file(&[c]), aedat4::DEFAULT_MAX_UNPACKED).expect_err("a lie")
    };
    // A stored chunk must hold what it declares.
    let mut c = mcap_support::chunk(&plain, "");
    c.declared += 1;
    let e = read(c);
    assert!(e.contains("uncompressed, it declares"), "{e}");
    // LZ4 that inflates to less than declared.
    let mut c = mcap_support::chunk(&plain, "lz4");
    c.declared += 7;
    let e = read(c);
    assert!(
        e.contains(&format!("bytes, not the {}", plain.len() + 7)),
        "{e}"
    );
    // A wrong CRC.
    let mut c = mcap_support::chunk(&plain, "zstd");
    c.crc ^= 1;
    let e = read(c);
    assert!(e.contains("CRC"), "{e}");
    // An unknown codec is named.
    let mut c = mcap_support::chunk(&plain, "");
    c.compression = "bz2".into();
    let e = read(c);
    assert!(e.contains("the chunk compression 'bz2'"), "{e}");
}

#[test]
fn the_process_wide_limit_reaches_mcap_opened_by_path() {
    let (plain, _) = mcap_records(3000);
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("m.mcap");
    std::fs::write(
        &path,
        mcap_support::file(&[mcap_support::chunk(&plain, "zstd")]),
    )
    .expect("w");
    let limited = recording::OpenOptions {
        max_unpacked: Some(plain.len() - 1),
        ..recording::OpenOptions::default()
    };
    let e = recording::open_with(&path, &limited)
        .err()
        .expect("limited");
    assert!(e.to_string().contains("limit on a chunk"), "{e}");
    assert!(recording::open(&path).is_ok());
}
