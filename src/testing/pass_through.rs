//! [`PassThrough`]: a stage that passes its input on unchanged after running a hook on every
//! packet — a stage of known behaviour for runtime tests, benches and examples: one of known
//! capacity (the hook spins or sleeps a cost per item), a tap (the hook copies or records what the
//! stage is fed).

use std::fmt;
use std::marker::PhantomData;
use std::time::{Duration, Instant};

use crate::stage::{Stage, StageStats};

/// Passes every packet on unchanged after calling `hook` on it; counts `items_in` and
/// `items_out` (always equal).
///
/// ```
/// use std::time::Duration;
/// use evstream::event::{Event, Timestamp};
/// use evstream::stage::{Stage, run_to_end};
/// use evstream::testing::PassThrough;
///
/// let events = vec![Event::new(Timestamp(1), 0, 0, true); 10];
/// let mut sizes = Vec::new();
/// let out = run_to_end(&mut PassThrough::new("tap", |p: &[Event]| sizes.push(p.len())), &events);
/// assert_eq!((out, sizes), (events.clone(), vec![10]));
/// // 1 µs of CPU per event: a stage of about 1 M events/s.
/// let mut busy = PassThrough::spinning(Duration::from_micros(1));
/// assert_eq!(run_to_end(&mut busy, &events), events);
/// assert_eq!(busy.stats().items_out, 10);
/// ```
pub struct PassThrough<T, F> {
    name: &'static str,
    hook: F,
    stats: StageStats,
    _items: PhantomData<fn(&[T])>,
}

impl<T, F> fmt::Debug for PassThrough<T, F> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PassThrough")
            .field("name", &self.name)
            .field("stats", &self.stats)
            .finish()
    }
}

impl<T, F: FnMut(&[T])> PassThrough<T, F> {
    /// A pass-through named `name` that calls `hook` on every packet before passing it on.
    pub fn new(name: &'static str, hook: F) -> Self {
        PassThrough {
            name,
            hook,
            stats: StageStats::default(),
            _items: PhantomData,
        }
    }
}

impl<T> PassThrough<T, fn(&[T])> {
    /// Spends `per_item` of CPU per item (a busy-wait on the monotonic clock), then passes the
    /// packet on: a stage of capacity `1/per_item` that occupies its thread as real work does.
    pub fn spinning(per_item: Duration) -> PassThrough<T, impl FnMut(&[T])> {
        PassThrough::new("busy", move |packet: &[T]| {
            let until = Instant::now()
                + per_item.saturating_mul(u32::try_from(packet.len()).unwrap_or(u32::MAX));
            while Instant::now() < until {
                std::hint::spin_loop();
            }
        })
    }

    /// Sleeps `per_item` per item, then passes the packet on: a stage of capacity at most
    /// `1/per_item` that leaves the CPU to others while "working".
    pub fn sleeping(per_item: Duration) -> PassThrough<T, impl FnMut(&[T])> {
        PassThrough::new("slow", move |packet: &[T]| {
            std::thread::sleep(
                per_item.saturating_mul(u32::try_from(packet.len()).unwrap_or(u32::MAX)),
            );
        })
    }
}

impl<T: Clone, F: FnMut(&[T])> Stage for PassThrough<T, F> {
    type In = T;
    type Out = T;

    fn process(&mut self, input: &[T], out: &mut Vec<T>) {
        (self.hook)(input);
        out.extend_from_slice(input);
        self.stats.items_in += input.len() as u64;
        self.stats.items_out += input.len() as u64;
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        self.name
    }
}
