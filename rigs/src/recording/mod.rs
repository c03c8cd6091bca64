//! Recording readers and writers: AEDAT 2.0 (jAER), AEDAT 4.0 (DV) and the Event Camera
//! Dataset's text format.
//!
//! Readers stream: they hold one chunk of the file at a time, so memory stays constant on
//! arbitrarily long recordings, and they fill a caller's [`EventBatch`] in place. [`open`]
//! recognises a file by its magic bytes (the extension is only a fallback) and returns a boxed
//! [`EventReader`]; [`create`] makes a writer that replaces its output atomically when
//! [`EventWriter::finish`] is called.

pub mod aedat2;
pub mod aedat4;
mod aedat4_fb;
mod atomic;
mod chunked;
pub mod text;

pub use atomic::{AtomicDir, AtomicFile, TempPath, remove_temporaries};

use std::fmt;
use std::fs::File;
use std::io::{self, Read, Write};
use std::path::Path;

use crate::error::{Error, Result};
use crate::event::EventBatch;

/// A recording file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Format {
    /// jAER's AEDAT 2.0: big-endian int32 address and timestamp per event.
    Aedat2,
    /// DV's AEDAT 4.0: compressed FlatBuffer packets.
    Aedat4,
    /// The Event Camera Dataset text format: `t x y p` per line, t in seconds.
    Text,
}

impl Format {
    /// The format's name as the CLI spells it.
    pub const fn name(self) -> &'static str {
        match self {
            Format::Aedat2 => "aedat2",
            Format::Aedat4 => "aedat4",
            Format::Text => "txt",
        }
    }

    /// Parses a CLI name (`aedat2`, `aedat`, `aedat4`, `txt`, `text`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name.to_ascii_lowercase().as_str() {
            "aedat2" | "aedat" | "aedat2.0" => Some(Format::Aedat2),
            "aedat4" | "aedat4.0" => Some(Format::Aedat4),
            "txt" | "text" => Some(Format::Text),
            _ => None,
        }
    }

    /// The format an extension suggests (`.aedat`, `.aedat2`, `.aedat4`, `.txt`).
    pub fn from_extension(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "aedat" | "aedat2" => Some(Format::Aedat2),
            "aedat4" => Some(Format::Aedat4),
            "txt" => Some(Format::Text),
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
    text::looks_like_text(head).then_some(Format::Text)
}

/// Recognises the format of the file at `path`: magic bytes first, then the extension.
pub fn detect(path: &Path) -> Result<Format> {
    let mut head = [0u8; 512];
    let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
    let n = read_up_to(&mut file, &mut head).map_err(|e| Error::io(path, e))?;
    let head = &head[..n];
    if let Some(f) = detect_bytes(head) {
        return Ok(f);
    }
    if head.starts_with(b"#!AER-DAT") {
        let line: String = head
            .iter()
            .take_while(|&&b| b != b'\r' && b != b'\n')
            .map(|&b| b as char)
            .collect();
        return Err(Error::Unsupported {
            path: path.into(),
            what: format!("the format '{}'", line.trim_start_matches("#!")),
        });
    }
    if let Some(f) = Format::from_extension(path) {
        return Ok(f);
    }
    Err(Error::UnknownFormat {
        path: path.into(),
        reason: if n == 0 {
            "the file is empty".into()
        } else {
            "no AEDAT magic, not 't x y p' text, and no known extension".into()
        },
    })
}

/// Opens the recording at `path`, recognising its format with [`detect`].
pub fn open(path: &Path) -> Result<Box<dyn EventReader>> {
    open_as(path, detect(path)?)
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
}

/// Opens the recording at `path` with `options`.
pub fn open_with(path: &Path, options: &OpenOptions) -> Result<Box<dyn EventReader>> {
    let format = match options.format {
        Some(f) => f,
        None => detect(path)?,
    };
    if options.stream.is_some() && format != Format::Aedat4 {
        return Err(Error::Unsupported {
            path: path.into(),
            what: format!("choosing a stream in a {format} file (only AEDAT 4 has streams)"),
        });
    }
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    Ok(match format {
        Format::Aedat2 => Box::new(aedat2::Reader::new(file, path)?),
        Format::Aedat4 => Box::new(aedat4::Reader::new(file, path, options.stream)?),
        Format::Text => Box::new(text::Reader::new(file, path)?),
    })
}

/// Options for [`create`].
#[derive(Clone, Debug, Default)]
pub struct WriteOptions {
    /// Source name written into the file's header (AEDAT).
    pub source: Option<String>,
    /// Array size written into the file's header (AEDAT 4).
    pub geometry: Option<Geometry>,
}

/// Creates a writer for `format` that replaces `path` atomically on
/// [`EventWriter::finish`]; dropped unfinished, it leaves `path` untouched.
pub fn create(path: &Path, format: Format, options: &WriteOptions) -> Result<Box<dyn EventWriter>> {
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
