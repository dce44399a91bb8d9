//! The `--stats-json` document. Scripts outside the project read it: fields are only ever added,
//! never renamed or reshaped.

use evstream::runtime::{BatcherStats, LatencySummary, QueueStats};
use serde::Serialize;

/// One stage's line in the stats.
#[derive(Debug, Serialize)]
pub(crate) struct StageReport {
    pub(crate) name: String,
    #[serde(rename = "in")]
    pub(crate) items_in: u64,
    #[serde(rename = "out")]
    pub(crate) items_out: u64,
    pub(crate) filtered: u64,
    /// Items lost at the queue in front of this stage (0 when stages share a thread).
    pub(crate) dropped: u64,
    /// Time spent inside this stage alone.
    pub(crate) busy_ns: u64,
    /// Input events per second of busy time.
    pub(crate) events_per_busy_s: f64,
}

/// What input validation skipped (under `--skip-invalid`).
#[derive(Debug, Default, Serialize)]
pub(crate) struct Skipped {
    pub(crate) malformed_lines: u64,
    pub(crate) outside_sensor: u64,
    pub(crate) time_went_backwards: u64,
}

/// The whole document.
#[derive(Debug, Serialize)]
pub(crate) struct RunStats {
    /// Events that entered the pipeline (after validation).
    pub(crate) input_events: u64,
    /// Wall time of the run: reading, processing and writing.
    pub(crate) wall_s: f64,
    /// `input_events / wall_s`.
    pub(crate) events_per_s: f64,
    pub(crate) stages: Vec<StageReport>,
    pub(crate) input: String,
    pub(crate) sensor: String,
    pub(crate) pipeline: String,
    /// Events that left the last stage.
    pub(crate) output_events: u64,
    /// Event time covered, first to last input event.
    pub(crate) duration_s: f64,
    pub(crate) skipped: Skipped,
    /// Every queue of the run, input first (empty when all stages share the reading thread).
    pub(crate) queues: Vec<QueueReport>,
    /// Event-to-output latency: from when a packet entered the pipeline (for `--realtime`, when
    /// its oldest event was due from the sensor) to when its output left the last stage.
    pub(crate) latency_us: LatencyReport,
    /// The `--realtime` speed factor, if the input was paced.
    pub(crate) realtime_speed: Option<f64>,
    /// The `--batcher`'s packets, thinning and keep probability over time (absent without one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) batcher: Option<BatcherReport>,
    /// What the `intrusion` stage reported (absent unless the pipeline ends in `intrusion`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) detections: Option<crate::detections::DetectionsReport>,
    /// The error that stopped the run early, if any (everything before it was processed).
    pub(crate) error: Option<String>,
    pub(crate) evstream_version: &'static str,
}

/// One queue's line in the stats.
#[derive(Debug, Serialize)]
pub(crate) struct QueueReport {
    pub(crate) name: String,
    pub(crate) capacity: usize,
    pub(crate) accepted: u64,
    pub(crate) delivered: u64,
    pub(crate) dropped: u64,
    /// The policy, as `--queue` spells it.
    pub(crate) policy: String,
    /// Most events ever queued at once.
    pub(crate) high_water: u64,
}

impl From<&QueueStats> for QueueReport {
    fn from(q: &QueueStats) -> Self {
        QueueReport {
            name: q.name.clone(),
            capacity: q.config.capacity,
            accepted: q.counts.accepted,
            delivered: q.counts.delivered,
            dropped: q.counts.dropped,
            policy: q.config.to_string(),
            high_water: q.counts.high_water,
        }
    }
}

/// Latency percentiles, microseconds.
#[derive(Debug, Serialize)]
pub(crate) struct LatencyReport {
    pub(crate) p50: f64,
    pub(crate) p99: f64,
    pub(crate) max: f64,
}

impl From<LatencySummary> for LatencyReport {
    fn from(l: LatencySummary) -> Self {
        LatencyReport {
            p50: l.p50_us,
            p99: l.p99_us,
            max: l.max_us,
        }
    }
}

/// The batcher's line in the stats.
#[derive(Debug, Serialize)]
pub(crate) struct BatcherReport {
    /// `asap`, `auto`, `time` or `size`.
    pub(crate) mode: &'static str,
    pub(crate) packets: u64,
    /// Events thinned (each also reported downstream as a gap).
    pub(crate) thinned: u64,
    pub(crate) size_p50: u32,
    pub(crate) size_max: u32,
    /// Events that reached the batcher.
    pub(crate) input: u64,
    /// `1 − thinned / input`.
    pub(crate) kept_fraction: f64,
    /// Median event-time span of a packet's input, µs.
    pub(crate) span_p50_us: u64,
    /// 99th-percentile event-time span of a packet's input, µs.
    pub(crate) span_p99_us: u64,
    /// Times the controller started thinning (0 for the other modes).
    pub(crate) thinning_episodes: u64,
    /// Of `thinned`, the stale backlog the controller shed at an overload's onset.
    pub(crate) shed: u64,
    /// `[[t_s, γ], …]`: the keep probability over event time (downsampled, at most 4096 points).
    pub(crate) gamma: Vec<[f64; 2]>,
}

impl From<&(&'static str, BatcherStats)> for BatcherReport {
    fn from((mode, s): &(&'static str, BatcherStats)) -> Self {
        BatcherReport {
            mode,
            packets: s.packets,
            thinned: s.thinned,
            size_p50: s.size_p50(),
            size_max: s.size_max(),
            input: s.input,
            kept_fraction: if s.input > 0 {
                1.0 - s.thinned as f64 / s.input as f64
            } else {
                1.0
            },
            span_p50_us: s.span_p50_us(),
            span_p99_us: s.span_p99_us(),
            thinning_episodes: s.thinning_episodes,
            shed: s.shed,
            gamma: s.gamma.iter().map(|(t, g)| [t.as_secs_f64(), *g]).collect(),
        }
    }
}
