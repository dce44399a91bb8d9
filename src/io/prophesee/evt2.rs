//! Prophesee EVT 2.0: 32-bit little-endian words, the type in bits 31..28.
//!
//! | type | word | meaning |
//! |---|---|---|
//! | `0x0` CD_OFF, `0x1` CD_ON | `[27:22]` t LSB, `[21:11]` x, `[10:0]` y | an event at `(time_high << 6) \| lsb` |
//! | `0x8` EVT_TIME_HIGH | `[27:0]` bits 33..6 of the time base | |
//! | `0xA` EXT_TRIGGER | `[27:22]` t LSB, `[12:8]` channel, `[0]` edge | |
//! | `0xE` OTHERS, `0xF` CONTINUED | vendor data | skipped |
//!
//! (Prophesee, *EVT 2.0 Format*, Metavision SDK documentation; OpenEB
//! `hal/cpp/include/metavision/hal/decoders/evt2/`.) The time base has 34 bits and wraps every
//! 2³⁴ µs (4 h 46 min): a TIME_HIGH that falls by at least half its range starts a new loop, so
//! decoded timestamps keep increasing; a smaller fall (which the format does not produce) is
//! decoded as written and left to [`EventValidator`](crate::event::EventValidator). Events
//! before the first TIME_HIGH have no time base and are counted, not emitted (as OpenEB does).
//! Other word types are reserved and counted.

use std::io::{self, Write};

use super::header::{EvtVersion, PropheseeHeader};
use super::words::{WordDecoder, WordFramer};
use crate::event::{Event, SensorSize, Timestamp};
use crate::io::{DecodeError, Decoder, Packet, Trigger, TriggerSource};

const CD_OFF: u32 = 0x0;
const CD_ON: u32 = 0x1;
const TIME_HIGH: u32 = 0x8;
const EXT_TRIGGER: u32 = 0xA;
const OTHERS: u32 = 0xE;
const CONTINUED: u32 = 0xF;
/// Bits of the time base.
const TIME_BITS: u32 = 34;

/// Counts of words that produced no item.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WordCounts {
    /// CD and trigger words before the first TIME_HIGH (no time base yet).
    pub before_time_base: u64,
    /// OTHERS and CONTINUED words (vendor data).
    pub vendor: u64,
    /// Words of a reserved type.
    pub reserved: u64,
    /// Times the time base wrapped.
    pub time_loops: u64,
}

/// Incremental EVT 2.0 decoder (header optional). See the [module docs](self).
#[derive(Debug)]
pub struct Evt2Decoder {
    words: WordFramer<4>,
    state: Evt2State,
}

/// What EVT 2.0 words decode against.
#[derive(Debug, Default)]
struct Evt2State {
    /// The current time base, `loops · 2³⁴ + time_high · 64`.
    base: i64,
    time_high: u32,
    have_time_high: bool,
    counts: WordCounts,
}

impl Default for Evt2Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Evt2Decoder {
    /// A decoder at the start of a stream.
    pub fn new() -> Self {
        Evt2Decoder {
            words: WordFramer::new(EvtVersion::Evt2),
            state: Evt2State::default(),
        }
    }

    /// The header (complete once [`Decoder::header_done`]).
    pub fn header(&self) -> &PropheseeHeader {
        self.words.header()
    }

    /// Words that produced no item.
    pub fn counts(&self) -> WordCounts {
        self.state.counts
    }
}

impl WordDecoder<4> for Evt2State {
    #[inline(always)]
    fn word(&mut self, bytes: [u8; 4], out: &mut Packet) {
        self.decode(u32::from_le_bytes(bytes), out);
    }
}

impl Evt2State {
    #[inline(always)]
    fn decode(&mut self, w: u32, out: &mut Packet) {
        match w >> 28 {
            CD_OFF | CD_ON => {
                if self.have_time_high {
                    out.events.push(Event::new(
                        Timestamp(self.base + i64::from((w >> 22) & 0x3f)),
                        ((w >> 11) & 0x7ff) as u16,
                        (w & 0x7ff) as u16,
                        w >> 28 == CD_ON,
                    ));
                } else {
                    self.counts.before_time_base += 1;
                }
            }
            TIME_HIGH => {
                let th = w & 0x0fff_ffff;
                let mut loops = self.base >> TIME_BITS;
                if self.have_time_high && th < self.time_high && self.time_high - th >= 1 << 27 {
                    loops += 1;
                    self.counts.time_loops += 1;
                }
                self.time_high = th;
                self.have_time_high = true;
                self.base = (loops << TIME_BITS) | (i64::from(th) << 6);
            }
            EXT_TRIGGER => {
                if self.have_time_high {
                    out.triggers.push(Trigger {
                        t: Timestamp(self.base + i64::from((w >> 22) & 0x3f)),
                        source: TriggerSource::Edge {
                            channel: ((w >> 8) & 0x1f) as u8,
                            rising: w & 1 == 1,
                        },
                    });
                } else {
                    self.counts.before_time_base += 1;
                }
            }
            OTHERS | CONTINUED => self.counts.vendor += 1,
            _ => self.counts.reserved += 1,
        }
    }
}

impl Decoder for Evt2Decoder {
    fn feed(&mut self, chunk: &[u8], out: &mut Packet) -> Result<(), DecodeError> {
        self.words.feed(chunk, out, &mut self.state)
    }

    fn finish(&mut self, _out: &mut Packet) -> Result<(), DecodeError> {
        self.words.finish()
    }

    fn header_done(&self) -> bool {
        self.words.header_done()
    }

    fn sensor(&self) -> Option<SensorSize> {
        self.words.header().sensor()
    }

    fn bytes_fed(&self) -> u64 {
        self.words.bytes_fed()
    }
}

/// Writes events as an EVT 2.0 RAW file: a `%` header declaring `evt 2.0` and the geometry, then
/// one TIME_HIGH word whenever bits 33..6 of the time change and one CD word per event.
///
/// Timestamps must be non-negative; they are written modulo 2³⁴ µs, as a camera's counter wraps
/// (the decoder restores the loops, so a write-read round trip is exact for streams starting
/// below 2³⁴ µs whose consecutive events are less than 2³³ µs apart). Coordinates must fit in
/// 11 bits (< 2048), the format's limit.
#[derive(Debug)]
pub struct Evt2Writer<W: Write> {
    inner: W,
    buf: Vec<u8>,
    time_high: Option<u32>,
    written: u64,
}

impl<W: Write> Evt2Writer<W> {
    /// Writes the header for `sensor` and returns the writer.
    pub fn new(mut inner: W, sensor: SensorSize) -> io::Result<Self> {
        let (w, h) = (sensor.width(), sensor.height());
        if w > 2048 || h > 2048 {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("EVT 2.0 holds sensors up to 2048x2048, not {sensor}"),
            ));
        }
        write!(
            inner,
            "% evt 2.0\n% format EVT2;height={h};width={w}\n% geometry {w}x{h}\n\
             % integrator_name evstream\n% end\n"
        )?;
        Ok(Evt2Writer {
            inner,
            buf: Vec::new(),
            time_high: None,
            written: 0,
        })
    }

    /// Writes `events`.
    pub fn write_events(&mut self, events: &[Event]) -> io::Result<()> {
        self.buf.clear();
        self.buf.reserve(events.len() * 4 + 64);
        for e in events {
            if e.t.0 < 0 || e.x >= 2048 || e.y >= 2048 {
                self.inner.write_all(&self.buf)?;
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!(
                        "EVT 2.0 cannot hold the event ({}, {}) at {} s (needs t >= 0, x and y < 2048)",
                        e.x, e.y, e.t
                    ),
                ));
            }
            let t = (e.t.0 as u64) & ((1 << TIME_BITS) - 1);
            let th = (t >> 6) as u32;
            if self.time_high != Some(th) {
                self.buf
                    .extend_from_slice(&((TIME_HIGH << 28) | th).to_le_bytes());
                self.time_high = Some(th);
            }
            let w = (u32::from(e.polarity) << 28)
                | (((t & 0x3f) as u32) << 22)
                | (u32::from(e.x) << 11)
                | u32::from(e.y);
            self.buf.extend_from_slice(&w.to_le_bytes());
            self.written += 1;
        }
        self.inner.write_all(&self.buf)
    }

    /// Events written so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Flushes and returns the underlying writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.inner.flush()?;
        Ok(self.inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::{DecodeErrorKind, decode_split};
    use proptest::prelude::*;

    fn cd(on: bool, lsb: u32, x: u32, y: u32) -> u32 {
        (u32::from(on) << 28) | (lsb << 22) | (x << 11) | y
    }

    fn bytes(words: &[u32]) -> Vec<u8> {
        words.iter().flat_map(|w| w.to_le_bytes()).collect()
    }

    #[test]
    fn decodes_hand_built_words() {
        let mut input = b"% evt 2.0\n% geometry 640x480\n".to_vec();
        input.extend(bytes(&[
            cd(true, 1, 5, 5), // before any TIME_HIGH: counted, not emitted
            0x8000_0010,       // time high 16 -> base 1024
            cd(true, 3, 639, 479),
            cd(false, 63, 0, 0),
            0xA000_0000 | (5 << 22) | (1 << 8) | 1,
            0xE000_0000,
            0x3000_0000,
        ]));
        let mut d = Evt2Decoder::new();
        let mut out = Packet::new();
        d.feed(&input, &mut out).unwrap();
        d.finish(&mut out).unwrap();
        assert_eq!(d.sensor(), SensorSize::new(640, 480));
        assert_eq!(
            out.events,
            vec![
                Event::new(Timestamp(1027), 639, 479, true),
                Event::new(Timestamp(1087), 0, 0, false),
            ]
        );
        assert_eq!(
            out.triggers,
            vec![Trigger {
                t: Timestamp(1029),
                source: TriggerSource::Edge {
                    channel: 1,
                    rising: true
                }
            }]
        );
        assert_eq!(
            d.counts(),
            WordCounts {
                before_time_base: 1,
                vendor: 1,
                reserved: 1,
                time_loops: 0
            }
        );
    }

    #[test]
    fn the_time_base_wraps_forward() {
        let input = bytes(&[
            0x8fff_ffff,
            cd(true, 63, 1, 1),
            0x8000_0000,
            cd(true, 0, 1, 1),
        ]);
        let (out, err) = decode_split(Evt2Decoder::new(), &input, &[]);
        assert_eq!(err, None);
        assert_eq!(out.events[0].t, Timestamp((1 << 34) - 1));
        assert_eq!(out.events[1].t, Timestamp(1 << 34));
    }

    #[test]
    fn a_partial_word_is_a_truncation_at_its_offset() {
        let mut input = b"% evt 2.0\n".to_vec();
        input.extend(bytes(&[0x8000_0001, cd(true, 0, 1, 1)]));
        input.extend([1, 2]);
        let (out, err) = decode_split(Evt2Decoder::new(), &input, &[]);
        assert_eq!(out.events.len(), 1);
        assert_eq!(err, Some(DecodeError::new(18, DecodeErrorKind::Truncated)));
        let wrong = b"% evt 3.0\n\x00\x00";
        let (_, err) = decode_split(Evt2Decoder::new(), wrong, &[3]);
        assert!(matches!(err.unwrap().kind, DecodeErrorKind::Unsupported(_)));
    }

    #[test]
    fn write_then_read_is_identity_including_a_wrap() {
        let events = vec![
            Event::new(Timestamp(0), 0, 0, false),
            Event::new(Timestamp(63), 2047, 2047, true),
            Event::new(Timestamp(64), 1, 2, true),
            Event::new(Timestamp(1_000_000), 3, 4, false),
            Event::new(Timestamp((1 << 34) - 1), 5, 6, true),
            Event::new(Timestamp((1 << 34) + 100), 7, 8, false),
        ];
        let mut w = Evt2Writer::new(Vec::new(), SensorSize::new(2048, 2048).unwrap()).unwrap();
        w.write_events(&events).unwrap();
        let bytes = w.finish().unwrap();
        let (out, err) = decode_split(Evt2Decoder::new(), &bytes, &[7]);
        assert_eq!(err, None);
        assert_eq!(out.events, events);
        let mut w = Evt2Writer::new(Vec::new(), SensorSize::DAVIS346).unwrap();
        assert!(
            w.write_events(&[Event::new(Timestamp(-1), 0, 0, true)])
                .is_err()
        );
        assert!(
            w.write_events(&[Event::new(Timestamp(1), 2048, 0, true)])
                .is_err()
        );
    }

    proptest! {
        #[test]
        fn any_split_gives_the_same_items_and_error(
            words in proptest::collection::vec(any::<u32>(), 0..200),
            tail in 0usize..4,
            header in any::<bool>(),
            cuts in proptest::collection::vec(0usize..900, 0..6),
        ) {
            let mut input = if header { b"% evt 2.0\n% geometry 64x64\n".to_vec() } else { vec![] };
            input.extend(bytes(&words));
            input.extend(std::iter::repeat_n(0x81u8, tail));
            let mut cuts = cuts;
            cuts.sort();
            let whole = decode_split(Evt2Decoder::new(), &input, &[]);
            prop_assert_eq!(decode_split(Evt2Decoder::new(), &input, &cuts), whole);
        }
    }
}
