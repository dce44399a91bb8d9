//! Bounded queues between threads (or tasks) with a declared
//! [`Backpressure`](super::Backpressure) policy, capacity
//! counted in items, every loss counted and reported in band as a [`Gap`].
//!
//! ```
//! use evstream::event::{Event, Timestamp};
//! use evstream::runtime::{queue, Backpressure, Message, QueueConfig};
//!
//! let (tx, rx) = queue::<Event>("input", QueueConfig::new(Backpressure::DropNewest, 2));
//! let ev = |t| Event::new(Timestamp(t), 0, 0, true);
//! tx.send(vec![ev(1), ev(2), ev(3)]).unwrap(); // only two fit: ev(3) is lost
//! drop(tx);
//! assert!(matches!(rx.recv(), Some(Message::Data(p)) if p.items.len() == 2));
//! assert!(matches!(rx.recv(), Some(Message::Gap(g)) if g.lost == 1));
//! assert!(rx.recv().is_none()); // end of stream
//! ```
//!
//! **Ordering.** Messages come out in the order their items went in; a gap marker stands where
//! the lost items would have been (`DropNewest`, `Thin`: after the kept part of the packet that
//! overflowed; `DropOldest`: at the head, before the oldest surviving items). Adjacent gaps merge.
//!
//! **Conservation.** `accepted == delivered + dropped + queued` at every moment; after the
//! consumer has drained the queue, `accepted == delivered + dropped`. Under `Block` nothing is
//! ever dropped while the consumer lives. If the consumer goes away, what was queued is counted as
//! dropped and senders get their items back in the error.
//!
//! **Ending and cancelling.** When every [`Sender`] is dropped, the [`Receiver`] delivers what is
//! queued and then `None` (end of stream). [`Sender::cancel`] or [`Receiver::cancel`] ends the
//! queue at once for both sides: blocked senders and receivers wake and return.
//!
//! Implementation: one mutex around a `VecDeque` of packets and two condition variables (plus
//! wakers for the async endpoints). A hop costs one lock and one notification per *packet*; the
//! `queue_hop` bench compares it with crossbeam-channel and rtrb.

mod state;

#[cfg(feature = "tokio")]
mod asynchronous;

use std::fmt;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::task::Waker;
use std::time::{Duration, Instant};

pub use state::QueueCounts;
pub(crate) use state::{Offer, State};

#[cfg(feature = "tokio")]
pub use asynchronous::{AsyncReceiver, AsyncSender};

use super::{Gap, Message, Packet, QueueConfig};
use crate::event::Timed;

/// A snapshot of a queue's counts, with its name and configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct QueueStats {
    /// The queue's name.
    pub name: String,
    /// Its configuration.
    pub config: QueueConfig,
    /// Its counts.
    pub counts: QueueCounts,
    /// Items queued right now.
    pub queued: usize,
}

struct Inner<T> {
    state: State<T>,
    senders: usize,
    receiver_alive: bool,
    cancelled: bool,
    rx_waker: Option<Waker>,
    tx_wakers: Vec<Waker>,
}

struct Shared<T> {
    name: String,
    inner: Mutex<Inner<T>>,
    not_empty: Condvar,
    not_full: Condvar,
}

impl<T> Shared<T> {
    fn lock(&self) -> MutexGuard<'_, Inner<T>> {
        // A panic while holding this lock cannot leave the state half-updated in a way that
        // matters more than losing the queue, and the pipeline reports panics itself.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn wake_receiver(&self, inner: &mut Inner<T>) {
        self.not_empty.notify_one();
        if let Some(w) = inner.rx_waker.take() {
            w.wake();
        }
    }

    fn wake_senders(&self, inner: &mut Inner<T>) {
        self.not_full.notify_all();
        for w in inner.tx_wakers.drain(..) {
            w.wake();
        }
    }

    fn cancel(&self) {
        let mut inner = self.lock();
        inner.cancelled = true;
        inner.state.abandon();
        self.wake_receiver(&mut inner);
        self.wake_senders(&mut inner);
    }
}

/// Creates a queue named `name`: the sending and the receiving end.
pub fn queue<T: Timed>(name: impl Into<String>, config: QueueConfig) -> (Sender<T>, Receiver<T>) {
    let shared = Arc::new(Shared {
        name: name.into(),
        inner: Mutex::new(Inner {
            state: State::new(config),
            senders: 1,
            receiver_alive: true,
            cancelled: false,
            rx_waker: None,
            tx_wakers: Vec::new(),
        }),
        not_empty: Condvar::new(),
        not_full: Condvar::new(),
    });
    (
        Sender {
            shared: Arc::clone(&shared),
        },
        Receiver { shared },
    )
}

/// The consumer is gone (or the queue was cancelled); the items that were not enqueued are
/// returned.
#[derive(Debug, PartialEq)]
pub struct SendError<T>(pub Packet<T>);

impl<T> fmt::Display for SendError<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "queue closed: {} items not sent", self.0.items.len())
    }
}

impl<T: fmt::Debug> std::error::Error for SendError<T> {}

/// Why [`Sender::try_send_packet`] did not take everything.
#[derive(Debug, PartialEq)]
pub enum TrySendError<T> {
    /// `Block` policy, queue full: these items (the prefix that fitted was enqueued) wait.
    Full(Packet<T>),
    /// The consumer is gone.
    Closed(Packet<T>),
}

/// Why [`Receiver::try_recv`] returned nothing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TryRecvError {
    /// Nothing queued right now.
    Empty,
    /// The stream has ended (every sender gone, or cancelled) and nothing is queued.
    Closed,
}

/// The sending end of a queue. Clone it to send from several threads (a camera driver, a
/// replay, a test); the queue ends when the last clone is dropped.
pub struct Sender<T> {
    shared: Arc<Shared<T>>,
}

impl<T> Clone for Sender<T> {
    fn clone(&self) -> Self {
        self.shared.lock().senders += 1;
        Sender {
            shared: Arc::clone(&self.shared),
        }
    }
}

impl<T> Drop for Sender<T> {
    fn drop(&mut self) {
        let mut inner = self.shared.lock();
        inner.senders -= 1;
        if inner.senders == 0 {
            self.shared.wake_receiver(&mut inner);
        }
    }
}

impl<T> fmt::Debug for Sender<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Sender")
            .field("queue", &self.shared.name)
            .finish()
    }
}

impl<T: Timed> Sender<T> {
    /// Sends `items` as a packet born now. Under `Block` this waits for room; other policies
    /// never wait.
    pub fn send(&self, items: Vec<T>) -> Result<(), SendError<T>> {
        self.send_packet(Packet::new(items))
    }

    /// Sends a packet, waiting for room under `Block`.
    pub fn send_packet(&self, packet: Packet<T>) -> Result<(), SendError<T>> {
        let mut inner = self.shared.lock();
        let mut packet = packet;
        loop {
            if inner.cancelled || !inner.receiver_alive {
                return Err(SendError(packet));
            }
            match inner.state.offer(packet) {
                Offer::Done => {
                    self.shared.wake_receiver(&mut inner);
                    return Ok(());
                }
                Offer::Wait(rest) => {
                    self.shared.wake_receiver(&mut inner);
                    packet = rest;
                    inner = self
                        .shared
                        .not_full
                        .wait(inner)
                        .unwrap_or_else(|e| e.into_inner());
                }
            }
        }
    }

    /// Sends without waiting: under `Block`, what does not fit comes back in
    /// [`TrySendError::Full`].
    pub fn try_send_packet(&self, packet: Packet<T>) -> Result<(), TrySendError<T>> {
        let mut inner = self.shared.lock();
        if inner.cancelled || !inner.receiver_alive {
            return Err(TrySendError::Closed(packet));
        }
        let result = match inner.state.offer(packet) {
            Offer::Done => Ok(()),
            Offer::Wait(rest) => Err(TrySendError::Full(rest)),
        };
        self.shared.wake_receiver(&mut inner);
        result
    }

    /// Passes on a gap reported upstream, in order. It takes no capacity and does not count as
    /// this queue's loss.
    pub fn send_gap(&self, gap: Gap) -> Result<(), SendError<T>> {
        let mut inner = self.shared.lock();
        if inner.cancelled || !inner.receiver_alive {
            return Err(SendError(Packet::new(Vec::new())));
        }
        inner.state.push_gap_back(gap);
        self.shared.wake_receiver(&mut inner);
        Ok(())
    }

    /// Ends the queue for both sides at once: blocked senders and the receiver return, queued
    /// items are counted as dropped.
    pub fn cancel(&self) {
        self.shared.cancel();
    }

    /// The queue's counts now.
    pub fn stats(&self) -> QueueStats {
        stats_of(&self.shared)
    }

    /// A handle that reads the queue's stats from anywhere.
    pub fn monitor(&self) -> QueueMonitor
    where
        T: Send + 'static,
    {
        QueueMonitor(Arc::clone(&self.shared) as Arc<dyn QueueStatsSource>)
    }
}

/// The receiving end of a queue (one consumer).
pub struct Receiver<T> {
    shared: Arc<Shared<T>>,
}

impl<T> Drop for Receiver<T> {
    fn drop(&mut self) {
        let mut inner = self.shared.lock();
        inner.receiver_alive = false;
        inner.state.abandon();
        self.shared.wake_senders(&mut inner);
    }
}

impl<T> fmt::Debug for Receiver<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Receiver")
            .field("queue", &self.shared.name)
            .finish()
    }
}

impl<T: Timed> Receiver<T> {
    /// The next message, waiting for one; `None` at the end of the stream.
    pub fn recv(&self) -> Option<Message<T>> {
        let mut inner = self.shared.lock();
        loop {
            if let Some(m) = take(&self.shared, &mut inner) {
                return Some(m);
            }
            if inner.cancelled || inner.senders == 0 {
                return None;
            }
            inner = self
                .shared
                .not_empty
                .wait(inner)
                .unwrap_or_else(|e| e.into_inner());
        }
    }

    /// The next message if one is queued.
    pub fn try_recv(&self) -> Result<Message<T>, TryRecvError> {
        let mut inner = self.shared.lock();
        match take(&self.shared, &mut inner) {
            Some(m) => Ok(m),
            None if inner.cancelled || inner.senders == 0 => Err(TryRecvError::Closed),
            None => Err(TryRecvError::Empty),
        }
    }

    /// The next message, waiting at most `timeout`.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Message<T>, TryRecvError> {
        let deadline = Instant::now() + timeout;
        let mut inner = self.shared.lock();
        loop {
            if let Some(m) = take(&self.shared, &mut inner) {
                return Ok(m);
            }
            if inner.cancelled || inner.senders == 0 {
                return Err(TryRecvError::Closed);
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(TryRecvError::Empty);
            }
            inner = self
                .shared
                .not_empty
                .wait_timeout(inner, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// Ends the queue for both sides at once.
    pub fn cancel(&self) {
        self.shared.cancel();
    }

    /// The queue's counts now.
    pub fn stats(&self) -> QueueStats {
        stats_of(&self.shared)
    }

    /// A handle that reads the queue's stats from anywhere.
    pub fn monitor(&self) -> QueueMonitor
    where
        T: Send + 'static,
    {
        QueueMonitor(Arc::clone(&self.shared) as Arc<dyn QueueStatsSource>)
    }
}

fn take<T: Timed>(shared: &Shared<T>, inner: &mut Inner<T>) -> Option<Message<T>> {
    let m = inner.state.take()?;
    if matches!(m, Message::Data(_)) {
        shared.wake_senders(inner);
    }
    Some(m)
}

fn stats_of<T>(shared: &Shared<T>) -> QueueStats {
    let inner = shared.lock();
    QueueStats {
        name: shared.name.clone(),
        config: inner.state.config,
        counts: inner.state.counts,
        queued: inner.state.fill,
    }
}

trait QueueStatsSource: Send + Sync {
    fn stats(&self) -> QueueStats;
    fn cancel(&self);
}

impl<T: Send> QueueStatsSource for Shared<T> {
    fn stats(&self) -> QueueStats {
        stats_of(self)
    }

    fn cancel(&self) {
        Shared::cancel(self);
    }
}

/// Reads a queue's stats, and can cancel it, without holding either end (for reports, periodic
/// logging and shutdown). It does not keep the stream open.
#[derive(Clone)]
pub struct QueueMonitor(Arc<dyn QueueStatsSource>);

impl QueueMonitor {
    /// The queue's counts now.
    pub fn stats(&self) -> QueueStats {
        self.0.stats()
    }

    /// Ends the queue for both sides at once (see [`Sender::cancel`]).
    pub fn cancel(&self) {
        self.0.cancel();
    }
}

impl fmt::Debug for QueueMonitor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_tuple("QueueMonitor")
            .field(&self.stats().name)
            .finish()
    }
}
