//! The framing that EVT 2.0 and EVT 3.0 share: an optional `%` header, then little-endian words
//! of `N` bytes, fed in chunks of any size (a word may straddle two chunks).
//!
//! [`WordFramer`] owns everything about the byte stream — the header scan and its version check,
//! the bytes of a word cut by a chunk boundary, the count of bytes fed, the error that stops the
//! stream — so that each decoder is only its word-level state machine.

use super::header::{EvtVersion, HeaderScanner, PropheseeHeader};
use crate::io::{DecodeError, DecodeErrorKind, Packet};

/// The word-level state machine of one format, fed by a [`WordFramer`].
pub(super) trait WordDecoder<const N: usize> {
    /// Decodes one word (its `N` bytes as they are in the file) into `out`.
    fn word(&mut self, bytes: [u8; N], out: &mut Packet);
}

/// Splits a Prophesee RAW stream into its header and `N`-byte words. See the [module docs](self).
#[derive(Debug)]
pub(super) struct WordFramer<const N: usize> {
    header: HeaderScanner,
    /// The version the decoder reads; a header declaring another is an error.
    version: EvtVersion,
    partial: [u8; N],
    partial_len: usize,
    fed: u64,
    failed: Option<DecodeError>,
}

impl<const N: usize> WordFramer<N> {
    /// A framer at the start of a stream of `version` words.
    pub(super) fn new(version: EvtVersion) -> Self {
        WordFramer {
            header: HeaderScanner::new(),
            version,
            partial: [0; N],
            partial_len: 0,
            fed: 0,
            failed: None,
        }
    }

    /// The header (complete once [`Self::header_done`]).
    pub(super) fn header(&self) -> &PropheseeHeader {
        self.header.header()
    }

    /// True once the header (possibly empty) has ended.
    pub(super) fn header_done(&self) -> bool {
        self.header.done()
    }

    /// Bytes fed so far, header included.
    pub(super) fn bytes_fed(&self) -> u64 {
        self.fed
    }

    fn check_header(&self) -> Result<(), DecodeError> {
        match self.header.header().evt_version() {
            None => Ok(()),
            Some(v) if v == self.version => Ok(()),
            Some(_) => Err(DecodeError::new(
                0,
                DecodeErrorKind::Unsupported("the header declares another EVT version"),
            )),
        }
    }

    fn fail(&mut self, e: DecodeError) -> DecodeError {
        self.failed = Some(e);
        e
    }

    /// Feeds `chunk`: scans the header while it lasts, then hands every complete word to `words`
    /// in stream order (the first may join bytes kept from the previous chunk); the bytes of an
    /// incomplete last word are kept for the next call. After an error every call returns it.
    #[inline(always)]
    pub(super) fn feed(
        &mut self,
        chunk: &[u8],
        out: &mut Packet,
        words: &mut impl WordDecoder<N>,
    ) -> Result<(), DecodeError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        let mut rest = chunk;
        if !self.header.done() {
            let n = match self.header.scan(rest) {
                Ok(n) => n,
                Err(e) => return Err(self.fail(e)),
            };
            self.fed += n as u64;
            rest = &rest[n..];
            if !self.header.done() {
                return Ok(());
            }
            if let Err(e) = self.check_header() {
                return Err(self.fail(e));
            }
        }
        self.fed += rest.len() as u64;
        if self.partial_len > 0 {
            let take = (N - self.partial_len).min(rest.len());
            self.partial[self.partial_len..self.partial_len + take].copy_from_slice(&rest[..take]);
            self.partial_len += take;
            rest = &rest[take..];
            if self.partial_len < N {
                return Ok(());
            }
            self.partial_len = 0;
            words.word(self.partial, out);
        }
        out.events.reserve(rest.len() / N);
        let mut chunks = rest.chunks_exact(N);
        for w in &mut chunks {
            words.word(w.try_into().expect("chunks_exact yields N bytes"), out);
        }
        let tail = chunks.remainder();
        self.partial[..tail.len()].copy_from_slice(tail);
        self.partial_len = tail.len();
        Ok(())
    }

    /// Ends the stream: checks a header that never ended (a file holding only a header), and
    /// reports a last word cut short as [`DecodeErrorKind::Truncated`] at its first byte.
    pub(super) fn finish(&mut self) -> Result<(), DecodeError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        if !self.header.done() {
            self.header.finish();
            if let Err(e) = self.check_header() {
                return Err(self.fail(e));
            }
        }
        if self.partial_len > 0 {
            let at = self.fed - self.partial_len as u64;
            return Err(self.fail(DecodeError::new(at, DecodeErrorKind::Truncated)));
        }
        Ok(())
    }
}
