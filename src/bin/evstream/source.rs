//! The events a run reads (any format `io::open` knows): decoded, validated, counted — as an iterator of packets that can be
//! consumed on this thread or fed to a pipeline's input queue.

use std::sync::{Arc, Mutex};

use evstream::event::{Event, EventValidator, SkipCounts, Timestamp};
use evstream::io::{Packet, Recording};

/// What the source has read so far.
#[derive(Clone, Debug, Default)]
pub(crate) struct SourceCounts {
    /// Valid events handed on.
    pub(crate) events: u64,
    pub(crate) first_t: Option<Timestamp>,
    pub(crate) last_t: Option<Timestamp>,
    pub(crate) malformed_lines: u64,
    pub(crate) skipped: SkipCounts,
    /// The error that ended the input early.
    pub(crate) failure: Option<String>,
}

impl SourceCounts {
    /// Event time covered, first to last event, seconds.
    pub(crate) fn span_s(&self) -> f64 {
        match (self.first_t, self.last_t) {
            (Some(f), Some(l)) => (l - f).as_secs_f64(),
            _ => 0.0,
        }
    }
}

/// Shared read access to a [`ValidatedSource`]'s counts (it may run on another thread).
#[derive(Clone, Debug)]
pub(crate) struct Counters(Arc<Mutex<SourceCounts>>);

impl Counters {
    pub(crate) fn snapshot(&self) -> SourceCounts {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }
}

/// Decoded and validated packets. A decoding or validation error ends the iteration: the valid
/// events before it come first, then one `Err` with the message, which is also kept in the
/// counts.
pub(crate) struct ValidatedSource {
    reader: Recording,
    validator: EventValidator,
    name: String,
    counts: Arc<Mutex<SourceCounts>>,
    raw: Packet,
    pending_error: Option<String>,
    done: bool,
}

impl ValidatedSource {
    pub(crate) fn new(reader: Recording, validator: EventValidator, name: String) -> Self {
        ValidatedSource {
            reader,
            validator,
            name,
            counts: Arc::new(Mutex::new(SourceCounts::default())),
            raw: Packet::new(),
            pending_error: None,
            done: false,
        }
    }

    pub(crate) fn counters(&self) -> Counters {
        Counters(Arc::clone(&self.counts))
    }

    fn fail(&mut self, message: String) -> Option<Result<Vec<Event>, String>> {
        self.done = true;
        self.update(&[]);
        self.counts
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .failure = Some(message.clone());
        Some(Err(message))
    }

    fn update(&self, valid: &[Event]) {
        let mut c = self.counts.lock().unwrap_or_else(|e| e.into_inner());
        c.events += valid.len() as u64;
        if let (Some(first), Some(last)) = (valid.first(), valid.last()) {
            c.first_t.get_or_insert(first.t);
            c.last_t = Some(last.t);
        }
        c.malformed_lines = self.reader.skipped_lines();
        c.skipped = self.validator.skipped();
    }
}

impl Iterator for ValidatedSource {
    type Item = Result<Vec<Event>, String>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(e) = self.pending_error.take() {
            return self.fail(e);
        }
        if self.done {
            return None;
        }
        match self.reader.read_packet(&mut self.raw) {
            Ok(false) => {
                self.done = true;
                self.update(&[]);
                None
            }
            Ok(true) => {
                let mut valid = Vec::with_capacity(self.raw.events.len());
                let checked = self.validator.check(&self.raw.events, &mut valid);
                self.update(&valid);
                if let Err(e) = checked {
                    let message = format!("{}: {e}", self.name);
                    if valid.is_empty() {
                        return self.fail(message);
                    }
                    self.pending_error = Some(message);
                }
                Some(Ok(valid))
            }
            Err(e) => {
                let message = format!("{}: {e}", self.name);
                self.fail(message)
            }
        }
    }
}
