//! Reading and writing recordings (`std`).
//!
//! | format | module | reader | writer | sensor size from |
//! |---|---|---|---|---|
//! | AEDAT 4.0 (iniVation; events, IMU, triggers, frames as metadata; LZ4 / Zstd) | [`aedat4`] | [`aedat4::Aedat4Decoder`] | [`aedat4::Aedat4Writer`] | the stream's `sizeX`/`sizeY` |
//! | Prophesee RAW EVT 2.0 | [`prophesee::evt2`] | [`prophesee::Evt2Decoder`] | [`prophesee::Evt2Writer`] | `% geometry` / `% format` |
//! | Prophesee RAW EVT 3.0 | [`prophesee::evt3`] | [`prophesee::Evt3Decoder`] | [`prophesee::Evt3Writer`] | `% geometry` / `% format` |
//! | Prophesee DAT | [`prophesee::dat`] | [`prophesee::DatDecoder`] | — | `% Width` / `% Height` |
//! | CSV `t,x,y,p` (t in µs) | [`csv`] | [`csv::CsvReader`] | [`csv::CsvWriter`] | — |
//! | ECD text `t[s] x y p` | [`ecd`] | [`ecd::EcdReader`] | [`ecd::EcdWriter`] | — |
//!
//! [`open`] detects the format of a file from its first bytes (and its extension where the
//! content says nothing, as for text) and returns a [`Recording`] that yields [`Packet`]s.
//!
//! Decoders are incremental over raw byte chunks, as a file, a camera driver or a socket delivers
//! them: any split of the same byte stream decodes to the same items and the same error (see
//! [`Decoder`]). Readers wrap a decoder around any [`std::io::Read`], yield packets of a bounded
//! number of items, and hold at most one read chunk, one AEDAT4 packet and one output packet in
//! memory, never the whole file.
//!
//! Bad input never panics: decoding stops with an error naming the byte offset (and line, for
//! text; or, when asked, text readers skip and count bad records), and every item decoded before
//! the fault is delivered first.

pub mod aedat4;
pub mod csv;
mod decoder;
pub mod ecd;
mod error;
mod format;
mod packet;
pub mod prophesee;
pub mod text;

use std::fmt;

pub use decoder::{Decoder, READ_CHUNK, Reader, decode_split};
pub use error::{DecodeError, DecodeErrorKind};
pub use format::{Format, OpenError, Recording, detect, open};
pub use packet::{FrameInfo, Packet, Trigger, TriggerSource};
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
    /// The bytes are not a valid binary stream of the format.
    Decode(DecodeError),
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReadError::Io { offset, source } => {
                write!(f, "read failed after {offset} bytes: {source}")
            }
            ReadError::Text(e) => e.fmt(f),
            ReadError::Decode(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for ReadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ReadError::Io { source, .. } => Some(source),
            ReadError::Text(e) => Some(e),
            ReadError::Decode(e) => Some(e),
        }
    }
}

impl From<TextError> for ReadError {
    fn from(e: TextError) -> Self {
        ReadError::Text(e)
    }
}

impl From<DecodeError> for ReadError {
    fn from(e: DecodeError) -> Self {
        ReadError::Decode(e)
    }
}
