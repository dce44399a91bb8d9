//! Sources: replay of a recording at its own pace ([`PacedReplay`]), feeding a queue from any
//! packet iterator ([`feed`]), and merging IMU samples with events by time
//! ([`merge_sources`]). A host program's own camera thread is simply a clone of the pipeline's
//! input [`Sender`](super::Sender).

use std::time::{Duration, Instant};

use super::{Packet, SendError, Sender};
use crate::event::{TimeDelta, Timed, Timestamp};
use crate::stage::{Either, MergeByTime};

/// Replays packets at the pace their timestamps say, optionally sped up.
///
/// Input packets (from any reader) are cut into slices of at most `slice` of event time; each
/// slice is released when the wall clock reaches the time of its *last* item (scaled by
/// `speed`), and stamped as born at the time of its *first* item, so that latency measured
/// downstream includes the wait a real sensor's events would have had. With `speed = None`
/// packets go out as fast as they come, born when released.
#[derive(Debug)]
pub struct PacedReplay<I, T> {
    inner: I,
    speed: Option<f64>,
    slice: TimeDelta,
    start: Option<(Instant, Timestamp)>,
    anchor: Option<Instant>,
    pending: Vec<T>,
    pending_pos: usize,
    done: bool,
}

impl<I, T, E> PacedReplay<I, T>
where
    I: Iterator<Item = Result<Vec<T>, E>>,
    T: Timed + Clone,
{
    /// Paces `inner` at `speed` × real time (`Some(1.0)` = the recording's own pace), or not at
    /// all (`None`). Slices are 1 ms of event time.
    pub fn new(inner: I, speed: Option<f64>) -> Self {
        PacedReplay {
            inner,
            speed: speed.filter(|s| *s > 0.0 && s.is_finite()),
            slice: TimeDelta::from_millis(1),
            start: None,
            anchor: None,
            pending: Vec::new(),
            pending_pos: 0,
            done: false,
        }
    }

    /// Sets the longest event-time span of one released packet.
    pub fn slice(mut self, slice: TimeDelta) -> Self {
        self.slice = if slice.is_positive() {
            slice
        } else {
            TimeDelta(1)
        };
        self
    }

    /// Makes the first item due at `wall` instead of when the first packet is asked for, so
    /// that a caller knows when every item is due: `wall + (t − t_first)/speed` (to measure
    /// each event's latency from its own birth, for one).
    pub fn starting_at(mut self, wall: Instant) -> Self {
        self.anchor = Some(wall);
        self
    }

    /// The wall-clock instant at which event time `t` is due.
    fn due(&mut self, t: Timestamp) -> Instant {
        let anchor = self.anchor;
        let (wall0, t0) = *self
            .start
            .get_or_insert_with(|| (anchor.unwrap_or_else(Instant::now), t));
        let speed = self.speed.unwrap_or(1.0);
        let offset_us = ((t - t0).as_micros().max(0) as f64 / speed) as u64;
        wall0 + Duration::from_micros(offset_us)
    }
}

impl<I, T, E> Iterator for PacedReplay<I, T>
where
    I: Iterator<Item = Result<Vec<T>, E>>,
    T: Timed + Clone,
{
    type Item = Result<Packet<T>, E>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        while self.pending_pos >= self.pending.len() {
            match self.inner.next() {
                None => {
                    self.done = true;
                    return None;
                }
                Some(Err(e)) => {
                    self.done = true;
                    return Some(Err(e));
                }
                Some(Ok(items)) => {
                    self.pending = items;
                    self.pending_pos = 0;
                }
            }
        }
        let rest = &self.pending[self.pending_pos..];
        if self.speed.is_none() {
            let items = rest.to_vec();
            self.pending_pos = self.pending.len();
            return Some(Ok(Packet::new(items)));
        }
        let first_t = rest[0].time();
        let limit = first_t.saturating_add(self.slice);
        let n = rest.iter().take_while(|i| i.time() < limit).count().max(1);
        let items: Vec<T> = rest[..n].to_vec();
        self.pending_pos += n;
        let born = self.due(first_t);
        let release = self.due(items[n - 1].time());
        let now = Instant::now();
        if release > now {
            std::thread::sleep(release - now);
        }
        Some(Ok(Packet { items, born }))
    }
}

/// What [`feed`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FeedReport {
    /// Packets sent.
    pub packets: u64,
    /// Items sent (offered to the queue; the queue's stats say what it kept).
    pub items: u64,
}

/// Why [`feed`] stopped early.
#[derive(Debug)]
pub enum FeedError<T, E> {
    /// The source failed; everything before was sent.
    Source(E, FeedReport),
    /// The pipeline stopped taking input.
    Closed(SendError<T>, FeedReport),
}

/// Sends every packet of `source` into `sender`, then drops the sender (ending the stream).
pub fn feed<T, E, I>(source: I, sender: Sender<T>) -> Result<FeedReport, FeedError<T, E>>
where
    T: Timed,
    I: IntoIterator<Item = Result<Packet<T>, E>>,
{
    let mut report = FeedReport::default();
    for packet in source {
        match packet {
            Err(e) => return Err(FeedError::Source(e, report)),
            Ok(p) => {
                let n = p.items.len() as u64;
                sender
                    .send_packet(p)
                    .map_err(|e| FeedError::Closed(e, report))?;
                report.packets += 1;
                report.items += n;
            }
        }
    }
    Ok(report)
}

/// Merges two time-sorted packet sources (IMU samples first on ties, then events, say) into one
/// source of [`Either`] packets, in time order, for stages that take both.
///
/// Each output packet holds what became ready after reading one input packet: an item is
/// released once the other source has shown an item or a packet end at a later time, or has
/// ended. The first error of either source ends the merge after everything before it.
pub fn merge_sources<A, B, E, IA, IB>(a: IA, b: IB) -> MergedSources<A, B, E, IA, IB>
where
    A: Timed,
    B: Timed,
    IA: Iterator<Item = Result<Vec<A>, E>>,
    IB: Iterator<Item = Result<Vec<B>, E>>,
{
    MergedSources {
        a: Some(a),
        b: Some(b),
        merge: MergeByTime::new(2),
        turn_b: false,
        stopped: false,
        pending_error: None,
    }
}

/// The iterator of [`merge_sources`].
pub struct MergedSources<A, B, E, IA, IB> {
    a: Option<IA>,
    b: Option<IB>,
    merge: MergeByTime<Either<A, B>>,
    turn_b: bool,
    stopped: bool,
    pending_error: Option<E>,
}

impl<A: Timed, B: Timed, E, IA, IB> MergedSources<A, B, E, IA, IB> {
    /// Ends both inputs and returns everything still held, in merged order.
    fn drain_all(&mut self) -> Vec<Either<A, B>> {
        self.merge.finish(0);
        self.merge.finish(1);
        let mut out = Vec::new();
        self.merge.drain_ready(&mut out);
        out
    }
}

impl<A, B, E, IA, IB> std::fmt::Debug for MergedSources<A, B, E, IA, IB> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MergedSources").finish_non_exhaustive()
    }
}

impl<A, B, E, IA, IB> Iterator for MergedSources<A, B, E, IA, IB>
where
    A: Timed,
    B: Timed,
    IA: Iterator<Item = Result<Vec<A>, E>>,
    IB: Iterator<Item = Result<Vec<B>, E>>,
{
    type Item = Result<Vec<Either<A, B>>, E>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(e) = self.pending_error.take() {
            return Some(Err(e));
        }
        let mut out = Vec::new();
        loop {
            self.merge.drain_ready(&mut out);
            if !out.is_empty() {
                return Some(Ok(out));
            }
            if self.stopped || (self.a.is_none() && self.b.is_none()) {
                return None;
            }
            // Alternate between the sources, reading from one that is still open.
            let use_b = (self.turn_b && self.b.is_some()) || self.a.is_none();
            self.turn_b = !self.turn_b;
            let read = if use_b {
                self.b.as_mut().and_then(Iterator::next).map(|r| {
                    r.map(|items| {
                        let _ = self.merge.push(1, items.into_iter().map(Either::Right));
                    })
                })
            } else {
                self.a.as_mut().and_then(Iterator::next).map(|r| {
                    r.map(|items| {
                        let _ = self.merge.push(0, items.into_iter().map(Either::Left));
                    })
                })
            };
            match read {
                Some(Ok(())) => {}
                None if use_b => {
                    self.b = None;
                    self.merge.finish(1);
                }
                None => {
                    self.a = None;
                    self.merge.finish(0);
                }
                Some(Err(e)) => {
                    // Deliver everything read before the fault, then the error, then nothing.
                    self.stopped = true;
                    self.a = None;
                    self.b = None;
                    let held = self.drain_all();
                    if held.is_empty() {
                        return Some(Err(e));
                    }
                    self.pending_error = Some(e);
                    return Some(Ok(held));
                }
            }
        }
    }
}
