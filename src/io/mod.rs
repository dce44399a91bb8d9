//! Reading and writing recordings (`std`).
//!
//! Decoders are incremental over raw byte chunks, as a file, a camera driver or a socket delivers
//! them: any split of the same byte stream decodes to the same items and the same error. Readers
//! wrap a decoder around any [`std::io::Read`], yield packets of a fixed number of items, and hold
//! at most one packet and one read chunk in memory, never the whole file.
//!
//! Bad input never panics: decoding stops with an error naming the line and byte offset (or, when
//! asked, skips and counts bad records), and every item decoded before the fault is delivered
//! first.

pub mod ecd;
pub mod text;
pub mod tracks;

use std::fmt;

pub use text::{TextError, TextErrorKind};

/// Why reading a recording stopped.
#[derive(Debug)]
#[non_exhaustive]
pub enum ReadError {
    /// The underlying reader failed after `offset` bytes had been read.
    Io {
        /// Bytes successfully read before the failure.
        offset: u64,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The bytes are not valid text records of the format.
    Text(TextError),
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReadError::Io { offset, source } => {
                write!(f, "read failed after {offset} bytes: {source}")
            }
            ReadError::Text(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for ReadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ReadError::Io { source, .. } => Some(source),
            ReadError::Text(e) => Some(e),
        }
    }
}

impl From<TextError> for ReadError {
    fn from(e: TextError) -> Self {
        ReadError::Text(e)
    }
}
