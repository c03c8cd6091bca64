//! Crafted MCAP files for the MCAP tests, built here byte by byte (not with evade's writer or
//! the `mcap` crate): a header, one chunk per list of messages (stored, zstd or LZ4; declared
//! sizes and CRCs as given), data end and a footer without a summary, so that evade lists
//! topics by reading the file through. Messages are ROS 2 CDR, also built here.

#![allow(dead_code)]

use std::io::Write;
use std::path::Path;

use evade_rigs::recording::{self, Format, WriteOptions};
use evade_rigs::{Event, EventBatch, Polarity};

/// The MCAP magic.
pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// `n` events as the bag tests make them.
pub fn events(n: u32) -> EventBatch {
    let mut b = EventBatch::default();
    for i in 0..n {
        b.events.push(Event::new(
            i64::from(i) * 13,
            (i % 128) as u16,
            (i * 7 % 128) as u16,
            Polarity::from_on(i % 2 == 0),
        ));
    }
    b
}

/// An MCAP file of `n` events on `/dvs/events` as evade writes it (zstd chunks, a summary).
pub fn evade_mcap(n: u32) -> Vec<u8> {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("e.mcap");
    let mut w = recording::create(&path, Format::Mcap, &WriteOptions::default()).expect("w");
    w.write_batch(&events(n)).expect("write");
    w.finish().expect("finish");
    std::fs::read(&path).expect("read")
}

/// A CDR (little-endian) message being built: fields aligned to their size from the end of
/// the encapsulation header.
pub struct Cdr(pub Vec<u8>);

impl Cdr {
    pub fn new() -> Self {
        Cdr(vec![0, 1, 0, 0])
    }
    fn align(&mut self, n: usize) {
        while (self.0.len() - 4) % n != 0 {
            self.0.push(0);
        }
    }
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.0.push(v);
        self
    }
    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.align(2);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
        self
    }
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.u32(b.len() as u32);
        self.0.extend_from_slice(b);
        self
    }
    /// A `std_msgs/Header` stamped `ns`.
    pub fn header(&mut self, ns: u64, frame: &str) -> &mut Self {
        self.u32((ns / 1_000_000_000) as u32)
            .u32((ns % 1_000_000_000) as u32)
            .string(frame)
    }
}

impl Default for Cdr {
    fn default() -> Self {
        Self::new()
    }
}

/// An `event_camera_msgs/msg/EventPacket` in CDR.
pub fn packet(
    stamp_ns: u64,
    (width, height): (u32, u32),
    seq: u64,
    time_base: u64,
    encoding: &str,
    events: &[u8],
) -> Vec<u8> {
    let mut c = Cdr::new();
    c.header(stamp_ns, "camera")
        .u32(height)
        .u32(width)
        .u64(seq)
        .u64(time_base)
        .string(encoding)
        .u8(0)
        .bytes(events);
    c.0
}

/// A `mono` word: polarity, y, x, dt (ns after `time_base`).
pub fn mono(on: bool, y: u16, x: u16, dt: u32) -> u64 {
    u64::from(on) << 63 | u64::from(y) << 48 | u64::from(x) << 32 | u64::from(dt)
}

fn record(out: &mut Vec<u8>, op: u8, body: &[u8]) {
    out.push(op);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

fn string(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// A channel: id, topic, schema name (its id is the channel's), message encoding.
pub struct Channel<'a> {
    pub id: u16,
    pub topic: &'a str,
    pub schema: &'a str,
    pub encoding: &'a str,
}

/// The schema and channel records of `channels`, then each (channel, log time, data) message.
pub fn records(channels: &[Channel<'_>], messages: &[(u16, u64, Vec<u8>)]) -> Vec<u8> {
    let mut out = Vec::new();
    for c in channels {
        let mut s = c.id.to_le_bytes().to_vec();
        string(&mut s, c.schema);
        string(&mut s, "ros2msg");
        s.extend_from_slice(&0u32.to_le_bytes()); // no definition text
        record(&mut out, 0x03, &s);
        let mut ch = c.id.to_le_bytes().to_vec();
        ch.extend_from_slice(&c.id.to_le_bytes());
        string(&mut ch, c.topic);
        string(&mut ch, c.encoding);
        ch.extend_from_slice(&0u32.to_le_bytes()); // no metadata
        record(&mut out, 0x04, &ch);
    }
    for (seq, (id, t, data)) in messages.iter().enumerate() {
        let mut m = id.to_le_bytes().to_vec();
        m.extend_from_slice(&(seq as u32).to_le_bytes());
        m.extend_from_slice(&t.to_le_bytes());
        m.extend_from_slice(&t.to_le_bytes());
        m.extend_from_slice(data);
        record(&mut out, 0x05, &m);
    }
    out
}

/// One chunk as it goes into the file.
pub struct Chunk {
    /// `""`, `"zstd"` or `"lz4"` (or anything, to test refusals).
    pub compression: String,
    /// The uncompressed size it declares.
    pub declared: u64,
    /// The CRC of the uncompressed records it declares (0: none).
    pub crc: u32,
    /// The stored bytes.
    pub packed: Vec<u8>,
}

/// `plain` records as a chunk compressed with `compression`, declaring the truth.
pub fn chunk(plain: &[u8], compression: &str) -> Chunk {
    let packed = match compression {
        "zstd" => zstd(plain),
        "lz4" => lz4(plain),
        _ => plain.to_vec(),
    };
    Chunk {
        compression: compression.into(),
        declared: plain.len() as u64,
        crc: crc32fast::hash(plain),
        packed,
    }
}

/// An MCAP file of one CDR channel (id 1) on `/dvs/events` of `schema` and its `messages`
/// (which name channel 1), in one stored chunk that declares no CRC, so that mutations of the
/// messages reach the decoders rather than the chunk's check.
pub fn one_topic_unchecked(schema: &str, messages: &[(u16, u64, Vec<u8>)]) -> Vec<u8> {
    let ch = [Channel {
        id: 1,
        topic: "/dvs/events",
        schema,
        encoding: "cdr",
    }];
    let mut c = chunk(&records(&ch, messages), "");
    c.crc = 0;
    file(&[c])
}

/// The length of the header record: the first chunk starts at `8 + header_len()`.
pub fn first_chunk_at() -> usize {
    let mut h = Vec::new();
    header(&mut h);
    MAGIC.len() + h.len()
}

fn header(out: &mut Vec<u8>) {
    let mut h = Vec::new();
    string(&mut h, "ros2");
    string(&mut h, "evade tests");
    record(out, 0x01, &h);
}

/// An MCAP file of `chunks`, without a summary.
pub fn file(chunks: &[Chunk]) -> Vec<u8> {
    let mut out = MAGIC.to_vec();
    header(&mut out);
    for c in chunks {
        let mut b = Vec::new();
        b.extend_from_slice(&0u64.to_le_bytes()); // message start time
        b.extend_from_slice(&0u64.to_le_bytes()); // message end time
        b.extend_from_slice(&c.declared.to_le_bytes());
        b.extend_from_slice(&c.crc.to_le_bytes());
        string(&mut b, &c.compression);
        b.extend_from_slice(&(c.packed.len() as u64).to_le_bytes());
        b.extend_from_slice(&c.packed);
        record(&mut out, 0x06, &b);
    }
    record(&mut out, 0x0f, &0u32.to_le_bytes());
    let mut f = Vec::new();
    f.extend_from_slice(&0u64.to_le_bytes());
    f.extend_from_slice(&0u64.to_le_bytes());
    f.extend_from_slice(&0u32.to_le_bytes());
    record(&mut out, 0x02, &f);
    out.extend_from_slice(MAGIC);
    out
}

/// A zstd frame of `plain` (declaring its size).
pub fn zstd(plain: &[u8]) -> Vec<u8> {
    zstd::bulk::compress(plain, 3).expect("zstd")
}

/// An LZ4 frame of `plain`.
pub fn lz4(plain: &[u8]) -> Vec<u8> {
    let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
    e.write_all(plain).expect("lz4");
    e.finish().expect("lz4")
}

/// A zstd frame that inflates to `mib` MiB of zeros without declaring its size.
pub fn zstd_zeros(mib: usize) -> Vec<u8> {
    let mut e = zstd::stream::write::Encoder::new(Vec::new(), 19).expect("zstd");
    e.include_contentsize(false).expect("zstd");
    let zeros = vec![0u8; 1 << 20];
    for _ in 0..mib {
        e.write_all(&zeros).expect("zstd");
    }
    e.finish().expect("zstd")
}

/// The `event_camera_msgs/EventPacket` messages of a ROS 1 bag, as (receive time ns, ROS 2 CDR
/// message): each ROS 1 message decoded here field by field and written again in CDR.
pub fn bag_packets_as_cdr(bag: &Path) -> Vec<(u64, Vec<u8>)> {
    use rosbag::{ChunkRecord, MessageRecord, RosBag};
    let bag = RosBag::new(bag).expect("bag");
    let mut out = Vec::new();
    for rec in bag.chunk_records() {
        let ChunkRecord::Chunk(c) = rec.expect("chunk") else {
            continue;
        };
        for m in c.messages() {
            let MessageRecord::MessageData(d) = m.expect("message") else {
                continue;
            };
            let b = d.data;
            let u32_at = |at: usize| u32::from_le_bytes(b[at..at + 4].try_into().expect("4"));
            let u64_at = |at: usize| u64::from_le_bytes(b[at..at + 8].try_into().expect("8"));
            let (sec, nsec) = (u32_at(4), u32_at(8));
            let mut at = 12;
            let frame_len = u32_at(at) as usize;
            let frame = std::str::from_utf8(&b[at + 4..at + 4 + frame_len]).expect("utf8");
            at += 4 + frame_len;
            let (height, width) = (u32_at(at), u32_at(at + 4));
            let (seq, time_base) = (u64_at(at + 8), u64_at(at + 16));
            at += 24;
            let enc_len = u32_at(at) as usize;
            let encoding = std::str::from_utf8(&b[at + 4..at + 4 + enc_len]).expect("utf8");
            at += 4 + enc_len;
            let big = b[at];
            let n = u32_at(at + 1) as usize;
            let events = &b[at + 5..at + 5 + n];
            assert_eq!(at + 5 + n, b.len(), "the whole ROS 1 message");
            let mut c = Cdr::new();
            c.header(u64::from(sec) * 1_000_000_000 + u64::from(nsec), frame)
                .u32(height)
                .u32(width)
                .u64(seq)
                .u64(time_base)
                .string(encoding)
                .u8(big)
                .bytes(events);
            out.push((d.time, c.0));
        }
    }
    out
}
