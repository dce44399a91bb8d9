//! [`Aedat4Decoder`]: AEDAT 4.0 over raw byte chunks.

use std::io::Read;

use nalgebra::Vector3;

use super::description::{StreamInfo, parse_streams};
use super::flatbuf::{Fb, FbError, Table};
use super::{Compression, G, MAGIC, MAX_HEADER, MAX_PACKET};
use crate::event::{Event, ImuSample, SensorSize, Timestamp};
use crate::io::{DecodeError, DecodeErrorKind, Decoder, FrameInfo, Packet, Trigger, TriggerSource};

/// What a stream's packets hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Events,
    Imu,
    Triggers,
    Frames,
    Other,
}

/// The file header: compression, data-table position and streams.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Aedat4Header {
    /// How packets are compressed.
    pub compression: Compression,
    /// Where the file's data table starts (−1: none).
    pub data_table_position: i64,
    /// The streams the file holds.
    pub streams: Vec<StreamInfo>,
}

impl Aedat4Header {
    /// The sensor size of the first event stream that declares one.
    pub fn sensor(&self) -> Option<SensorSize> {
        self.streams
            .iter()
            .filter(|s| s.type_identifier == "EVTS")
            .find_map(|s| s.sensor)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    Magic,
    HeaderSize,
    Header,
    PacketHeader,
    PacketBody {
        stream: i32,
    },
    /// The data table (or anything after it): not needed to stream the file.
    Tail,
}

/// Counts of packets that produced no item.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PacketCounts {
    /// Packets decoded.
    pub packets: u64,
    /// Packets of streams whose type this crate does not decode (skipped whole).
    pub skipped: u64,
}

/// Incremental AEDAT 4.0 decoder: events (`EVTS`), IMU samples (`IMUS`, converted from g and °/s
/// to m/s² and rad/s), triggers (`TRIG`) and frame metadata (`FRME`, pixels skipped), with
/// uncompressed, LZ4-frame and Zstandard-frame packets.
///
/// Holds at most one packet (compressed and decompressed, each at most
/// [`MAX_PACKET`](super::MAX_PACKET) bytes). The data table at the end of the file is not needed
/// for streaming and is skipped.
#[derive(Debug)]
pub struct Aedat4Decoder {
    stage: Stage,
    /// Bytes of the current piece (magic, size, header, packet header or body) gathered so far.
    buf: Vec<u8>,
    need: usize,
    /// Stream offset where the current piece starts.
    piece_start: u64,
    fed: u64,
    header: Option<Aedat4Header>,
    kinds: Vec<(i32, Kind)>,
    scratch: Vec<u8>,
    /// The Zstandard frame decoder, kept across packets (ruzstd resets it per frame).
    zstd: Option<ZstdFrames>,
    counts: PacketCounts,
    failed: Option<DecodeError>,
}

/// ruzstd's frame decoder (which has no `Debug`).
struct ZstdFrames(ruzstd::decoding::FrameDecoder);

impl std::fmt::Debug for ZstdFrames {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ZstdFrames")
    }
}

impl Default for Aedat4Decoder {
    fn default() -> Self {
        Self::new()
    }
}

fn fb_err(offset: u64) -> impl Fn(FbError) -> DecodeError {
    move |what| DecodeError::new(offset, DecodeErrorKind::Flatbuffer(what))
}

impl Aedat4Decoder {
    /// A decoder at the start of a file.
    pub fn new() -> Self {
        Aedat4Decoder {
            stage: Stage::Magic,
            buf: Vec::new(),
            need: MAGIC.len(),
            piece_start: 0,
            fed: 0,
            header: None,
            kinds: Vec::new(),
            scratch: Vec::new(),
            zstd: None,
            counts: PacketCounts::default(),
            failed: None,
        }
    }

    /// The header, once read.
    pub fn header(&self) -> Option<&Aedat4Header> {
        self.header.as_ref()
    }

    /// Packets decoded and skipped.
    pub fn counts(&self) -> PacketCounts {
        self.counts
    }

    fn fail(&mut self, e: DecodeError) -> DecodeError {
        self.failed = Some(e);
        e
    }

    /// Handles a complete piece.
    fn piece(&mut self, bytes: &[u8], out: &mut Packet) -> Result<(), DecodeError> {
        let at = self.piece_start;
        match self.stage {
            Stage::Magic => {
                if bytes != MAGIC {
                    return Err(DecodeError::new(0, DecodeErrorKind::BadMagic));
                }
                self.next(Stage::HeaderSize, 4);
            }
            Stage::HeaderSize => {
                let size = u32::from_le_bytes(bytes.try_into().expect("4 bytes")) as usize;
                if size > MAX_HEADER {
                    return Err(DecodeError::new(
                        at,
                        DecodeErrorKind::HeaderTooLong {
                            limit: MAX_HEADER as u64,
                        },
                    ));
                }
                self.next(Stage::Header, size);
            }
            Stage::Header => {
                let header = parse_header(bytes, at)?;
                self.kinds = header
                    .streams
                    .iter()
                    .map(|s| {
                        let kind = match s.type_identifier.as_str() {
                            "EVTS" => Kind::Events,
                            "IMUS" => Kind::Imu,
                            "TRIG" => Kind::Triggers,
                            "FRME" => Kind::Frames,
                            _ => Kind::Other,
                        };
                        (s.id, kind)
                    })
                    .collect();
                self.header = Some(header);
                self.next_packet();
            }
            Stage::PacketHeader => {
                let stream = i32::from_le_bytes(bytes[..4].try_into().expect("4 bytes"));
                let size = i32::from_le_bytes(bytes[4..].try_into().expect("4 bytes"));
                if size < 0 || size as usize > MAX_PACKET {
                    return Err(DecodeError::new(
                        at + 4,
                        DecodeErrorKind::PacketTooLarge {
                            size: u64::from(size as u32),
                            limit: MAX_PACKET as u64,
                        },
                    ));
                }
                if !self.kinds.iter().any(|&(id, _)| id == stream) {
                    return Err(DecodeError::new(at, DecodeErrorKind::UnknownStream(stream)));
                }
                self.next(Stage::PacketBody { stream }, size as usize);
            }
            Stage::PacketBody { stream } => {
                // Errors inside a packet name the packet's start (its 8-byte header).
                self.packet(stream, bytes, at - 8, out)?;
                self.counts.packets += 1;
                self.next_packet();
            }
            Stage::Tail => {}
        }
        Ok(())
    }

    /// Moves past the piece just completed to the next one.
    fn next(&mut self, stage: Stage, need: usize) {
        self.piece_start += self.need as u64;
        self.stage = stage;
        self.need = need;
    }

    fn next_packet(&mut self) {
        let at = self.piece_start + self.need as u64;
        let table = self.header.as_ref().map_or(-1, |h| h.data_table_position);
        if table >= 0 && at >= table as u64 {
            self.next(Stage::Tail, usize::MAX);
        } else {
            self.next(Stage::PacketHeader, 8);
        }
    }

    /// Decompresses and decodes one packet of `stream` found at stream offset `at`.
    fn packet(
        &mut self,
        stream: i32,
        body: &[u8],
        at: u64,
        out: &mut Packet,
    ) -> Result<(), DecodeError> {
        let kind = self
            .kinds
            .iter()
            .find(|&&(id, _)| id == stream)
            .map_or(Kind::Other, |&(_, k)| k);
        if kind == Kind::Other {
            self.counts.skipped += 1;
            return Ok(());
        }
        let compression = self
            .header
            .as_ref()
            .map_or(Compression::None, |h| h.compression);
        let data: &[u8] = match compression {
            Compression::None => body,
            Compression::Lz4 | Compression::Lz4High => {
                // A fresh frame decoder per packet: lz4_flex's keeps buffers sized for the
                // previous frame's block size, which a reused decoder must not assume.
                let lz4 = lz4_flex::frame::FrameDecoder::new(body);
                decompress(lz4, &mut self.scratch, at, "lz4 frame")?;
                &self.scratch
            }
            Compression::Zstd | Compression::ZstdHigh => {
                let frames = self
                    .zstd
                    .get_or_insert_with(|| ZstdFrames(ruzstd::decoding::FrameDecoder::new()));
                let decoder =
                    ruzstd::decoding::StreamingDecoder::new_with_decoder(body, &mut frames.0)
                        .map_err(|_| {
                            DecodeError::new(at, DecodeErrorKind::Decompress("zstd frame header"))
                        })?;
                decompress(decoder, &mut self.scratch, at, "zstd frame")?;
                &self.scratch
            }
        };
        decode_packet(kind, data, at, out)
    }
}

/// Reads a decompressor to its end into `scratch`, refusing more than [`MAX_PACKET`] bytes.
fn decompress(
    reader: impl Read,
    scratch: &mut Vec<u8>,
    at: u64,
    what: &'static str,
) -> Result<(), DecodeError> {
    scratch.clear();
    let mut limited = reader.take(MAX_PACKET as u64 + 1);
    limited
        .read_to_end(scratch)
        .map_err(|_| DecodeError::new(at, DecodeErrorKind::Decompress(what)))?;
    if scratch.len() > MAX_PACKET {
        return Err(DecodeError::new(
            at,
            DecodeErrorKind::PacketTooLarge {
                size: scratch.len() as u64,
                limit: MAX_PACKET as u64,
            },
        ));
    }
    Ok(())
}

/// Parses the IOHeader flatbuffer (`bytes` follow its size prefix, which starts at `at - 4`).
fn parse_header(bytes: &[u8], at: u64) -> Result<Aedat4Header, DecodeError> {
    let err = fb_err(at);
    let root = Fb { buf: bytes }.root(b"IOHE").map_err(&err)?;
    let compression = match root.i32(0, 0).map_err(&err)? {
        0 => Compression::None,
        1 => Compression::Lz4,
        2 => Compression::Lz4High,
        3 => Compression::Zstd,
        4 => Compression::ZstdHigh,
        _ => {
            return Err(DecodeError::new(
                at,
                DecodeErrorKind::Unsupported("AEDAT4 compression type"),
            ));
        }
    };
    let data_table_position = root.i64(1, -1).map_err(&err)?;
    let xml = root.string(2).map_err(&err)?.unwrap_or(b"");
    let xml = std::str::from_utf8(xml)
        .map_err(|_| DecodeError::new(at, DecodeErrorKind::BadHeader("infoNode is not UTF-8")))?;
    Ok(Aedat4Header {
        compression,
        data_table_position,
        streams: parse_streams(xml),
    })
}

/// Decodes one decompressed, size-prefixed packet buffer.
fn decode_packet(kind: Kind, data: &[u8], at: u64, out: &mut Packet) -> Result<(), DecodeError> {
    let err = fb_err(at);
    if data.len() < 4 {
        return Err(err("packet shorter than its size prefix"));
    }
    let size = u32::from_le_bytes(data[..4].try_into().expect("4 bytes")) as usize;
    let Some(buf) = data.get(4..4 + size) else {
        return Err(err("size prefix beyond the packet"));
    };
    let fb = Fb { buf };
    match kind {
        Kind::Events => {
            let root = fb.root(b"EVTS").map_err(&err)?;
            let Some((first, n)) = root.vector(0, 16).map_err(&err)? else {
                return Ok(());
            };
            let bytes = &buf[first..first + 16 * n];
            out.events.reserve(n);
            for e in bytes.chunks_exact(16) {
                let t = i64::from_le_bytes(e[..8].try_into().expect("8 bytes"));
                let x = i16::from_le_bytes([e[8], e[9]]);
                let y = i16::from_le_bytes([e[10], e[11]]);
                if (x | y) < 0 {
                    // The events before it in this packet are delivered, as everywhere.
                    return Err(DecodeError::new(at, DecodeErrorKind::Coordinate));
                }
                out.events
                    .push(Event::new(Timestamp(t), x as u16, y as u16, e[12] != 0));
            }
        }
        Kind::Imu => {
            let root = fb.root(b"IMUS").map_err(&err)?;
            if let Some((first, n)) = root.vector(0, 4).map_err(&err)? {
                for i in 0..n {
                    let s = root.table_at(first, i).map_err(&err)?;
                    out.imu.push(imu(&s).map_err(&err)?);
                }
            }
        }
        Kind::Triggers => {
            let root = fb.root(b"TRIG").map_err(&err)?;
            if let Some((first, n)) = root.vector(0, 4).map_err(&err)? {
                for i in 0..n {
                    let s = root.table_at(first, i).map_err(&err)?;
                    out.triggers.push(Trigger {
                        t: Timestamp(s.i64(0, 0).map_err(&err)?),
                        source: TriggerSource::Aedat4(s.i8(1, 0).map_err(&err)?),
                    });
                }
            }
        }
        Kind::Frames => {
            let f = fb.root(b"FRME").map_err(&err)?;
            let pixels = f.vector(10, 1).map_err(&err)?.map_or(0, |(_, n)| n);
            out.frames.push(FrameInfo {
                t: Timestamp(f.i64(0, 0).map_err(&err)?),
                exposure_begin: Timestamp(f.i64(3, 0).map_err(&err)?),
                exposure_end: Timestamp(f.i64(4, 0).map_err(&err)?),
                format: f.i8(5, 0).map_err(&err)?,
                width: f.i16(6, 0).map_err(&err)?,
                height: f.i16(7, 0).map_err(&err)?,
                pixel_bytes: pixels as u32,
            });
        }
        Kind::Other => {}
    }
    Ok(())
}

/// One `dv::IMU` table: `timestamp`, `temperature`, accelerometer x/y/z (g), gyroscope x/y/z
/// (°/s), magnetometer x/y/z (µT); fields 0..=10, absent ones 0 (the schema default).
fn imu(s: &Table<'_>) -> Result<ImuSample, FbError> {
    let f = |i| s.f32(i, 0.0).map(f64::from);
    Ok(ImuSample::new(
        Timestamp(s.i64(0, 0)?),
        Vector3::new(f(2)?, f(3)?, f(4)?) * G,
        Vector3::new(f(5)?, f(6)?, f(7)?) * (std::f64::consts::PI / 180.0),
    ))
}

impl Decoder for Aedat4Decoder {
    fn feed(&mut self, chunk: &[u8], out: &mut Packet) -> Result<(), DecodeError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        self.fed += chunk.len() as u64;
        let mut rest = chunk;
        while !rest.is_empty() {
            if self.stage == Stage::Tail {
                return Ok(());
            }
            if self.buf.is_empty() && rest.len() >= self.need {
                // The whole piece is in this chunk: no copy.
                let (piece, tail) = rest.split_at(self.need);
                rest = tail;
                self.piece(piece, out).map_err(|e| self.fail(e))?;
                continue;
            }
            let take = (self.need - self.buf.len()).min(rest.len());
            self.buf.extend_from_slice(&rest[..take]);
            rest = &rest[take..];
            if self.buf.len() == self.need {
                let piece = std::mem::take(&mut self.buf);
                let result = self.piece(&piece, out);
                self.buf = piece;
                self.buf.clear();
                result.map_err(|e| self.fail(e))?;
            }
        }
        // A zero-length piece (an empty header or packet) completes without bytes.
        while self.need == 0 && self.buf.is_empty() && self.stage != Stage::Tail {
            self.piece(&[], out).map_err(|e| self.fail(e))?;
        }
        Ok(())
    }

    fn finish(&mut self, out: &mut Packet) -> Result<(), DecodeError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        while self.need == 0 && self.stage != Stage::Tail {
            self.piece(&[], out).map_err(|e| self.fail(e))?;
        }
        let clean_end = match self.stage {
            Stage::Tail => true,
            // Between packets, with no data table announced: the end of a file. (With one
            // announced, the file was cut before it.)
            Stage::PacketHeader => {
                self.buf.is_empty()
                    && self
                        .header
                        .as_ref()
                        .is_some_and(|h| h.data_table_position < 0)
            }
            _ => false,
        };
        if !clean_end {
            return Err(self.fail(DecodeError::new(
                self.piece_start,
                DecodeErrorKind::Truncated,
            )));
        }
        Ok(())
    }

    fn header_done(&self) -> bool {
        self.header.is_some()
    }

    fn sensor(&self) -> Option<SensorSize> {
        self.header.as_ref().and_then(Aedat4Header::sensor)
    }

    fn bytes_fed(&self) -> u64 {
        self.fed
    }
}
