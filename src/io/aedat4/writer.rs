//! [`Aedat4Writer`]: events and IMU samples as an AEDAT 4.0 file that dv-processing reads.

use std::io::{self, Seek, SeekFrom, Write};

use super::description::{StreamInfo, write_streams};
use super::flatbuf::Builder;
use super::{Compression, G, MAGIC};
use crate::event::{Event, ImuSample, SensorSize};

/// Events per `EVTS` packet (dv-processing's recorder writes packets of a few thousand).
pub const EVENTS_PER_PACKET: usize = 8192;
/// Samples per `IMUS` packet.
pub const IMU_PER_PACKET: usize = 1024;

/// Options of an [`Aedat4Writer`].
#[derive(Clone, Debug)]
pub struct Aedat4Options {
    /// Packet compression (dv-processing's default is LZ4).
    pub compression: Compression,
    /// Declare an IMU stream (id 1) as well as the events (id 0).
    pub imu: bool,
    /// The camera name written as each stream's `source` (dv-processing groups streams by it).
    pub source: String,
}

impl Default for Aedat4Options {
    fn default() -> Self {
        Aedat4Options {
            compression: Compression::Lz4,
            imu: false,
            source: "evstream".to_string(),
        }
    }
}

/// One entry of the file's data table.
#[derive(Clone, Copy, Debug)]
struct TableEntry {
    offset: u64,
    stream: i32,
    size: i32,
    count: i64,
    first: i64,
    last: i64,
}

/// Writes events (stream 0, `EVTS`) and, if asked, IMU samples (stream 1, `IMUS`, converted to
/// g and °/s as `f32`, the format's units) as an AEDAT 4.0 file, with the data table
/// dv-processing uses for seeking. Call [`finish`](Self::finish) at the end: it writes the table
/// and patches its position into the header (hence `Seek`).
#[derive(Debug)]
pub struct Aedat4Writer<W: Write + Seek> {
    inner: W,
    compression: Compression,
    imu: bool,
    /// File position of the header's `dataTablePosition` field.
    table_field: u64,
    position: u64,
    table: Vec<TableEntry>,
    scratch: Vec<u8>,
    written: u64,
    imu_written: u64,
}

impl<W: Write + Seek> Aedat4Writer<W> {
    /// Writes the header for a camera of `sensor` and returns the writer.
    pub fn new(mut inner: W, sensor: SensorSize, options: Aedat4Options) -> io::Result<Self> {
        let mut streams = vec![StreamInfo {
            id: 0,
            type_identifier: "EVTS".into(),
            name: "events".into(),
            source: options.source.clone(),
            sensor: Some(sensor),
        }];
        if options.imu {
            streams.push(StreamInfo {
                id: 1,
                type_identifier: "IMUS".into(),
                name: "imu".into(),
                source: options.source.clone(),
                sensor: None,
            });
        }
        let xml = write_streams(&streams, options.compression.attribute());
        let (header, field) = io_header(options.compression, &xml);
        let start = inner.stream_position()?;
        inner.write_all(MAGIC)?;
        inner.write_all(&header)?;
        Ok(Aedat4Writer {
            inner,
            compression: options.compression,
            imu: options.imu,
            table_field: start + (MAGIC.len() + field) as u64,
            position: start + (MAGIC.len() + header.len()) as u64,
            table: Vec::new(),
            scratch: Vec::new(),
            written: 0,
            imu_written: 0,
        })
    }

    /// Writes `events` (any number; split into packets of [`EVENTS_PER_PACKET`]).
    pub fn write_events(&mut self, events: &[Event]) -> io::Result<()> {
        for chunk in events.chunks(EVENTS_PER_PACKET) {
            if chunk
                .iter()
                .any(|e| e.x > i16::MAX as u16 || e.y > i16::MAX as u16)
            {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    "AEDAT4 coordinates are 16-bit signed: x and y must be below 32768",
                ));
            }
            let buf = events_packet(chunk);
            self.packet(
                0,
                &buf,
                chunk.len(),
                chunk[0].t.0,
                chunk[chunk.len() - 1].t.0,
            )?;
            self.written += chunk.len() as u64;
        }
        Ok(())
    }

    /// Writes IMU samples (the writer must have been created with `imu: true`).
    pub fn write_imu(&mut self, samples: &[ImuSample]) -> io::Result<()> {
        if !self.imu {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "this AEDAT4 writer declares no IMU stream (Aedat4Options::imu)",
            ));
        }
        for chunk in samples.chunks(IMU_PER_PACKET) {
            let buf = imu_packet(chunk);
            self.packet(
                1,
                &buf,
                chunk.len(),
                chunk[0].t.0,
                chunk[chunk.len() - 1].t.0,
            )?;
            self.imu_written += chunk.len() as u64;
        }
        Ok(())
    }

    /// Events written so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Compresses `data` into `scratch`; returns whether `scratch` (or `data`) holds the bytes.
    fn compress(&mut self, data: &[u8]) -> io::Result<bool> {
        self.scratch.clear();
        match self.compression {
            Compression::None => return Ok(false),
            Compression::Lz4 | Compression::Lz4High => {
                let mut enc = lz4_flex::frame::FrameEncoder::new(&mut self.scratch);
                enc.write_all(data)?;
                enc.finish().map_err(io::Error::other)?;
            }
            Compression::Zstd | Compression::ZstdHigh => {
                ruzstd::encoding::compress(
                    data,
                    &mut self.scratch,
                    ruzstd::encoding::CompressionLevel::Fastest,
                );
                declare_content_size(&mut self.scratch, data.len() as u64);
            }
        }
        Ok(true)
    }

    fn packet(
        &mut self,
        stream: i32,
        data: &[u8],
        count: usize,
        first: i64,
        last: i64,
    ) -> io::Result<()> {
        let compressed = self.compress(data)?;
        let body: &[u8] = if compressed { &self.scratch } else { data };
        let size = i32::try_from(body.len())
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "packet too large"))?;
        self.inner.write_all(&stream.to_le_bytes())?;
        self.inner.write_all(&size.to_le_bytes())?;
        self.inner.write_all(body)?;
        self.table.push(TableEntry {
            // dv-processing's tables point at the packet's data, after its 8-byte header.
            offset: self.position + 8,
            stream,
            size,
            count: count as i64,
            first,
            last,
        });
        self.position += 8 + body.len() as u64;
        Ok(())
    }

    /// Writes the data table, patches its position into the header, flushes and returns the
    /// underlying writer.
    pub fn finish(mut self) -> io::Result<W> {
        let table = data_table(&self.table);
        let compressed = self.compress(&table)?;
        let body: &[u8] = if compressed { &self.scratch } else { &table };
        self.inner.write_all(body)?;
        let end = self.inner.stream_position()?;
        self.inner.seek(SeekFrom::Start(self.table_field))?;
        self.inner
            .write_all(&(self.position as i64).to_le_bytes())?;
        self.inner.seek(SeekFrom::Start(end))?;
        self.inner.flush()?;
        Ok(self.inner)
    }
}

/// Writes the uncompressed size into a Zstandard frame header that has none.
///
/// dv-processing sizes its output from the frame's `Frame_Content_Size` and refuses frames
/// without it; ruzstd's encoder leaves it out. Its header is the magic number, a descriptor byte
/// with the content-size, single-segment and dictionary flags clear, and a window descriptor:
/// setting the content-size flag to 3 and inserting the size as 8 little-endian bytes after the
/// window descriptor gives the same frame with its size declared (RFC 8878 §3.1.1.1).
fn declare_content_size(frame: &mut Vec<u8>, size: u64) {
    const MAGIC: [u8; 4] = 0xFD2F_B528u32.to_le_bytes();
    if frame.len() >= 6 && frame[..4] == MAGIC && frame[4] & 0b1110_0011 == 0 {
        frame[4] |= 0b1100_0000;
        frame.splice(6..6, size.to_le_bytes());
    }
}

/// The start of a file declaring `streams`: the signature and the IOHeader (no data table).
#[cfg(feature = "testing")]
pub(crate) fn file_header(streams: &[StreamInfo], compression: Compression) -> Vec<u8> {
    let xml = write_streams(streams, compression.attribute());
    let mut bytes = MAGIC.to_vec();
    bytes.extend(io_header(compression, &xml).0);
    bytes
}

/// The IOHeader, size-prefixed; and the position of its `dataTablePosition` field.
fn io_header(compression: Compression, xml: &str) -> (Vec<u8>, usize) {
    let mut b = Builder::new(b"IOHE", xml.len() + 64);
    // Fields: compression (i32) at +4, dataTablePosition (i64) at +8, infoNode at +16.
    let vt = b.u16s(&[10, 20, 4, 8, 16]);
    b.align_ahead(8, 8);
    let t = b.table_start(vt);
    b.put(&(compression as i32).to_le_bytes());
    let field = b.pos();
    b.put(&(-1i64).to_le_bytes());
    let info = b.pos();
    b.put(&[0; 4]);
    let s = b.pos();
    b.patch_u32(info, (s - info) as u32);
    b.put(&(xml.len() as u32).to_le_bytes());
    b.put(xml.as_bytes());
    b.put(&[0]);
    (b.finish(t), field)
}

/// An `EVTS` packet: table `EventPacket { elements: [Event] }`, `Event` a 16-byte struct
/// `{ t: int64, x: int16, y: int16, on: bool }`.
fn events_packet(events: &[Event]) -> Vec<u8> {
    let mut b = Builder::new(b"EVTS", events.len() * 16);
    let vt = b.u16s(&[6, 8, 4]);
    b.align(4);
    let t = b.table_start(vt);
    let field = b.pos();
    b.put(&[0; 4]);
    b.align_ahead(4, 8);
    let v = b.pos();
    b.patch_u32(field, (v - field) as u32);
    b.put(&(events.len() as u32).to_le_bytes());
    for e in events {
        b.put(&e.t.0.to_le_bytes());
        b.put(&(e.x as i16).to_le_bytes());
        b.put(&(e.y as i16).to_le_bytes());
        b.put(&[u8::from(e.polarity), 0, 0, 0]);
    }
    b.finish(t)
}

/// A packet whose root table holds one vector of `n` tables — `{ elements: [T] }`, the shape of
/// `IMUPacket` and `FileDataTable`: each element table is 8-aligned, shares the vtable
/// `element_vtable`, and has its fields written by `write(b, i)` after its 4-byte vtable offset.
fn vector_of_tables(
    tag: &[u8; 4],
    n: usize,
    element_vtable: &[u16],
    mut write: impl FnMut(&mut Builder, usize),
) -> Vec<u8> {
    let mut b = Builder::new(tag, n * 64 + 64);
    let vt = b.u16s(&[6, 8, 4]);
    b.align(4);
    let t = b.table_start(vt);
    let field = b.pos();
    b.put(&[0; 4]);
    let v = b.pos();
    b.patch_u32(field, (v - field) as u32);
    b.put(&(n as u32).to_le_bytes());
    let offsets = b.pos();
    b.put(&vec![0; 4 * n]);
    let evt = b.u16s(element_vtable);
    for i in 0..n {
        b.align(8);
        let at = b.table_start(evt);
        let slot = offsets + 4 * i;
        b.patch_u32(slot, (at - slot) as u32);
        b.put(&[0; 4]);
        write(&mut b, i);
    }
    b.finish(t)
}

/// An `IMUS` packet: table `IMUPacket { elements: [IMU] }`, each `IMU` a table of `timestamp`
/// (i64), `temperature`, accelerometer x/y/z (g), gyroscope x/y/z (°/s), magnetometer x/y/z
/// (f32). Temperature and magnetometer, which [`ImuSample`] does not carry, are written as 0.
fn imu_packet(samples: &[ImuSample]) -> Vec<u8> {
    // One vtable for every sample: t at +8, then the ten floats from +16.
    let mut entries = vec![26u16, 56, 8];
    entries.extend((0..10).map(|i| 16 + 4 * i));
    let to_deg = 180.0 / std::f64::consts::PI;
    vector_of_tables(b"IMUS", samples.len(), &entries, |b, i| {
        let s = &samples[i];
        b.put(&s.t.0.to_le_bytes());
        let values = [
            0.0,
            s.accel.x / G,
            s.accel.y / G,
            s.accel.z / G,
            s.gyro.x * to_deg,
            s.gyro.y * to_deg,
            s.gyro.z * to_deg,
            0.0,
            0.0,
            0.0,
        ];
        for v in values {
            b.put(&(v as f32).to_le_bytes());
        }
    })
}

/// The `FTAB` data table: `FileDataTable { Table: [FileDataDefinition] }`, each definition a
/// table `{ ByteOffset: int64, PacketInfo: PacketHeader (struct of StreamID, Size: int32),
/// NumElements, TimestampStart, TimestampEnd: int64 }`.
fn data_table(entries: &[TableEntry]) -> Vec<u8> {
    vector_of_tables(
        b"FTAB",
        entries.len(),
        &[14, 48, 8, 16, 24, 32, 40],
        |b, i| {
            let e = &entries[i];
            b.put(&(e.offset as i64).to_le_bytes());
            b.put(&e.stream.to_le_bytes());
            b.put(&e.size.to_le_bytes());
            b.put(&e.count.to_le_bytes());
            b.put(&e.first.to_le_bytes());
            b.put(&e.last.to_le_bytes());
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    #[test]
    fn zstd_frames_declare_their_content_size_and_still_decode() {
        let data: Vec<u8> = (0..100_000u32)
            .flat_map(|i| (i % 251).to_le_bytes())
            .collect();
        let mut frame = Vec::new();
        ruzstd::encoding::compress(
            &data[..],
            &mut frame,
            ruzstd::encoding::CompressionLevel::Fastest,
        );
        declare_content_size(&mut frame, data.len() as u64);
        assert_eq!(frame[4] >> 6, 3);
        assert_eq!(
            u64::from_le_bytes(frame[6..14].try_into().unwrap()),
            data.len() as u64
        );
        let mut back = Vec::new();
        ruzstd::decoding::StreamingDecoder::new(&frame[..])
            .unwrap()
            .read_to_end(&mut back)
            .unwrap();
        assert_eq!(back, data);
    }
}
