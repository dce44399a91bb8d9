//! A small JSON reader (RFC 8259) for the planar logs, `no_std`: a value tree whose every node
//! remembers its byte offset, so that errors further up can say where the bad value is.
//! Nesting is limited to 64 levels (a hostile file cannot exhaust the stack).

use alloc::string::String;
use alloc::vec::Vec;
use core::fmt;

/// A parsed JSON value and the byte offset where it starts.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Value {
    pub(crate) offset: usize,
    pub(crate) kind: Kind,
}

/// The kinds of JSON value.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Kind {
    Null,
    Bool(bool),
    Number(f64),
    String(String),
    Array(Vec<Value>),
    Object(Vec<(String, Value)>),
}

/// A syntax error at a byte offset.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyntaxError {
    /// Byte offset of the problem.
    pub offset: usize,
    /// What was wrong.
    pub message: &'static str,
}

impl fmt::Display for SyntaxError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "JSON syntax error at byte {}: {}",
            self.offset, self.message
        )
    }
}

const MAX_DEPTH: usize = 64;

struct Parser<'a> {
    b: &'a [u8],
    i: usize,
}

/// Parses one JSON document (surrounding whitespace allowed, nothing else after it).
pub(crate) fn parse(text: &[u8]) -> Result<Value, SyntaxError> {
    let mut p = Parser { b: text, i: 0 };
    p.ws();
    let v = p.value(0)?;
    p.ws();
    if p.i != p.b.len() {
        return Err(p.err("trailing characters after the document"));
    }
    Ok(v)
}

impl Parser<'_> {
    fn err(&self, message: &'static str) -> SyntaxError {
        SyntaxError {
            offset: self.i,
            message,
        }
    }

    fn ws(&mut self) {
        while let Some(b' ' | b'\t' | b'\n' | b'\r') = self.b.get(self.i) {
            self.i += 1;
        }
    }

    fn literal(&mut self, word: &'static [u8], kind: Kind) -> Result<Value, SyntaxError> {
        let offset = self.i;
        if self.b[self.i..].starts_with(word) {
            self.i += word.len();
            Ok(Value { offset, kind })
        } else {
            Err(self.err("unknown literal"))
        }
    }

    fn value(&mut self, depth: usize) -> Result<Value, SyntaxError> {
        if depth > MAX_DEPTH {
            return Err(self.err("nesting deeper than 64 levels"));
        }
        let offset = self.i;
        match self.b.get(self.i) {
            None => Err(self.err("unexpected end of input")),
            Some(b'n') => self.literal(b"null", Kind::Null),
            Some(b't') => self.literal(b"true", Kind::Bool(true)),
            Some(b'f') => self.literal(b"false", Kind::Bool(false)),
            Some(b'"') => Ok(Value {
                offset,
                kind: Kind::String(self.string()?),
            }),
            Some(b'[') => {
                self.i += 1;
                let mut items = Vec::new();
                self.ws();
                if self.b.get(self.i) == Some(&b']') {
                    self.i += 1;
                } else {
                    loop {
                        self.ws();
                        items.push(self.value(depth + 1)?);
                        self.ws();
                        match self.b.get(self.i) {
                            Some(b',') => self.i += 1,
                            Some(b']') => {
                                self.i += 1;
                                break;
                            }
                            _ => return Err(self.err("expected ',' or ']'")),
                        }
                    }
                }
                Ok(Value {
                    offset,
                    kind: Kind::Array(items),
                })
            }
            Some(b'{') => {
                self.i += 1;
                let mut members = Vec::new();
                self.ws();
                if self.b.get(self.i) == Some(&b'}') {
                    self.i += 1;
                } else {
                    loop {
                        self.ws();
                        if self.b.get(self.i) != Some(&b'"') {
                            return Err(self.err("expected a string key"));
                        }
                        let key = self.string()?;
                        self.ws();
                        if self.b.get(self.i) != Some(&b':') {
                            return Err(self.err("expected ':'"));
                        }
                        self.i += 1;
                        self.ws();
                        let v = self.value(depth + 1)?;
                        members.push((key, v));
                        self.ws();
                        match self.b.get(self.i) {
                            Some(b',') => self.i += 1,
                            Some(b'}') => {
                                self.i += 1;
                                break;
                            }
                            _ => return Err(self.err("expected ',' or '}'")),
                        }
                    }
                }
                Ok(Value {
                    offset,
                    kind: Kind::Object(members),
                })
            }
            Some(b'-' | b'0'..=b'9') => self.number(),
            Some(_) => Err(self.err("unexpected character")),
        }
    }

    fn number(&mut self) -> Result<Value, SyntaxError> {
        let offset = self.i;
        let digits = |p: &mut Self| {
            let start = p.i;
            while let Some(b'0'..=b'9') = p.b.get(p.i) {
                p.i += 1;
            }
            p.i - start
        };
        if self.b.get(self.i) == Some(&b'-') {
            self.i += 1;
        }
        let int_start = self.i;
        if digits(self) == 0 {
            return Err(self.err("expected a digit"));
        }
        if self.b[int_start] == b'0' && self.i - int_start > 1 {
            return Err(SyntaxError {
                offset: int_start,
                message: "leading zero in a number",
            });
        }
        if self.b.get(self.i) == Some(&b'.') {
            self.i += 1;
            if digits(self) == 0 {
                return Err(self.err("expected a digit after '.'"));
            }
        }
        if let Some(b'e' | b'E') = self.b.get(self.i) {
            self.i += 1;
            if let Some(b'+' | b'-') = self.b.get(self.i) {
                self.i += 1;
            }
            if digits(self) == 0 {
                return Err(self.err("expected a digit in the exponent"));
            }
        }
        // The bytes are ASCII digits, signs, '.', 'e': valid UTF-8 and a valid Rust float.
        let text =
            core::str::from_utf8(&self.b[offset..self.i]).map_err(|_| self.err("bad number"))?;
        let v: f64 = text.parse().map_err(|_| SyntaxError {
            offset,
            message: "bad number",
        })?;
        if !v.is_finite() {
            return Err(SyntaxError {
                offset,
                message: "number out of the f64 range",
            });
        }
        Ok(Value {
            offset,
            kind: Kind::Number(v),
        })
    }

    fn hex4(&mut self) -> Result<u32, SyntaxError> {
        let mut v = 0u32;
        for _ in 0..4 {
            let d = match self.b.get(self.i) {
                Some(c @ b'0'..=b'9') => c - b'0',
                Some(c @ b'a'..=b'f') => c - b'a' + 10,
                Some(c @ b'A'..=b'F') => c - b'A' + 10,
                _ => return Err(self.err("expected 4 hex digits after \\u")),
            };
            v = v * 16 + u32::from(d);
            self.i += 1;
        }
        Ok(v)
    }

    fn string(&mut self) -> Result<String, SyntaxError> {
        self.i += 1; // opening quote
        let mut out = String::new();
        loop {
            let start = self.i;
            while let Some(&c) = self.b.get(self.i) {
                if c == b'"' || c == b'\\' || c < 0x20 {
                    break;
                }
                self.i += 1;
            }
            let chunk = core::str::from_utf8(&self.b[start..self.i]).map_err(|e| SyntaxError {
                offset: start + e.valid_up_to(),
                message: "invalid UTF-8 in a string",
            })?;
            out.push_str(chunk);
            match self.b.get(self.i) {
                None => return Err(self.err("unterminated string")),
                Some(b'"') => {
                    self.i += 1;
                    return Ok(out);
                }
                Some(b'\\') => {
                    self.i += 1;
                    let c = match self.b.get(self.i) {
                        Some(b'"') => '"',
                        Some(b'\\') => '\\',
                        Some(b'/') => '/',
                        Some(b'b') => '\u{8}',
                        Some(b'f') => '\u{c}',
                        Some(b'n') => '\n',
                        Some(b'r') => '\r',
                        Some(b't') => '\t',
                        Some(b'u') => {
                            self.i += 1;
                            let hi = self.hex4()?;
                            let code = if (0xD800..0xDC00).contains(&hi) {
                                if !self.b[self.i..].starts_with(b"\\u") {
                                    return Err(self.err("unpaired surrogate"));
                                }
                                self.i += 2;
                                let lo = self.hex4()?;
                                if !(0xDC00..0xE000).contains(&lo) {
                                    return Err(self.err("unpaired surrogate"));
                                }
                                0x10000 + ((hi - 0xD800) << 10) + (lo - 0xDC00)
                            } else {
                                hi
                            };
                            out.push(char::from_u32(code).ok_or(self.err("unpaired surrogate"))?);
                            continue;
                        }
                        _ => return Err(self.err("bad escape")),
                    };
                    self.i += 1;
                    out.push(c);
                }
                Some(_) => return Err(self.err("control character in a string")),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn num(v: &Value) -> f64 {
        match v.kind {
            Kind::Number(x) => x,
            _ => panic!("{v:?}"),
        }
    }

    #[test]
    fn parses_documents_and_remembers_offsets() {
        let v = parse(
            br#" {"a": [1, -2.5e-3, 0.30000000000000004], "b": {"c": "x\u00e9\n"}, "d": null} "#,
        )
        .unwrap();
        let Kind::Object(m) = &v.kind else { panic!() };
        assert_eq!(v.offset, 1);
        assert_eq!(m[0].0, "a");
        let Kind::Array(a) = &m[0].1.kind else {
            panic!()
        };
        assert_eq!(num(&a[1]), -2.5e-3);
        assert_eq!(num(&a[2]), 0.30000000000000004);
        assert_eq!(a[1].offset, 11);
        let Kind::Object(b) = &m[1].1.kind else {
            panic!()
        };
        assert_eq!(b[0].1.kind, Kind::String("xé\n".into()));
        assert_eq!(m[2].1.kind, Kind::Null);
        assert_eq!(
            parse(b"\"\\ud83d\\ude00\"").unwrap().kind,
            Kind::String("😀".into())
        );
    }

    #[test]
    fn rejects_bad_documents_with_offsets() {
        for (text, offset) in [
            (&b"[1, 2"[..], 5),
            (b"[1 2]", 3),
            (b"{\"a\" 1}", 5),
            (b"01", 0),
            (b"1.", 2),
            (b"[1] x", 4),
            (b"\"abc", 4),
            (b"-", 1),
            (b"1e999", 0),
            (b"nul", 0),
            (b"\"\\ud800\"", 7),
        ] {
            let e = parse(text).unwrap_err();
            assert_eq!(e.offset, offset, "{:?}: {e}", core::str::from_utf8(text));
        }
        let deep: Vec<u8> = core::iter::repeat_n(b'[', 100).collect();
        assert_eq!(
            parse(&deep).unwrap_err().message,
            "nesting deeper than 64 levels"
        );
    }
}
