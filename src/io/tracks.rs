//! `tracks.txt`: feature-track updates, one per line, `t[s] id x y` (pixels, distorted image
//! coordinates). evstream's own addition to the ECD directory layout: `evstream sim flight`
//! writes the simulator's feature-level tracks there, and `evstream run DIR --pipeline vio`
//! uses them when present (see the README).

use std::io::{self, Write};

use crate::estimate::track::TrackUpdate;
use crate::event::Timestamp;
use crate::io::text::{
    RecordParser, TextErrorKind, TextReader, parse_f64, push_seconds, split_fields,
};

/// Parses `t id x y` lines.
#[derive(Clone, Copy, Debug, Default)]
pub struct TrackLineParser;

impl RecordParser for TrackLineParser {
    type Record = TrackUpdate;

    fn parse(&mut self, line: &[u8]) -> Result<TrackUpdate, TextErrorKind> {
        let mut f = [&b""[..]; 4];
        let n = split_fields(line, &mut f);
        if n != 4 {
            return Err(TextErrorKind::FieldCount {
                expected: 4,
                found: n,
            });
        }
        let t = Timestamp::parse_seconds_bytes(f[0]).map_err(TextErrorKind::Timestamp)?;
        let id = std::str::from_utf8(f[1])
            .ok()
            .and_then(|s| s.parse::<u32>().ok())
            .ok_or(TextErrorKind::Integer { field: "id" })?;
        let x = parse_f64(f[2]).ok_or(TextErrorKind::Number { field: "x" })?;
        let y = parse_f64(f[3]).ok_or(TextErrorKind::Number { field: "y" })?;
        Ok(TrackUpdate { id, t, x, y })
    }
}

/// Streaming reader of `tracks.txt`.
pub type TrackReader<R> = TextReader<R, TrackLineParser>;

/// Writes updates as `tracks.txt` lines (shortest round-trip form of the coordinates).
pub fn write_tracks<W: Write>(mut out: W, updates: &[TrackUpdate]) -> io::Result<()> {
    let mut buf = Vec::with_capacity(updates.len() * 40);
    for u in updates {
        push_seconds(&mut buf, u.t);
        write!(buf, " {} {} {}", u.id, u.x, u.y)?;
        buf.push(b'\n');
    }
    out.write_all(&buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let ups = vec![
            TrackUpdate {
                id: 3,
                t: Timestamp(1_000_001),
                x: 10.25,
                y: 179.5,
            },
            TrackUpdate {
                id: 4_000_000_000,
                t: Timestamp(1_000_002),
                x: 0.0,
                y: 1e-7,
            },
        ];
        let mut bytes = Vec::new();
        write_tracks(&mut bytes, &ups).unwrap();
        let back: Vec<TrackUpdate> = TrackReader::new(&bytes[..])
            .flat_map(Result::unwrap)
            .collect();
        assert_eq!(back, ups);
        assert_eq!(
            TrackLineParser.parse(b"1.0 -3 1 2"),
            Err(TextErrorKind::Integer { field: "id" })
        );
        assert_eq!(
            TrackLineParser.parse(b"1.0 3 nan 2"),
            Err(TextErrorKind::Number { field: "x" })
        );
    }
}
