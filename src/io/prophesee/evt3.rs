//! Prophesee EVT 3.0: 16-bit little-endian words, the type in bits 15..12, decoded against a
//! state (row, vector base, polarity, time base) that each word updates.
//!
//! Per the specification (Prophesee, *EVT 3.0 Format*, Metavision SDK documentation):
//!
//! | type | payload | effect |
//! |---|---|---|
//! | `0x0` EVT_ADDR_Y | `[11]` system type, `[10:0]` y | sets the row |
//! | `0x2` EVT_ADDR_X | `[11]` polarity, `[10:0]` x | one event at (x, row), current time |
//! | `0x3` VECT_BASE_X | `[11]` polarity, `[10:0]` x | sets the vector base and polarity |
//! | `0x4` VECT_12 | `[11:0]` valid | an event at base + i for each set bit i; base += 12 |
//! | `0x5` VECT_8 | `[7:0]` valid | an event at base + i for each set bit i; base += 8 |
//! | `0x6` EVT_TIME_LOW | `[11:0]` | time bits 11..0 |
//! | `0x8` EVT_TIME_HIGH | `[11:0]` | time bits 23..12 |
//! | `0xA` EXT_TRIGGER | `[11:8]` channel, `[0]` edge | a trigger at the current time |
//! | `0x7`, `0xE`, `0xF` | CONTINUED_4, OTHERS, CONTINUED_12 | vendor data, skipped |
//!
//! **Time.** "To reconstitute the full event timestamp, the EVT_TIME_LOW information must be
//! concatenated with the last EVT_TIME_HIGH event received prior to EVT_TIME_LOW", and "within a
//! Time Low period, the same Time High value is repeated 256 times (every 16 µs). This
//! redundancy allows to resynchronize faster": a repeated TIME_HIGH carries no new information
//! and changes nothing. A TIME_HIGH with a new value starts its 4096 µs period: the time is
//! `high << 12` until the next TIME_LOW (as OpenEB's decoder does). When TIME_LOW wraps past
//! 4095 the *sensor* sends the incremented TIME_HIGH; the decoder adds nothing itself (adding a
//! period on the TIME_LOW wrap as well would count it twice). TIME_HIGH "is monotonic
//! irrespective of the event source" and wraps after 16.777215 s: a fall of at least half its
//! range (2048 periods) is a wrap and starts a new loop of 2²⁴ µs, so timestamps keep
//! increasing; a smaller fall (not produced by the format) is decoded as written and left to
//! [`EventValidator`](crate::event::EventValidator). Events before the first TIME_HIGH have no
//! time base and are counted, not emitted.

use std::io::{self, Write};

use super::evt2::WordCounts;
use super::header::{EvtVersion, PropheseeHeader};
use super::words::{WordDecoder, WordFramer};
use crate::event::{Event, SensorSize, Timestamp};
use crate::io::{DecodeError, Decoder, Packet, Trigger, TriggerSource};

const ADDR_Y: u16 = 0x0;
const ADDR_X: u16 = 0x2;
const VECT_BASE_X: u16 = 0x3;
const VECT_12: u16 = 0x4;
const VECT_8: u16 = 0x5;
const TIME_LOW: u16 = 0x6;
const CONTINUED_4: u16 = 0x7;
const TIME_HIGH: u16 = 0x8;
const EXT_TRIGGER: u16 = 0xA;
const OTHERS: u16 = 0xE;
const CONTINUED_12: u16 = 0xF;

/// Incremental EVT 3.0 decoder (header optional). See the [module docs](self).
#[derive(Debug)]
pub struct Evt3Decoder {
    words: WordFramer<2>,
    state: Evt3State,
}

/// What EVT 3.0 words decode against.
#[derive(Debug, Default)]
struct Evt3State {
    y: u16,
    base_x: u16,
    polarity: bool,
    time_high: u16,
    time_low: u16,
    have_time_high: bool,
    /// Loops of 2²⁴ µs.
    loops: i64,
    /// The current time, kept up to date by TIME_HIGH and TIME_LOW.
    t: i64,
    counts: WordCounts,
}

impl Default for Evt3Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Evt3Decoder {
    /// A decoder at the start of a stream.
    pub fn new() -> Self {
        Evt3Decoder {
            words: WordFramer::new(EvtVersion::Evt3),
            state: Evt3State::default(),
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

impl WordDecoder<2> for Evt3State {
    #[inline(always)]
    fn word(&mut self, bytes: [u8; 2], out: &mut Packet) {
        self.decode(u16::from_le_bytes(bytes), out);
    }
}

impl Evt3State {
    #[inline(always)]
    fn vector(&mut self, mut valid: u32, width: u16, out: &mut Packet) {
        if self.have_time_high {
            let t = Timestamp(self.t);
            while valid != 0 {
                let i = valid.trailing_zeros() as u16;
                valid &= valid - 1;
                out.events.push(Event::new(
                    t,
                    self.base_x.saturating_add(i),
                    self.y,
                    self.polarity,
                ));
            }
        } else {
            self.counts.before_time_base += u64::from(valid.count_ones());
        }
        self.base_x = self.base_x.saturating_add(width);
    }

    #[inline(always)]
    fn decode(&mut self, w: u16, out: &mut Packet) {
        let payload = w & 0x0fff;
        match w >> 12 {
            ADDR_Y => self.y = w & 0x07ff,
            ADDR_X => {
                if self.have_time_high {
                    out.events.push(Event::new(
                        Timestamp(self.t),
                        w & 0x07ff,
                        self.y,
                        w & 0x0800 != 0,
                    ));
                } else {
                    self.counts.before_time_base += 1;
                }
            }
            VECT_BASE_X => {
                self.base_x = w & 0x07ff;
                self.polarity = w & 0x0800 != 0;
            }
            VECT_12 => self.vector(u32::from(payload), 12, out),
            VECT_8 => self.vector(u32::from(payload & 0xff), 8, out),
            TIME_LOW => {
                self.time_low = payload;
                self.t = (self.loops << 24) | i64::from(self.time_high) << 12 | i64::from(payload);
            }
            TIME_HIGH => {
                if !self.have_time_high || payload != self.time_high {
                    if self.have_time_high
                        && payload < self.time_high
                        && self.time_high - payload >= 2048
                    {
                        self.loops += 1;
                        self.counts.time_loops += 1;
                    }
                    self.have_time_high = true;
                    self.time_high = payload;
                    self.time_low = 0;
                    self.t = (self.loops << 24) | i64::from(payload) << 12;
                }
            }
            EXT_TRIGGER => {
                if self.have_time_high {
                    out.triggers.push(Trigger {
                        t: Timestamp(self.t),
                        source: TriggerSource::Edge {
                            channel: ((w >> 8) & 0xf) as u8,
                            rising: w & 1 == 1,
                        },
                    });
                } else {
                    self.counts.before_time_base += 1;
                }
            }
            CONTINUED_4 | OTHERS | CONTINUED_12 => self.counts.vendor += 1,
            _ => self.counts.reserved += 1,
        }
    }
}

impl Decoder for Evt3Decoder {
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

/// Writes events as an EVT 3.0 RAW file, as an IMX636 would: TIME_HIGH when bits 23..12 of the
/// time change, TIME_LOW when bits 11..0 change, EVT_ADDR_Y when the row changes, and runs of
/// events with the same time, row and polarity within 12 columns as VECT_BASE_X + VECT_12;
/// other events as EVT_ADDR_X.
///
/// Timestamps must be non-negative and are written modulo 2²⁴ µs (the decoder restores the
/// loops when consecutive events are less than 2²³ µs apart); coordinates must be below 2048.
#[derive(Debug)]
pub struct Evt3Writer<W: Write> {
    inner: W,
    buf: Vec<u8>,
    time_high: Option<u16>,
    time_low: Option<u16>,
    y: Option<u16>,
    written: u64,
}

impl<W: Write> Evt3Writer<W> {
    /// Writes the header for `sensor` and returns the writer.
    pub fn new(mut inner: W, sensor: SensorSize) -> io::Result<Self> {
        let (w, h) = (sensor.width(), sensor.height());
        if w > 2048 || h > 2048 {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("EVT 3.0 holds sensors up to 2048x2048, not {sensor}"),
            ));
        }
        write!(
            inner,
            "% evt 3.0\n% format EVT3;height={h};width={w}\n% geometry {w}x{h}\n\
             % integrator_name evstream\n% end\n"
        )?;
        Ok(Evt3Writer {
            inner,
            buf: Vec::new(),
            time_high: None,
            time_low: None,
            y: None,
            written: 0,
        })
    }

    fn push(&mut self, ty: u16, payload: u16) {
        self.buf
            .extend_from_slice(&((ty << 12) | payload).to_le_bytes());
    }

    /// Writes `events`.
    pub fn write_events(&mut self, events: &[Event]) -> io::Result<()> {
        self.buf.clear();
        let mut i = 0;
        while i < events.len() {
            let e = events[i];
            if e.t.0 < 0 || e.x >= 2048 || e.y >= 2048 {
                self.inner.write_all(&self.buf)?;
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!(
                        "EVT 3.0 cannot hold the event ({}, {}) at {} s (needs t >= 0, x and y < 2048)",
                        e.x, e.y, e.t
                    ),
                ));
            }
            let t = (e.t.0 as u64 & 0xff_ffff) as u32;
            let (high, low) = ((t >> 12) as u16, (t & 0xfff) as u16);
            if self.time_high != Some(high) {
                self.push(TIME_HIGH, high);
                self.time_high = Some(high);
                self.time_low = None;
            }
            if self.time_low != Some(low) {
                self.push(TIME_LOW, low);
                self.time_low = Some(low);
            }
            if self.y != Some(e.y) {
                self.push(ADDR_Y, e.y);
                self.y = Some(e.y);
            }
            // The run of events that one VECT_12 can carry.
            let mut mask = 1u16;
            let mut j = i + 1;
            while j < events.len() {
                let f = events[j];
                let (prev, dx) = (events[j - 1].x, f.x.wrapping_sub(e.x));
                if f.t != e.t || f.y != e.y || f.polarity != e.polarity || f.x <= prev || dx >= 12 {
                    break;
                }
                mask |= 1 << dx;
                j += 1;
            }
            let pol = u16::from(e.polarity) << 11;
            if j - i >= 2 {
                self.push(VECT_BASE_X, pol | e.x);
                self.push(VECT_12, mask);
            } else {
                self.push(ADDR_X, pol | e.x);
            }
            self.written += (j - i) as u64;
            i = j;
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
    use crate::io::decode_split;
    use proptest::prelude::*;

    fn bytes(words: &[u16]) -> Vec<u8> {
        words.iter().flat_map(|w| w.to_le_bytes()).collect()
    }

    fn ev(t: i64, x: u16, y: u16, p: bool) -> Event {
        Event::new(Timestamp(t), x, y, p)
    }

    #[test]
    fn vectors_single_events_and_triggers() {
        let input = bytes(&[
            0x2005,              // before any TIME_HIGH: counted
            0x8001,              // time high 1 -> t = 4096
            0x0010,              // y = 16
            0x2805,              // ON at x 5
            0x6002,              // time low 2 -> t = 4098
            0x3864,              // base x 100, ON
            0x4801,              // VECT_12: bits 0 and 11 -> x 100, 111; base 112
            0x5f03,              // VECT_8 (bits 8..11 unused): bits 0,1 -> 112, 113; base 120
            0x2000 | 0x0800 | 7, // single ON at 7
            0xa101,              // trigger channel 1 rising
            0x7000,
            0xe000,
            0xf000,
            0x1000,
        ]);
        let (out, err) = decode_split(Evt3Decoder::new(), &input, &[]);
        assert_eq!(err, None);
        assert_eq!(
            out.events,
            vec![
                ev(4096, 5, 16, true),
                ev(4098, 100, 16, true),
                ev(4098, 111, 16, true),
                ev(4098, 112, 16, true),
                ev(4098, 113, 16, true),
                ev(4098, 7, 16, true),
            ]
        );
        assert_eq!(out.triggers.len(), 1);
        let mut d = Evt3Decoder::new();
        d.feed(&input, &mut Packet::new()).unwrap();
        let c = d.counts();
        assert_eq!((c.before_time_base, c.vendor, c.reserved), (1, 3, 1));
    }

    #[test]
    fn repeated_time_high_keeps_time_low_and_a_new_one_resets_it() {
        let input = bytes(&[
            0x8aae, 0x66e0, 0x2001, // t = 0xaae6e0
            0x8aae, 0x2002, // redundant TIME_HIGH: same time
            0x66e1, 0x8aae, 0x8aae, 0x2003, // still 0xaae6e1
            0x8aaf, 0x2004, // new period, no TIME_LOW yet: 0xaaf000
            0x6005, 0x2005, // 0xaaf005
        ]);
        let (out, err) = decode_split(Evt3Decoder::new(), &input, &[]);
        assert_eq!(err, None);
        let ts: Vec<i64> = out.events.iter().map(|e| e.t.0).collect();
        assert_eq!(ts, vec![0xaae6e0, 0xaae6e0, 0xaae6e1, 0xaaf000, 0xaaf005]);
    }

    #[test]
    fn time_low_wrap_is_not_counted_twice_and_time_high_wraps_into_a_new_loop() {
        let input = bytes(&[
            0x8005, 0x6fff, 0x2001, // 5·4096 + 4095
            0x8006, 0x6000, 0x2001, // next period: + 1 µs, not + 4097
            0x8fff, 0x6fff, 0x2001, // 2^24 - 1
            0x8000, 0x6000, 0x2001, // wrap: 2^24
            0x8003, 0x2001, 0x8002, 0x2001, // a small fall is taken as written
        ]);
        let (out, _) = decode_split(Evt3Decoder::new(), &input, &[]);
        let ts: Vec<i64> = out.events.iter().map(|e| e.t.0).collect();
        assert_eq!(
            ts,
            vec![
                5 * 4096 + 4095,
                6 * 4096,
                (1 << 24) - 1,
                1 << 24,
                (1 << 24) + 3 * 4096,
                (1 << 24) + 2 * 4096
            ]
        );
    }

    #[test]
    fn write_then_read_is_identity() {
        let events = vec![
            ev(0, 0, 0, false),
            ev(10, 3, 1, true),
            ev(10, 4, 1, true),
            ev(10, 14, 1, true),
            ev(10, 15, 1, true), // outside the first vector's 12 columns
            ev(10, 2047, 2047, false),
            ev(5000, 7, 7, true),
            ev(10_000_000, 7, 7, true),
            ev((1 << 24) + 3, 1, 1, true),
        ];
        let mut w = Evt3Writer::new(Vec::new(), SensorSize::new(2048, 2048).unwrap()).unwrap();
        w.write_events(&events).unwrap();
        let bytes = w.finish().unwrap();
        let (out, err) = decode_split(Evt3Decoder::new(), &bytes, &[11]);
        assert_eq!(err, None);
        assert_eq!(out.events, events);
    }

    fn arb_events() -> impl Strategy<Value = Vec<Event>> {
        proptest::collection::vec((0i64..5000, 0u16..40, 0u16..4, any::<bool>()), 0..300).prop_map(
            |v| {
                let mut t = 0;
                v.into_iter()
                    .map(|(dt, x, y, p)| {
                        t += dt / 1000; // many equal times, so vectors occur
                        ev(t, x, y, p)
                    })
                    .collect()
            },
        )
    }

    proptest! {
        #[test]
        fn written_streams_decode_to_their_events(events in arb_events(), cut in 0usize..2000) {
            let mut w = Evt3Writer::new(Vec::new(), SensorSize::new(64, 64).unwrap()).unwrap();
            w.write_events(&events).unwrap();
            let bytes = w.finish().unwrap();
            let (out, err) = decode_split(Evt3Decoder::new(), &bytes, &[cut]);
            prop_assert_eq!(err, None);
            prop_assert_eq!(out.events, events);
        }

        #[test]
        fn any_split_gives_the_same_items_and_error(
            words in proptest::collection::vec(any::<u16>(), 0..300),
            odd in any::<bool>(),
            cuts in proptest::collection::vec(0usize..700, 0..6),
        ) {
            let mut input = b"% evt 3.0\n".to_vec();
            input.extend(bytes(&words));
            if odd { input.push(0x80); }
            let mut cuts = cuts;
            cuts.sort();
            let whole = decode_split(Evt3Decoder::new(), &input, &[]);
            prop_assert_eq!(decode_split(Evt3Decoder::new(), &input, &cuts), whole);
        }
    }
}
