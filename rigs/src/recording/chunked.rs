//! A refillable byte window over a reader, shared by the byte-oriented readers.

use std::io::{self, Read};
use std::sync::Arc;

use super::mapped::Mapping;

/// Holds a window `buf[start..end]` of the stream; `offset` is the stream position of
/// `buf[start]`. Refilling moves the unread tail to the front and reads more, so memory stays at
/// the buffer's size however long the stream is. Switched to a [`Mapping`] of the file
/// ([`Chunked::map_rest`]), the window is the rest of the mapped file and nothing is copied.
pub(crate) struct Chunked<R> {
    inner: R,
    buf: Vec<u8>,
    map: Option<Arc<Mapping>>,
    start: usize,
    end: usize,
    offset: u64,
    eof: bool,
}

impl<R: Read> Chunked<R> {
    pub(crate) fn new(inner: R, capacity: usize) -> Self {
        Chunked {
            inner,
            buf: vec![0; capacity],
            map: None,
            start: 0,
            end: 0,
            offset: 0,
            eof: false,
        }
    }

    /// The unread bytes in the window.
    #[inline]
    pub(crate) fn window(&self) -> &[u8] {
        match &self.map {
            Some(m) => &m.bytes()[self.start..self.end],
            None => &self.buf[self.start..self.end],
        }
    }

    /// Reads the rest of the stream from `map`, a mapping of the file the stream reads, which
    /// is at its byte `offset()` now: the window becomes every mapped byte from the current
    /// offset on, and the stream ends there. Returns false, and changes nothing, if the mapping
    /// does not hold the current offset.
    pub(crate) fn map_rest(&mut self, map: Arc<Mapping>) -> bool {
        let Some(start) = self
            .offset
            .checked_sub(map.base())
            .and_then(|s| usize::try_from(s).ok())
            .filter(|&s| s <= map.bytes().len())
        else {
            return false;
        };
        self.start = start;
        self.end = map.bytes().len();
        self.map = Some(map);
        self.buf = Vec::new();
        self.eof = true;
        true
    }

    /// Stream offset of the first unread byte.
    #[inline]
    pub(crate) fn offset(&self) -> u64 {
        self.offset
    }

    /// Marks `n` bytes of the window as read.
    #[inline]
    pub(crate) fn consume(&mut self, n: usize) {
        debug_assert!(n <= self.end - self.start);
        self.start += n;
        self.offset += n as u64;
    }

    /// Reads more bytes after the window, growing the buffer if the window already fills it.
    /// Returns how many bytes were added (0 at the end of the stream).
    pub(crate) fn fill(&mut self) -> io::Result<usize> {
        if self.eof {
            return Ok(0);
        }
        if self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        if self.end == self.buf.len() {
            let grown = self.buf.len().max(4096) * 2;
            self.buf.resize(grown, 0);
        }
        loop {
            match self.inner.read(&mut self.buf[self.end..]) {
                Ok(0) => {
                    self.eof = true;
                    return Ok(0);
                }
                Ok(n) => {
                    self.end += n;
                    return Ok(n);
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
    }

    /// Fills until the window holds at least `n` bytes or the stream ends; returns whether it
    /// does.
    pub(crate) fn fill_to(&mut self, n: usize) -> io::Result<bool> {
        while self.end - self.start < n {
            if self.fill()? == 0 {
                return Ok(false);
            }
        }
        Ok(true)
    }
}
