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
