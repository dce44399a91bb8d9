//! Hosting stages (feature `runtime`): bounded queues with a declared [`Backpressure`] policy,
//! the threaded [`Pipeline`] (and, with feature `tokio`, the same graph on tokio tasks), an
//! inline single-thread runner, sources paced at the sensor's rate, and sinks.
//!
//! The runtime's promise is the library's promise to a drone: processing keeps up with the
//! sensor or says exactly what it lost. Stages stay synchronous ([`Stage`](crate::stage::Stage));
//! the runtime moves packets between them. Every queue boundary declares what happens when it is
//! full; every lost item is counted at the queue that lost it and reported downstream, in place,
//! as a [`Gap`]; `accepted == delivered + dropped` holds at every queue once drained.
//!
//! Tracing: each group opens a `debug` span per packet (`stage`, with the group name and the
//! packet size); [`log_report`] and [`Running::log_stats`] emit `info` events with rates, queue
//! fill, drops and latency. With no subscriber installed these cost a relaxed atomic load.

pub mod asap;
mod backpressure;
mod inline;
mod latency;
mod message;
mod pipeline;
pub mod queue;
mod sink;
mod source;
#[cfg(feature = "tokio")]
mod tokio_host;

pub use asap::{
    AsapParams, Batch, BatchMode, Batcher, BatcherStats, ControllerParams, MIN_PART_INPUT,
};
pub use backpressure::{Backpressure, ParseQueueError, QueueConfig, Thinning};
pub use inline::{InlineError, InlineReport, run_inline};
pub use latency::{LatencyHistogram, LatencySummary};
pub use message::{Gap, Message, Packet};
pub use pipeline::{
    Built, GroupReport, Open, Pipeline, PipelineError, PipelineReport, Running, Staged, log_report,
};
#[cfg(feature = "tokio")]
pub use queue::{AsyncReceiver, AsyncSender};
pub use queue::{
    QueueCounts, QueueMonitor, QueueStats, Receiver, SendError, Sender, TryRecvError, TrySendError,
    queue,
};
pub use sink::{
    Callback, ChannelSink, Collect, Collected, Discard, Flow, Output, PacketSink, collect,
};
pub use source::{FeedError, FeedReport, MergedSources, PacedReplay, feed, merge_sources};
#[cfg(feature = "tokio")]
pub use tokio_host::AsyncRunning;
