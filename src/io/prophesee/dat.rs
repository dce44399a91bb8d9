//! Prophesee DAT: a `%` header (`% Version 2`, `% Width`, `% Height`), two bytes (event type,
//! event size), then 8-byte little-endian records: a 32-bit timestamp (µs) and a 32-bit address.
//!
//! | version | x | y | polarity |
//! |---|---|---|---|
//! | 2 (default when the header names none) | bits 13..0 | bits 27..14 | bits 31..28 ≠ 0 |
//! | 1 | bits 8..0 | bits 16..9 | bits 20..17 ≠ 0 |
//!
//! Event types `0x00` (2D) and `0x0C` (CD) are events; `0x0E` (external triggers) are triggers,
//! with the x field as the channel and the polarity field as the edge. The 32-bit timestamp wraps
//! every 2³² µs (71 min): a fall of more than 2³¹ µs starts a new loop; a smaller fall is decoded
//! as written and left to [`EventValidator`](crate::event::EventValidator). (Layout as read by
//! OpenEB's and faery's DAT readers.)

use super::header::{HeaderScanner, PropheseeHeader};
use crate::event::{Event, SensorSize, Timestamp};
use crate::io::{DecodeError, DecodeErrorKind, Decoder, Packet, Trigger, TriggerSource};

/// Incremental DAT decoder. See the [module docs](self).
#[derive(Debug, Default)]
pub struct DatDecoder {
    header: HeaderScanner,
    /// Event type and size bytes.
    kind: [u8; 2],
    kind_len: usize,
    version: u32,
    partial: [u8; 8],
    partial_len: usize,
    fed: u64,
    last_t: u32,
    loops: i64,
    failed: Option<DecodeError>,
}

impl DatDecoder {
    /// A decoder at the start of a stream.
    pub fn new() -> Self {
        Self::default()
    }

    /// The header (complete once [`Decoder::header_done`]).
    pub fn header(&self) -> &PropheseeHeader {
        self.header.header()
    }

    /// The event type byte (known once the header and the two bytes after it are read).
    pub fn event_type(&self) -> Option<u8> {
        (self.kind_len == 2).then_some(self.kind[0])
    }

    fn fail(&mut self, offset: u64, kind: DecodeErrorKind) -> DecodeError {
        let e = DecodeError::new(offset, kind);
        self.failed = Some(e);
        e
    }

    fn check_kind(&mut self) -> Result<(), DecodeError> {
        let at = self.header.header().length;
        self.version = match self.header.header().get("version") {
            None => 2,
            Some(_) => match self.header.header().dat_version() {
                Some(v @ (1 | 2)) => v,
                _ => {
                    return Err(
                        self.fail(0, DecodeErrorKind::Unsupported("DAT version not 1 or 2"))
                    );
                }
            },
        };
        if !matches!(self.kind[0], 0x00 | 0x0c | 0x0e) {
            return Err(self.fail(at, DecodeErrorKind::Unsupported("DAT event type")));
        }
        if self.kind[1] != 8 {
            return Err(self.fail(
                at + 1,
                DecodeErrorKind::Unsupported("DAT record size other than 8"),
            ));
        }
        Ok(())
    }

    #[inline(always)]
    fn record(&mut self, r: u64, out: &mut Packet) {
        let t32 = r as u32;
        if t32 < self.last_t && self.last_t - t32 > 1 << 31 {
            self.loops += 1;
        }
        self.last_t = t32;
        let t = Timestamp((self.loops << 32) | i64::from(t32));
        let a = (r >> 32) as u32;
        let (x, y, p) = if self.version == 2 {
            (a & 0x3fff, (a >> 14) & 0x3fff, a >> 28)
        } else {
            (a & 0x1ff, (a >> 9) & 0xff, (a >> 17) & 0xf)
        };
        if self.kind[0] == 0x0e {
            out.triggers.push(Trigger {
                t,
                source: TriggerSource::Edge {
                    channel: x as u8,
                    rising: p != 0,
                },
            });
        } else {
            out.events.push(Event::new(t, x as u16, y as u16, p != 0));
        }
    }
}

impl Decoder for DatDecoder {
    fn feed(&mut self, chunk: &[u8], out: &mut Packet) -> Result<(), DecodeError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        let mut rest = chunk;
        if !self.header.done() {
            let n = self
                .header
                .scan(rest)
                .inspect_err(|&e| self.failed = Some(e))?;
            self.fed += n as u64;
            rest = &rest[n..];
            if !self.header.done() {
                return Ok(());
            }
        }
        if self.kind_len < 2 {
            let take = (2 - self.kind_len).min(rest.len());
            self.kind[self.kind_len..self.kind_len + take].copy_from_slice(&rest[..take]);
            self.kind_len += take;
            self.fed += take as u64;
            rest = &rest[take..];
            if self.kind_len < 2 {
                return Ok(());
            }
            self.check_kind()?;
        }
        self.fed += rest.len() as u64;
        if self.partial_len > 0 {
            let take = (8 - self.partial_len).min(rest.len());
            self.partial[self.partial_len..self.partial_len + take].copy_from_slice(&rest[..take]);
            self.partial_len += take;
            rest = &rest[take..];
            if self.partial_len < 8 {
                return Ok(());
            }
            self.partial_len = 0;
            self.record(u64::from_le_bytes(self.partial), out);
        }
        let mut records = rest.chunks_exact(8);
        if self.version == 2 && self.kind[0] != 0x0e {
            // The common case in one tight loop the compiler sizes in advance.
            let (mut last, mut loops) = (self.last_t, self.loops);
            out.events.extend((&mut records).map(|r| {
                let t32 = u32::from_le_bytes([r[0], r[1], r[2], r[3]]);
                let a = u32::from_le_bytes([r[4], r[5], r[6], r[7]]);
                loops += i64::from(t32 < last && last - t32 > 1 << 31);
                last = t32;
                Event::new(
                    Timestamp((loops << 32) | i64::from(t32)),
                    (a & 0x3fff) as u16,
                    ((a >> 14) & 0x3fff) as u16,
                    a >> 28 != 0,
                )
            }));
            (self.last_t, self.loops) = (last, loops);
        } else {
            for r in &mut records {
                self.record(u64::from_le_bytes(r.try_into().expect("8 bytes")), out);
            }
        }
        let tail = records.remainder();
        self.partial[..tail.len()].copy_from_slice(tail);
        self.partial_len = tail.len();
        Ok(())
    }

    fn finish(&mut self, _out: &mut Packet) -> Result<(), DecodeError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        if !self.header.done() {
            self.header.finish();
        }
        if self.kind_len == 1 || self.partial_len > 0 {
            let at = self.fed - (self.kind_len % 2 + self.partial_len) as u64;
            return Err(self.fail(at, DecodeErrorKind::Truncated));
        }
        Ok(())
    }

    fn header_done(&self) -> bool {
        self.header.done()
    }

    fn sensor(&self) -> Option<SensorSize> {
        self.header.header().sensor()
    }

    fn bytes_fed(&self) -> u64 {
        self.fed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::decode_split;
    use proptest::prelude::*;

    fn rec(t: u32, x: u32, y: u32, p: u32) -> [u8; 8] {
        (u64::from(t) | (u64::from(x | (y << 14) | (p << 28)) << 32)).to_le_bytes()
    }

    #[test]
    fn decodes_version_2_records_and_wraps_time() {
        let mut input =
            b"% Date 2019-01-01\n% Version 2\n% Width 304\n% Height 240\n\x0c\x08".to_vec();
        for r in [
            rec(10, 303, 239, 1),
            rec(11, 0, 0, 0),
            rec(u32::MAX, 1, 2, 1),
            rec(5, 3, 4, 1),
        ] {
            input.extend(r);
        }
        let (out, err) = decode_split(DatDecoder::new(), &input, &[60]);
        assert_eq!(err, None);
        assert_eq!(
            out.events,
            vec![
                Event::new(Timestamp(10), 303, 239, true),
                Event::new(Timestamp(11), 0, 0, false),
                Event::new(Timestamp(i64::from(u32::MAX)), 1, 2, true),
                Event::new(Timestamp((1 << 32) + 5), 3, 4, true),
            ]
        );
        let mut d = DatDecoder::new();
        d.feed(&input[..70], &mut Packet::new()).unwrap();
        assert_eq!(d.sensor(), SensorSize::new(304, 240));
        assert_eq!(d.event_type(), Some(0x0c));
    }

    #[test]
    fn version_1_layout_and_bad_type_size_and_truncation() {
        let mut input = b"% Version 1\n\x00\x08".to_vec();
        let a: u32 = 300 | (200 << 9) | (1 << 17);
        input.extend((u64::from(7u32) | (u64::from(a) << 32)).to_le_bytes());
        let (out, _) = decode_split(DatDecoder::new(), &input, &[]);
        assert_eq!(out.events, vec![Event::new(Timestamp(7), 300, 200, true)]);
        let (_, e) = decode_split(DatDecoder::new(), b"% Version 2\n\x0c\x10", &[]);
        assert_eq!(e.unwrap().offset, 13);
        let (_, e) = decode_split(DatDecoder::new(), b"% Version 2\n\x07\x08", &[]);
        assert_eq!(e.unwrap().offset, 12);
        let (_, e) = decode_split(DatDecoder::new(), b"% Version 9\n\x0c\x08", &[]);
        assert!(matches!(e.unwrap().kind, DecodeErrorKind::Unsupported(_)));
        let mut cut = b"% Version 2\n\x0c\x08".to_vec();
        cut.extend(rec(1, 1, 1, 1));
        cut.extend([1, 2, 3]);
        let (out, e) = decode_split(DatDecoder::new(), &cut, &[]);
        assert_eq!(out.events.len(), 1);
        assert_eq!(e, Some(DecodeError::new(22, DecodeErrorKind::Truncated)));
    }

    proptest! {
        #[test]
        fn any_split_gives_the_same_items_and_error(
            body in proptest::collection::vec(any::<u8>(), 0..400),
            cuts in proptest::collection::vec(0usize..500, 0..6),
        ) {
            let mut input = b"% Version 2\n\x0c\x08".to_vec();
            input.extend(body);
            let mut cuts = cuts;
            cuts.sort();
            let whole = decode_split(DatDecoder::new(), &input, &[]);
            prop_assert_eq!(decode_split(DatDecoder::new(), &input, &cuts), whole);
        }
    }
}
