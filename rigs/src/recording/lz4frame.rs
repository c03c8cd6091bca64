//! One LZ4 frame decoded whole into a reused buffer: the fast path for AEDAT 4 packets.
//!
//! lz4_flex's `FrameDecoder` (the plain path, and the one whose messages name what is wrong)
//! decodes each block into its own window, zero-filled first, and copies it out through
//! `Read`. An AEDAT 4 packet is one frame of a few blocks that is wanted whole, so
//! [`decode_into`] walks the frame format itself (LZ4 frame format 1.6.x: magic, FLG, BD,
//! optional content size, header checksum, blocks, end mark, optional content checksum) and
//! decodes every block with lz4_flex's block decoder straight into the caller's buffer, each
//! linked block taking the frame's earlier output as its dictionary, and hashes each block
//! while it is still in cache.
//!
//! It declines (returns `None`) anything it does not expect from one frame: a dictionary id,
//! a skippable or legacy frame, bytes after the frame, and any error or checksum mismatch; the
//! caller then runs the plain path, which decodes it or says why it cannot. Whatever it
//! accepts, `FrameDecoder` decodes to the same bytes (the property test below).

use std::hash::Hasher;

use twox_hash::XxHash32;

const MAGIC: u32 = 0x184D_2204;
const FLG_VERSION_MASK: u8 = 0b1100_0000;
const FLG_VERSION: u8 = 0b0100_0000;
const FLG_INDEPENDENT_BLOCKS: u8 = 0b0010_0000;
const FLG_BLOCK_CHECKSUMS: u8 = 0b0001_0000;
const FLG_CONTENT_SIZE: u8 = 0b0000_1000;
const FLG_CONTENT_CHECKSUM: u8 = 0b0000_0100;
const FLG_RESERVED: u8 = 0b0000_0010;
const FLG_DICTIONARY_ID: u8 = 0b0000_0001;
const BD_BLOCK_SIZE_MASK: u8 = 0b0111_0000;
const BLOCK_UNCOMPRESSED: u32 = 0x8000_0000;
/// How far back a linked block's matches reach.
const WINDOW: usize = 64 << 10;

/// Decodes the single LZ4 frame `frame` into `buf[..n]` and returns `n`; `None` if the frame
/// is not one this fast path takes, is corrupt, or unpacks to more than `limit` bytes. `buf`
/// only grows (zero-filled where it does), so a buffer reused across frames is written, never
/// cleared.
pub(crate) fn decode_into(frame: &[u8], buf: &mut Vec<u8>, limit: usize) -> Option<usize> {
    let u32_at = |at: usize| -> Option<u32> {
        let b = frame.get(at..at.checked_add(4)?)?;
        Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    if u32_at(0)? != MAGIC {
        return None;
    }
    let (flg, bd) = (*frame.get(4)?, *frame.get(5)?);
    if flg & FLG_VERSION_MASK != FLG_VERSION
        || flg & (FLG_RESERVED | FLG_DICTIONARY_ID) != 0
        || bd & !BD_BLOCK_SIZE_MASK != 0
    {
        return None;
    }
    let block_max: usize = match (bd & BD_BLOCK_SIZE_MASK) >> 4 {
        4 => 64 << 10,
        5 => 256 << 10,
        6 => 1 << 20,
        7 => 4 << 20,
        _ => return None,
    };
    let mut at = 6;
    let content_size = if flg & FLG_CONTENT_SIZE != 0 {
        let b = frame.get(at..at + 8)?;
        at += 8;
        Some(u64::from_le_bytes(b.try_into().ok()?))
    } else {
        None
    };
    let header_checksum = *frame.get(at)?;
    if (XxHash32::oneshot(0, &frame[4..at]) >> 8) as u8 != header_checksum {
        return None;
    }
    at += 1;
    let linked = flg & FLG_INDEPENDENT_BLOCKS == 0;
    let mut content = (flg & FLG_CONTENT_CHECKSUM != 0).then(|| XxHash32::with_seed(0));
    let mut n = 0usize;
    loop {
        let word = u32_at(at)?;
        at += 4;
        if word == 0 {
            break;
        }
        let size = (word & !BLOCK_UNCOMPRESSED) as usize;
        if size > block_max {
            return None;
        }
        let data = frame.get(at..at.checked_add(size)?)?;
        at += size;
        if flg & FLG_BLOCK_CHECKSUMS != 0 {
            if XxHash32::oneshot(0, data) != u32_at(at)? {
                return None;
            }
            at += 4;
        }
        if n.checked_add(block_max)? > buf.len() {
            buf.resize(n + block_max, 0);
        }
        let got = if word & BLOCK_UNCOMPRESSED != 0 {
            buf[n..n + size].copy_from_slice(data);
            size
        } else {
            let (before, after) = buf.split_at_mut(n);
            let out = &mut after[..block_max];
            // lz4_flex's block decoder, not liblz4's (5-10 % faster here): liblz4 takes a match
            // offset of 0, which the format calls corrupt, and copies whatever the buffer held.
            if linked && n > 0 {
                let dict = &before[n.saturating_sub(WINDOW)..];
                lz4_flex::block::decompress_into_with_dict(data, out, dict).ok()?
            } else {
                lz4_flex::block::decompress_into(data, out).ok()?
            }
        };
        if let Some(h) = content.as_mut() {
            h.write(&buf[n..n + got]);
        }
        n += got;
        if n > limit {
            return None;
        }
    }
    if let Some(h) = content {
        if h.finish_32() != u32_at(at)? {
            return None;
        }
        at += 4;
    }
    (at == frame.len() && content_size.is_none_or(|c| c == n as u64)).then_some(n)
}

#[cfg(test)]
mod tests {
    use std::io::{Read, Write};

    use lz4_flex::frame::{BlockMode, BlockSize, FrameDecoder, FrameEncoder, FrameInfo};
    use proptest::prelude::*;

    use super::decode_into;

    fn encode(data: &[u8], info: FrameInfo) -> Vec<u8> {
        let mut out = Vec::new();
        let mut enc = FrameEncoder::with_frame_info(info, &mut out);
        enc.write_all(data).expect("writes to a Vec");
        enc.finish().expect("finishes into a Vec");
        out
    }

    fn plain(frame: &[u8]) -> Option<Vec<u8>> {
        let mut out = Vec::new();
        FrameDecoder::new(frame).read_to_end(&mut out).ok()?;
        Some(out)
    }

    /// Event-like data: 16-byte records with slowly rising times (short matches at offset 16,
    /// as AEDAT 4 packets have), then some runs and noise.
    fn data(seed: u64, len: usize) -> Vec<u8> {
        let mut s = seed | 1;
        let mut t = 0u64;
        let mut out = Vec::with_capacity(len + 16);
        while out.len() < len {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            t += s % 3;
            out.extend_from_slice(&t.to_le_bytes());
            out.extend_from_slice(&(s >> 40).to_le_bytes());
        }
        out.truncate(len);
        out
    }

    fn info(mode: u8, size: u8, checksums: u8) -> FrameInfo {
        FrameInfo::new()
            .block_mode(if mode == 0 {
                BlockMode::Independent
            } else {
                BlockMode::Linked
            })
            .block_size(match size {
                0 => BlockSize::Max64KB,
                1 => BlockSize::Max256KB,
                _ => BlockSize::Max1MB,
            })
            .content_checksum(checksums & 1 != 0)
            .block_checksums(checksums & 2 != 0)
    }

    #[test]
    fn decodes_what_lz4_flex_writes_in_every_mode() {
        let d = data(7, 700_000);
        for mode in 0..2 {
            for size in 0..3 {
                for checksums in 0..4 {
                    let frame = encode(&d, info(mode, size, checksums));
                    let mut buf = vec![0xAA; 1000];
                    let n = decode_into(&frame, &mut buf, usize::MAX)
                        .unwrap_or_else(|| panic!("declined mode {mode} size {size} {checksums}"));
                    assert_eq!(&buf[..n], &d[..], "mode {mode} size {size} {checksums}");
                }
            }
        }
    }

    #[test]
    fn declines_a_flipped_bit_a_cut_frame_a_second_frame_and_the_limit() {
        let d = data(3, 200_000);
        let frame = encode(&d, info(1, 0, 1));
        let mut buf = Vec::new();
        assert_eq!(decode_into(&frame, &mut buf, d.len()), Some(d.len()));
        assert_eq!(decode_into(&frame, &mut buf, d.len() - 1), None);
        // The content checksum, the header checksum, a block's size (a flip in the middle may
        // only change a match's offset to another with the same bytes, the same content).
        for at in [frame.len() - 2, 6, 7] {
            let mut flipped = frame.clone();
            flipped[at] ^= 0x10;
            assert_eq!(
                decode_into(&flipped, &mut buf, usize::MAX),
                None,
                "flip at {at}"
            );
        }
        assert_eq!(
            decode_into(&frame[..frame.len() - 1], &mut buf, usize::MAX),
            None
        );
        let twice = [frame.clone(), frame].concat();
        assert_eq!(decode_into(&twice, &mut buf, usize::MAX), None);
    }

    /// A match offset of 0 is corrupt (the LZ4 block format); liblz4's decoder took it (found
    /// by the property test below when this path used liblz4) and copied stale bytes.
    #[test]
    fn declines_a_zero_match_offset() {
        // One block: literal "a" then a 4-byte match at offset 0, then the last literals.
        let block = [0x10, b'a', 0, 0, 0x50, b'b', b'c', b'd', b'e', b'f'];
        let (flg, bd) = (0x60, 0x40);
        let hc = (twox_hash::XxHash32::oneshot(0, &[flg, bd]) >> 8) as u8;
        let mut frame = vec![0x04, 0x22, 0x4D, 0x18, flg, bd, hc];
        frame.extend_from_slice(&(block.len() as u32).to_le_bytes());
        frame.extend_from_slice(&block);
        frame.extend_from_slice(&[0; 4]);
        assert_eq!(plain(&frame), None, "lz4_flex's frame decoder refuses it");
        let mut buf = vec![0x55; 1 << 17];
        assert_eq!(decode_into(&frame, &mut buf, usize::MAX), None);
        // The same block with offset 1 is fine: "a" repeated.
        let mut good = frame.clone();
        good[7 + 4 + 2] = 1;
        let mut buf = Vec::new();
        let n = decode_into(&good, &mut buf, usize::MAX).expect("decodes");
        assert_eq!(&buf[..n], b"aaaaabcdef");
        assert_eq!(plain(&good).as_deref(), Some(&b"aaaaabcdef"[..]));
    }

    proptest! {
        /// Whatever the fast path accepts, lz4_flex's frame decoder decodes to the same bytes;
        /// and on intact frames it accepts, in every mode.
        #[test]
        fn agrees_with_the_frame_decoder(
            seed in any::<u64>(),
            len in 0usize..300_000,
            mode in 0u8..2,
            size in 0u8..3,
            checksums in 0u8..4,
            cut in proptest::option::of(any::<prop::sample::Index>()),
            flips in proptest::collection::vec((any::<prop::sample::Index>(), 1u8..=255), 0..3),
        ) {
            let d = data(seed, len);
            let mut frame = encode(&d, info(mode, size, checksums));
            let intact = cut.is_none() && flips.is_empty();
            for (i, x) in &flips {
                let i = i.index(frame.len());
                frame[i] ^= x;
            }
            if let Some(c) = cut {
                frame.truncate(c.index(frame.len()));
            }
            let mut buf = data(seed ^ 1, 5000);
            let fast = decode_into(&frame, &mut buf, usize::MAX).map(|n| buf[..n].to_vec());
            if intact {
                prop_assert_eq!(fast.as_deref(), Some(&d[..]));
            }
            if let Some(fast) = fast {
                prop_assert_eq!(Some(fast), plain(&frame));
            }
        }
    }
}
