//! Crafted ROS bags for the bag tests: a bag evade writes (one uncompressed chunk), with its
//! chunk replaced by compressed (or bomb) data under a declared size.

#![allow(dead_code)]

use std::io::Write;

use evade_rigs::recording::{self, Format, WriteOptions};
use evade_rigs::{Event, EventBatch, Polarity};

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

/// A bag of `n` events on `/dvs/events` as evade writes it: one uncompressed chunk when `n`
/// is small.
pub fn plain_bag(n: u32) -> Vec<u8> {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("b.bag");
    let mut b = EventBatch::default();
    for i in 0..n {
        b.events.push(Event::new(
            i64::from(i) * 13,
            (i % 128) as u16,
            (i * 7 % 128) as u16,
            Polarity::from_on(i % 2 == 0),
        ));
    }
    let mut w = recording::create(&path, Format::Bag, &WriteOptions::default()).expect("w");
    w.write_batch(&b).expect("write");
    w.finish().expect("finish");
    std::fs::read(&path).expect("read")
}

/// Byte offset of the first chunk record (after the magic and the bag-header record).
pub fn chunk_pos(bag: &[u8]) -> usize {
    let hlen = u32_at(bag, 13) as usize;
    let dlen = u32_at(bag, 17 + hlen) as usize;
    21 + hlen + dlen
}

/// The (uncompressed) data of the first chunk of `bag`.
pub fn chunk_data(bag: &[u8]) -> Vec<u8> {
    let pos = chunk_pos(bag);
    let hlen = u32_at(bag, pos) as usize;
    let dlen = u32_at(bag, pos + 4 + hlen) as usize;
    bag[pos + 8 + hlen..pos + 8 + hlen + dlen].to_vec()
}

fn field(out: &mut Vec<u8>, name: &str, value: &[u8]) {
    out.extend_from_slice(&((name.len() + 1 + value.len()) as u32).to_le_bytes());
    out.extend_from_slice(name.as_bytes());
    out.push(b'=');
    out.extend_from_slice(value);
}

/// `bag` (one chunk) with its chunk record replaced by `data` under `compression`
/// (`none`, `lz4`, `bz2`) declaring `size` unpacked bytes; the bag header's `index_pos` is
/// moved by the change in length (the chunk keeps its position).
pub fn with_chunk(bag: &[u8], compression: &str, size: u32, data: &[u8]) -> Vec<u8> {
    let pos = chunk_pos(bag);
    let hlen = u32_at(bag, pos) as usize;
    let dlen = u32_at(bag, pos + 4 + hlen) as usize;
    let end = pos + 8 + hlen + dlen;
    let mut h = Vec::new();
    field(&mut h, "op", &[0x05]);
    field(&mut h, "compression", compression.as_bytes());
    field(&mut h, "size", &size.to_le_bytes());
    let mut out = bag[..pos].to_vec();
    out.extend_from_slice(&(h.len() as u32).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&bag[end..]);
    // index_pos is the bag header's first field: its value is at byte 31.
    let delta = out.len() as i64 - bag.len() as i64;
    let old = u64::from_le_bytes(bag[31..39].try_into().expect("8 bytes"));
    out[31..39].copy_from_slice(&((old as i64 + delta) as u64).to_le_bytes());
    out
}

/// An LZ4 frame of `plain` (independent blocks, as roslz4 writes).
pub fn lz4(plain: &[u8]) -> Vec<u8> {
    let info = lz4_flex::frame::FrameInfo::new()
        .block_mode(lz4_flex::frame::BlockMode::Independent)
        .block_size(lz4_flex::frame::BlockSize::Max4MB);
    let mut e = lz4_flex::frame::FrameEncoder::with_frame_info(info, Vec::new());
    e.write_all(plain).expect("lz4");
    e.finish().expect("lz4")
}

/// A bz2 stream of `plain`.
pub fn bz2(plain: &[u8]) -> Vec<u8> {
    let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::best());
    e.write_all(plain).expect("bz2");
    e.finish().expect("bz2")
}

/// An LZ4 frame that inflates to `blocks` x 4 MiB of zeros, about 16 KiB a block: one
/// compressed block of zeros repeated.
pub fn lz4_zeros(blocks: usize) -> Vec<u8> {
    let one = lz4(&vec![0u8; 4 << 20]);
    // Frame: 7-byte descriptor (no content size), blocks, 4-byte end mark.
    let block = &one[7..one.len() - 4];
    let mut out = one[..7].to_vec();
    for _ in 0..blocks {
        out.extend_from_slice(block);
    }
    out.extend_from_slice(&[0; 4]);
    out
}

/// A connection of a bag built by [`build`]: id, topic, message type.
pub struct Conn<'a> {
    pub id: u32,
    pub topic: &'a str,
    pub msg_type: &'a str,
}

/// The md5 ROS gives a message type (what a connection record carries; readers do not check it).
fn md5_of(msg_type: &str) -> &'static str {
    match msg_type {
        "dvs_msgs/EventArray" => "5e8beee5a6c107e504c2e78903c224b8",
        // As in the real bag ../shared/realdata/formats/event_camera_msgs_evt3.bag.
        "event_camera_msgs/EventPacket" => "8a6101b351a64529ac77bd8b71074e52",
        _ => "00000000000000000000000000000000",
    }
}

fn time_field(ns: u64) -> [u8; 8] {
    let mut b = [0u8; 8];
    b[..4].copy_from_slice(&((ns / 1_000_000_000) as u32).to_le_bytes());
    b[4..].copy_from_slice(&((ns % 1_000_000_000) as u32).to_le_bytes());
    b
}

fn bag_record(out: &mut Vec<u8>, header: &[u8], data: &[u8]) {
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(header);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

fn connection_record(out: &mut Vec<u8>, c: &Conn<'_>) {
    let mut h = Vec::new();
    field(&mut h, "op", &[0x07]);
    field(&mut h, "conn", &c.id.to_le_bytes());
    field(&mut h, "topic", c.topic.as_bytes());
    let mut d = Vec::new();
    field(&mut d, "topic", c.topic.as_bytes());
    field(&mut d, "type", c.msg_type.as_bytes());
    field(&mut d, "md5sum", md5_of(c.msg_type).as_bytes());
    field(&mut d, "message_definition", b"");
    bag_record(out, &h, &d);
}

/// A ROS bag built here record by record (not with evade's writer), as rosbag lays one out:
/// the magic, the bag header (padded to 4096 bytes), one uncompressed chunk holding a
/// connection record per connection and the `(connection, receive time ns, data)` messages,
/// an index data record per connection, then the index section: the connection records and
/// one chunk info. The chunk starts at [`chunk_pos`].
pub fn build(conns: &[Conn<'_>], messages: &[(u32, u64, Vec<u8>)]) -> Vec<u8> {
    let mut chunk = Vec::new();
    for c in conns {
        connection_record(&mut chunk, c);
    }
    // Per connection: (time, offset in the chunk) of its messages.
    let mut index: Vec<Vec<(u64, u32)>> = conns.iter().map(|_| Vec::new()).collect();
    for (conn, t, data) in messages {
        let k = conns
            .iter()
            .position(|c| c.id == *conn)
            .expect("a defined connection");
        index[k].push((*t, chunk.len() as u32));
        let mut h = Vec::new();
        field(&mut h, "op", &[0x02]);
        field(&mut h, "conn", &conn.to_le_bytes());
        field(&mut h, "time", &time_field(*t));
        bag_record(&mut chunk, &h, data);
    }
    let bag_header = |index_pos: u64| {
        let mut h = Vec::new();
        field(&mut h, "index_pos", &index_pos.to_le_bytes());
        field(&mut h, "conn_count", &(conns.len() as u32).to_le_bytes());
        field(&mut h, "chunk_count", &1u32.to_le_bytes());
        field(&mut h, "op", &[0x03]);
        let mut out = Vec::new();
        bag_record(&mut out, &h, &vec![b' '; 4096 - 8 - h.len()]);
        out
    };
    let mut out = b"#ROSBAG V2.0\n".to_vec();
    out.extend_from_slice(&bag_header(0));
    let chunk_at = out.len() as u64;
    let mut h = Vec::new();
    field(&mut h, "op", &[0x05]);
    field(&mut h, "compression", b"none");
    field(&mut h, "size", &(chunk.len() as u32).to_le_bytes());
    bag_record(&mut out, &h, &chunk);
    for (c, entries) in conns.iter().zip(&index) {
        let mut h = Vec::new();
        field(&mut h, "op", &[0x04]);
        field(&mut h, "ver", &1u32.to_le_bytes());
        field(&mut h, "conn", &c.id.to_le_bytes());
        field(&mut h, "count", &(entries.len() as u32).to_le_bytes());
        let mut d = Vec::new();
        for (t, off) in entries {
            d.extend_from_slice(&time_field(*t));
            d.extend_from_slice(&off.to_le_bytes());
        }
        bag_record(&mut out, &h, &d);
    }
    let index_pos = out.len() as u64;
    for c in conns {
        connection_record(&mut out, c);
    }
    let times = messages.iter().map(|m| m.1);
    let mut h = Vec::new();
    field(&mut h, "op", &[0x06]);
    field(&mut h, "ver", &1u32.to_le_bytes());
    field(&mut h, "chunk_pos", &chunk_at.to_le_bytes());
    field(
        &mut h,
        "start_time",
        &time_field(times.clone().min().unwrap_or(0)),
    );
    field(&mut h, "end_time", &time_field(times.max().unwrap_or(0)));
    field(&mut h, "count", &(conns.len() as u32).to_le_bytes());
    let mut d = Vec::new();
    for (c, entries) in conns.iter().zip(&index) {
        d.extend_from_slice(&c.id.to_le_bytes());
        d.extend_from_slice(&(entries.len() as u32).to_le_bytes());
    }
    bag_record(&mut out, &h, &d);
    let head = bag_header(index_pos);
    out[13..13 + head.len()].copy_from_slice(&head);
    out
}

/// A ROS 1 `event_camera_msgs/EventPacket`: `Header` (seq, stamp, frame_id "camera"),
/// height, width, seq, time_base, encoding, is_bigendian 0, the events' bytes.
pub fn ros1_packet(
    stamp_ns: u64,
    (width, height): (u32, u32),
    seq: u64,
    time_base: u64,
    encoding: &str,
    events: &[u8],
) -> Vec<u8> {
    let mut m = Vec::new();
    m.extend_from_slice(&(seq as u32).to_le_bytes());
    m.extend_from_slice(&time_field(stamp_ns));
    m.extend_from_slice(&6u32.to_le_bytes());
    m.extend_from_slice(b"camera");
    m.extend_from_slice(&height.to_le_bytes());
    m.extend_from_slice(&width.to_le_bytes());
    m.extend_from_slice(&seq.to_le_bytes());
    m.extend_from_slice(&time_base.to_le_bytes());
    m.extend_from_slice(&(encoding.len() as u32).to_le_bytes());
    m.extend_from_slice(encoding.as_bytes());
    m.push(0);
    m.extend_from_slice(&(events.len() as u32).to_le_bytes());
    m.extend_from_slice(events);
    m
}
