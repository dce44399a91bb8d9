//! The ASCII header of Prophesee RAW (EVT 2.0 / 3.0) and DAT files: lines starting with `%`
//! before the binary data, read incrementally.
//!
//! RAW files carry `% evt 2.0` or `% evt 3.0`, and the geometry as `% geometry 1280x720` or in
//! `% format EVT3;height=720;width=1280`; newer files end the header with `% end`. DAT files
//! carry `% Version 2`, `% Width 304`, `% Height 240`. The header ends at the first line that does
//! not start with `%` (or after `% end`); a stream without one is fine (a camera's raw output).

use crate::event::SensorSize;
use crate::io::{DecodeError, DecodeErrorKind};

/// The longest header accepted, bytes.
pub const MAX_HEADER: usize = 1 << 20;

/// What the header says, as far as decoding is concerned.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PropheseeHeader {
    /// Every `% key value` line, in order (`key` as written; `value` may be empty).
    pub fields: Vec<(String, String)>,
    /// Header bytes, `%` lines and newlines included.
    pub length: u64,
}

/// The event encodings a RAW header can declare.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EvtVersion {
    /// EVT 2.0.
    Evt2,
    /// EVT 2.1 (not decoded by this crate).
    Evt21,
    /// EVT 3.0.
    Evt3,
}

impl PropheseeHeader {
    /// The value of the first field named `key` (ASCII case-insensitive).
    pub fn get(&self, key: &str) -> Option<&str> {
        self.fields
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(key))
            .map(|(_, v)| v.as_str())
    }

    /// The event encoding, from `% evt 3.0` or `% format EVT3;…`.
    pub fn evt_version(&self) -> Option<EvtVersion> {
        let by_name = |s: &str| match s.trim().to_ascii_lowercase().as_str() {
            "2.0" | "2" | "evt2" | "evt20" => Some(EvtVersion::Evt2),
            "2.1" | "evt21" => Some(EvtVersion::Evt21),
            "3.0" | "3" | "evt3" | "evt30" => Some(EvtVersion::Evt3),
            _ => None,
        };
        if let Some(v) = self.get("evt").and_then(by_name) {
            return Some(v);
        }
        self.get("format")
            .and_then(|f| by_name(f.split(';').next().unwrap_or("")))
    }

    /// The sensor size: `% geometry WxH`, the `width=`/`height=` options of `% format`, or
    /// `% Width` and `% Height` (DAT).
    pub fn sensor(&self) -> Option<SensorSize> {
        if let Some(g) = self.get("geometry") {
            if let Ok(s) = g.parse::<SensorSize>() {
                return Some(s);
            }
        }
        if let Some(f) = self.get("format") {
            let (mut w, mut h) = (None, None);
            for opt in f.split(';').skip(1) {
                if let Some((k, v)) = opt.split_once('=') {
                    match k.trim() {
                        "width" => w = v.trim().parse::<u16>().ok(),
                        "height" => h = v.trim().parse::<u16>().ok(),
                        _ => {}
                    }
                }
            }
            if let (Some(w), Some(h)) = (w, h) {
                return SensorSize::new(w, h);
            }
        }
        let w = self.get("width")?.trim().parse::<u16>().ok()?;
        let h = self.get("height")?.trim().parse::<u16>().ok()?;
        SensorSize::new(w, h)
    }

    /// The DAT version (`% Version 2`).
    pub fn dat_version(&self) -> Option<u32> {
        self.get("version")?.trim().parse().ok()
    }

    fn push_line(&mut self, line: &[u8]) {
        let text = String::from_utf8_lossy(line);
        let text = text.trim_end_matches('\r');
        let body = text.strip_prefix('%').unwrap_or(text).trim();
        let (k, v) = body.split_once([' ', '\t']).unwrap_or((body, ""));
        self.fields.push((k.to_string(), v.trim().to_string()));
    }
}

/// Incremental reader of the header: feed bytes until it reports the header complete.
#[derive(Debug, Default)]
pub struct HeaderScanner {
    header: PropheseeHeader,
    line: Vec<u8>,
    in_line: bool,
    done: bool,
}

impl HeaderScanner {
    /// A scanner at the start of a stream.
    pub fn new() -> Self {
        Self::default()
    }

    /// `true` once the header is complete.
    pub fn done(&self) -> bool {
        self.done
    }

    /// The header (complete once [`done`](Self::done)).
    pub fn header(&self) -> &PropheseeHeader {
        &self.header
    }

    /// Consumes header bytes from the front of `bytes`; returns how many were header. Once the
    /// header is complete, returns 0.
    pub fn scan(&mut self, bytes: &[u8]) -> Result<usize, DecodeError> {
        let mut i = 0;
        while i < bytes.len() && !self.done {
            if !self.in_line {
                if bytes[i] != b'%' {
                    self.done = true;
                    break;
                }
                self.in_line = true;
            }
            let rest = &bytes[i..];
            let nl = rest.iter().position(|&b| b == b'\n');
            let take = nl.map_or(rest.len(), |p| p + 1);
            if self.header.length as usize + take > MAX_HEADER {
                return Err(DecodeError::new(
                    0,
                    DecodeErrorKind::HeaderTooLong {
                        limit: MAX_HEADER as u64,
                    },
                ));
            }
            self.header.length += take as u64;
            match nl {
                Some(p) => {
                    self.line.extend_from_slice(&rest[..p]);
                    self.end_line();
                }
                None => self.line.extend_from_slice(rest),
            }
            i += take;
        }
        Ok(i)
    }

    fn end_line(&mut self) {
        let line = std::mem::take(&mut self.line);
        self.header.push_line(&line);
        self.in_line = false;
        if self
            .header
            .fields
            .last()
            .is_some_and(|(k, v)| k.eq_ignore_ascii_case("end") && v.is_empty())
        {
            self.done = true;
        }
    }

    /// The stream ended: a header line without its newline still counts.
    pub fn finish(&mut self) {
        if self.in_line {
            self.end_line();
        }
        self.done = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan_all(bytes: &[u8], cut: usize) -> (PropheseeHeader, usize) {
        let mut s = HeaderScanner::new();
        let a = s.scan(&bytes[..cut]).unwrap();
        let b = if s.done() {
            0
        } else {
            s.scan(&bytes[cut..]).unwrap()
        };
        if !s.done() {
            s.finish();
        }
        (s.header().clone(), a + b)
    }

    #[test]
    fn reads_the_fields_whatever_the_split() {
        let bytes = b"% date 2023-10-19 03:51:23\r\n% evt 3.0\n% format EVT3;height=720;width=1280\n\x8a\xae";
        for cut in 0..bytes.len() {
            let (h, n) = scan_all(bytes, cut);
            assert_eq!(n, bytes.len() - 2, "cut {cut}");
            assert_eq!(h.length as usize, n);
            assert_eq!(h.get("date"), Some("2023-10-19 03:51:23"));
            assert_eq!(h.evt_version(), Some(EvtVersion::Evt3));
            assert_eq!(h.sensor(), SensorSize::new(1280, 720));
        }
    }

    #[test]
    fn geometry_dat_fields_end_marker_and_no_header() {
        let (h, n) = scan_all(b"% geometry 640x480\n% end\n%\x00\x01", 3);
        assert_eq!(n, 25);
        assert_eq!(h.sensor(), SensorSize::new(640, 480));
        let (h, _) = scan_all(b"% Version 2\n% Width 304\n% Height 240\n\x00\x08", 10);
        assert_eq!(h.dat_version(), Some(2));
        assert_eq!(h.sensor(), SensorSize::new(304, 240));
        let (h, n) = scan_all(b"\x00\x80", 1);
        assert_eq!((h.fields.len(), n), (0, 0));
    }

    #[test]
    fn an_endless_header_is_an_error() {
        let mut s = HeaderScanner::new();
        let line = vec![b'%'; 1000];
        let mut err = None;
        for _ in 0..2000 {
            if let Err(e) = s.scan(&line) {
                err = Some(e);
                break;
            }
        }
        assert!(matches!(
            err.unwrap().kind,
            DecodeErrorKind::HeaderTooLong { .. }
        ));
    }
}
