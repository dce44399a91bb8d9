//! [`open`]: a recording of any supported format, detected from its content and extension.

use std::fmt;
use std::fs::File;
use std::io::Read;
use std::path::Path;

use super::aedat4::{self, Aedat4Decoder};
use super::csv::CsvReader;
use super::ecd::EcdReader;
use super::prophesee::{DatDecoder, Evt2Decoder, Evt3Decoder, EvtVersion, PropheseeHeader};
use super::{DecodeError, Decoder, Packet, ReadError, Reader};
use crate::event::{InvalidPolicy, SensorSize};

/// A recording format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Format {
    /// iniVation AEDAT 4.0.
    Aedat4,
    /// Prophesee RAW, EVT 2.0.
    Evt2,
    /// Prophesee RAW, EVT 3.0.
    Evt3,
    /// Prophesee DAT.
    Dat,
    /// CSV `t,x,y,p` (µs).
    Csv,
    /// Event Camera Dataset text `t[s] x y p`.
    EcdText,
}

impl Format {
    /// Every format.
    pub const ALL: [Format; 6] = [
        Format::Aedat4,
        Format::Evt2,
        Format::Evt3,
        Format::Dat,
        Format::Csv,
        Format::EcdText,
    ];

    /// A human-readable name (`"AEDAT 4.0"`, `"EVT 3.0"`, …).
    pub fn name(self) -> &'static str {
        match self {
            Format::Aedat4 => "AEDAT 4.0",
            Format::Evt2 => "EVT 2.0",
            Format::Evt3 => "EVT 3.0",
            Format::Dat => "DAT",
            Format::Csv => "CSV",
            Format::EcdText => "ECD text",
        }
    }

    /// `true` for formats whose files carry a sensor size.
    pub fn has_sensor_size(self) -> bool {
        !matches!(self, Format::Csv | Format::EcdText)
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Bytes read to detect a format.
const SNIFF: usize = 64 * 1024;

/// The format of a file starting with `head` (its first bytes, up to 64 KiB) and named with
/// `extension` (lower case, without the dot), or `None`.
///
/// Content first: the AEDAT4 signature; a Prophesee `%` header declaring `evt 2.0`/`3.0` (or
/// `format EVT2`/`EVT3`); a DAT header (`% Version`, `% Width`) followed by a DAT type byte.
/// Then the extension: `.aedat4`, `.raw` (EVT 3.0 when the header declares nothing — the
/// encoding of every current Prophesee sensor), `.dat`, `.csv`, `.txt`. Without one, text whose
/// first record line holds commas is CSV, other text ECD.
pub fn detect(head: &[u8], extension: Option<&str>) -> Option<Format> {
    if head.starts_with(aedat4::MAGIC) {
        return Some(Format::Aedat4);
    }
    let ext = extension.map(str::to_ascii_lowercase);
    let ext = ext.as_deref();
    if head.first() == Some(&b'%') {
        let header = sniff_header(head);
        match header.evt_version() {
            Some(EvtVersion::Evt2) => return Some(Format::Evt2),
            Some(EvtVersion::Evt3) => return Some(Format::Evt3),
            Some(EvtVersion::Evt21) => return None,
            None => {}
        }
        let dat_like = header.get("version").is_some() || header.get("width").is_some();
        let after = head.get(header.length as usize..header.length as usize + 2);
        if ext == Some("dat") || (dat_like && matches!(after, Some([0x00 | 0x0c | 0x0e, 8]))) {
            return Some(Format::Dat);
        }
        if ext == Some("raw") {
            return Some(Format::Evt3);
        }
    }
    match ext {
        Some("aedat4") => return Some(Format::Aedat4),
        Some("raw") => return Some(Format::Evt3),
        Some("dat") => return Some(Format::Dat),
        Some("csv") => return Some(Format::Csv),
        Some("txt") => return Some(Format::EcdText),
        _ => {}
    }
    let text = head
        .iter()
        .take(4096)
        .all(|&b| b.is_ascii_graphic() || b.is_ascii_whitespace());
    if !text {
        return None;
    }
    let first = head
        .split(|&b| b == b'\n')
        .map(<[u8]>::trim_ascii)
        .find(|l| !l.is_empty() && !l.starts_with(b"#"))?;
    Some(if first.contains(&b',') {
        Format::Csv
    } else {
        Format::EcdText
    })
}

fn sniff_header(head: &[u8]) -> PropheseeHeader {
    let mut scanner = super::prophesee::header::HeaderScanner::new();
    let _ = scanner.scan(head);
    scanner.finish();
    scanner.header().clone()
}

/// Why a recording could not be opened.
#[derive(Debug)]
#[non_exhaustive]
pub enum OpenError {
    /// The file could not be opened or read.
    Io(std::io::Error),
    /// The format could not be told (neither content nor extension says).
    UnknownFormat,
    /// The header is bad.
    Header(ReadError),
}

impl fmt::Display for OpenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OpenError::Io(e) => e.fmt(f),
            OpenError::UnknownFormat => f.write_str(
                "unknown format (reads AEDAT 4.0 .aedat4, Prophesee EVT 2.0/3.0 .raw, DAT .dat, \
                 CSV .csv and ECD text .txt)",
            ),
            OpenError::Header(e) => write!(f, "bad header: {e}"),
        }
    }
}

impl std::error::Error for OpenError {}

impl From<std::io::Error> for OpenError {
    fn from(e: std::io::Error) -> Self {
        OpenError::Io(e)
    }
}

/// The binary decoders, as one type.
#[derive(Debug)]
enum AnyDecoder {
    Aedat4(Box<Aedat4Decoder>),
    Evt2(Evt2Decoder),
    Evt3(Evt3Decoder),
    Dat(DatDecoder),
}

macro_rules! each {
    ($self:expr, $d:ident => $e:expr) => {
        match $self {
            AnyDecoder::Aedat4($d) => $e,
            AnyDecoder::Evt2($d) => $e,
            AnyDecoder::Evt3($d) => $e,
            AnyDecoder::Dat($d) => $e,
        }
    };
}

impl Decoder for AnyDecoder {
    fn feed(&mut self, chunk: &[u8], out: &mut Packet) -> Result<(), DecodeError> {
        each!(self, d => d.feed(chunk, out))
    }
    fn finish(&mut self, out: &mut Packet) -> Result<(), DecodeError> {
        each!(self, d => d.finish(out))
    }
    fn header_done(&self) -> bool {
        each!(self, d => d.header_done())
    }
    fn sensor(&self) -> Option<SensorSize> {
        each!(self, d => d.sensor())
    }
    fn bytes_fed(&self) -> u64 {
        each!(self, d => d.bytes_fed())
    }
}

type Source = Box<dyn Read + Send>;

enum Inner {
    Binary(Reader<Source, AnyDecoder>),
    Ecd(EcdReader<Source>),
    Csv(CsvReader<Source>),
}

/// An open recording of any [`Format`]: yields [`Packet`]s of events (and, for AEDAT4, IMU
/// samples in SI units, triggers and frame metadata; triggers for Prophesee formats).
///
/// Reads in bounded memory, as the format's reader does; see [`Reader`] and
/// [`TextReader`](super::text::TextReader) for packets and errors.
pub struct Recording {
    format: Format,
    inner: Inner,
    sensor: Option<SensorSize>,
    /// An error was returned: nothing more is read.
    done: bool,
}

impl fmt::Debug for Recording {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Recording")
            .field("format", &self.format)
            .field("sensor", &self.sensor)
            .finish_non_exhaustive()
    }
}

/// Opens the recording at `path`, its format detected from its content and extension; bad text
/// lines stop the reading (see [`Recording::open`]).
pub fn open(path: impl AsRef<Path>) -> Result<Recording, OpenError> {
    Recording::open(path, InvalidPolicy::Reject)
}

impl Recording {
    /// Opens `path`, detecting its format; `policy` applies to bad lines of text formats
    /// (binary decoders always stop at the first fault). The header is read now, so
    /// [`sensor`](Self::sensor) is known.
    pub fn open(path: impl AsRef<Path>, policy: InvalidPolicy) -> Result<Recording, OpenError> {
        let path = path.as_ref();
        let mut file = File::open(path)?;
        let mut head = Vec::with_capacity(SNIFF);
        (&mut file).take(SNIFF as u64).read_to_end(&mut head)?;
        let ext = path.extension().and_then(|e| e.to_str());
        let format = detect(&head, ext).ok_or(OpenError::UnknownFormat)?;
        let source: Source = Box::new(std::io::Cursor::new(head).chain(file));
        Self::from_reader(source, format, policy)
    }

    /// A recording of `format` read from `source`.
    pub fn from_reader(
        source: Box<dyn Read + Send>,
        format: Format,
        policy: InvalidPolicy,
    ) -> Result<Recording, OpenError> {
        let decoder = match format {
            Format::Aedat4 => AnyDecoder::Aedat4(Box::default()),
            Format::Evt2 => AnyDecoder::Evt2(Evt2Decoder::new()),
            Format::Evt3 => AnyDecoder::Evt3(Evt3Decoder::new()),
            Format::Dat => AnyDecoder::Dat(DatDecoder::new()),
            Format::Csv => {
                return Ok(Recording {
                    format,
                    inner: Inner::Csv(CsvReader::with_policy(source, policy)),
                    sensor: None,
                    done: false,
                });
            }
            Format::EcdText => {
                return Ok(Recording {
                    format,
                    inner: Inner::Ecd(EcdReader::with_policy(source, policy)),
                    sensor: None,
                    done: false,
                });
            }
        };
        let mut reader = Reader::new(source, decoder);
        reader.read_header().map_err(OpenError::Header)?;
        let sensor = reader.sensor();
        Ok(Recording {
            format,
            inner: Inner::Binary(reader),
            sensor,
            done: false,
        })
    }

    /// Sets the number of events per packet (at least 1).
    pub fn packet_size(mut self, events: usize) -> Self {
        self.inner = match self.inner {
            Inner::Binary(r) => Inner::Binary(r.packet_size(events)),
            Inner::Ecd(r) => Inner::Ecd(r.packet_size(events)),
            Inner::Csv(r) => Inner::Csv(r.packet_size(events)),
        };
        self
    }

    /// The format.
    pub fn format(&self) -> Format {
        self.format
    }

    /// The sensor size the header declares, if the format has one and the file declares it.
    pub fn sensor(&self) -> Option<SensorSize> {
        self.sensor
    }

    /// Bytes read so far.
    pub fn bytes_read(&self) -> u64 {
        match &self.inner {
            Inner::Binary(r) => r.bytes_read(),
            Inner::Ecd(r) => r.bytes_read(),
            Inner::Csv(r) => r.bytes_read(),
        }
    }

    /// Malformed lines skipped (text formats under [`InvalidPolicy::Skip`]).
    pub fn skipped_lines(&self) -> u64 {
        match &self.inner {
            Inner::Binary(_) => 0,
            Inner::Ecd(r) => r.skipped_lines(),
            Inner::Csv(r) => r.skipped_lines(),
        }
    }

    /// Fills `out` (cleared first) with the next packet; returns `false` at the end. After an
    /// error (returned once, after the packets decoded before it) it returns `false`.
    pub fn read_packet(&mut self, out: &mut Packet) -> Result<bool, ReadError> {
        if self.done {
            out.clear();
            return Ok(false);
        }
        let result = self.read_inner(out);
        self.done = result.is_err();
        result
    }

    fn read_inner(&mut self, out: &mut Packet) -> Result<bool, ReadError> {
        match &mut self.inner {
            Inner::Binary(r) => r.read_packet(out),
            Inner::Ecd(r) => {
                out.clear();
                Ok(r.read_packet(&mut out.events)? > 0)
            }
            Inner::Csv(r) => {
                out.clear();
                Ok(r.read_packet(&mut out.events)? > 0)
            }
        }
    }
}

impl Iterator for Recording {
    type Item = Result<Packet, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        let mut p = Packet::new();
        match self.read_packet(&mut p) {
            Ok(true) => Some(Ok(p)),
            Ok(false) => None,
            Err(e) => Some(Err(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_by_content_then_extension() {
        assert_eq!(
            detect(b"#!AER-DAT4.0\r\n....", Some("bin")),
            Some(Format::Aedat4)
        );
        assert_eq!(detect(b"% evt 3.0\n\x00\x80", None), Some(Format::Evt3));
        assert_eq!(
            detect(b"% Date x\n% evt 2.0\n", Some("dat")),
            Some(Format::Evt2)
        );
        assert_eq!(
            detect(b"% format EVT3;height=720;width=1280\n", None),
            Some(Format::Evt3)
        );
        assert_eq!(
            detect(b"% Version 2\n% Width 304\n\x0c\x08", None),
            Some(Format::Dat)
        );
        assert_eq!(
            detect(b"% Date x\n\x0c\x08", Some("DAT")),
            Some(Format::Dat)
        );
        assert_eq!(
            detect(b"% plugin_name x\n\x01\x02", Some("raw")),
            Some(Format::Evt3)
        );
        assert_eq!(detect(b"t,x,y,p\n1,2,3,1\n", None), Some(Format::Csv));
        assert_eq!(detect(b"# c\n1.0 2 3 1\n", None), Some(Format::EcdText));
        assert_eq!(detect(b"1.0 2 3 1\n", Some("csv")), Some(Format::Csv));
        assert_eq!(detect(b"\x00\x01\x02", None), None);
        assert_eq!(detect(b"% evt 2.1\n", Some("raw")), None);
    }
}
