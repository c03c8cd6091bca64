//! Recording readers and writers: AEDAT 2.0 (jAER), AEDAT 4.0 (DV), the Event Camera
//! Dataset's text format, Prophesee `.raw` (EVT 2.0, EVT 3.0) and `.dat` (DAT v2), ROS 1
//! bags and ROS 2 MCAP files (`dvs_msgs/EventArray`, `event_camera_msgs/EventPacket`).
//!
//! Readers stream: they hold one chunk of the file at a time, so memory stays constant on
//! arbitrarily long recordings, and they fill a caller's [`EventBatch`] in place. [`open`]
//! recognises a file by its magic bytes (the extension is only a fallback) and returns a boxed
//! [`EventReader`]. It reads its input once, peeking at the first bytes in its own buffer, so
//! pipes, FIFOs and `-` (standard input) work for every format but ROS bags and MCAP files
//! (which list their topics first). A path `rec.bag#/dvs/left/events` (or
//! `rec.mcap#/dvs/left/events`) names one topic. [`create`] makes a writer that replaces its output atomically when
//! [`EventWriter::finish`] is called.

/// [`EventReader`] for a streaming `Reader<R>` that appends events to a batch with
/// `fn fill(&mut self, batch: &mut EventBatch, max: usize) -> Result<()>` and keeps its
/// `info: StreamInfo`; `position` is the byte offset the expression gives for `$r` (the
/// reader). `read_batch` fills up to [`EventBatch::DEFAULT_CAPACITY`], `read_all` to the end.
/// With `; mapped: field` the reader's `Chunked` source in that field can be switched to a
/// mapping of the file ([`bulk::Bulk`]).
macro_rules! filling_reader {
    ($r:ident => $position:expr; mapped: $src:ident) => {
        filling_reader!(@reader $r => $position);
        impl<R: std::io::Read + Send> $crate::recording::bulk::Bulk for Reader<R> {
            fn takes_map(&self) -> bool {
                true
            }

            fn map_rest(
                &mut self,
                map: std::sync::Arc<$crate::recording::mapped::Mapping>,
            ) -> bool {
                self.$src.map_rest(map)
            }
        }
    };
    ($r:ident => $position:expr) => {
        filling_reader!(@reader $r => $position);
        impl<R: std::io::Read + Send> $crate::recording::bulk::Bulk for Reader<R> {}
    };
    (@reader $r:ident => $position:expr) => {
        impl<R: std::io::Read + Send> $crate::recording::EventReader for Reader<R> {
            fn info(&self) -> &$crate::recording::StreamInfo {
                &self.info
            }

            fn read_batch(
                &mut self,
                batch: &mut $crate::event::EventBatch,
            ) -> $crate::error::Result<bool> {
                batch.clear();
                self.fill(batch, $crate::event::EventBatch::DEFAULT_CAPACITY)?;
                Ok(!batch.is_empty())
            }

            fn read_all(
                &mut self,
                out: &mut $crate::event::EventBatch,
            ) -> $crate::error::Result<()> {
                self.fill(out, usize::MAX)
            }

            fn position(&self) -> u64 {
                let $r = self;
                $position
            }
        }
    };
}

pub mod aedat2;
pub mod aedat4;
mod aedat4_fb;
mod atomic;
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;
pub mod bag;
pub(crate) mod bulk;
mod chunked;
pub mod dat;
pub mod evt2;
pub mod evt3;
mod lz4frame;
pub(crate) mod mapped;
pub mod mcap;
mod pending;
pub mod prophesee;
pub mod raw;
pub mod rosmsg;
pub mod text;

pub use atomic::{
    AtomicDir, AtomicFile, TempPath, remove_temporaries, remove_temporaries_and_exit,
};

use std::fmt;
use std::fs::File;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use crate::error::{Error, Result};
use crate::event::EventBatch;

/// The default limit on one decompressed unit of a recording: an AEDAT 4 packet, a ROS bag
/// chunk, or an MCAP chunk or record. DV writes packets of tens of KiB and rosbag chunks of 768 KiB; 64 MiB holds four
/// million events, so only a decompression bomb (or an unusual writer) exceeds it.
pub const DEFAULT_MAX_UNPACKED: usize = 64 << 20;

/// The process-wide limit readers start with (see [`set_max_unpacked`]).
static MAX_UNPACKED: AtomicUsize = AtomicUsize::new(DEFAULT_MAX_UNPACKED);

/// Sets the limit, in bytes, on one decompressed AEDAT 4 packet, ROS bag chunk or MCAP chunk
/// or record, for every
/// reader opened afterwards in this process (default [`DEFAULT_MAX_UNPACKED`]). A unit that
/// declares or unpacks to more is an error naming the file and byte offset; memory stays
/// proportional to this limit whatever the file says. evade's `--max-unpacked-mib` sets it.
pub fn set_max_unpacked(bytes: usize) {
    MAX_UNPACKED.store(bytes, Ordering::Relaxed);
}

/// The limit readers opened now start with (see [`set_max_unpacked`]).
pub fn max_unpacked() -> usize {
    MAX_UNPACKED.load(Ordering::Relaxed)
}

/// The clock of the events of `event_camera_msgs/EventPacket` messages (ROS bags and MCAP),
/// as the event-camera drivers define it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PacketTime {
    /// Sensor time: `time_base + dt` for `mono` and `trigger`, the decoded EVT time for `evt2`
    /// and `evt3` (whose `time_base` is undefined). Each camera keeps its own clock.
    #[default]
    Sensor,
    /// ROS time: the topic's first header stamp, the ROS time of its first packet's start
    /// (its `time_base` for mono and trigger, its first event or trigger for EVT), anchors the
    /// sensor clock; later stamps carry the transport's jitter and are not used.
    Ros,
}

static PACKET_TIME_ROS: AtomicBool = AtomicBool::new(false);

/// Sets the clock of `EventPacket` events for every ROS bag and MCAP reader opened afterwards
/// in this process (default [`PacketTime::Sensor`]). evade's `--packet-time` sets it.
pub fn set_packet_time(time: PacketTime) {
    PACKET_TIME_ROS.store(time == PacketTime::Ros, Ordering::Relaxed);
}

/// The clock readers opened now give `EventPacket` events (see [`set_packet_time`]).
pub fn packet_time() -> PacketTime {
    if PACKET_TIME_ROS.load(Ordering::Relaxed) {
        PacketTime::Ros
    } else {
        PacketTime::Sensor
    }
}

/// A recording file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// jAER's AEDAT 2.0: big-endian int32 address and timestamp per event.
    Aedat2,
    /// DV's AEDAT 4.0: compressed FlatBuffer packets.
    Aedat4,
    /// The Event Camera Dataset text format: `t x y p` per line, t in seconds.
    Text,
    /// Prophesee `.raw` with EVT 2.0 words.
    Evt2,
    /// Prophesee `.raw` with EVT 3.0 words.
    Evt3,
    /// Prophesee DAT v2 `.dat`.
    Dat,
    /// A ROS 1 bag with `dvs_msgs/EventArray` or `event_camera_msgs/EventPacket` messages.
    Bag,
    /// An MCAP file (a ROS 2 bag) with `dvs_msgs/msg/EventArray` or
    /// `event_camera_msgs/msg/EventPacket` messages.
    Mcap,
}

impl Format {
    /// The format's name as the CLI spells it.
    pub const fn name(self) -> &'static str {
        match self {
            Format::Aedat2 => "aedat2",
            Format::Aedat4 => "aedat4",
            Format::Text => "txt",
            Format::Evt2 => "evt2",
            Format::Evt3 => "evt3",
            Format::Dat => "dat",
            Format::Bag => "bag",
            Format::Mcap => "mcap",
        }
    }

    /// The extension a file of this format gets.
    pub const fn extension(self) -> &'static str {
        match self {
            Format::Aedat2 => "aedat",
            Format::Aedat4 => "aedat4",
            Format::Text => "txt",
            Format::Evt2 | Format::Evt3 => "raw",
            Format::Dat => "dat",
            Format::Bag => "bag",
            Format::Mcap => "mcap",
        }
    }

    /// Every format, in the order the CLI lists them.
    pub const ALL: [Format; 8] = [
        Format::Aedat2,
        Format::Aedat4,
        Format::Text,
        Format::Evt2,
        Format::Evt3,
        Format::Dat,
        Format::Bag,
        Format::Mcap,
    ];

    /// Parses a CLI name (`aedat2`, `aedat`, `aedat4`, `txt`, `text`, `evt2`, `evt3`, `raw`
    /// (EVT 3.0), `dat`, `bag`, `mcap`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name.to_ascii_lowercase().as_str() {
            "aedat2" | "aedat" | "aedat2.0" => Some(Format::Aedat2),
            "aedat4" | "aedat4.0" => Some(Format::Aedat4),
            "txt" | "text" => Some(Format::Text),
            "evt2" | "evt2.0" => Some(Format::Evt2),
            "evt3" | "evt3.0" | "raw" => Some(Format::Evt3),
            "dat" => Some(Format::Dat),
            "bag" | "rosbag" => Some(Format::Bag),
            "mcap" => Some(Format::Mcap),
            _ => None,
        }
    }

    /// The format an extension suggests (`.aedat`, `.aedat2`, `.aedat4`, `.txt`, `.raw`
    /// (EVT 3.0, for writing), `.dat`, `.bag`, `.mcap`).
    pub fn from_extension(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "aedat" | "aedat2" => Some(Format::Aedat2),
            "aedat4" => Some(Format::Aedat4),
            "txt" => Some(Format::Text),
            "raw" => Some(Format::Evt3),
            "dat" => Some(Format::Dat),
            "bag" => Some(Format::Bag),
            "mcap" => Some(Format::Mcap),
            _ => None,
        }
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The pixel array a recording comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Geometry {
    /// Columns.
    pub width: u16,
    /// Rows.
    pub height: u16,
}

impl Geometry {
    /// The DVS128's 128 x 128 array.
    pub const DVS128: Geometry = Geometry {
        width: 128,
        height: 128,
    };

    /// Whether pixel `(x, y)` lies inside the array.
    pub fn contains(&self, x: u16, y: u16) -> bool {
        x < self.width && y < self.height
    }

    /// The index in `events` of the first event outside the array, if any.
    pub fn first_outside(&self, events: &[crate::event::Event]) -> Option<usize> {
        events.iter().position(|e| !self.contains(e.x, e.y))
    }
}

/// What a reader knows about its recording before reading events.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StreamInfo {
    /// The file format.
    pub format: Format,
    /// Sensor or source name from the file (`DVS128`, `DAVIS240C`, `DVS128_0279`, ...), if any.
    pub source: Option<String>,
    /// Array size, when the file says it (text files do not).
    pub geometry: Option<Geometry>,
}

/// A streaming source of events.
pub trait EventReader: Send {
    /// What the recording says about itself.
    fn info(&self) -> &StreamInfo;

    /// Clears `batch` and fills it with the next events, about [`EventBatch::DEFAULT_CAPACITY`]
    /// pixel events at most. Returns `Ok(false)` once the recording is exhausted (then the batch
    /// is empty).
    fn read_batch(&mut self, batch: &mut EventBatch) -> Result<bool>;

    /// Appends every remaining event to `out` (pixel events to `out.events`, special events to
    /// `out.specials`) without clearing it: the whole recording decoded into memory. The byte
    /// readers decode straight into `out` rather than batch by batch; memory beyond `out` stays
    /// bounded as in [`EventReader::read_batch`], which this gives the same events as.
    fn read_all(&mut self, out: &mut EventBatch) -> Result<()> {
        let mut batch = EventBatch::default();
        while self.read_batch(&mut batch)? {
            bulk::reserve(&mut out.events, batch.events.len());
            out.events.extend_from_slice(&batch.events);
            out.specials.extend_from_slice(&batch.specials);
        }
        Ok(())
    }

    /// Bytes consumed so far, for progress reporting.
    fn position(&self) -> u64;
}

/// A sink for events.
pub trait EventWriter {
    /// Appends every event of `batch` (pixel and special events, merged by timestamp where
    /// the format interleaves them).
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()>;

    /// Pushes buffered bytes to the file so that everything written so far is readable.
    fn flush(&mut self) -> Result<()>;

    /// Flushes and closes the output; an atomic output is renamed into place here.
    fn finish(self: Box<Self>) -> Result<()>;
}

/// How many bytes format detection peeks at.
const PEEK: usize = 4096;

/// Recognises a recording's format from its first bytes, or `None`.
pub fn detect_bytes(head: &[u8]) -> Option<Format> {
    if head.starts_with(b"#!AER-DAT4") {
        return Some(Format::Aedat4);
    }
    if head.starts_with(b"#!AER-DAT2") || head.starts_with(b"#!AER-DAT1") {
        return Some(Format::Aedat2);
    }
    if head.starts_with(b"#!AER-DAT") {
        return None;
    }
    if head.starts_with(b"#ROSBAG V2.0\n") {
        return Some(Format::Bag);
    }
    if head.starts_with(mcap::MAGIC) {
        return Some(Format::Mcap);
    }
    match prophesee::sniff(head) {
        Some(Some(prophesee::Encoding::Evt2)) => return Some(Format::Evt2),
        Some(Some(prophesee::Encoding::Evt3)) => return Some(Format::Evt3),
        Some(Some(prophesee::Encoding::Evt21)) => return None,
        Some(None) => return Some(Format::Dat),
        None => {}
    }
    text::looks_like_text(head).then_some(Format::Text)
}

/// The format of a stream whose first bytes are `head`: magic bytes first, then the
/// extension of `path`.
fn detect_head(head: &[u8], path: &Path) -> Result<Format> {
    if let Some(f) = detect_bytes(head) {
        // A `%` header without an encoding is DAT, unless the file is called `.raw`.
        if f == Format::Dat && Format::from_extension(path) == Some(Format::Evt3) {
            return Err(Error::UnknownFormat {
                path: path.into(),
                reason: "a .raw file whose '%' header has no '% evt' or '% format' line: \
                         give the encoding (--format evt2 or evt3)"
                    .into(),
            });
        }
        return Ok(f);
    }
    let first_line = || -> String {
        head.iter()
            .take_while(|&&b| b != b'\r' && b != b'\n')
            .take(80)
            .map(|&b| b as char)
            .collect()
    };
    if head.starts_with(b"#!AER-DAT") {
        return Err(Error::Unsupported {
            path: path.into(),
            what: format!("the format '{}'", first_line().trim_start_matches("#!")),
        });
    }
    if head.starts_with(b"#ROSBAG") {
        return Err(Error::Unsupported {
            path: path.into(),
            what: format!("the bag version '{}' (only V2.0 is read)", first_line()),
        });
    }
    if prophesee::sniff(head) == Some(Some(prophesee::Encoding::Evt21)) {
        return Err(Error::Unsupported {
            path: path.into(),
            what: "the EVT 2.1 encoding".into(),
        });
    }
    match Format::from_extension(path) {
        // `.raw` and `.dat` files start with a `%` header; without one they are not read.
        Some(Format::Evt3) | Some(Format::Dat) | None => Err(Error::UnknownFormat {
            path: path.into(),
            reason: if head.is_empty() {
                "the file is empty".into()
            } else {
                "no AEDAT, ROS bag, MCAP or Prophesee '%' header, not 't x y p' text, and no known \
                 extension"
                    .into()
            },
        }),
        Some(f) => Ok(f),
    }
}

/// Recognises the format of the file at `path` (a topic suffix `#/topic` is ignored).
pub fn detect(path: &Path) -> Result<Format> {
    let (file, _) = split_topic(path);
    let mut input = Input::open(&file)?;
    let mut head = vec![0u8; PEEK];
    let n = read_up_to(&mut input, &mut head).map_err(|e| Error::io(&file, e))?;
    detect_head(&head[..n], &file)
}

/// Splits `rec.bag#/topic` (or `rec.mcap#/topic`) into the file and the topic. A path that exists as it is is not
/// split, so a file name may hold a `#`.
pub fn split_topic(path: &Path) -> (PathBuf, Option<String>) {
    if path.exists() {
        return (path.into(), None);
    }
    let s = path.to_string_lossy();
    match s.rsplit_once('#') {
        Some((file, topic)) if !file.is_empty() && !topic.is_empty() => {
            (PathBuf::from(file), Some(topic.to_string()))
        }
        _ => (path.into(), None),
    }
}

/// A recording's byte source: a file, or standard input for `-`.
enum Input {
    File(File),
    Stdin(io::Stdin),
}

impl Input {
    fn open(path: &Path) -> Result<Self> {
        if path.as_os_str() == "-" {
            return Ok(Input::Stdin(io::stdin()));
        }
        File::open(path)
            .map(Input::File)
            .map_err(|e| Error::io(path, e))
    }
}

impl Read for Input {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self {
            Input::File(f) => f.read(buf),
            Input::Stdin(s) => s.read(buf),
        }
    }
}

/// The first bytes of a stream, read for detection, followed by the rest of it: the stream
/// is read once, so it may be a pipe.
type Peeked = io::Chain<io::Cursor<Vec<u8>>, Input>;

/// Opens the recording at `path`, recognising its format from its first bytes.
pub fn open(path: &Path) -> Result<Box<dyn EventReader>> {
    open_with(path, &OpenOptions::default())
}

/// Opens the recording at `path` as `format`.
pub fn open_as(path: &Path, format: Format) -> Result<Box<dyn EventReader>> {
    open_with(
        path,
        &OpenOptions {
            format: Some(format),
            ..OpenOptions::default()
        },
    )
}

/// Options for [`open_with`].
#[derive(Clone, Debug, Default)]
pub struct OpenOptions {
    /// The format; `None` detects it.
    pub format: Option<Format>,
    /// For AEDAT 4: the event stream's id; `None` takes the first `EVTS` stream.
    pub stream: Option<i32>,
    /// For a ROS bag or MCAP file: the topic; `None` takes the one in the path
    /// (`rec.bag#/topic`) or the file's only event topic.
    pub topic: Option<String>,
    /// The limit on one decompressed AEDAT 4 packet, bag chunk or MCAP chunk, bytes; `None` takes the
    /// process-wide [`max_unpacked`].
    pub max_unpacked: Option<usize>,
}

/// Opens the recording at `path` (a file, `-` for standard input, `rec.bag#/topic` or
/// `rec.mcap#/topic`) with
/// `options`.
pub fn open_with(path: &Path, options: &OpenOptions) -> Result<Box<dyn EventReader>> {
    let (file, path_topic) = split_topic(path);
    let path = file.as_path();
    let topic = options.topic.clone().or(path_topic);
    let mut input = Input::open(path)?;
    let mut head = vec![0u8; PEEK];
    let n = read_up_to(&mut input, &mut head).map_err(|e| Error::io(path, e))?;
    head.truncate(n);
    let format = match options.format {
        Some(f) => f,
        None => detect_head(&head, path)?,
    };
    if options.stream.is_some() && format != Format::Aedat4 {
        return Err(Error::Unsupported {
            path: path.into(),
            what: format!("choosing a stream in a {format} file (only AEDAT 4 has streams)"),
        });
    }
    if topic.is_some() && !matches!(format, Format::Bag | Format::Mcap) {
        return Err(Error::Unsupported {
            path: path.into(),
            what: format!(
                "choosing a topic in a {format} file (only ROS bags and MCAP files have topics)"
            ),
        });
    }
    // A regular file's own second handle, for the mapping that `read_all` reads through.
    let file = match &input {
        Input::File(f) => f
            .metadata()
            .ok()
            .filter(|m| m.is_file())
            .and_then(|m| Some((f.try_clone().ok()?, m.len()))),
        Input::Stdin(_) => None,
    };
    let reader = open_format(format, input, head, path, topic.as_deref(), options)?;
    Ok(match file {
        Some((file, len)) => Box::new(bulk::Presized::new(reader, file, path.into(), len, format)),
        None => reader,
    })
}

/// [`open_with`]'s reader for `format`, reading `head` and then the rest of `input`.
fn open_format(
    format: Format,
    input: Input,
    head: Vec<u8>,
    path: &Path,
    topic: Option<&str>,
    options: &OpenOptions,
) -> Result<Box<dyn bulk::Bulk>> {
    let limit = options.max_unpacked.unwrap_or_else(max_unpacked);
    if format == Format::Bag && matches!(input, Input::File(_)) {
        drop(input);
        return Ok(Box::new(bag::Reader::open_limited(path, topic, limit)?));
    }
    if format == Format::Mcap && matches!(input, Input::File(_)) {
        drop(input);
        return Ok(Box::new(mcap::Reader::open_limited(path, topic, limit)?));
    }
    let src: Peeked = io::Cursor::new(head).chain(input);
    Ok(match format {
        Format::Aedat2 => Box::new(aedat2::Reader::new(src, path)?),
        Format::Aedat4 => {
            let mut r = aedat4::Reader::new(src, path, options.stream)?;
            r.set_max_unpacked(limit);
            Box::new(r)
        }
        Format::Text => Box::new(text::Reader::new(src, path)?),
        Format::Evt2 => Box::new(raw::Reader::new(
            src,
            path,
            Some(prophesee::Encoding::Evt2),
        )?),
        Format::Evt3 => Box::new(raw::Reader::new(
            src,
            path,
            Some(prophesee::Encoding::Evt3),
        )?),
        Format::Dat => Box::new(dat::Reader::new(src, path)?),
        Format::Bag => {
            return Err(Error::Unsupported {
                path: path.into(),
                what: "reading a ROS bag from standard input (a bag is indexed; give a file)"
                    .into(),
            });
        }
        Format::Mcap => {
            return Err(Error::Unsupported {
                path: path.into(),
                what: "reading an MCAP file from standard input (its topics are listed first; give a file)"
                    .into(),
            });
        }
    })
}

/// Options for [`create`].
#[derive(Clone, Debug, Default)]
pub struct WriteOptions {
    /// Source name written into the file's header (AEDAT, EVT).
    pub source: Option<String>,
    /// Array size written into the file's header (AEDAT 4, EVT, DAT, bag and MCAP messages).
    pub geometry: Option<Geometry>,
}

/// Creates a writer for `format` that replaces `path` atomically on
/// [`EventWriter::finish`]; dropped unfinished, it leaves `path` untouched. A bag's (or MCAP
/// file's) topic is given as `out.bag#/dvs/left/events` (default `/dvs/events`).
pub fn create(path: &Path, format: Format, options: &WriteOptions) -> Result<Box<dyn EventWriter>> {
    if matches!(format, Format::Bag | Format::Mcap) {
        let s = path.to_string_lossy();
        let (file, topic) = match s.rsplit_once("#/") {
            Some((file, topic)) if !file.is_empty() => (PathBuf::from(file), format!("/{topic}")),
            _ => (path.to_path_buf(), "/dvs/events".to_string()),
        };
        let out = AtomicFile::create(&file)?;
        if format == Format::Mcap {
            return Ok(Box::new(mcap::Writer::new(
                out,
                &file,
                &[topic.as_str()],
                options,
            )?));
        }
        return Ok(Box::new(bag::Writer::new(
            out,
            &file,
            &[topic.as_str()],
            options,
        )?));
    }
    let file = AtomicFile::create(path)?;
    Ok(match format {
        Format::Aedat2 => Box::new(aedat2::Writer::new(file, path, options)?),
        Format::Aedat4 => Box::new(aedat4::Writer::new(
            file,
            path,
            options,
            aedat4::Compression::Lz4,
        )?),
        Format::Text => Box::new(text::Writer::new(file, path)),
        Format::Evt2 => Box::new(evt2::Writer::new(file, path, options)?),
        Format::Evt3 => Box::new(evt3::Writer::new(file, path, options)?),
        Format::Dat => Box::new(dat::Writer::new(file, path, options)?),
        Format::Bag => Box::new(bag::Writer::new(file, path, &["/dvs/events"], options)?),
        Format::Mcap => Box::new(mcap::Writer::new(file, path, &["/dvs/events"], options)?),
    })
}

/// Something a writer can close: a plain file or an [`AtomicFile`].
pub trait Sink: Write {
    /// Flushes and closes; an atomic file is renamed into place.
    fn commit(self) -> io::Result<()>;
}

impl Sink for File {
    fn commit(self) -> io::Result<()> {
        self.sync_all()
    }
}

impl Sink for Vec<u8> {
    fn commit(self) -> io::Result<()> {
        Ok(())
    }
}

/// Reads until `buf` is full or the reader is exhausted; returns the bytes read.
pub(crate) fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}
