//! Prophesee `.raw` recordings: a `%` header (see [`super::prophesee`]) naming the encoding,
//! then EVT 2.0 ([`super::evt2`]) or EVT 3.0 ([`super::evt3`]) words to the end of the file.

use std::io::Read;
use std::path::{Path, PathBuf};

use super::chunked::Chunked;
use super::prophesee::{self, Encoding, Header};
use super::{Format, StreamInfo, evt2, evt3};
use crate::error::{Error, Result};
use crate::event::EventBatch;

const CHUNK: usize = 1 << 20;

enum Words {
    Evt2(evt2::Decoder),
    Evt3(evt3::Decoder),
}

/// Streaming `.raw` reader.
pub struct Reader<R> {
    src: Chunked<R>,
    path: PathBuf,
    info: StreamInfo,
    header: Header,
    words: Words,
}

impl<R: Read + Send> Reader<R> {
    /// Parses the header of `inner`; `path` names the file in errors. A header without an
    /// encoding is read as `default` (when given) or refused.
    pub fn new(inner: R, path: &Path, default: Option<Encoding>) -> Result<Self> {
        let mut src = Chunked::new(inner, CHUNK);
        let header = prophesee::read_header(&mut src, path)?;
        let encoding = match header.encoding().or(default) {
            Some(e) => e,
            None => {
                return Err(Error::UnknownFormat {
                    path: path.into(),
                    reason: format!(
                        "the '%' header (bytes 0..{}) has no '% evt' or '% format' line: give \
                         the encoding (evt2 or evt3)",
                        header.len
                    ),
                });
            }
        };
        let geometry = header.geometry();
        let (words, format) = match encoding {
            Encoding::Evt2 => (Words::Evt2(evt2::Decoder::new(geometry)), Format::Evt2),
            Encoding::Evt3 => (Words::Evt3(evt3::Decoder::new(geometry)), Format::Evt3),
            Encoding::Evt21 => {
                return Err(Error::Unsupported {
                    path: path.into(),
                    what: format!(
                        "the EVT 2.1 encoding (named in the '%' header, bytes 0..{})",
                        header.len
                    ),
                });
            }
        };
        Ok(Reader {
            src,
            path: path.into(),
            info: StreamInfo {
                format,
                source: header.source(),
                geometry,
            },
            header,
            words,
        })
    }

    /// The parsed header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// CD events dropped because they came before the first time word or lie outside the
    /// sensor.
    pub fn dropped(&self) -> u64 {
        match &self.words {
            Words::Evt2(d) => d.dropped(),
            Words::Evt3(d) => d.dropped(),
        }
    }

    fn word_len(&self) -> usize {
        match self.words {
            Words::Evt2(_) => 4,
            Words::Evt3(_) => 2,
        }
    }
}

filling_reader!(r => r.src.offset(); mapped: src);

impl<R: Read + Send> Reader<R> {
    /// Appends words' events to `batch` until it holds `max` events or the stream ends.
    fn fill(&mut self, batch: &mut EventBatch, max: usize) -> Result<()> {
        let wl = self.word_len();
        while batch.events.len() < max {
            if self.src.window().len() < wl {
                if self.src.fill().map_err(|e| Error::io(&self.path, e))? == 0 {
                    let left = self.src.window().len();
                    if left > 0 {
                        return Err(Error::corrupt(
                            &self.path,
                            self.src.offset(),
                            format!("truncated word: {left} trailing bytes, a word is {wl}"),
                        ));
                    }
                    break;
                }
                continue;
            }
            let window = self.src.window();
            let r = match &mut self.words {
                Words::Evt2(d) => d.decode(window, batch, max),
                Words::Evt3(d) => d.decode(window, batch, max),
            };
            match r {
                Ok(n) => self.src.consume(n),
                Err((at, reason)) => {
                    return Err(Error::corrupt(
                        &self.path,
                        self.src.offset() + at as u64,
                        reason,
                    ));
                }
            }
        }
        Ok(())
    }
}
