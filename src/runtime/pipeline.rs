//! The threaded pipeline: stage groups, queues between them, reports and failures; documented on
//! [`Pipeline`].

use std::any::Any;
use std::fmt;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use super::{
    BatchMode, Batcher, BatcherStats, Flow, Gap, LatencyHistogram, LatencySummary, Message, Packet,
    PacketSink, QueueConfig, QueueMonitor, QueueStats, Receiver, SendError, Sender, TryRecvError,
    queue,
};
use crate::event::Timed;
use crate::stage::{Stage, StageStats};

/// Stage groups on threads (or tokio tasks) connected by bounded queues.
///
/// ```
/// use evstream::event::{Event, SensorSize, Timestamp};
/// use evstream::filter::baf::{BackgroundActivity, BafParams};
/// use evstream::runtime::{collect, Backpressure, Pipeline, QueueConfig};
/// use evstream::stage::filter_fn;
///
/// let baf = BackgroundActivity::new(SensorSize::DAVIS240, BafParams::default()).unwrap();
/// let (sink, collected) = collect();
/// let running = Pipeline::input("camera", QueueConfig::new(Backpressure::Block, 10_000))
///     .stage("denoise", baf)                                   // thread 1
///     .queue("to_polarity", QueueConfig::new(Backpressure::DropOldest, 4096))
///     .stage("on_only", filter_fn("on_only", |e: &Event| e.polarity)) // thread 2
///     .sink(sink)
///     .spawn();
/// running.send(vec![Event::new(Timestamp(5_000), 3, 3, true), Event::new(Timestamp(5_100), 4, 3, true)]).unwrap();
/// let report = running.finish().unwrap();
/// assert_eq!(collected.items().len(), 1);
/// assert_eq!(report.groups.len(), 2);
/// ```
///
/// **Groups and queues.** Each `.stage(name, s)` is one group: it runs on its own thread (or
/// task) and owns its stage; compose several stages into one group with
/// [`Stage::then`](crate::stage::Stage::then) to keep them on one thread. `.queue(name, config)`
/// puts a bounded queue with a declared policy between two groups. The pipeline's input is a queue
/// too: clone [`Running::sender`] to push from a camera-driver thread.
///
/// **Ending.** Dropping every input sender — [`Running::finish`] drops its own — ends the stream:
/// each group flushes its stage and passes on what it released, in order, then ends its output.
/// `finish` waits for that and returns the [`PipelineReport`].
///
/// **Failures.** A stage that panics does not take the host down: the panic is caught, every
/// queue is cancelled (blocked senders and receivers wake), and `finish` returns a
/// [`PipelineError`] naming the group, with the report up to that point. A sink that returns
/// [`Flow::Stop`] ends the pipeline the same way, without an error. Dropping a [`Running`]
/// pipeline without finishing cancels it and joins its threads.
///
/// **Gaps.** Losses at any queue travel downstream as [`Gap`] markers, past every group, to the
/// sink or the output receiver.
///
/// **Latency.** The last group records, for every output packet, the time from its input packet's
/// birth (when its oldest event was released by the source) to its emission, weighted by the
/// packet's items; [`PipelineReport::latency`] gives p50, p99 and max.
#[derive(Debug)]
pub struct Pipeline;

impl Pipeline {
    /// Starts a pipeline whose input is a queue named `name`.
    pub fn input<T: Timed + Send + 'static>(name: &str, config: QueueConfig) -> Open<T, T> {
        let (tx, rx) = queue(name, config);
        let shared = Arc::new(Shared::new());
        lock(&shared.queues).push(tx.monitor());
        Open {
            parts: Parts {
                input: tx,
                launches: Vec::new(),
                shared,
            },
            tail: rx,
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// One stage group's counts.
#[derive(Clone, Debug, PartialEq)]
pub struct GroupReport {
    /// The group's name.
    pub name: String,
    /// Name and stats of every primitive stage in the group, in order.
    pub stages: Vec<(String, StageStats)>,
    /// Time spent inside the group's stage (`process` and `flush`).
    pub busy: Duration,
    /// Packets processed.
    pub packets: u64,
    /// The group's batcher, if it has one: packets, thinning, sizes, γ over time.
    pub batcher: Option<BatcherStats>,
}

/// What a pipeline did.
#[derive(Clone, Debug, PartialEq)]
pub struct PipelineReport {
    /// Every group, in order.
    pub groups: Vec<GroupReport>,
    /// Every queue, input first.
    pub queues: Vec<QueueStats>,
    /// Event-to-output latency.
    pub latency: LatencySummary,
    /// `true` if a sink asked to stop.
    pub stopped_by_sink: bool,
    /// Time since the pipeline was spawned.
    pub wall: Duration,
}

/// A stage panicked; the pipeline stopped.
#[derive(Clone, Debug)]
pub struct PipelineError {
    /// The group whose stage panicked.
    pub group: String,
    /// The panic message.
    pub message: String,
    /// Counts up to the failure.
    pub report: Box<PipelineReport>,
}

impl fmt::Display for PipelineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "stage group `{}` panicked: {}", self.group, self.message)
    }
}

impl std::error::Error for PipelineError {}

/// State shared by a pipeline's groups and its handle.
pub(crate) struct Shared {
    queues: Mutex<Vec<QueueMonitor>>,
    groups: Mutex<Vec<Arc<Mutex<GroupReport>>>>,
    latency: Mutex<LatencyHistogram>,
    failure: Mutex<Option<(String, String)>>,
    cancelled: AtomicBool,
    stopped_by_sink: AtomicBool,
    started: Mutex<Instant>,
}

impl Shared {
    fn new() -> Self {
        Shared {
            queues: Mutex::new(Vec::new()),
            groups: Mutex::new(Vec::new()),
            latency: Mutex::new(LatencyHistogram::new()),
            failure: Mutex::new(None),
            cancelled: AtomicBool::new(false),
            stopped_by_sink: AtomicBool::new(false),
            started: Mutex::new(Instant::now()),
        }
    }

    pub(crate) fn cancel_all(&self) {
        self.cancelled.store(true, Ordering::SeqCst);
        for q in lock(&self.queues).iter() {
            q.cancel();
        }
    }

    pub(crate) fn fail(&self, group: &str, panic: Box<dyn Any + Send>) {
        let message = panic
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "non-string panic payload".to_string());
        tracing::error!(group, %message, "stage panicked; cancelling the pipeline");
        lock(&self.failure).get_or_insert((group.to_string(), message));
        self.cancel_all();
    }

    pub(crate) fn report(&self) -> PipelineReport {
        PipelineReport {
            groups: lock(&self.groups).iter().map(|g| lock(g).clone()).collect(),
            queues: lock(&self.queues).iter().map(QueueMonitor::stats).collect(),
            latency: lock(&self.latency).summary(),
            stopped_by_sink: self.stopped_by_sink.load(Ordering::SeqCst),
            wall: lock(&self.started).elapsed(),
        }
    }
}

/// Where a group's output goes.
enum Out<T> {
    Queue(Sender<T>),
    Sink(Box<dyn PacketSink<T>>),
    /// The queue sender was moved into an async sender (tokio host).
    #[cfg(feature = "tokio")]
    Detached,
}

/// Where groups run.
enum Host {
    Threads,
    #[cfg(feature = "tokio")]
    Tokio(tokio::runtime::Handle),
}

enum GroupHandle {
    Thread(std::thread::JoinHandle<()>),
    #[cfg(feature = "tokio")]
    Task(tokio::task::JoinHandle<()>),
    /// The group could not be started (recorded as the pipeline's failure).
    NotStarted,
}

type Launch = Box<dyn FnOnce(&Host) -> GroupHandle + Send>;
type Pending<T> = Box<dyn FnOnce(Out<T>, bool) -> Launch + Send>;

struct Parts<In> {
    input: Sender<In>,
    launches: Vec<Launch>,
    shared: Arc<Shared>,
}

/// A pipeline under construction whose end is a queue: the next step is a stage.
pub struct Open<In, Cur> {
    parts: Parts<In>,
    tail: Receiver<Cur>,
}

/// A pipeline under construction whose end is a stage: the next step is a queue, a sink or the
/// output.
pub struct Staged<In, Cur> {
    parts: Parts<In>,
    pending: Pending<Cur>,
}

impl<In, Cur> fmt::Debug for Open<In, Cur> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Open")
            .field("groups", &self.parts.launches.len())
            .finish()
    }
}

impl<In, Cur> fmt::Debug for Staged<In, Cur> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Staged")
            .field("groups", &(self.parts.launches.len() + 1))
            .finish()
    }
}

impl<In: Timed + Send + 'static, Cur: Timed + Send + 'static> Open<In, Cur> {
    /// Adds a group running `stage` on its own thread (or task), named `name` in reports.
    pub fn stage<S>(self, name: &str, stage: S) -> Staged<In, S::Out>
    where
        S: Stage<In = Cur> + Send + 'static,
        S::Out: Timed + Clone + Send + 'static,
        Cur: Clone,
    {
        self.group(name, stage, None)
    }

    /// Adds a group whose input goes through a [`Batcher`] in `mode` before `stage`: the group
    /// measures the time the stage takes on each packet and feeds it back, and reports the events
    /// the batcher thins as gaps (see [`asap`](super::asap)).
    pub fn batched_stage<S>(self, name: &str, mode: BatchMode, stage: S) -> Staged<In, S::Out>
    where
        S: Stage<In = Cur> + Send + 'static,
        S::Out: Timed + Clone + Send + 'static,
        Cur: Clone,
    {
        self.group(name, stage, Some(Batcher::new(mode)))
    }

    fn group<S>(self, name: &str, stage: S, batcher: Option<Batcher<Cur>>) -> Staged<In, S::Out>
    where
        S: Stage<In = Cur> + Send + 'static,
        S::Out: Timed + Clone + Send + 'static,
        Cur: Clone,
    {
        let record = Arc::new(Mutex::new(GroupReport {
            name: name.to_string(),
            stages: Vec::new(),
            busy: Duration::ZERO,
            packets: 0,
            batcher: None,
        }));
        lock(&self.parts.shared.groups).push(Arc::clone(&record));
        let shared = Arc::clone(&self.parts.shared);
        let rx = self.tail;
        let name = name.to_string();
        let pending: Pending<S::Out> = Box::new(move |out, last| {
            let group = Group {
                name,
                stage,
                batcher,
                out,
                last,
                record,
                shared,
                buf: Vec::new(),
                service_mark: None,
            };
            Box::new(move |host: &Host| group.launch(rx, host))
        });
        Staged {
            parts: self.parts,
            pending,
        }
    }
}

impl<In: Timed + Send + 'static, Cur: Timed + Send + 'static> Staged<In, Cur> {
    /// Puts a bounded queue named `name` after the last group.
    pub fn queue(mut self, name: &str, config: QueueConfig) -> Open<In, Cur> {
        let (tx, rx) = queue(name, config);
        self.register_queue(&tx);
        let launch = (self.pending)(Out::Queue(tx), false);
        self.parts.launches.push(launch);
        Open {
            parts: self.parts,
            tail: rx,
        }
    }

    fn register_queue(&self, tx: &Sender<Cur>) {
        lock(&self.parts.shared.queues).push(tx.monitor());
    }

    /// Ends the pipeline in `sink`, called on the last group's thread.
    pub fn sink(mut self, sink: impl PacketSink<Cur> + 'static) -> Built<In, Cur> {
        let launch = (self.pending)(Out::Sink(Box::new(sink)), true);
        self.parts.launches.push(launch);
        Built {
            parts: self.parts,
            output: None,
        }
    }

    /// Ends the pipeline in an output queue named `name`, read through
    /// [`Running::take_output`]. Read it while the pipeline runs: under `Block` a full output
    /// queue holds the last group back.
    pub fn output(mut self, name: &str, config: QueueConfig) -> Built<In, Cur> {
        let (tx, rx) = queue(name, config);
        self.register_queue(&tx);
        let launch = (self.pending)(Out::Queue(tx), true);
        self.parts.launches.push(launch);
        Built {
            parts: self.parts,
            output: Some(rx),
        }
    }
}

/// A complete pipeline, ready to spawn.
pub struct Built<In, Out> {
    parts: Parts<In>,
    output: Option<Receiver<Out>>,
}

impl<In, Out> fmt::Debug for Built<In, Out> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Built")
            .field("groups", &self.parts.launches.len())
            .finish()
    }
}

impl<In: Timed + Send + 'static, Out: Timed + Send + 'static> Built<In, Out> {
    /// Starts every group on its own thread.
    pub fn spawn(self) -> Running<In, Out> {
        *lock(&self.parts.shared.started) = Instant::now();
        let handles = self
            .parts
            .launches
            .into_iter()
            .map(|l| l(&Host::Threads))
            .collect();
        Running {
            input: Some(self.parts.input),
            output: self.output,
            handles,
            shared: self.parts.shared,
        }
    }

    /// Starts every group as a task on the tokio runtime `handle` (feature `tokio`). Stages
    /// still run synchronously, one packet at a time, between awaits.
    #[cfg(feature = "tokio")]
    pub fn spawn_on(self, handle: &tokio::runtime::Handle) -> super::AsyncRunning<In, Out>
    where
        In: Unpin,
    {
        *lock(&self.parts.shared.started) = Instant::now();
        let host = Host::Tokio(handle.clone());
        let handles = self
            .parts
            .launches
            .into_iter()
            .filter_map(|l| match l(&host) {
                GroupHandle::Task(t) => Some(t),
                GroupHandle::Thread(_) | GroupHandle::NotStarted => None,
            })
            .collect();
        super::AsyncRunning::new(
            super::AsyncSender::new(self.parts.input),
            self.output.map(super::AsyncReceiver::new),
            handles,
            self.parts.shared,
        )
    }
}

/// A pipeline whose groups run on threads.
pub struct Running<In, Out> {
    input: Option<Sender<In>>,
    output: Option<Receiver<Out>>,
    handles: Vec<GroupHandle>,
    shared: Arc<Shared>,
}

impl<In, Out> fmt::Debug for Running<In, Out> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Running")
            .field("groups", &self.handles.len())
            .finish()
    }
}

impl<In: Timed + Send + 'static, Out: Timed> Running<In, Out> {
    /// A sender into the pipeline's input queue, for another thread (a camera driver). The
    /// stream ends when every sender, this one included, is dropped.
    pub fn sender(&self) -> Sender<In> {
        self.input
            .as_ref()
            .expect("input open until finish")
            .clone()
    }

    /// Sends a packet of items, born now (waits under a `Block` input queue).
    pub fn send(&self, items: Vec<In>) -> Result<(), SendError<In>> {
        self.input
            .as_ref()
            .expect("input open until finish")
            .send(items)
    }

    /// Sends a packet with its birth time.
    pub fn send_packet(&self, packet: Packet<In>) -> Result<(), SendError<In>> {
        self.input
            .as_ref()
            .expect("input open until finish")
            .send_packet(packet)
    }

    /// The output queue's receiver, if the pipeline ends in one (once).
    pub fn take_output(&mut self) -> Option<Receiver<Out>> {
        self.output.take()
    }

    /// Counts so far.
    pub fn report(&self) -> PipelineReport {
        self.shared.report()
    }

    /// Logs the counts so far at `info` level (rates, queue fill, drops, latency).
    pub fn log_stats(&self) {
        log_report(&self.report());
    }

    /// Ends the input, waits for every group to flush and finish, and returns the report — or
    /// the error of a stage that panicked, with the report up to then.
    pub fn finish(mut self) -> Result<PipelineReport, PipelineError> {
        self.input = None;
        for handle in self.handles.drain(..) {
            if let GroupHandle::Thread(t) = handle
                && let Err(panic) = t.join()
            {
                self.shared.fail("<group thread>", panic);
            }
        }
        outcome(&self.shared)
    }

    /// Stops at once: cancels every queue (queued items are counted as dropped) and joins.
    pub fn cancel(mut self) -> PipelineReport {
        self.shared.cancel_all();
        self.input = None;
        for handle in self.handles.drain(..) {
            if let GroupHandle::Thread(t) = handle {
                let _ = t.join();
            }
        }
        self.shared.report()
    }
}

impl<In, Out> Drop for Running<In, Out> {
    fn drop(&mut self) {
        if self.handles.is_empty() {
            return;
        }
        self.shared.cancel_all();
        self.input = None;
        for handle in self.handles.drain(..) {
            if let GroupHandle::Thread(t) = handle {
                let _ = t.join();
            }
        }
    }
}

pub(crate) fn outcome(shared: &Shared) -> Result<PipelineReport, PipelineError> {
    let report = shared.report();
    match lock(&shared.failure).clone() {
        Some((group, message)) => Err(PipelineError {
            group,
            message,
            report: Box::new(report),
        }),
        None => Ok(report),
    }
}

/// Logs a report at `info` level.
pub fn log_report(report: &PipelineReport) {
    let wall = report.wall.as_secs_f64().max(1e-9);
    for g in &report.groups {
        let items_in = g.stages.first().map_or(0, |(_, s)| s.items_in);
        tracing::info!(
            group = %g.name,
            packets = g.packets,
            items_in,
            rate_ev_per_s = items_in as f64 / wall,
            busy_fraction = g.busy.as_secs_f64() / wall,
            "stage group"
        );
    }
    for q in &report.queues {
        tracing::info!(
            queue = %q.name,
            fill = q.queued,
            capacity = q.config.capacity,
            accepted = q.counts.accepted,
            dropped = q.counts.dropped,
            "queue"
        );
    }
    tracing::info!(
        p50_us = report.latency.p50_us,
        p99_us = report.latency.p99_us,
        max_us = report.latency.max_us,
        "latency"
    );
}

/// One group: its stage, its optional batcher, its output, and its bookkeeping.
struct Group<S: Stage> {
    name: String,
    stage: S,
    batcher: Option<Batcher<S::In>>,
    out: Out<S::Out>,
    last: bool,
    record: Arc<Mutex<GroupReport>>,
    shared: Arc<Shared>,
    buf: Vec<S::Out>,
    /// Thread host: when the group last finished a batch or woke up to input, whichever is
    /// later — the start of the next batch's service time (`None` on tokio, where the stage's
    /// own time stands for it).
    service_mark: Option<Instant>,
}

/// What the group loop should do next.
enum Next {
    Go,
    Stop,
}

/// Something a group passes downstream.
enum Emit<T> {
    Data(Packet<T>),
    Gap(Gap),
}

/// A stage's output for one packet (if any) and the time it took.
type StageRun<T> = (Option<Packet<T>>, Duration);

/// How often (in packets) a batcher's stats are copied into the group's report.
const BATCHER_REPORT_EVERY: u64 = 64;

impl<S> Group<S>
where
    S: Stage + Send + 'static,
    S::In: Timed + Clone + Send + 'static,
    S::Out: Timed + Clone + Send + 'static,
{
    fn launch(self, rx: Receiver<S::In>, host: &Host) -> GroupHandle {
        match host {
            Host::Threads => {
                let name = format!("evstream:{}", self.name);
                let (shared, group_name) = (Arc::clone(&self.shared), self.name.clone());
                let spawned = std::thread::Builder::new()
                    .name(name)
                    .spawn(move || self.run_blocking(rx));
                match spawned {
                    Ok(h) => GroupHandle::Thread(h),
                    Err(e) => {
                        // Without a thread the pipeline cannot run: report it as this group's
                        // failure instead of panicking in the host.
                        shared.fail(&group_name, Box::new(format!("cannot spawn a thread: {e}")));
                        GroupHandle::NotStarted
                    }
                }
            }
            #[cfg(feature = "tokio")]
            Host::Tokio(handle) => GroupHandle::Task(handle.spawn(self.run_async(rx))),
        }
    }

    /// Runs the stage on `items`, timed and guarded; `Err` if it panicked.
    fn run_stage(&mut self, items: &[S::In], born: Instant) -> Result<StageRun<S::Out>, ()> {
        let span = tracing::debug_span!("stage", group = %self.name, items = items.len());
        let _entered = span.enter();
        let start = Instant::now();
        self.buf.clear();
        let (stage, buf) = (&mut self.stage, &mut self.buf);
        let result = catch_unwind(AssertUnwindSafe(|| stage.process(items, buf)));
        let busy = start.elapsed();
        self.account(busy, 1);
        if let Err(panic) = result {
            self.shared.fail(&self.name, panic);
            return Err(());
        }
        Ok((self.take_output(born), busy))
    }

    /// Processes one input packet — through the batcher, if the group has one.
    fn on_data(&mut self, packet: Packet<S::In>, backlog: usize) -> Result<Vec<Emit<S::Out>>, ()> {
        let mut emits = Vec::new();
        let Some(mut batcher) = self.batcher.take() else {
            let (out, _) = self.run_stage(&packet.items, packet.born)?;
            emits.extend(out.map(Emit::Data));
            return Ok(emits);
        };
        batcher.push(&packet.items, packet.born, Instant::now(), backlog);
        let result = self.run_next_batch(&mut batcher, &mut emits);
        self.batcher = Some(batcher);
        result.map(|_| emits)
    }

    /// Runs the next batch the batcher has ready, if any, and returns its emissions. The hosts
    /// call this after handing on what [`on_data`](Self::on_data) or
    /// [`on_timeout`](Self::on_timeout) returned, until it gives `None`: one push can complete
    /// several packets (ASAP cuts a large push into `s_min` packets at an overload's onset), and
    /// each packet's output goes downstream as soon as it is ready rather than after all of them
    /// (at 8× the first of four 256-event packets waited ≈ 1.2 ms for the other three). The
    /// batcher's decisions are the same either way: no input arrives between the batches.
    fn next_ready_batch(&mut self) -> Result<Option<Vec<Emit<S::Out>>>, ()> {
        let Some(mut batcher) = self.batcher.take() else {
            return Ok(None);
        };
        let mut emits = Vec::new();
        let result = self.run_next_batch(&mut batcher, &mut emits);
        self.batcher = Some(batcher);
        Ok(result?.then_some(emits))
    }

    /// Runs one ready batch into `emits`; `false` if none was ready.
    fn run_next_batch(
        &mut self,
        batcher: &mut Batcher<S::In>,
        emits: &mut Vec<Emit<S::Out>>,
    ) -> Result<bool, ()> {
        match batcher.next_batch() {
            Some(batch) => self.run_batch(batcher, batch, emits).map(|()| true),
            None => Ok(false),
        }
    }

    fn run_batch(
        &mut self,
        batcher: &mut Batcher<S::In>,
        batch: super::Batch<S::In>,
        emits: &mut Vec<Emit<S::Out>>,
    ) -> Result<(), ()> {
        // Thinned events come before the output of the events kept beside them.
        emits.extend(batch.thinned.map(Emit::Gap));
        let (out, busy) = self.run_stage(&batch.items, batch.born)?;
        match self.service_mark {
            Some(mark) => {
                let end = Instant::now();
                let service = end.saturating_duration_since(mark);
                self.service_mark = Some(end);
                batcher.feedback_with_service(busy, service, batch.items.len());
            }
            None => batcher.feedback(busy, batch.items.len()),
        }
        emits.extend(out.map(Emit::Data));
        if batcher.stats().packets % BATCHER_REPORT_EVERY == 0 {
            lock(&self.record).batcher = Some(batcher.stats().clone());
        }
        Ok(())
    }

    fn on_end(&mut self) -> Result<Vec<Emit<S::Out>>, ()> {
        let mut emits = Vec::new();
        if let Some(mut batcher) = self.batcher.take() {
            // Every batch still ready, then the batcher's last partial one.
            let mut result = loop {
                match self.run_next_batch(&mut batcher, &mut emits) {
                    Ok(true) => {}
                    done => break done.map(|_| ()),
                }
            };
            if result.is_ok()
                && let Some(last) = batcher.finish(Instant::now())
            {
                result = self.run_batch(&mut batcher, last, &mut emits);
            }
            lock(&self.record).batcher = Some(batcher.stats().clone());
            result?;
        }
        let start = Instant::now();
        self.buf.clear();
        let (stage, buf) = (&mut self.stage, &mut self.buf);
        let result = catch_unwind(AssertUnwindSafe(|| stage.flush(buf)));
        self.account(start.elapsed(), 0);
        if let Err(panic) = result {
            self.shared.fail(&self.name, panic);
            return Err(());
        }
        emits.extend(self.take_output(Instant::now()).map(Emit::Data));
        Ok(emits)
    }

    fn take_output(&mut self, born: Instant) -> Option<Packet<S::Out>> {
        if self.buf.is_empty() {
            return None;
        }
        let capacity = self.buf.capacity();
        let items = std::mem::replace(&mut self.buf, Vec::with_capacity(capacity));
        if self.last {
            lock(&self.shared.latency).record(born.elapsed(), items.len() as u64);
        }
        Some(Packet { items, born })
    }

    fn account(&self, busy: Duration, packets: u64) {
        let mut r = lock(&self.record);
        r.busy += busy;
        r.packets += packets;
        let mut i = 0;
        let stages = &mut r.stages;
        self.stage.visit_stats(&mut |name, stats| {
            if i < stages.len() {
                stages[i].1 = *stats;
            } else {
                stages.push((name.to_string(), *stats));
            }
            i += 1;
        });
    }

    fn stop_for_sink(&self) -> Next {
        self.shared.stopped_by_sink.store(true, Ordering::SeqCst);
        self.shared.cancel_all();
        Next::Stop
    }

    /// Hands emissions to the sink (`Out::Sink`) or the output queue (`Out::Queue`, blocking).
    fn emit_blocking(&mut self, emits: Vec<Emit<S::Out>>) -> Next {
        for e in emits {
            let next = match (&mut self.out, e) {
                (Out::Queue(tx), Emit::Data(p)) => {
                    tx.send_packet(p).map_or(Next::Stop, |()| Next::Go)
                }
                (Out::Queue(tx), Emit::Gap(g)) => tx.send_gap(g).map_or(Next::Stop, |()| Next::Go),
                (Out::Sink(sink), Emit::Data(p)) => match sink.packet(&p.items) {
                    Flow::Continue => Next::Go,
                    Flow::Stop => self.stop_for_sink(),
                },
                (Out::Sink(sink), Emit::Gap(g)) => match sink.gap(&g) {
                    Flow::Continue => Next::Go,
                    Flow::Stop => self.stop_for_sink(),
                },
                #[cfg(feature = "tokio")]
                (Out::Detached, _) => Next::Go,
            };
            if let Next::Stop = next {
                return Next::Stop;
            }
        }
        Next::Go
    }

    fn finish_sink(&mut self) {
        if let Out::Sink(sink) = &mut self.out {
            sink.finish();
        }
    }

    /// The next message; while the batcher holds events due to close on time, waits only until
    /// then and closes them (`Ok(None)` then: nothing to pass on but those packets).
    ///
    /// Time spent waiting for input is not service time: when the group has to wait, its
    /// service mark moves to the moment it wakes.
    fn next_blocking(&mut self, rx: &Receiver<S::In>) -> Option<Result<Message<S::In>, ()>> {
        match rx.try_recv() {
            Ok(m) => return Some(Ok(m)),
            Err(TryRecvError::Closed) => return None,
            Err(TryRecvError::Empty) => {}
        }
        let next = match self.batcher.as_ref().and_then(|b| b.deadline()) {
            None => rx.recv().map(Ok),
            Some(deadline) => {
                let waited = match deadline.checked_duration_since(Instant::now()) {
                    Some(left) if !left.is_zero() => rx.recv_timeout(left),
                    _ => Err(TryRecvError::Empty),
                };
                match waited {
                    Ok(m) => Some(Ok(m)),
                    Err(TryRecvError::Empty) => Some(Err(())),
                    Err(TryRecvError::Closed) => None,
                }
            }
        };
        self.service_mark = Some(Instant::now());
        next
    }

    /// The input stayed empty until the batcher's deadline: close and run what is due.
    fn on_timeout(&mut self) -> Result<Vec<Emit<S::Out>>, ()> {
        let mut emits = Vec::new();
        let Some(mut batcher) = self.batcher.take() else {
            return Ok(emits);
        };
        batcher.poll(Instant::now());
        let result = self.run_next_batch(&mut batcher, &mut emits);
        self.batcher = Some(batcher);
        result.map(|_| emits)
    }

    /// Hands on the output of every further ready batch, one batch at a time
    /// ([`next_ready_batch`](Self::next_ready_batch)); `Stop` if the stage failed or the output
    /// stopped.
    fn emit_ready_batches_blocking(&mut self) -> Next {
        loop {
            match self.next_ready_batch() {
                Err(()) => return Next::Stop,
                Ok(None) => return Next::Go,
                Ok(Some(emits)) => {
                    if let Next::Stop = self.emit_blocking(emits) {
                        return Next::Stop;
                    }
                }
            }
        }
    }

    fn run_blocking(mut self, rx: Receiver<S::In>) {
        self.service_mark = Some(Instant::now());
        while let Some(next) = self.next_blocking(&rx) {
            let Ok(message) = next else {
                match self.on_timeout() {
                    Err(()) => return,
                    Ok(emits) => {
                        if let Next::Stop = self.emit_blocking(emits) {
                            return;
                        }
                        if let Next::Stop = self.emit_ready_batches_blocking() {
                            return;
                        }
                    }
                }
                continue;
            };
            let emits = match message {
                Message::Data(p) => {
                    let backlog = if self.batcher.is_some() {
                        rx.stats().queued
                    } else {
                        0
                    };
                    match self.on_data(p, backlog) {
                        Err(()) => return,
                        Ok(emits) => emits,
                    }
                }
                Message::Gap(g) => vec![Emit::Gap(g)],
            };
            if let Next::Stop = self.emit_blocking(emits) {
                return;
            }
            if let Next::Stop = self.emit_ready_batches_blocking() {
                return;
            }
        }
        if self.shared.cancelled.load(Ordering::SeqCst) {
            return;
        }
        if let Ok(emits) = self.on_end() {
            self.emit_blocking(emits);
            self.finish_sink();
        }
    }

    #[cfg(feature = "tokio")]
    async fn run_async(mut self, rx: Receiver<S::In>) {
        use futures::{SinkExt, StreamExt};
        let mut rx = super::AsyncReceiver::new(rx);
        let mut tx = match std::mem::replace(&mut self.out, Out::Detached) {
            Out::Queue(tx) => Some(super::AsyncSender::new(tx)),
            other => {
                self.out = other;
                None
            }
        };
        let mut ended = true;
        while let Some(message) = rx.next().await {
            let emits = match message {
                Message::Data(p) => {
                    let backlog = if self.batcher.is_some() {
                        rx.queued()
                    } else {
                        0
                    };
                    match self.on_data(p, backlog) {
                        Err(()) => return,
                        Ok(emits) => emits,
                    }
                }
                Message::Gap(g) => vec![Emit::Gap(g)],
            };
            if let Next::Stop = self.emit_async(&mut tx, emits).await {
                ended = false;
                break;
            }
            loop {
                match self.next_ready_batch() {
                    Err(()) => return,
                    Ok(None) => break,
                    Ok(Some(emits)) => {
                        if let Next::Stop = self.emit_async(&mut tx, emits).await {
                            ended = false;
                            break;
                        }
                    }
                }
            }
            if !ended {
                break;
            }
            // Let other tasks run between packets.
            tokio::task::yield_now().await;
        }
        if !ended || self.shared.cancelled.load(Ordering::SeqCst) {
            return;
        }
        if let Ok(emits) = self.on_end() {
            self.emit_async(&mut tx, emits).await;
            if let Some(tx) = tx.as_mut() {
                let _ = tx.close().await;
            }
            self.finish_sink();
        }
    }

    #[cfg(feature = "tokio")]
    async fn emit_async(
        &mut self,
        tx: &mut Option<super::AsyncSender<S::Out>>,
        emits: Vec<Emit<S::Out>>,
    ) -> Next {
        let Some(tx) = tx.as_mut() else {
            return self.emit_blocking(emits);
        };
        for e in emits {
            let ok = match e {
                Emit::Data(p) => tx.send_packet(p).await.is_ok(),
                Emit::Gap(g) => tx.sender().is_some_and(|s| s.send_gap(g).is_ok()),
            };
            if !ok {
                return Next::Stop;
            }
        }
        Next::Go
    }
}
