//! Line-oriented text records: an incremental [`LineDecoder`] over byte chunks, a packet
//! [`TextReader`] over any [`Read`], and the number formatting the writers share.
//!
//! Lines end with `\n` (a `\r` before it is ignored); the last line needs no newline. Blank lines
//! and lines whose first non-blank character is `#` are skipped. Fields are separated by runs of
//! spaces or tabs. A line longer than [`MAX_LINE_LEN`] bytes is an error, which bounds the memory
//! a decoder holds whatever the input.

use std::fmt;
use std::io::Read;

use crate::event::{InvalidPolicy, ParseTimeError};

/// The longest line accepted, in bytes between two newlines (a `\r` before the newline counts).
pub const MAX_LINE_LEN: usize = 4096;

/// What is wrong with one line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum TextErrorKind {
    /// The line has the wrong number of fields.
    FieldCount {
        /// Fields a record of this kind has.
        expected: usize,
        /// Fields found on the line.
        found: usize,
    },
    /// The timestamp field is not a decimal number of seconds in range.
    Timestamp(ParseTimeError),
    /// An integer field (a pixel coordinate) is not an integer in `0..=65535`.
    Integer {
        /// The field's name.
        field: &'static str,
    },
    /// The polarity field is none of `0`, `1`, `-1`, `+1`.
    Polarity,
    /// A real-number field is not a finite number.
    Number {
        /// The field's name.
        field: &'static str,
    },
    /// The line exceeds [`MAX_LINE_LEN`] bytes.
    LineTooLong,
    /// A timestamp field is not an integer number of microseconds (CSV).
    Micros,
    /// A CSV header does not name the `t`, `x`, `y` and `p` columns.
    CsvHeader,
}

/// A bad line and where it is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TextError {
    /// Line number, from 1.
    pub line: u64,
    /// Byte offset of the start of the line in the stream.
    pub offset: u64,
    /// What is wrong.
    pub kind: TextErrorKind,
}

impl fmt::Display for TextError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {} (byte {}): ", self.line, self.offset)?;
        match self.kind {
            TextErrorKind::FieldCount { expected, found } => {
                write!(f, "expected {expected} fields, found {found}")
            }
            TextErrorKind::Timestamp(e) => write!(f, "bad timestamp: {e}"),
            TextErrorKind::Integer { field } => {
                write!(f, "bad {field}: expected an integer in 0..=65535")
            }
            TextErrorKind::Polarity => f.write_str("bad polarity: expected 0, 1, -1 or +1"),
            TextErrorKind::Number { field } => write!(f, "bad {field}: expected a finite number"),
            TextErrorKind::LineTooLong => write!(f, "line longer than {MAX_LINE_LEN} bytes"),
            TextErrorKind::Micros => f.write_str("bad t: expected an integer number of µs"),
            TextErrorKind::CsvHeader => f.write_str(
                "bad CSV header: expected columns named t (or timestamp), x, y and p (or polarity, on)",
            ),
        }
    }
}

impl std::error::Error for TextError {}

/// Turns one line into one record.
pub trait RecordParser {
    /// What a line holds.
    type Record;
    /// Parses `line` (no newline, no trailing `\r`; never blank or a comment).
    fn parse(&mut self, line: &[u8]) -> Result<Self::Record, TextErrorKind>;

    /// Parses `line` into `out`: one record, or none for lines that carry no record (a CSV
    /// header). The default pushes what [`parse`](Self::parse) returns.
    #[inline]
    fn parse_into(
        &mut self,
        line: &[u8],
        out: &mut Vec<Self::Record>,
    ) -> Result<(), TextErrorKind> {
        out.push(self.parse(line)?);
        Ok(())
    }
}

/// Position of the first `\n` in `bytes`, eight bytes at a time.
#[inline]
pub fn find_newline(bytes: &[u8]) -> Option<usize> {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const HIGHS: u64 = 0x8080_8080_8080_8080;
    const NL: u64 = 0x0a0a_0a0a_0a0a_0a0a;
    let mut chunks = bytes.chunks_exact(8);
    let mut base = 0;
    for chunk in &mut chunks {
        let word = u64::from_le_bytes(chunk.try_into().expect("chunks of 8"));
        let x = word ^ NL;
        // Exact zero-byte test: (x − 1) & !x & 0x80 is set in the lowest zero byte and never
        // below it, so the lowest set bit names the first newline.
        let found = x.wrapping_sub(ONES) & !x & HIGHS;
        if found != 0 {
            return Some(base + (found.trailing_zeros() / 8) as usize);
        }
        base += 8;
    }
    chunks
        .remainder()
        .iter()
        .position(|&b| b == b'\n')
        .map(|i| base + i)
}

/// Splits `line` into at most `N` whitespace-separated fields; returns how many there were in
/// all (possibly more than `N`).
#[inline]
pub fn split_fields<'a, const N: usize>(line: &'a [u8], fields: &mut [&'a [u8]; N]) -> usize {
    let mut count = 0;
    let mut i = 0;
    let n = line.len();
    while i < n {
        while i < n && (line[i] == b' ' || line[i] == b'\t') {
            i += 1;
        }
        if i == n {
            break;
        }
        let start = i;
        while i < n && line[i] != b' ' && line[i] != b'\t' {
            i += 1;
        }
        if count < N {
            fields[count] = &line[start..i];
        }
        count += 1;
    }
    count
}

/// Parses an unsigned decimal integer that fits in `u16`.
#[inline]
pub fn parse_u16(field: &[u8]) -> Option<u16> {
    if field.is_empty() || field.len() > 5 {
        return None;
    }
    let mut v: u32 = 0;
    for &c in field {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        v = v * 10 + u32::from(d);
    }
    u16::try_from(v).ok()
}

/// Parses a finite `f64`.
pub fn parse_f64(field: &[u8]) -> Option<f64> {
    std::str::from_utf8(field)
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|v| v.is_finite())
}

/// Incremental decoder of line records over byte chunks.
///
/// Feed chunks as they arrive with [`feed`](Self::feed) and end with [`finish`](Self::finish).
/// The records and the first error do not depend on where the chunks are cut. Under
/// [`InvalidPolicy::Reject`] the first bad line stops decoding: `feed` returns the error (every
/// record before it has been appended) and so does every later call. Under
/// [`InvalidPolicy::Skip`] bad lines are counted ([`skipped`](Self::skipped)), the first one is
/// kept for reporting ([`first_skipped`](Self::first_skipped)), and decoding goes on.
#[derive(Debug)]
pub struct LineDecoder<P> {
    parser: P,
    policy: InvalidPolicy,
    /// The start of a line whose end has not arrived yet.
    partial: Vec<u8>,
    /// Number of the next line to complete.
    line: u64,
    /// Stream offset of the start of the next line.
    offset: u64,
    skipped: u64,
    first_skipped: Option<TextError>,
    failed: Option<TextError>,
}

impl<P: RecordParser> LineDecoder<P> {
    /// A decoder using `parser`, treating bad lines by `policy`.
    pub fn new(parser: P, policy: InvalidPolicy) -> Self {
        LineDecoder {
            parser,
            policy,
            partial: Vec::new(),
            line: 1,
            offset: 0,
            skipped: 0,
            first_skipped: None,
            failed: None,
        }
    }

    /// Decodes the complete lines in `chunk` (together with what earlier chunks left open),
    /// appending records to `out`.
    pub fn feed(&mut self, chunk: &[u8], out: &mut Vec<P::Record>) -> Result<(), TextError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        let mut rest = chunk;
        if !self.partial.is_empty() {
            let Some(nl) = find_newline(rest) else {
                return self.extend_partial(rest);
            };
            self.extend_partial(&rest[..nl])?;
            let line = std::mem::take(&mut self.partial);
            let result = self.complete_line(&line, line.len() + 1, out);
            // Keep the allocation for the next open line.
            self.partial = line;
            self.partial.clear();
            result?;
            rest = &rest[nl + 1..];
        }
        while let Some(nl) = find_newline(rest) {
            let (line, tail) = rest.split_at(nl);
            if line.len() > MAX_LINE_LEN {
                return self.fail_overlong();
            }
            self.complete_line(line, nl + 1, out)?;
            rest = &tail[1..];
        }
        self.extend_partial(rest)
    }

    /// Decodes a last line that has no newline. Call once, at the end of the stream.
    pub fn finish(&mut self, out: &mut Vec<P::Record>) -> Result<(), TextError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        if !self.partial.is_empty() {
            let line = std::mem::take(&mut self.partial);
            self.complete_line(&line, line.len(), out)?;
        }
        Ok(())
    }

    /// Lines skipped as bad (under `Skip`).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// The first line skipped as bad, if any.
    pub fn first_skipped(&self) -> Option<TextError> {
        self.first_skipped
    }

    /// Lines completed so far.
    pub fn lines(&self) -> u64 {
        self.line - 1
    }

    /// Keeps the open end of a line, refusing to hold more than a line's worth.
    fn extend_partial(&mut self, bytes: &[u8]) -> Result<(), TextError> {
        if self.partial.len() + bytes.len() > MAX_LINE_LEN {
            self.partial.clear();
            return self.fail_overlong();
        }
        self.partial.extend_from_slice(bytes);
        Ok(())
    }

    /// An over-long line cannot be skipped without holding all of it, so it stops decoding under
    /// either policy (and so gives the same result wherever the chunks are cut).
    fn fail_overlong(&mut self) -> Result<(), TextError> {
        let err = TextError {
            line: self.line,
            offset: self.offset,
            kind: TextErrorKind::LineTooLong,
        };
        self.failed = Some(err);
        Err(err)
    }

    /// Parses one complete line of `consumed` bytes (newline included) and advances the cursor.
    fn complete_line(
        &mut self,
        line: &[u8],
        consumed: usize,
        out: &mut Vec<P::Record>,
    ) -> Result<(), TextError> {
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        let first = line.iter().position(|&b| b != b' ' && b != b'\t');
        let result = match first {
            None => Ok(()),
            Some(i) if line[i] == b'#' => Ok(()),
            Some(_) => match self.parser.parse_into(line, out) {
                Ok(()) => Ok(()),
                Err(kind) => return self.bad_line(kind, consumed),
            },
        };
        self.advance(consumed);
        result
    }

    fn advance(&mut self, consumed: usize) {
        self.line += 1;
        self.offset += consumed as u64;
    }

    fn bad_line(&mut self, kind: TextErrorKind, consumed: usize) -> Result<(), TextError> {
        let err = TextError {
            line: self.line,
            offset: self.offset,
            kind,
        };
        match self.policy {
            InvalidPolicy::Reject => {
                self.failed = Some(err);
                Err(err)
            }
            InvalidPolicy::Skip => {
                self.skipped += 1;
                self.first_skipped.get_or_insert(err);
                self.advance(consumed);
                Ok(())
            }
        }
    }
}

/// Size of the chunks a [`TextReader`] reads.
pub const READ_CHUNK: usize = 64 * 1024;

/// Reads line records from any [`Read`] in packets of a fixed size, in bounded memory.
///
/// Every packet but the last holds exactly `packet_size` records. On a bad line or an I/O error,
/// the records decoded before it are delivered first; the error follows on the next call, and
/// after it the reader yields nothing more. Use it through [`read_packet`](Self::read_packet)
/// (reusing one vector) or as an iterator of `Vec`s.
#[derive(Debug)]
pub struct TextReader<R, P: RecordParser> {
    source: R,
    decoder: LineDecoder<P>,
    chunk: Vec<u8>,
    pending: Vec<P::Record>,
    packet_size: usize,
    bytes_read: u64,
    error: Option<super::ReadError>,
    eof: bool,
    done: bool,
}

/// Default number of records per packet.
pub const DEFAULT_PACKET: usize = 4096;

impl<R: Read, P: RecordParser + Default> TextReader<R, P> {
    /// A reader of `source` that stops at the first bad line.
    pub fn new(source: R) -> Self {
        Self::with_policy(source, InvalidPolicy::Reject)
    }

    /// A reader of `source` with the given treatment of bad lines.
    pub fn with_policy(source: R, policy: InvalidPolicy) -> Self {
        Self::with_parser(source, P::default(), policy)
    }
}

impl<P: RecordParser + Default> TextReader<std::fs::File, P> {
    /// Opens a file for reading.
    pub fn open(path: impl AsRef<std::path::Path>) -> std::io::Result<Self> {
        Ok(Self::new(std::fs::File::open(path)?))
    }
}

impl<R: Read, P: RecordParser> TextReader<R, P> {
    /// A reader of `source` with `parser`, bad lines treated by `policy`.
    pub fn with_parser(source: R, parser: P, policy: InvalidPolicy) -> Self {
        TextReader {
            source,
            decoder: LineDecoder::new(parser, policy),
            chunk: vec![0; READ_CHUNK],
            pending: Vec::new(),
            packet_size: DEFAULT_PACKET,
            bytes_read: 0,
            error: None,
            eof: false,
            done: false,
        }
    }

    /// Sets the number of records per packet (at least 1).
    pub fn packet_size(mut self, records: usize) -> Self {
        self.packet_size = records.max(1);
        self
    }

    /// Bytes read from the source so far.
    pub fn bytes_read(&self) -> u64 {
        self.bytes_read
    }

    /// Bad lines skipped so far (under [`InvalidPolicy::Skip`]).
    pub fn skipped_lines(&self) -> u64 {
        self.decoder.skipped()
    }

    /// The first bad line skipped, if any.
    pub fn first_skipped(&self) -> Option<TextError> {
        self.decoder.first_skipped()
    }

    /// Appends the next packet to `out`; returns how many records it holds, 0 at the end.
    pub fn read_packet(&mut self, out: &mut Vec<P::Record>) -> Result<usize, super::ReadError> {
        if self.done {
            return Ok(0);
        }
        while self.pending.len() < self.packet_size && !self.eof && self.error.is_none() {
            self.fill();
        }
        if self.pending.is_empty() {
            if let Some(e) = self.error.take() {
                self.done = true;
                return Err(e);
            }
            return Ok(0);
        }
        let n = self.pending.len().min(self.packet_size);
        out.extend(self.pending.drain(..n));
        Ok(n)
    }

    /// Reads one chunk and decodes it into `pending`.
    fn fill(&mut self) {
        match self.source.read(&mut self.chunk) {
            Ok(0) => {
                self.eof = true;
                if let Err(e) = self.decoder.finish(&mut self.pending) {
                    self.error = Some(e.into());
                }
            }
            Ok(n) => {
                self.bytes_read += n as u64;
                if let Err(e) = self.decoder.feed(&self.chunk[..n], &mut self.pending) {
                    self.error = Some(e.into());
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                self.error = Some(super::ReadError::Io {
                    offset: self.bytes_read,
                    source: e,
                });
            }
        }
    }
}

impl<R: Read, P: RecordParser> Iterator for TextReader<R, P> {
    type Item = Result<Vec<P::Record>, super::ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let mut packet = Vec::with_capacity(self.packet_size);
        match self.read_packet(&mut packet) {
            Ok(0) => {
                self.done = true;
                None
            }
            Ok(_) => Some(Ok(packet)),
            Err(e) => Some(Err(e)),
        }
    }
}

/// Appends the decimal digits of `v`.
#[inline]
pub fn push_u64(buf: &mut Vec<u8>, mut v: u64) {
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    loop {
        i -= 1;
        digits[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    buf.extend_from_slice(&digits[i..]);
}

/// Appends `t` as seconds with six decimals (`2.097134`, `-0.000001`): exact, the inverse of
/// [`Timestamp::parse_seconds`](crate::event::Timestamp::parse_seconds).
#[inline]
pub fn push_seconds(buf: &mut Vec<u8>, t: crate::event::Timestamp) {
    if t.0 < 0 {
        buf.push(b'-');
    }
    let abs = t.0.unsigned_abs();
    push_u64(buf, abs / 1_000_000);
    buf.push(b'.');
    let frac = abs % 1_000_000;
    let mut digits = [b'0'; 6];
    let mut f = frac;
    for d in digits.iter_mut().rev() {
        *d = b'0' + (f % 10) as u8;
        f /= 10;
    }
    buf.extend_from_slice(&digits);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;

    /// Records each line's first field as bytes; fails on lines starting with "bad".
    struct Words;
    impl RecordParser for Words {
        type Record = Vec<u8>;
        fn parse(&mut self, line: &[u8]) -> Result<Vec<u8>, TextErrorKind> {
            if line.trim_ascii_start().starts_with(b"bad") {
                Err(TextErrorKind::Polarity)
            } else {
                Ok(line.to_vec())
            }
        }
    }

    fn decode_split(
        input: &[u8],
        cuts: &[usize],
        policy: InvalidPolicy,
    ) -> (Vec<Vec<u8>>, Option<TextError>) {
        let mut d = LineDecoder::new(Words, policy);
        let mut out = vec![];
        let mut prev = 0;
        let mut err = None;
        for &c in cuts.iter().chain(std::iter::once(&input.len())) {
            if let Err(e) = d.feed(&input[prev..c], &mut out) {
                err = Some(e);
                break;
            }
            prev = c;
        }
        if err.is_none() {
            err = d.finish(&mut out).err();
        }
        (out, err)
    }

    #[test]
    fn lines_comments_blanks_crlf_and_a_last_line_without_newline() {
        let input = b"a 1\r\n\n  # comment\n\t\nb 2\nc 3";
        let (out, err) = decode_split(input, &[], InvalidPolicy::Reject);
        assert_eq!(err, None);
        assert_eq!(out, vec![b"a 1".to_vec(), b"b 2".to_vec(), b"c 3".to_vec()]);
    }

    #[test]
    fn every_split_gives_the_same_records_and_error() {
        let input = b"a\nbb\r\n# c\nbad one\nd\n";
        let whole = decode_split(input, &[], InvalidPolicy::Reject);
        assert_eq!(whole.0, vec![b"a".to_vec(), b"bb".to_vec()]);
        assert_eq!(
            whole.1,
            Some(TextError {
                line: 4,
                offset: 10,
                kind: TextErrorKind::Polarity
            })
        );
        for i in 0..=input.len() {
            for j in i..=input.len() {
                assert_eq!(
                    decode_split(input, &[i, j], InvalidPolicy::Reject),
                    whole,
                    "{i} {j}"
                );
            }
        }
    }

    #[test]
    fn skip_counts_bad_lines_and_goes_on() {
        let input = b"a\nbad\nb\nbad again\n";
        let mut d = LineDecoder::new(Words, InvalidPolicy::Skip);
        let mut out = vec![];
        d.feed(input, &mut out).unwrap();
        d.finish(&mut out).unwrap();
        assert_eq!(out, vec![b"a".to_vec(), b"b".to_vec()]);
        assert_eq!(d.skipped(), 2);
        assert_eq!(d.first_skipped().unwrap().line, 2);
    }

    #[test]
    fn an_overlong_line_is_an_error_under_any_split() {
        let mut input = b"ok\n".to_vec();
        input.extend(std::iter::repeat_n(b'x', MAX_LINE_LEN + 10));
        input.extend_from_slice(b"\nok\n");
        for policy in [InvalidPolicy::Reject, InvalidPolicy::Skip] {
            let whole = decode_split(&input, &[], policy);
            assert_eq!(whole.0, vec![b"ok".to_vec()]);
            assert_eq!(whole.1.unwrap().kind, TextErrorKind::LineTooLong);
            assert_eq!(whole.1.unwrap().line, 2);
            for cut in [
                1,
                3,
                4,
                100,
                MAX_LINE_LEN,
                MAX_LINE_LEN + 3,
                MAX_LINE_LEN + 13,
            ] {
                assert_eq!(decode_split(&input, &[cut], policy), whole, "cut {cut}");
            }
        }
    }

    #[test]
    fn newline_search_matches_the_naive_one() {
        let mut rng = crate::rng::SeededRng::new(3);
        for len in 0..70 {
            for _ in 0..50 {
                let bytes: Vec<u8> = (0..len)
                    .map(|_| match rng.below(4) {
                        0 => b'\n',
                        1 => 0x8a,
                        2 => 0x0b,
                        _ => rng.below(256) as u8,
                    })
                    .collect();
                assert_eq!(find_newline(&bytes), bytes.iter().position(|&b| b == b'\n'));
            }
        }
    }

    #[test]
    fn fields_and_numbers() {
        let mut f = [&b""[..]; 4];
        assert_eq!(split_fields(b"  1.5\t2  3 4 ", &mut f), 4);
        assert_eq!(f, [&b"1.5"[..], b"2", b"3", b"4"]);
        assert_eq!(split_fields(b"1 2 3 4 5 6", &mut f), 6);
        assert_eq!(split_fields(b"", &mut f), 0);
        assert_eq!(parse_u16(b"65535"), Some(65535));
        assert_eq!(parse_u16(b"65536"), None);
        assert_eq!(parse_u16(b"-1"), None);
        assert_eq!(parse_u16(b""), None);
        assert_eq!(parse_u16(b"123456"), None);
        assert_eq!(parse_f64(b"-9.81"), Some(-9.81));
        assert_eq!(parse_f64(b"nan"), None);
        assert_eq!(parse_f64(b"inf"), None);
    }

    #[test]
    fn seconds_format_is_exact() {
        for us in [
            0i64,
            1,
            -1,
            999_999,
            1_000_000,
            2_097_134,
            -1_500_000,
            i64::MAX,
            i64::MIN,
        ] {
            let mut buf = vec![];
            push_seconds(&mut buf, Timestamp(us));
            let text = String::from_utf8(buf).unwrap();
            assert_eq!(text, Timestamp(us).to_string());
            assert_eq!(Timestamp::parse_seconds(&text), Ok(Timestamp(us)));
        }
    }
}
