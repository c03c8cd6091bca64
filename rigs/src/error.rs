//! The error type of evade-rigs.
//!
//! Every error that comes from user input names where it happened: the file, and for a bad byte
//! stream the byte offset, so that a corrupt recording can be found with a hex editor.

use std::io;
use std::path::PathBuf;

/// Errors from recordings, rig files and the DVS128 driver.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Reading or writing a file failed.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said (in the message, so not also a `source`).
        cause: io::Error,
    },
    /// A recording's bytes are not what its format allows.
    #[error("{}: at byte {offset}: {reason}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Byte offset in the file where the problem starts.
        offset: u64,
        /// What is wrong there.
        reason: String,
    },
    /// A line of a text recording does not parse.
    #[error("{}: line {line} (byte {offset}): {reason}", path.display())]
    BadLine {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// Byte offset of the line's start.
        offset: u64,
        /// What is wrong with it.
        reason: String,
    },
    /// The file's format could not be recognised.
    #[error("{}: unrecognised recording format: {reason}", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// What was seen instead.
        reason: String,
    },
    /// The format is recognised but this part of it is not supported.
    #[error("{}: {what} is not supported", path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What is not supported.
        what: String,
    },
    /// An event cannot be written in the chosen format.
    #[error("{}: event {index}: {reason}", path.display())]
    Unwritable {
        /// The output file.
        path: PathBuf,
        /// 0-based index of the event in the stream.
        index: u64,
        /// Why it does not fit.
        reason: String,
    },
    /// A YAML file (rig, board, biases) is malformed or holds an impossible value.
    #[error("{}: {reason}", path.display())]
    Config {
        /// The file.
        path: PathBuf,
        /// The key and what is wrong with it.
        reason: String,
    },
    /// A USB operation on a DVS128 failed.
    #[error(transparent)]
    Usb(#[from] crate::dvs128::UsbError),
}

impl Error {
    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: io::Error) -> Self {
        Error::Io {
            path: path.into(),
            cause: source,
        }
    }

    /// An [`Error::Corrupt`] for `path` at `offset`.
    pub fn corrupt(path: impl Into<PathBuf>, offset: u64, reason: impl Into<String>) -> Self {
        Error::Corrupt {
            path: path.into(),
            offset,
            reason: reason.into(),
        }
    }
}

impl From<Error> for io::Error {
    fn from(e: Error) -> Self {
        match e {
            Error::Io { cause, .. } => cause,
            other => io::Error::new(io::ErrorKind::InvalidData, other),
        }
    }
}

/// Shorthand for results in this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
