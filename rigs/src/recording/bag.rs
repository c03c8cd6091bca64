//! ROS 1 bags (`#ROSBAG V2.0`), read with the `rosbag` crate: events from one topic of type
//! `dvs_msgs/EventArray` or `event_camera_msgs/EventPacket` (see [`super::rosmsg`]); written
//! as `dvs_msgs/EventArray` so that evade's recordings play back in ROS.
//!
//! A bag is indexed, so it must be a regular file (not a pipe). The topic is chosen with
//! [`super::OpenOptions::topic`] or the path syntax `rec.bag#/dvs/left/events`; without one, the
//! bag's only event topic is read, and a bag with several is an error naming them.
//!
//! Chunks are bounded before `rosbag` decompresses them (it inflates LZ4 without a limit):
//! the reader reads the chunk record's header itself and refuses a chunk that declares more
//! than the limit on an unpacked chunk ([`super::max_unpacked`], 64 MiB by default), whose
//! compressed bytes could not produce the declared size, or that inflates to more (or less)
//! than it declares, checked by a bounded streaming decompression that stores nothing.

use std::collections::HashMap;
use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use rosbag::{ChunkRecord, IndexRecord, MessageRecord, RosBag};

use super::pending::{self, Pending, Units};
use super::rosmsg::{self, EventMsgType, MessageDecoder};
use super::{EventReader, EventWriter, Format, Geometry, Sink, StreamInfo, WriteOptions};
use crate::error::{Error, Result};
use crate::event::{Event, EventBatch};

/// One topic of a bag, from its index (or of an MCAP file, see [`super::mcap::topics`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Topic {
    /// The topic name.
    pub name: String,
    /// The message type (`dvs_msgs/EventArray`, `dvs_msgs/msg/EventArray`, ...).
    pub msg_type: String,
    /// Messages on the topic.
    pub messages: u64,
    /// Receive time of the first chunk holding the topic, ns since the epoch (MCAP: the
    /// earliest log time of its chunks or messages).
    pub start_ns: u64,
    /// Receive time of the last chunk holding the topic, ns (MCAP: the latest log time).
    pub end_ns: u64,
}

impl Topic {
    /// Whether evade reads events from this topic's type.
    pub fn is_events(&self) -> bool {
        EventMsgType::from_ros_type(&self.msg_type).is_some()
    }
}

struct Index {
    topics: Vec<Topic>,
    /// Connection id -> topic index.
    conns: HashMap<u32, usize>,
    /// (chunk position, connection ids in the chunk), in file order.
    chunks: Vec<(u64, Vec<u32>)>,
}

/// Checks what the `rosbag` crate takes on trust (it slices the file with the header's
/// `index_pos` without a bounds check): the bag-header record and its `index_pos`, which it
/// returns.
fn check_header(path: &Path, len: u64) -> Result<u64> {
    let mut head = Vec::new();
    File::open(path)
        .and_then(|f| f.take(8192).read_to_end(&mut head))
        .map_err(|e| Error::io(path, e))?;
    if !head.starts_with(b"#ROSBAG V2.0\n") {
        let what = if head.starts_with(b"#ROSBAG V") {
            let line: String = head.iter().take(12).map(|&b| b as char).collect();
            return Err(Error::Unsupported {
                path: path.into(),
                what: format!("the bag version '{line}' at byte 0 (only V2.0 is read)"),
            });
        } else {
            "no '#ROSBAG V2.0' magic"
        };
        return Err(Error::corrupt(path, 0, what));
    }
    let rd = |at: usize| -> Option<u32> {
        head.get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    let hlen = rd(13).ok_or_else(|| Error::corrupt(path, 13, "truncated bag header"))? as usize;
    let fields = head
        .get(17..17 + hlen)
        .ok_or_else(|| Error::corrupt(path, 13, "truncated bag header"))?;
    let mut at = 0;
    let mut index_pos = None;
    while at + 4 <= fields.len() {
        let n = u32::from_le_bytes([fields[at], fields[at + 1], fields[at + 2], fields[at + 3]])
            as usize;
        let Some(f) = fields.get(at + 4..at + 4 + n) else {
            break;
        };
        if let Some(v) = f.strip_prefix(b"index_pos=")
            && v.len() == 8
        {
            index_pos = Some(u64::from_le_bytes([
                v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7],
            ]));
        }
        at += 4 + n;
    }
    let data_len = rd(17 + hlen).ok_or_else(|| Error::corrupt(path, 13, "truncated bag header"))?;
    let start = 17 + hlen as u64 + 4 + data_len as u64;
    match index_pos {
        None => Err(Error::corrupt(path, 17, "bag header without index_pos")),
        Some(0) => Err(Error::Unsupported {
            path: path.into(),
            what: "an unindexed bag (was the recording cut off? run `rosbag reindex`)".into(),
        }),
        Some(p) if p < start || p > len => Err(Error::corrupt(
            path,
            17,
            format!("index_pos {p} is outside the file's records ({start}..{len})"),
        )),
        Some(p) => Ok(p),
    }
}

/// The bag at `path` and its `index_pos` (where the index section starts).
fn open_bag(path: &Path) -> Result<(RosBag, u64)> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if !meta.is_file() {
        return Err(Error::Unsupported {
            path: path.into(),
            what: "reading a ROS bag from a pipe (a bag is indexed; give a regular file)".into(),
        });
    }
    let index_pos = check_header(path, meta.len())?;
    // The magic and index_pos are checked: what `rosbag` refuses now is the bag-header
    // record (at byte 13) itself.
    let bag = RosBag::new(path).map_err(|e| match e.kind() {
        io::ErrorKind::InvalidData => Error::corrupt(path, 13, format!("bag header record: {e}")),
        _ => Error::io(path, e),
    })?;
    Ok((bag, index_pos))
}

/// The byte offset of record `i` of the index section starting at `index_pos`, walked from the
/// records' length fields (for an error message; as far as the file allows).
fn index_record_offset(path: &Path, index_pos: u64, i: usize) -> u64 {
    let Ok(mut f) = File::open(path) else {
        return index_pos;
    };
    let mut u32_at = |at: u64| -> Option<u64> {
        let mut b = [0u8; 4];
        f.seek(SeekFrom::Start(at)).ok()?;
        f.read_exact(&mut b).ok()?;
        Some(u64::from(u32::from_le_bytes(b)))
    };
    let mut at = index_pos;
    for _ in 0..i {
        let Some(hlen) = u32_at(at) else { break };
        let Some(dlen) = u32_at(at + 4 + hlen) else {
            break;
        };
        at += 8 + hlen + dlen;
    }
    at
}

fn read_index(bag: &RosBag, path: &Path, index_pos: u64) -> Result<Index> {
    let mut topics: Vec<Topic> = Vec::new();
    let mut by_name: HashMap<String, usize> = HashMap::new();
    let mut conns = HashMap::new();
    let mut chunks = Vec::new();
    // (connection, messages, start, end, index record).
    let mut counts: Vec<(u32, u64, u64, u64, usize)> = Vec::new();
    for (i, rec) in bag.index_records().enumerate() {
        let rec = rec.map_err(|e| {
            Error::corrupt(
                path,
                index_record_offset(path, index_pos, i),
                format!("index record {i}: {e}"),
            )
        })?;
        match rec {
            IndexRecord::Connection(c) => {
                let t = *by_name.entry(c.topic.to_string()).or_insert_with(|| {
                    topics.push(Topic {
                        name: c.topic.into(),
                        msg_type: c.tp.into(),
                        messages: 0,
                        start_ns: u64::MAX,
                        end_ns: 0,
                    });
                    topics.len() - 1
                });
                conns.insert(c.id, t);
            }
            IndexRecord::ChunkInfo(ci) => {
                let mut ids = Vec::new();
                for e in ci.entries() {
                    ids.push(e.conn_id);
                    counts.push((e.conn_id, e.count as u64, ci.start_time, ci.end_time, i));
                }
                chunks.push((ci.chunk_pos, ids));
            }
            IndexRecord::IndexData(_) => {}
        }
    }
    for (conn, n, start, end, i) in counts {
        let t = conns.get(&conn).copied().ok_or_else(|| {
            Error::corrupt(
                path,
                index_record_offset(path, index_pos, i),
                format!("index record {i} (a chunk info) names connection {conn}, never defined"),
            )
        })?;
        let t = &mut topics[t];
        t.messages += n;
        t.start_ns = t.start_ns.min(start);
        t.end_ns = t.end_ns.max(end);
    }
    for t in &mut topics {
        if t.messages == 0 {
            t.start_ns = 0;
        }
    }
    chunks.sort_by_key(|c| c.0);
    Ok(Index {
        topics,
        conns,
        chunks,
    })
}

/// The topics of the bag at `path`, from its index.
pub fn topics(path: &Path) -> Result<Vec<Topic>> {
    let (bag, index_pos) = open_bag(path)?;
    Ok(read_index(&bag, path, index_pos)?.topics)
}

fn topic_list(topics: &[Topic]) -> String {
    topics
        .iter()
        .map(|t| format!("{} ({}, {} messages)", t.name, t.msg_type, t.messages))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The most one byte of an LZ4 frame can expand to: a match-length byte of 255 adds 255
/// bytes. A chunk declaring more than this times its compressed size (plus a frame's worth)
/// is refused without decompressing.
const LZ4_MAX_RATIO: u64 = 255;
/// A chunk record header longer than this is a lie (rosbag writes about 40 bytes).
const MAX_CHUNK_HEADER: u32 = 64 << 10;

/// A chunk's codec, from its record header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ChunkCodec {
    None,
    Lz4,
    Bz2,
}

/// Reads and checks the chunk record at `pos` of `file` (`len` bytes) before `rosbag` unpacks
/// it: the record header's `op`, `compression` and `size`, and the data length. Refuses a
/// declared size over `limit`, one the compressed data could not produce, and data that
/// inflates to anything but the declared size. Memory: the header and the decoders' buffers.
fn check_chunk(file: &mut File, len: u64, pos: u64, limit: usize, path: &Path) -> Result<()> {
    let corrupt = |what: String| Error::corrupt(path, pos, format!("chunk: {what}"));
    let mut u32_at = |at: u64| -> Result<u32> {
        let mut b = [0u8; 4];
        file.seek(SeekFrom::Start(at))
            .and_then(|_| file.read_exact(&mut b))
            .map_err(|e| match e.kind() {
                io::ErrorKind::UnexpectedEof => corrupt("the file ends inside its record".into()),
                _ => Error::io(path, e),
            })?;
        Ok(u32::from_le_bytes(b))
    };
    if pos >= len {
        // (A position past what a file can hold would fail the seek, not say where.)
        return Err(corrupt(format!(
            "the index puts it past the end of the {len}-byte file"
        )));
    }
    let hlen = u32_at(pos)?;
    if hlen > MAX_CHUNK_HEADER {
        return Err(corrupt(format!("a record header of {hlen} bytes")));
    }
    let data_len = u32_at(pos + 4 + u64::from(hlen))?;
    let data_at = pos + 8 + u64::from(hlen);
    if data_at + u64::from(data_len) > len {
        return Err(corrupt(format!(
            "{data_len} bytes of data declared but the file ends {} bytes after the header",
            len.saturating_sub(data_at)
        )));
    }
    let mut header = vec![0u8; hlen as usize];
    file.seek(SeekFrom::Start(pos + 4))
        .and_then(|_| file.read_exact(&mut header))
        .map_err(|e| Error::io(path, e))?;
    let (mut op, mut codec, mut size) = (None, None, None);
    let mut rest = header.as_slice();
    while rest.len() >= 4 {
        let n = u32::from_le_bytes([rest[0], rest[1], rest[2], rest[3]]) as usize;
        let Some(f) = rest.get(4..4 + n) else {
            return Err(corrupt("a header field runs past the header".into()));
        };
        rest = &rest[4 + n..];
        let Some(eq) = f.iter().position(|&b| b == b'=') else {
            return Err(corrupt("a header field without '='".into()));
        };
        let (name, value) = (&f[..eq], &f[eq + 1..]);
        match name {
            b"op" => op = value.first().copied(),
            b"compression" => {
                codec = Some(match value {
                    b"none" => ChunkCodec::None,
                    b"lz4" => ChunkCodec::Lz4,
                    b"bz2" => ChunkCodec::Bz2,
                    other => {
                        return Err(Error::Unsupported {
                            path: path.into(),
                            what: format!(
                                "the chunk compression '{}' at byte {pos} (none, lz4 and bz2 \
                                 are read)",
                                String::from_utf8_lossy(other)
                            ),
                        });
                    }
                })
            }
            b"size" => {
                let v: [u8; 4] = value
                    .try_into()
                    .map_err(|_| corrupt(format!("a {}-byte size field", value.len())))?;
                size = Some(u32::from_le_bytes(v));
            }
            _ => {}
        }
    }
    if op != Some(0x05) {
        return Err(corrupt("the index points at a non-chunk record".into()));
    }
    let (Some(codec), Some(size)) = (codec, size) else {
        return Err(corrupt(
            "no compression or size in the record header".into(),
        ));
    };
    let (size, data_len) = (u64::from(size), u64::from(data_len));
    if size > limit as u64 {
        return Err(corrupt(format!(
            "it declares {size} bytes unpacked, over the {limit}-byte limit on a chunk (a \
             decompression bomb? evade's --max-unpacked-mib raises the limit)"
        )));
    }
    let bomb = |what: String| corrupt(format!("{what} (a decompression bomb?)"));
    match codec {
        ChunkCodec::None if size != data_len => Err(corrupt(format!(
            "uncompressed, it declares {size} bytes but holds {data_len}"
        ))),
        ChunkCodec::None => Ok(()),
        ChunkCodec::Lz4 if size > data_len.saturating_mul(LZ4_MAX_RATIO) + 64 => {
            Err(bomb(format!(
                "it declares {size} bytes unpacked, more than its {data_len} bytes of LZ4 could \
             hold ({LZ4_MAX_RATIO}x at most)"
            )))
        }
        ChunkCodec::Lz4 | ChunkCodec::Bz2 => {
            file.seek(SeekFrom::Start(data_at))
                .map_err(|e| Error::io(path, e))?;
            let src = BufReader::new((&mut *file).take(data_len));
            let name = if codec == ChunkCodec::Lz4 {
                "LZ4"
            } else {
                "bz2"
            };
            let bad = |e: io::Error| corrupt(format!("corrupt {name} data: {e}"));
            // One more byte than declared tells a chunk that inflates to more.
            let got = match codec {
                ChunkCodec::Lz4 => {
                    let d = lz4::Decoder::new(src).map_err(bad)?;
                    io::copy(&mut d.take(size + 1), &mut io::sink())
                }
                _ => io::copy(
                    &mut bzip2::read::BzDecoder::new(src).take(size + 1),
                    &mut io::sink(),
                ),
            }
            .map_err(bad)?;
            if got > size {
                Err(bomb(format!(
                    "its {name} data inflates to more than the {size} bytes it declares"
                )))
            } else if got < size {
                Err(corrupt(format!(
                    "its {name} data inflates to {got} bytes, not the {size} it declares"
                )))
            } else {
                Ok(())
            }
        }
    }
}

/// The topic to read among `topics` of the `container` (`bag`, `MCAP file`) at `path`: the
/// one named, or the only event topic; an error names the topics otherwise.
pub(crate) fn choose_topic(
    path: &Path,
    topics: &[Topic],
    topic: Option<&str>,
    container: &str,
) -> Result<Topic> {
    let events: Vec<&Topic> = topics.iter().filter(|t| t.is_events()).collect();
    match topic {
        Some(name) => {
            let t = topics
                .iter()
                .find(|t| t.name == name)
                .ok_or_else(|| Error::Config {
                    path: path.into(),
                    reason: format!(
                        "no topic '{name}' in the {container}; its topics: {}",
                        topic_list(topics)
                    ),
                })?;
            if !t.is_events() {
                return Err(Error::Unsupported {
                    path: path.into(),
                    what: format!(
                        "reading events from topic '{name}' of type {} (dvs_msgs/EventArray \
                         and event_camera_msgs/EventPacket are read)",
                        t.msg_type
                    ),
                });
            }
            Ok(t.clone())
        }
        None => match events.as_slice() {
            [one] => Ok((*one).clone()),
            [] => Err(Error::Config {
                path: path.into(),
                reason: format!(
                    "the {container} has no event topic (dvs_msgs/EventArray or \
                         event_camera_msgs/EventPacket); its topics: {}",
                    topic_list(topics)
                ),
            }),
            many => Err(Error::Config {
                path: path.into(),
                reason: format!(
                    "the {container} has {} event topics; choose one with --topic or \
                         '{}#TOPIC': {}",
                    many.len(),
                    path.display(),
                    many.iter()
                        .map(|t| t.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            }),
        },
    }
}

/// Streaming reader of one event topic of a bag.
pub struct Reader {
    bag: RosBag,
    /// The bag file, for reading chunk headers before `rosbag` unpacks them.
    file: File,
    len: u64,
    /// The limit on one chunk's unpacked size, bytes.
    max_unpacked: usize,
    path: PathBuf,
    info: StreamInfo,
    topic: Topic,
    /// Connection ids of the topic.
    ids: Vec<u32>,
    /// Chunks holding the topic, in file order.
    chunks: Vec<u64>,
    next_chunk: usize,
    decoder: MessageDecoder,
    pending: Pending,
    message: u64,
    position: u64,
}

impl Reader {
    /// Opens `topic` of the bag at `path` (or its only event topic), with the process-wide
    /// limit on a chunk's unpacked size ([`super::max_unpacked`]).
    pub fn open(path: &Path, topic: Option<&str>) -> Result<Self> {
        Self::open_limited(path, topic, super::max_unpacked())
    }

    /// Opens `topic` of the bag at `path` (or its only event topic); a chunk that declares or
    /// unpacks to more than `max_unpacked` bytes is an error naming its byte offset.
    pub fn open_limited(path: &Path, topic: Option<&str>, max_unpacked: usize) -> Result<Self> {
        let (bag, index_pos) = open_bag(path)?;
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        let index = read_index(&bag, path, index_pos)?;
        let chosen = choose_topic(path, &index.topics, topic, "bag")?;
        let kind =
            EventMsgType::from_ros_type(&chosen.msg_type).ok_or_else(|| Error::Unsupported {
                path: path.into(),
                what: format!("the message type {}", chosen.msg_type),
            })?;
        let t = index
            .topics
            .iter()
            .position(|t| t.name == chosen.name)
            .unwrap_or_default();
        let ids: Vec<u32> = index
            .conns
            .iter()
            .filter(|&(_, &ti)| ti == t)
            .map(|(&id, _)| id)
            .collect();
        let chunks = index
            .chunks
            .iter()
            .filter(|(_, c)| c.iter().any(|id| ids.contains(id)))
            .map(|(pos, _)| *pos)
            .collect();
        let mut r = Reader {
            bag,
            file,
            len,
            max_unpacked,
            path: path.into(),
            info: StreamInfo {
                format: Format::Bag,
                source: Some(format!("{} ({})", chosen.name, chosen.msg_type)),
                geometry: None,
            },
            topic: chosen,
            ids,
            chunks,
            next_chunk: 0,
            decoder: MessageDecoder::new(kind),
            pending: Pending::default(),
            message: 0,
            position: 0,
        };
        // The first chunk gives the sensor size (from the first message).
        r.refill()?;
        r.info.geometry = r.decoder.geometry;
        Ok(r)
    }

    /// The topic being read.
    pub fn topic(&self) -> &Topic {
        &self.topic
    }
}

impl Units for Reader {
    fn pending(&mut self) -> &mut Pending {
        &mut self.pending
    }

    /// Decodes the next chunk holding the topic into `pending`; false when none is left.
    fn refill(&mut self) -> Result<bool> {
        self.pending.clear();
        let Some(&pos) = self.chunks.get(self.next_chunk) else {
            return Ok(false);
        };
        self.next_chunk += 1;
        check_chunk(&mut self.file, self.len, pos, self.max_unpacked, &self.path)?;
        let path = &self.path;
        let mut it = self.bag.chunk_records();
        it.seek(pos)
            .map_err(|e| Error::corrupt(path, pos, format!("chunk: {e}")))?;
        let rec = it
            .next()
            .ok_or_else(|| Error::corrupt(path, pos, "no chunk where the index says"))?
            .map_err(|e| Error::corrupt(path, pos, format!("chunk: {e}")))?;
        let ChunkRecord::Chunk(chunk) = rec else {
            return Err(Error::corrupt(
                path,
                pos,
                "the index points at a non-chunk record",
            ));
        };
        for (k, m) in chunk.messages().enumerate() {
            let m = m.map_err(|e| {
                Error::corrupt(
                    path,
                    pos,
                    format!("record {k} of the chunk at this byte: {e}"),
                )
            })?;
            let MessageRecord::MessageData(d) = m else {
                continue;
            };
            if !self.ids.contains(&d.conn_id) {
                continue;
            }
            let index = self.message;
            self.message += 1;
            self.decoder
                .decode(d.data, &mut self.pending.batch)
                .map_err(|reason| Error::Corrupt {
                    path: path.clone(),
                    offset: pos,
                    reason: format!(
                        "message {index} of {} (in the chunk at this byte): {reason}",
                        self.topic.name
                    ),
                })?;
        }
        self.position = pos;
        Ok(true)
    }
}

impl super::bulk::Bulk for Reader {}

impl EventReader for Reader {
    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, batch: &mut EventBatch) -> Result<bool> {
        pending::read_batch(self, batch)
    }

    fn position(&self) -> u64 {
        self.position
    }
}

const MESSAGE_DEFINITION: &str = "# A DVS event array (rpg_dvs_ros dvs_msgs)\n\
Header header\n\
uint32 height\n\
uint32 width\n\
Event[] events\n\
\n\
================================================================================\n\
MSG: std_msgs/Header\n\
uint32 seq\n\
time stamp\n\
string frame_id\n\
\n\
================================================================================\n\
MSG: dvs_msgs/Event\n\
uint16 x\n\
uint16 y\n\
time ts\n\
bool polarity\n";

/// The md5 ROS computes for `dvs_msgs/EventArray`.
const MD5: &str = "5e8beee5a6c107e504c2e78903c224b8";
/// Messages close after this many events...
const MSG_EVENTS: usize = 10_000;
/// ...or once they span this long.
const MSG_SPAN_US: i64 = 10_000;
/// Chunks close beyond this many bytes (rosbag's default is 768 KiB).
const CHUNK_BYTES: usize = 768 * 1024;
/// The bag header record is padded to this size, as rosbag writes it.
const HEADER_RECORD: usize = 4096;

fn field(out: &mut Vec<u8>, name: &str, value: &[u8]) {
    out.extend_from_slice(&((name.len() + 1 + value.len()) as u32).to_le_bytes());
    out.extend_from_slice(name.as_bytes());
    out.push(b'=');
    out.extend_from_slice(value);
}

fn record(out: &mut Vec<u8>, header: &[u8], data: &[u8]) {
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(header);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

fn time_bytes(ns: u64) -> [u8; 8] {
    let mut b = [0u8; 8];
    b[..4].copy_from_slice(&((ns / 1_000_000_000) as u32).to_le_bytes());
    b[4..].copy_from_slice(&((ns % 1_000_000_000) as u32).to_le_bytes());
    b
}

/// A chunk written: its position, time span (ns) and (connection, messages) counts.
struct ChunkOut {
    pos: u64,
    start_ns: u64,
    end_ns: u64,
    counts: Vec<(u32, u32)>,
}

/// One topic being written.
struct TopicOut {
    name: String,
    msg: Vec<Event>,
    seq: u32,
    /// (time ns, offset in chunk) of the topic's messages in the open chunk.
    chunk_index: Vec<(u64, u32)>,
    /// Whether the open chunk holds the topic's connection record.
    conn_in_chunk: bool,
    written: u64,
    dropped: u64,
}

/// Writes `dvs_msgs/EventArray` messages on one or more topics (default `/dvs/events`; a
/// stereo rig's `/dvs/left/events` and `/dvs/right/events`) into an uncompressed bag.
/// Messages hold at most 10,000 events or 10 ms; each event keeps its own time as `ts`, and a
/// message's stamp (and bag time) is its last event's. Special events have no EventArray form
/// and are counted, not written. As [`EventWriter`] it writes the first topic.
pub struct Writer<W: Sink + Seek> {
    out: W,
    path: PathBuf,
    geometry: Option<Geometry>,
    topics: Vec<TopicOut>,
    chunk: Vec<u8>,
    /// The chunks written.
    chunks: Vec<ChunkOut>,
    pos: u64,
    scratch: Vec<u8>,
}

impl<W: Sink + Seek> Writer<W> {
    /// A writer of `topics` (at least one) into `out`; `path` names the file in errors.
    pub fn new(mut out: W, path: &Path, topics: &[&str], options: &WriteOptions) -> Result<Self> {
        if topics.is_empty() || topics.iter().any(|t| t.is_empty()) {
            return Err(Error::Config {
                path: path.into(),
                reason: "a bag needs at least one non-empty topic name".into(),
            });
        }
        let mut head = b"#ROSBAG V2.0\n".to_vec();
        head.extend_from_slice(&header_record(0, 0, 0));
        out.write_all(&head).map_err(|e| Error::io(path, e))?;
        Ok(Writer {
            out,
            path: path.into(),
            geometry: options.geometry,
            topics: topics
                .iter()
                .map(|&name| TopicOut {
                    name: name.into(),
                    msg: Vec::new(),
                    seq: 0,
                    chunk_index: Vec::new(),
                    conn_in_chunk: false,
                    written: 0,
                    dropped: 0,
                })
                .collect(),
            chunk: Vec::new(),
            chunks: Vec::new(),
            pos: head.len() as u64,
            scratch: Vec::new(),
        })
    }

    /// Appends `batch` to topic `k` (its index in the list given to [`Writer::new`]).
    pub fn write_topic(&mut self, k: usize, batch: &EventBatch) -> Result<()> {
        if k >= self.topics.len() {
            return Err(Error::Config {
                path: self.path.clone(),
                reason: format!("topic index {k}: the bag has {} topics", self.topics.len()),
            });
        }
        for e in &batch.events {
            let t = &self.topics[k];
            if let Some(first) = t.msg.first()
                && (t.msg.len() >= MSG_EVENTS || e.t_us - first.t_us >= MSG_SPAN_US)
            {
                self.close_message(k)?;
            }
            let t = &mut self.topics[k];
            t.msg.push(*e);
            t.written += 1;
        }
        self.topics[k].dropped += batch.specials.len() as u64;
        Ok(())
    }

    fn connection(&self, k: usize, out: &mut Vec<u8>) {
        let name = self.topics[k].name.as_bytes();
        let mut h = Vec::new();
        field(&mut h, "op", &[0x07]);
        field(&mut h, "conn", &(k as u32).to_le_bytes());
        field(&mut h, "topic", name);
        let mut d = Vec::new();
        field(&mut d, "topic", name);
        field(&mut d, "type", b"dvs_msgs/EventArray");
        field(&mut d, "md5sum", MD5.as_bytes());
        field(&mut d, "message_definition", MESSAGE_DEFINITION.as_bytes());
        field(&mut d, "callerid", b"/evade");
        field(&mut d, "latching", b"0");
        record(out, &h, &d);
    }

    fn close_message(&mut self, k: usize) -> Result<()> {
        if self.topics[k].msg.is_empty() {
            return Ok(());
        }
        if !self.topics[k].conn_in_chunk {
            let mut c = Vec::new();
            self.connection(k, &mut c);
            self.chunk.extend_from_slice(&c);
            self.topics[k].conn_in_chunk = true;
        }
        self.scratch.clear();
        let t = &mut self.topics[k];
        let first = t.written - t.msg.len() as u64;
        rosmsg::encode_event_array(t.seq, self.geometry, &t.msg, &mut self.scratch).map_err(
            |(i, reason)| Error::Unwritable {
                path: self.path.clone(),
                index: first + i as u64,
                reason: format!("{}: {reason}", t.name),
            },
        )?;
        let stamp = rosmsg::stamp_ns(&t.msg);
        let mut h = Vec::new();
        field(&mut h, "op", &[0x02]);
        field(&mut h, "conn", &(k as u32).to_le_bytes());
        field(&mut h, "time", &time_bytes(stamp));
        t.chunk_index.push((stamp, self.chunk.len() as u32));
        t.seq = t.seq.wrapping_add(1);
        t.msg.clear();
        record(&mut self.chunk, &h, &self.scratch);
        if self.chunk.len() >= CHUNK_BYTES {
            self.close_chunk()?;
        }
        Ok(())
    }

    fn close_chunk(&mut self) -> Result<()> {
        if self.topics.iter().all(|t| t.chunk_index.is_empty()) {
            return Ok(());
        }
        let mut h = Vec::new();
        field(&mut h, "op", &[0x05]);
        field(&mut h, "compression", b"none");
        field(&mut h, "size", &(self.chunk.len() as u32).to_le_bytes());
        let mut rec = Vec::with_capacity(self.chunk.len() + 256);
        record(&mut rec, &h, &self.chunk);
        let (mut start, mut end) = (u64::MAX, 0);
        let mut counts = Vec::new();
        for (k, t) in self.topics.iter_mut().enumerate() {
            t.conn_in_chunk = false;
            if t.chunk_index.is_empty() {
                continue;
            }
            let mut ih = Vec::new();
            field(&mut ih, "op", &[0x04]);
            field(&mut ih, "ver", &1u32.to_le_bytes());
            field(&mut ih, "conn", &(k as u32).to_le_bytes());
            field(
                &mut ih,
                "count",
                &(t.chunk_index.len() as u32).to_le_bytes(),
            );
            let mut id = Vec::with_capacity(t.chunk_index.len() * 12);
            for &(ns, off) in &t.chunk_index {
                id.extend_from_slice(&time_bytes(ns));
                id.extend_from_slice(&off.to_le_bytes());
                start = start.min(ns);
                end = end.max(ns);
            }
            record(&mut rec, &ih, &id);
            counts.push((k as u32, t.chunk_index.len() as u32));
            t.chunk_index.clear();
        }
        self.out
            .write_all(&rec)
            .map_err(|e| Error::io(&self.path, e))?;
        self.chunks.push(ChunkOut {
            pos: self.pos,
            start_ns: start,
            end_ns: end,
            counts,
        });
        self.pos += rec.len() as u64;
        self.chunk.clear();
        Ok(())
    }

    /// Closes the last messages and chunk, writes the index and commits the file.
    pub fn finish_bag(mut self) -> Result<()> {
        for k in 0..self.topics.len() {
            self.close_message(k)?;
        }
        self.close_chunk()?;
        let index_pos = self.pos;
        let mut idx = Vec::new();
        for k in 0..self.topics.len() {
            self.connection(k, &mut idx);
        }
        for c in &self.chunks {
            let (pos, start, end, counts) = (&c.pos, &c.start_ns, &c.end_ns, &c.counts);
            let mut h = Vec::new();
            field(&mut h, "op", &[0x06]);
            field(&mut h, "ver", &1u32.to_le_bytes());
            field(&mut h, "chunk_pos", &pos.to_le_bytes());
            field(&mut h, "start_time", &time_bytes(*start));
            field(&mut h, "end_time", &time_bytes(*end));
            field(&mut h, "count", &(counts.len() as u32).to_le_bytes());
            let mut d = Vec::new();
            for (conn, n) in counts {
                d.extend_from_slice(&conn.to_le_bytes());
                d.extend_from_slice(&n.to_le_bytes());
            }
            record(&mut idx, &h, &d);
        }
        let path = self.path.clone();
        let header = header_record(
            index_pos,
            self.topics.len() as u32,
            self.chunks.len() as u32,
        );
        for t in &self.topics {
            if t.dropped > 0 {
                tracing::warn!(
                    "{} {}: {} special events have no dvs_msgs/EventArray form and were left out",
                    path.display(),
                    t.name,
                    t.dropped
                );
            }
        }
        let mut out = self.out;
        out.write_all(&idx)
            .and_then(|()| out.seek(SeekFrom::Start(13)))
            .and_then(|_| out.write_all(&header))
            .and_then(|()| out.seek(SeekFrom::End(0)).map(|_| ()))
            .map_err(|e| Error::io(&path, e))?;
        out.commit().map_err(|e| Error::io(&path, e))
    }
}

fn header_record(index_pos: u64, conn_count: u32, chunk_count: u32) -> Vec<u8> {
    let mut h = Vec::new();
    field(&mut h, "index_pos", &index_pos.to_le_bytes());
    field(&mut h, "conn_count", &conn_count.to_le_bytes());
    field(&mut h, "chunk_count", &chunk_count.to_le_bytes());
    field(&mut h, "op", &[0x03]);
    let pad = HEADER_RECORD - 8 - h.len();
    let mut out = Vec::with_capacity(HEADER_RECORD);
    record(&mut out, &h, &vec![b' '; pad]);
    out
}

impl<W: Sink + Seek> EventWriter for Writer<W> {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        self.write_topic(0, batch)
    }

    fn flush(&mut self) -> Result<()> {
        self.out.flush().map_err(|e| Error::io(&self.path, e))
    }

    fn finish(self: Box<Self>) -> Result<()> {
        (*self).finish_bag()
    }
}
