//! CSV events: `t,x,y,p` with `t` an integer number of microseconds, `p` `1`/`0` (also `-1`,
//! `+1`, `true`, `false`).
//!
//! An optional header line names the columns (`t` or `timestamp`, `x`, `y`, `p` or `polarity`
//! or `on`, in any order, other columns ignored; faery writes `t,x,y,on`); without one the
//! columns are `t,x,y,p`. Blank lines and `#` comments are skipped; fields may be padded with
//! blanks. The [`CsvWriter`] writes the header `t,x,y,p`.

use std::io::{self, Write};

use crate::event::{Event, Timestamp};
use crate::io::text::{RecordParser, TextErrorKind, TextReader, parse_u16, push_u64};

/// Parses CSV event lines (stateful: the first line may be a header).
#[derive(Clone, Copy, Debug, Default)]
pub struct CsvParser {
    /// Column of t, x, y, p.
    columns: Option<[usize; 4]>,
    /// Records (or the header) seen: a header is only accepted first.
    lines: u64,
}

fn parse_micros(f: &[u8]) -> Option<i64> {
    let (neg, digits) = match f {
        [b'-', rest @ ..] => (true, rest),
        [b'+', rest @ ..] => (false, rest),
        _ => (false, f),
    };
    if digits.is_empty() || digits.len() > 19 {
        return None;
    }
    let mut v: i64 = 0;
    for &c in digits {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        v = v.checked_mul(10)?.checked_add(i64::from(d))?;
    }
    Some(if neg { -v } else { v })
}

fn parse_polarity(f: &[u8]) -> Option<bool> {
    match f {
        b"1" | b"+1" | b"true" | b"True" | b"TRUE" => Some(true),
        b"0" | b"-1" | b"false" | b"False" | b"FALSE" => Some(false),
        _ => None,
    }
}

impl CsvParser {
    fn header(line: &[u8]) -> Result<[usize; 4], TextErrorKind> {
        let mut cols = [usize::MAX; 4];
        for (i, name) in line.split(|&b| b == b',').enumerate() {
            let name = name.trim_ascii().to_ascii_lowercase();
            let slot = match name.as_slice() {
                b"t" | b"ts" | b"timestamp" | b"t_us" | b"time" => 0,
                b"x" => 1,
                b"y" => 2,
                b"p" | b"pol" | b"polarity" | b"on" => 3,
                _ => continue,
            };
            if cols[slot] == usize::MAX {
                cols[slot] = i;
            }
        }
        if cols.contains(&usize::MAX) {
            return Err(TextErrorKind::CsvHeader);
        }
        Ok(cols)
    }
}

impl RecordParser for CsvParser {
    type Record = Event;

    fn parse(&mut self, line: &[u8]) -> Result<Event, TextErrorKind> {
        let cols = self.columns.unwrap_or([0, 1, 2, 3]);
        let width = cols.iter().max().copied().unwrap_or(3) + 1;
        let mut f: [&[u8]; 4] = [b""; 4];
        let mut n = 0;
        for (i, field) in line.split(|&b| b == b',').enumerate() {
            if let Some(slot) = cols.iter().position(|&c| c == i) {
                f[slot] = field.trim_ascii();
            }
            n += 1;
        }
        if (self.columns.is_none() && n != 4) || n < width {
            return Err(TextErrorKind::FieldCount {
                expected: width.max(4),
                found: n,
            });
        }
        let t = parse_micros(f[0]).ok_or(TextErrorKind::Micros)?;
        let x = parse_u16(f[1]).ok_or(TextErrorKind::Integer { field: "x" })?;
        let y = parse_u16(f[2]).ok_or(TextErrorKind::Integer { field: "y" })?;
        let p = parse_polarity(f[3]).ok_or(TextErrorKind::Polarity)?;
        Ok(Event::new(Timestamp(t), x, y, p))
    }

    fn parse_into(&mut self, line: &[u8], out: &mut Vec<Event>) -> Result<(), TextErrorKind> {
        self.lines += 1;
        if self.lines == 1 && line.iter().any(u8::is_ascii_alphabetic) && {
            let first = line.split(|&b| b == b',').next().unwrap_or(b"");
            parse_micros(first.trim_ascii()).is_none()
        } {
            self.columns = Some(Self::header(line)?);
            return Ok(());
        }
        out.push(self.parse(line)?);
        Ok(())
    }
}

/// Streaming reader of CSV events (see [`TextReader`] for packets and errors).
pub type CsvReader<R> = TextReader<R, CsvParser>;

/// Writes events as CSV: the header `t,x,y,p`, then `t,x,y,p` lines (`t` in µs, `p` 0 or 1).
#[derive(Debug)]
pub struct CsvWriter<W: Write> {
    inner: W,
    buf: Vec<u8>,
    written: u64,
}

impl<W: Write> CsvWriter<W> {
    /// Writes the header and returns the writer.
    pub fn new(mut inner: W) -> io::Result<Self> {
        inner.write_all(b"t,x,y,p\n")?;
        Ok(CsvWriter {
            inner,
            buf: Vec::new(),
            written: 0,
        })
    }

    /// Writes `events`, one line each.
    pub fn write_events(&mut self, events: &[Event]) -> io::Result<()> {
        self.buf.clear();
        self.buf.reserve(events.len() * 24);
        for e in events {
            if e.t.0 < 0 {
                self.buf.push(b'-');
            }
            push_u64(&mut self.buf, e.t.0.unsigned_abs());
            self.buf.push(b',');
            push_u64(&mut self.buf, u64::from(e.x));
            self.buf.push(b',');
            push_u64(&mut self.buf, u64::from(e.y));
            self.buf
                .extend_from_slice(if e.polarity { b",1\n" } else { b",0\n" });
        }
        self.inner.write_all(&self.buf)?;
        self.written += events.len() as u64;
        Ok(())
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
    use crate::event::InvalidPolicy;
    use crate::io::text::LineDecoder;
    use proptest::prelude::*;

    fn read(text: &[u8]) -> Result<Vec<Event>, crate::io::ReadError> {
        let mut all = vec![];
        for p in CsvReader::new(text) {
            all.extend(p?);
        }
        Ok(all)
    }

    #[test]
    fn headers_orders_and_polarity_forms() {
        let e = |t, x, y, p| Event::new(Timestamp(t), x, y, p);
        assert_eq!(
            read(b"t,x,y,on\n5,1,2,true\n6,3,4,False\n").unwrap(),
            vec![e(5, 1, 2, true), e(6, 3, 4, false)]
        );
        assert_eq!(
            read(b"# faery\nx, y, polarity, timestamp, extra\n1, 2, 1, -7, z\n").unwrap(),
            vec![e(-7, 1, 2, true)]
        );
        assert_eq!(read(b"10,0,0,-1\r\n11,65535,1,+1").unwrap().len(), 2);
        assert!(read(b"a,b,c,d\n1,1,1,1\n").is_err());
        assert!(read(b"1,2,3\n").is_err());
        assert!(read(b"1.5,2,3,1\n").is_err());
        assert!(read(b"1,2,3,1\nt,x,y,p\n").is_err());
    }

    #[test]
    fn write_then_read_is_identity() {
        let events = vec![
            Event::new(Timestamp(i64::MIN + 1), 0, 0, false),
            Event::new(Timestamp(0), 65535, 65535, true),
            Event::new(Timestamp(1_600_000_000_123_456), 3, 4, true),
        ];
        let mut w = CsvWriter::new(Vec::new()).unwrap();
        w.write_events(&events).unwrap();
        let bytes = w.finish().unwrap();
        assert_eq!(read(&bytes).unwrap(), events);
    }

    proptest! {
        #[test]
        fn any_split_gives_the_same_events_and_error(
            text in "(t,x,y,p\n)?([0-9a-z,+ -]{0,12}\n){0,20}",
            cut in 0usize..300,
        ) {
            let bytes = text.as_bytes();
            let run = |cuts: &[usize]| {
                let mut d = LineDecoder::new(CsvParser::default(), InvalidPolicy::Reject);
                let mut out = vec![];
                let mut prev = 0;
                for &c in cuts.iter().chain(std::iter::once(&bytes.len())) {
                    let c = c.clamp(prev, bytes.len());
                    if let Err(e) = d.feed(&bytes[prev..c], &mut out) {
                        return (out, Some(e));
                    }
                    prev = c;
                }
                let e = d.finish(&mut out).err();
                (out, e)
            };
            prop_assert_eq!(run(&[cut]), run(&[]));
        }
    }
}
