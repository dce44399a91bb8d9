//! The [`Decoder`] contract shared by the binary formats, and [`Reader`], which runs a decoder
//! over any [`Read`] in bounded memory and yields [`Packet`]s.

use std::io::Read;

use super::{DecodeError, Packet, ReadError};
use crate::event::SensorSize;

/// An incremental decoder of one recording format over raw byte chunks.
///
/// Feed the bytes in chunks of any size as they arrive ([`feed`](Self::feed)), then call
/// [`finish`](Self::finish) once. The items decoded and the first error do not depend on where
/// the chunks are cut. Items go to the end of `out`'s lists; on an error, every item decoded
/// before the faulty bytes has been appended first, and every later call returns the same error.
pub trait Decoder {
    /// Decodes `chunk` (together with whatever earlier chunks left incomplete).
    fn feed(&mut self, chunk: &[u8], out: &mut Packet) -> Result<(), DecodeError>;
    /// Ends the stream: bytes still held (a partial word or packet) are an error.
    fn finish(&mut self, out: &mut Packet) -> Result<(), DecodeError>;
    /// `true` once the header (if the format has one) has been read.
    fn header_done(&self) -> bool;
    /// The sensor size declared by the header, if it declares one (known once
    /// [`header_done`](Self::header_done)).
    fn sensor(&self) -> Option<SensorSize>;
    /// Bytes fed so far.
    fn bytes_fed(&self) -> u64;
}

impl<D: Decoder + ?Sized> Decoder for Box<D> {
    fn feed(&mut self, chunk: &[u8], out: &mut Packet) -> Result<(), DecodeError> {
        (**self).feed(chunk, out)
    }
    fn finish(&mut self, out: &mut Packet) -> Result<(), DecodeError> {
        (**self).finish(out)
    }
    fn header_done(&self) -> bool {
        (**self).header_done()
    }
    fn sensor(&self) -> Option<SensorSize> {
        (**self).sensor()
    }
    fn bytes_fed(&self) -> u64 {
        (**self).bytes_fed()
    }
}

/// Decodes `bytes` cut at `cuts` (increasing offsets), as a test or fuzz target does: returns
/// what was decoded and the first error.
pub fn decode_split<D: Decoder>(
    mut decoder: D,
    bytes: &[u8],
    cuts: &[usize],
) -> (Packet, Option<DecodeError>) {
    let mut out = Packet::new();
    let mut prev = 0;
    for &c in cuts.iter().chain(std::iter::once(&bytes.len())) {
        let c = c.clamp(prev, bytes.len());
        if let Err(e) = decoder.feed(&bytes[prev..c], &mut out) {
            return (out, Some(e));
        }
        prev = c;
    }
    let err = decoder.finish(&mut out).err();
    (out, err)
}

/// Size of the chunks a [`Reader`] reads.
pub const READ_CHUNK: usize = 256 * 1024;

/// Reads a recording from any [`Read`] through a [`Decoder`], in packets of at most
/// `packet_size` events (IMU samples, triggers and frame records travel with the events decoded
/// from the same bytes; a packet also ends when one of those lists reaches `packet_size`).
///
/// Memory is bounded: one read chunk, what the decoder holds (one AEDAT4 packet at most) and the
/// events of one chunk. On a decoding or I/O error, everything decoded before it is delivered
/// first; the error follows on the next call, and after it the reader yields nothing more.
#[derive(Debug)]
pub struct Reader<R, D> {
    source: R,
    decoder: D,
    chunk: Vec<u8>,
    pending: Packet,
    packet_size: usize,
    bytes_read: u64,
    error: Option<ReadError>,
    eof: bool,
    done: bool,
}

impl<R: Read, D: Decoder> Reader<R, D> {
    /// A reader of `source` through `decoder`, with packets of
    /// [`DEFAULT_PACKET`](super::text::DEFAULT_PACKET) events.
    pub fn new(source: R, decoder: D) -> Self {
        Reader {
            source,
            decoder,
            chunk: vec![0; READ_CHUNK],
            pending: Packet::new(),
            packet_size: super::text::DEFAULT_PACKET,
            bytes_read: 0,
            error: None,
            eof: false,
            done: false,
        }
    }

    /// Sets the number of events per packet (at least 1).
    pub fn packet_size(mut self, events: usize) -> Self {
        self.packet_size = events.max(1);
        self
    }

    /// Reads until the decoder has its header (or the stream ends or fails), so that
    /// [`sensor`](Self::sensor) is known. Items decoded meanwhile are kept for the first packet.
    pub fn read_header(&mut self) -> Result<(), ReadError> {
        while !self.decoder.header_done() && !self.eof && self.error.is_none() {
            self.fill();
        }
        match &self.error {
            // A header error is reported now; a later one waits for its packet.
            Some(_) if !self.decoder.header_done() => Err(self.error.take().expect("checked")),
            _ => Ok(()),
        }
    }

    /// The sensor size the header declares, if any.
    pub fn sensor(&self) -> Option<SensorSize> {
        self.decoder.sensor()
    }

    /// The decoder.
    pub fn decoder(&self) -> &D {
        &self.decoder
    }

    /// Bytes read from the source so far.
    pub fn bytes_read(&self) -> u64 {
        self.bytes_read
    }

    fn full(&self) -> bool {
        let p = &self.pending;
        let n = self.packet_size;
        p.events.len() >= n || p.imu.len() >= n || p.triggers.len() >= n || p.frames.len() >= n
    }

    /// Fills `out` (cleared first) with the next packet; returns `false` at the end, and for
    /// ever after an error has been returned.
    pub fn read_packet(&mut self, out: &mut Packet) -> Result<bool, ReadError> {
        out.clear();
        if self.done {
            return Ok(false);
        }
        while !self.full() && !self.eof && self.error.is_none() {
            self.fill();
        }
        if self.pending.is_empty() {
            if let Some(e) = self.error.take() {
                self.done = true;
                return Err(e);
            }
            self.done = true;
            return Ok(false);
        }
        let n = self.packet_size;
        let p = &mut self.pending;
        if p.events.len() <= n && p.imu.len() <= n && p.triggers.len() <= n && p.frames.len() <= n {
            std::mem::swap(out, p);
        } else {
            out.events.extend(p.events.drain(..p.events.len().min(n)));
            out.imu.extend(p.imu.drain(..p.imu.len().min(n)));
            out.triggers
                .extend(p.triggers.drain(..p.triggers.len().min(n)));
            out.frames.extend(p.frames.drain(..p.frames.len().min(n)));
        }
        Ok(true)
    }

    /// Reads one chunk and decodes it into `pending`.
    fn fill(&mut self) {
        match self.source.read(&mut self.chunk) {
            Ok(0) => {
                self.eof = true;
                if let Err(e) = self.decoder.finish(&mut self.pending) {
                    self.error = Some(ReadError::Decode(e));
                }
            }
            Ok(n) => {
                self.bytes_read += n as u64;
                if let Err(e) = self.decoder.feed(&self.chunk[..n], &mut self.pending) {
                    self.error = Some(ReadError::Decode(e));
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                self.error = Some(ReadError::Io {
                    offset: self.bytes_read,
                    source: e,
                });
            }
        }
    }
}

impl<R: Read, D: Decoder> Iterator for Reader<R, D> {
    type Item = Result<Packet, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let mut packet = Packet::new();
        match self.read_packet(&mut packet) {
            Ok(false) => {
                self.done = true;
                None
            }
            Ok(true) => Some(Ok(packet)),
            Err(e) => Some(Err(e)),
        }
    }
}
