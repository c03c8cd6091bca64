//! ROS 2 bags in MCAP (`.mcap`, what `ros2 bag record` writes by default), read with the
//! `mcap` crate: events from one topic of type `dvs_msgs/msg/EventArray` or
//! `event_camera_msgs/msg/EventPacket` in CDR (or their ROS 1 types in an MCAP converted from
//! a ROS 1 bag, message encoding `ros1`), decoded by [`super::rosmsg`] as for ROS 1 bags;
//! written as `dvs_msgs/msg/EventArray` in CDR so that evade's recordings play back in ROS 2.
//!
//! Topics are chosen as in a ROS 1 bag ([`super::bag`]): [`super::OpenOptions::topic`] or
//! `rec.mcap#/dvs/left/events`; without one the file's only event topic is read, and a file
//! with several is an error naming them. The topic list comes from the summary section when
//! the file has one (with statistics and chunk indexes); otherwise, as in a recording that was
//! cut off, from reading the file through. A topic's time span is the log time of its chunks
//! (summary) or messages (read through), ns.
//!
//! Memory is bounded by the limit on an unpacked unit ([`super::max_unpacked`], 64 MiB by
//! default), whatever the file declares: a record (chunk, message, schema, ...) longer than it
//! is refused before it is read, and so is a chunk that declares more than it unpacked, or
//! whose zstd or LZ4 data inflates to anything but its declared size (a bounded
//! decompression). A chunk's CRC is checked when the writer gave one. Errors name the file and
//! the byte offset of the record (and the message's index on its topic).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{self, BufReader, Read, Seek};
use std::path::{Path, PathBuf};

use ::mcap::records::{MessageHeader, Record, op};
use ::mcap::sans_io::{
    LinearReadEvent, LinearReader, LinearReaderOptions, SummaryReadEvent, SummaryReader,
    SummaryReaderOptions,
};

use super::bag::{Topic, choose_topic};
use super::pending::{self, Pending, Units};
use super::rosmsg::{self, EventMsgType, MessageDecoder, Wire};
use super::{EventReader, EventWriter, Format, Geometry, Sink, StreamInfo, WriteOptions};
use crate::error::{Error, Result};
use crate::event::{Event, EventBatch};

/// The magic bytes an MCAP file starts (and ends) with.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Room for a chunk record's header beyond the limit on its records.
const CHUNK_HEADER_SLACK: usize = 4 << 10;

/// A channel met in the file.
struct Chan {
    topic: String,
    /// The schema's name: the ROS message type.
    schema: String,
    /// The message encoding (`cdr`, `ros1`, ...).
    encoding: String,
}

fn corrupt(path: &Path, at: u64, what: impl std::fmt::Display) -> Error {
    Error::corrupt(path, at, format!("not a readable MCAP file: {what}"))
}

/// Checks that `path` is a regular file starting with the MCAP magic; returns its length.
fn check_file(path: &Path) -> Result<u64> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if !meta.is_file() {
        return Err(Error::Unsupported {
            path: path.into(),
            what: "reading an MCAP file from a pipe (its topics are listed first; give a \
                   regular file)"
                .into(),
        });
    }
    let mut head = [0u8; 8];
    let n = super::read_up_to(
        &mut File::open(path).map_err(|e| Error::io(path, e))?,
        &mut head,
    )
    .map_err(|e| Error::io(path, e))?;
    if &head[..n] != MAGIC {
        return Err(Error::corrupt(path, 0, "no MCAP magic (\\x89MCAP0\\r\\n)"));
    }
    Ok(meta.len())
}

/// Reads an MCAP file's records front to back with `mcap`'s linear reader, unpacking chunks
/// itself (bounded), and hands each message to a visitor.
struct Walker {
    file: BufReader<File>,
    lin: LinearReader,
    path: PathBuf,
    limit: usize,
    /// Byte offset of the next top-level record.
    offset: u64,
    /// Bytes of the file not yet handed to `lin`.
    unread: u64,
    /// The unpacked records of the current compressed chunk.
    unpacked: Vec<u8>,
    /// Schema id -> name.
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, Chan>,
}

/// One message: its channel, log time (ns) and serialised bytes.
struct Msg<'a> {
    channel: &'a Chan,
    log_time: u64,
    data: &'a [u8],
}

/// The visitor a [`Walker`] hands messages to, with the byte offset of the record (the chunk)
/// holding each.
type Visit<'v> = dyn FnMut(Msg<'_>, u64) -> Result<()> + 'v;

impl Walker {
    fn open(path: &Path, limit: usize) -> Result<Self> {
        let len = check_file(path)?;
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        // A chunk record holds its header (tens of bytes) besides the unpacked size the limit
        // is on; unpack checks that size.
        let options = LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_record_length_limit(limit.saturating_add(CHUNK_HEADER_SLACK));
        Ok(Walker {
            file: BufReader::with_capacity(64 << 10, file),
            lin: LinearReader::new_with_options(options),
            path: path.into(),
            limit,
            offset: MAGIC.len() as u64,
            unread: len,
            unpacked: Vec::new(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
        })
    }

    /// Handles the next top-level record (a chunk: all its records), handing its messages to
    /// `visit`. Returns the record's byte offset, or `None` at the end of the file.
    fn step(&mut self, visit: &mut Visit<'_>) -> Result<Option<u64>> {
        let Walker {
            file,
            lin,
            path,
            limit,
            offset,
            unread,
            unpacked,
            schemas,
            channels,
        } = self;
        loop {
            let Some(event) = lin.next_event() else {
                return Ok(None);
            };
            let event = event.map_err(|e| match e {
                ::mcap::McapError::UnexpectedEof => corrupt(
                    path,
                    *offset,
                    "the file ends inside this record (was the recording cut off? `mcap recover` \
                     rewrites what is readable)",
                ),
                ::mcap::McapError::RecordTooLarge { opcode, len } => corrupt(
                    path,
                    *offset,
                    format!(
                        "a record (opcode 0x{opcode:02x}) of {len} bytes, over the {limit}-byte \
                         limit on an unpacked unit (evade's --max-unpacked-mib raises it)"
                    ),
                ),
                e => corrupt(path, *offset, e),
            })?;
            match event {
                LinearReadEvent::ReadRequest(n) => {
                    // No more than the file holds (a cut record asks for what it declares).
                    let n = n.min(usize::try_from(*unread).unwrap_or(usize::MAX).max(1));
                    let buf = lin.insert(n);
                    let got = loop {
                        match file.read(buf) {
                            Ok(k) => break k,
                            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                            Err(e) => return Err(Error::io(&**path, e)),
                        }
                    };
                    *unread = unread.saturating_sub(got as u64);
                    lin.notify_read(got);
                }
                LinearReadEvent::Record { opcode, data } => {
                    let at = *offset;
                    *offset += 9 + data.len() as u64;
                    let mut ctx = Ctx {
                        path,
                        schemas,
                        channels,
                        at,
                        visit: &mut *visit,
                    };
                    match opcode {
                        op::CHUNK => {
                            let records = unpack(path, at, *limit, data, unpacked)?;
                            ctx.records(records)?;
                        }
                        op::SCHEMA | op::CHANNEL | op::MESSAGE => ctx.record(opcode, data)?,
                        _ => continue,
                    }
                    return Ok(Some(at));
                }
            }
        }
    }
}

/// Unpacks the chunk record `data` (at byte `at`) into `unpacked` if it is compressed, and
/// returns its records' bytes.
fn unpack<'a>(
    path: &Path,
    at: u64,
    limit: usize,
    data: &'a [u8],
    unpacked: &'a mut Vec<u8>,
) -> Result<&'a [u8]> {
    let bad = |what: String| corrupt(path, at, format!("chunk: {what}"));
    let Record::Chunk { header, data } =
        ::mcap::parse_record(op::CHUNK, data).map_err(|e| bad(e.to_string()))?
    else {
        return Err(bad("not a chunk record".into()));
    };
    let size = header.uncompressed_size;
    if size > limit as u64 {
        return Err(bad(format!(
            "it declares {size} bytes unpacked, over the {limit}-byte limit on a chunk (a \
             decompression bomb? evade's --max-unpacked-mib raises the limit)"
        )));
    }
    let name = match header.compression.as_str() {
        "" => "",
        "zstd" => "zstd",
        "lz4" => "LZ4",
        other => {
            return Err(Error::Unsupported {
                path: path.into(),
                what: format!(
                    "the chunk compression '{other}' at byte {at} (zstd, lz4 and none are read)"
                ),
            });
        }
    };
    let records: &[u8] = match data {
        std::borrow::Cow::Borrowed(d) if name.is_empty() => {
            if d.len() as u64 != size {
                return Err(bad(format!(
                    "uncompressed, it declares {size} bytes but holds {}",
                    d.len()
                )));
            }
            d
        }
        d => {
            unpacked.clear();
            let fail = |e: io::Error| bad(format!("corrupt {name} data: {e}"));
            // One byte more than declared tells data that inflates to more.
            let got = match name {
                "zstd" => {
                    let mut z = zstd::stream::read::Decoder::with_buffer(&d[..]).map_err(fail)?;
                    // The window the frame may ask for, no larger than the limit.
                    let window_log = usize::BITS - limit.max(1 << 10).leading_zeros();
                    z.window_log_max(window_log.min(31)).map_err(fail)?;
                    z.take(size.saturating_add(1)).read_to_end(unpacked)
                }
                "LZ4" => lz4::Decoder::new(&d[..])
                    .and_then(|z| z.take(size.saturating_add(1)).read_to_end(unpacked)),
                _ => {
                    unpacked.extend_from_slice(&d);
                    Ok(d.len())
                }
            }
            .map_err(fail)? as u64;
            let name = if name.is_empty() { "stored" } else { name };
            if got > size {
                return Err(bad(format!(
                    "its {name} data inflates to more than the {size} bytes it declares (a \
                     decompression bomb?)"
                )));
            }
            if got < size {
                return Err(bad(format!(
                    "its {name} data inflates to {got} bytes, not the {size} it declares"
                )));
            }
            unpacked
        }
    };
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(records);
        if crc != header.uncompressed_crc {
            return Err(bad(format!(
                "its records' CRC is {crc:08x}, the chunk says {:08x}",
                header.uncompressed_crc
            )));
        }
    }
    Ok(records)
}

/// What handling a record needs.
struct Ctx<'c, 'v> {
    path: &'c Path,
    schemas: &'c mut HashMap<u16, String>,
    channels: &'c mut HashMap<u16, Chan>,
    /// Byte offset of the top-level record (the chunk) being handled.
    at: u64,
    visit: &'c mut Visit<'v>,
}

impl Ctx<'_, '_> {
    /// Handles the records of an unpacked chunk.
    fn records(&mut self, mut rest: &[u8]) -> Result<()> {
        let mut inside = 0u64;
        while !rest.is_empty() {
            let cut = || {
                corrupt(
                    self.path,
                    self.at,
                    format!("chunk: the record at unpacked byte {inside} is cut short"),
                )
            };
            let (&opcode, tail) = rest.split_first().ok_or_else(cut)?;
            let len = tail
                .get(..8)
                .map(|b| u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
                .ok_or_else(cut)?;
            let tail = &tail[8..];
            if len > tail.len() as u64 {
                return Err(cut());
            }
            let (data, next) = tail.split_at(len as usize);
            if matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
                self.record(opcode, data)?;
            }
            inside += 9 + len;
            rest = next;
        }
        Ok(())
    }

    /// Handles a schema, channel or message record.
    fn record(&mut self, opcode: u8, data: &[u8]) -> Result<()> {
        let record = ::mcap::parse_record(opcode, data)
            .map_err(|e| corrupt(self.path, self.at, format!("record 0x{opcode:02x}: {e}")))?;
        match record {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                let schema = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                self.channels.insert(
                    c.id,
                    Chan {
                        topic: c.topic,
                        schema,
                        encoding: c.message_encoding,
                    },
                );
            }
            Record::Message { header, data } => {
                let channel = self.channels.get(&header.channel_id).ok_or_else(|| {
                    corrupt(
                        self.path,
                        self.at,
                        format!(
                            "a message on channel {}, which no channel record defines",
                            header.channel_id
                        ),
                    )
                })?;
                (self.visit)(
                    Msg {
                        channel,
                        log_time: header.log_time,
                        data: &data,
                    },
                    self.at,
                )?;
            }
            _ => {}
        }
        Ok(())
    }
}

/// The topics of the MCAP file at `path`, with the process-wide limit on an unpacked unit.
pub fn topics(path: &Path) -> Result<Vec<Topic>> {
    topics_limited(path, super::max_unpacked())
}

/// The topics of the MCAP file at `path`: from its summary section, or by reading it through.
pub fn topics_limited(path: &Path, limit: usize) -> Result<Vec<Topic>> {
    let len = check_file(path)?;
    if let Some(t) = summary_topics(path, len, limit)? {
        return Ok(t);
    }
    scan_topics(path, limit)
}

/// Groups channels by topic name, in channel-id order.
fn add_topic(topics: &mut Vec<Topic>, name: &str, msg_type: &str) -> usize {
    match topics.iter().position(|t| t.name == name) {
        Some(i) => i,
        None => {
            topics.push(Topic {
                name: name.into(),
                msg_type: msg_type.into(),
                messages: 0,
                start_ns: u64::MAX,
                end_ns: 0,
            });
            topics.len() - 1
        }
    }
}

fn finish_topics(mut topics: Vec<Topic>) -> Vec<Topic> {
    for t in &mut topics {
        if t.messages == 0 || t.start_ns == u64::MAX {
            t.start_ns = 0;
        }
    }
    topics
}

/// The topics the summary section gives, if it has statistics and chunk indexes covering
/// every channel with messages; `None` (read the file through) otherwise, or if the summary
/// does not read.
fn summary_topics(path: &Path, len: u64, limit: usize) -> Result<Option<Vec<Topic>>> {
    let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
    let mut r = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(len)
            .with_record_length_limit(limit),
    );
    while let Some(event) = r.next_event() {
        let Ok(event) = event else {
            return Ok(None);
        };
        match event {
            SummaryReadEvent::ReadRequest(n) => {
                let got = file.read(r.insert(n)).map_err(|e| Error::io(path, e))?;
                r.notify_read(got);
            }
            SummaryReadEvent::SeekRequest(to) => {
                // A summary offset past what a file can hold (the OS refuses the seek) is a
                // summary that does not read.
                let Ok(at) = file.seek(to) else {
                    return Ok(None);
                };
                r.notify_seeked(at);
            }
        }
    }
    let Some(summary) = r.finish() else {
        return Ok(None);
    };
    let Some(stats) = &summary.stats else {
        return Ok(None);
    };
    let mut ids: Vec<u16> = summary.channels.keys().copied().collect();
    ids.sort_unstable();
    let mut topics = Vec::new();
    for id in ids {
        let c = &summary.channels[&id];
        let schema = c.schema.as_ref().map_or("", |s| s.name.as_str());
        let t = add_topic(&mut topics, &c.topic, schema);
        let n = stats.channel_message_counts.get(&id).copied().unwrap_or(0);
        let mut covered = false;
        for ci in &summary.chunk_indexes {
            if ci.message_index_offsets.contains_key(&id) {
                covered = true;
                topics[t].start_ns = topics[t].start_ns.min(ci.message_start_time);
                topics[t].end_ns = topics[t].end_ns.max(ci.message_end_time);
            }
        }
        if n > 0 && !covered {
            return Ok(None);
        }
        topics[t].messages += n;
    }
    Ok(Some(finish_topics(topics)))
}

/// The topics found by reading every record.
fn scan_topics(path: &Path, limit: usize) -> Result<Vec<Topic>> {
    let mut w = Walker::open(path, limit)?;
    let mut topics = Vec::new();
    let mut visit = |m: Msg<'_>, _at: u64| -> Result<()> {
        let t = add_topic(&mut topics, &m.channel.topic, &m.channel.schema);
        let t = &mut topics[t];
        t.messages += 1;
        t.start_ns = t.start_ns.min(m.log_time);
        t.end_ns = t.end_ns.max(m.log_time);
        Ok(())
    };
    while w.step(&mut visit)?.is_some() {}
    // Channels without messages are topics too.
    let mut ids: Vec<&u16> = w.channels.keys().collect();
    ids.sort_unstable();
    for id in ids {
        let c = &w.channels[id];
        add_topic(&mut topics, &c.topic, &c.schema);
    }
    Ok(finish_topics(topics))
}

/// Streaming reader of one event topic of an MCAP file.
pub struct Reader {
    walker: Walker,
    path: PathBuf,
    info: StreamInfo,
    topic: Topic,
    kind: EventMsgType,
    /// Created at the topic's first message, whose channel gives the wire format.
    decoder: Option<MessageDecoder>,
    pending: Pending,
    message: u64,
    position: u64,
    done: bool,
}

impl Reader {
    /// Opens `topic` of the MCAP file at `path` (or its only event topic), with the
    /// process-wide limit on an unpacked unit ([`super::max_unpacked`]).
    pub fn open(path: &Path, topic: Option<&str>) -> Result<Self> {
        Self::open_limited(path, topic, super::max_unpacked())
    }

    /// Opens `topic` of the MCAP file at `path` (or its only event topic); a record or chunk
    /// that declares or unpacks to more than `max_unpacked` bytes is an error naming its byte
    /// offset.
    pub fn open_limited(path: &Path, topic: Option<&str>, max_unpacked: usize) -> Result<Self> {
        let topics = topics_limited(path, max_unpacked)?;
        let chosen = choose_topic(path, &topics, topic, "MCAP file")?;
        let kind =
            EventMsgType::from_ros_type(&chosen.msg_type).ok_or_else(|| Error::Unsupported {
                path: path.into(),
                what: format!("the message type {}", chosen.msg_type),
            })?;
        let mut r = Reader {
            walker: Walker::open(path, max_unpacked)?,
            path: path.into(),
            info: StreamInfo {
                format: Format::Mcap,
                source: Some(format!("{} ({})", chosen.name, chosen.msg_type)),
                geometry: None,
            },
            topic: chosen,
            kind,
            decoder: None,
            pending: Pending::default(),
            message: 0,
            position: 0,
            done: false,
        };
        // The first message gives the sensor size.
        r.refill()?;
        r.info.geometry = r.decoder.as_ref().and_then(|d| d.geometry);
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

    /// Decodes records into `pending` until it holds events; false at the end of the file.
    fn refill(&mut self) -> Result<bool> {
        self.pending.clear();
        while !self.done && self.pending.batch.is_empty() {
            let Reader {
                walker,
                path,
                topic,
                kind,
                decoder,
                pending,
                message,
                ..
            } = self;
            let mut visit = |m: Msg<'_>, at: u64| -> Result<()> {
                if m.channel.topic != topic.name {
                    return Ok(());
                }
                let index = *message;
                *message += 1;
                let fail = |reason: String| Error::Corrupt {
                    path: path.to_path_buf(),
                    offset: at,
                    reason: format!(
                        "message {index} of {} (in the record at this byte): {reason}",
                        topic.name
                    ),
                };
                if decoder.is_none() {
                    let wire = match m.channel.encoding.as_str() {
                        "cdr" => Wire::Cdr,
                        "ros1" => Wire::Ros1,
                        other => {
                            return Err(Error::Unsupported {
                                path: path.clone(),
                                what: format!(
                                    "the message encoding '{other}' of topic {} (message \
                                     {index}, in the record at byte {at}; cdr and ros1 are read)",
                                    topic.name
                                ),
                            });
                        }
                    };
                    *decoder = Some(MessageDecoder::with_wire(*kind, wire));
                }
                let Some(d) = decoder.as_mut() else {
                    unreachable!("set above")
                };
                d.decode(m.data, &mut pending.batch).map_err(fail)
            };
            match walker.step(&mut visit)? {
                Some(at) => self.position = at,
                None => self.done = true,
            }
        }
        Ok(!self.pending.batch.is_empty())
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

/// The `ros2msg` schema of `dvs_msgs/msg/EventArray`, with its dependencies, as ROS 2's
/// MCAP storage plugin writes one.
const MESSAGE_DEFINITION: &str = "# A DVS event array (dvs_msgs, ROS 2)\n\
std_msgs/Header header\n\
uint32 height\n\
uint32 width\n\
Event[] events\n\
\n\
================================================================================\n\
MSG: dvs_msgs/Event\n\
uint16 x\n\
uint16 y\n\
builtin_interfaces/Time ts\n\
bool polarity\n\
\n\
================================================================================\n\
MSG: std_msgs/Header\n\
builtin_interfaces/Time stamp\n\
string frame_id\n\
\n\
================================================================================\n\
MSG: builtin_interfaces/Time\n\
int32 sec\n\
uint32 nanosec\n";

/// The ROS 2 type written.
const MSG_TYPE: &str = "dvs_msgs/msg/EventArray";
/// Messages close after this many events...
const MSG_EVENTS: usize = 10_000;
/// ...or once they span this long.
const MSG_SPAN_US: i64 = 10_000;

/// One topic being written.
struct TopicOut {
    name: String,
    channel: u16,
    msg: Vec<Event>,
    seq: u32,
    written: u64,
    dropped: u64,
}

/// Writes `dvs_msgs/msg/EventArray` messages in little-endian CDR on one or more topics
/// (default `/dvs/events`) into a zstd-chunked MCAP file with the `ros2` profile, a summary
/// and message indexes. Messages hold at most 10,000 events or 10 ms, as in a ROS 1 bag
/// ([`super::bag::Writer`]); each event keeps its own time as `ts`, and a message's stamp
/// (and log time) is its last event's. Special events have no EventArray form and are
/// counted, not written. As [`EventWriter`] it writes the first topic.
pub struct Writer<W: Sink + Seek> {
    out: ::mcap::Writer<W>,
    path: PathBuf,
    geometry: Option<Geometry>,
    topics: Vec<TopicOut>,
    scratch: Vec<u8>,
}

impl<W: Sink + Seek> Writer<W> {
    /// A writer of `topics` (at least one) into `out`; `path` names the file in errors.
    pub fn new(out: W, path: &Path, topics: &[&str], options: &WriteOptions) -> Result<Self> {
        if topics.is_empty() || topics.iter().any(|t| t.is_empty()) {
            return Err(Error::Config {
                path: path.into(),
                reason: "an MCAP file needs at least one non-empty topic name".into(),
            });
        }
        let err = |e: ::mcap::McapError| Error::io(path, io::Error::other(e));
        let mut out = ::mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("evade ", env!("CARGO_PKG_VERSION")))
            .compression(Some(::mcap::Compression::Zstd))
            .compression_threads(0)
            .create(out)
            .map_err(err)?;
        let schema = out
            .add_schema(MSG_TYPE, "ros2msg", MESSAGE_DEFINITION.as_bytes())
            .map_err(err)?;
        let mut outs = Vec::new();
        for &name in topics {
            let channel = out
                .add_channel(schema, name, "cdr", &BTreeMap::new())
                .map_err(err)?;
            outs.push(TopicOut {
                name: name.into(),
                channel,
                msg: Vec::new(),
                seq: 0,
                written: 0,
                dropped: 0,
            });
        }
        Ok(Writer {
            out,
            path: path.into(),
            geometry: options.geometry,
            topics: outs,
            scratch: Vec::new(),
        })
    }

    /// Appends `batch` to topic `k` (its index in the list given to [`Writer::new`]).
    pub fn write_topic(&mut self, k: usize, batch: &EventBatch) -> Result<()> {
        if k >= self.topics.len() {
            return Err(Error::Config {
                path: self.path.clone(),
                reason: format!(
                    "topic index {k}: the MCAP file has {} topics",
                    self.topics.len()
                ),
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

    fn close_message(&mut self, k: usize) -> Result<()> {
        let t = &mut self.topics[k];
        if t.msg.is_empty() {
            return Ok(());
        }
        self.scratch.clear();
        let first = t.written - t.msg.len() as u64;
        rosmsg::encode_event_array_cdr(self.geometry, &t.msg, &mut self.scratch).map_err(
            |(i, reason)| Error::Unwritable {
                path: self.path.clone(),
                index: first + i as u64,
                reason: format!("{}: {reason}", t.name),
            },
        )?;
        let stamp = rosmsg::stamp_ns(&t.msg);
        let header = MessageHeader {
            channel_id: t.channel,
            sequence: t.seq,
            log_time: stamp,
            publish_time: stamp,
        };
        t.seq = t.seq.wrapping_add(1);
        t.msg.clear();
        self.out
            .write_to_known_channel(&header, &self.scratch)
            .map_err(|e| Error::io(&self.path, io::Error::other(e)))
    }

    /// Closes the last messages, writes the summary and commits the file.
    pub fn finish_mcap(mut self) -> Result<()> {
        for k in 0..self.topics.len() {
            self.close_message(k)?;
        }
        let path = self.path.clone();
        for t in &self.topics {
            if t.dropped > 0 {
                tracing::warn!(
                    "{} {}: {} special events have no {MSG_TYPE} form and were left out",
                    path.display(),
                    t.name,
                    t.dropped
                );
            }
        }
        self.out
            .finish()
            .map_err(|e| Error::io(&path, io::Error::other(e)))?;
        self.out
            .into_inner()
            .commit()
            .map_err(|e| Error::io(&path, e))
    }
}

impl<W: Sink + Seek> EventWriter for Writer<W> {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        self.write_topic(0, batch)
    }

    fn flush(&mut self) -> Result<()> {
        // A chunk is readable once it is closed; the summary only comes with `finish`.
        self.out
            .flush()
            .map_err(|e| Error::io(&self.path, io::Error::other(e)))
    }

    fn finish(self: Box<Self>) -> Result<()> {
        (*self).finish_mcap()
    }
}
