//! [`DecodeError`]: why a binary decoder stopped, and where.

use std::fmt;

/// What is wrong with the bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum DecodeErrorKind {
    /// The stream does not start with the format's signature (AEDAT4 `#!AER-DAT4.0\r\n`).
    BadMagic,
    /// The header is longer than the decoder accepts (a bound on the memory it holds).
    HeaderTooLong {
        /// The limit, bytes.
        limit: u64,
    },
    /// A header is malformed.
    BadHeader(&'static str),
    /// The stream ended inside a word, record or packet.
    Truncated,
    /// Valid, but not something this decoder reads (a DAT record size other than 8, an unknown
    /// AEDAT4 compression, a header declaring another format).
    Unsupported(&'static str),
    /// An AEDAT4 packet larger than the decoder accepts (compressed or decompressed).
    PacketTooLarge {
        /// The packet's size, bytes.
        size: u64,
        /// The limit, bytes.
        limit: u64,
    },
    /// An AEDAT4 packet names a stream its header does not declare.
    UnknownStream(i32),
    /// Compressed data are corrupt.
    Decompress(&'static str),
    /// A flatbuffer is malformed (an offset or length points outside it, a wrong identifier).
    Flatbuffer(&'static str),
    /// A pixel coordinate outside `0..=65535` (AEDAT4 stores signed 16-bit coordinates).
    Coordinate,
}

/// A decoding failure and the byte offset, in the whole stream, of the word, record, packet or
/// header field where it was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DecodeError {
    /// Byte offset from the start of the stream.
    pub offset: u64,
    /// What is wrong.
    pub kind: DecodeErrorKind,
}

impl DecodeError {
    /// An error of `kind` at `offset`.
    pub const fn new(offset: u64, kind: DecodeErrorKind) -> Self {
        DecodeError { offset, kind }
    }
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "byte {}: ", self.offset)?;
        match self.kind {
            DecodeErrorKind::BadMagic => f.write_str("not the format's signature"),
            DecodeErrorKind::HeaderTooLong { limit } => {
                write!(f, "header longer than {limit} bytes")
            }
            DecodeErrorKind::BadHeader(what) => write!(f, "bad header: {what}"),
            DecodeErrorKind::Truncated => f.write_str("stream ends inside a record"),
            DecodeErrorKind::Unsupported(what) => write!(f, "unsupported: {what}"),
            DecodeErrorKind::PacketTooLarge { size, limit } => {
                write!(f, "packet of {size} bytes exceeds the limit of {limit}")
            }
            DecodeErrorKind::UnknownStream(id) => {
                write!(
                    f,
                    "packet of stream {id}, which the header does not declare"
                )
            }
            DecodeErrorKind::Decompress(what) => write!(f, "corrupt compressed data: {what}"),
            DecodeErrorKind::Flatbuffer(what) => write!(f, "malformed flatbuffer: {what}"),
            DecodeErrorKind::Coordinate => f.write_str("pixel coordinate outside 0..=65535"),
        }
    }
}

impl std::error::Error for DecodeError {}
