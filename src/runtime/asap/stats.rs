//! [`BatcherStats`]: what a batcher formed and thinned, with the γ trace and the packet-span
//! histogram, in memory bounded whatever the run's length.

use std::collections::BTreeMap;

use crate::event::{TimeDelta, Timestamp};
use crate::runtime::LatencyHistogram;

/// Counts and traces of a batcher, in memory bounded whatever the run's length.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BatcherStats {
    /// Packets formed.
    pub packets: u64,
    /// Events received.
    pub input: u64,
    /// Events thinned.
    pub thinned: u64,
    /// Of `thinned`, the events shed as the stale backlog of an overload's onset
    /// ([`ControllerParams::shed_after_packets`](super::ControllerParams::shed_after_packets)).
    pub shed: u64,
    /// How many packets had each size (kept events).
    pub sizes: BTreeMap<u32, u64>,
    /// `(event time of a packet's first event, γ)`: one point per `gamma_interval` of event
    /// time; when 4096 points are reached every other one is dropped and the interval doubles.
    pub gamma: Vec<(Timestamp, f64)>,
    /// Event time between two points of the γ trace (starts at 1 ms).
    pub gamma_interval: TimeDelta,
    /// Event-time span of each packet's input (last − first event time), one record per
    /// packet, in log-linear buckets (≤ 1/16 relative error).
    pub spans: LatencyHistogram,
    /// Times the controller started thinning (its hysteresis engaged).
    pub thinning_episodes: u64,
}

/// Most points the γ trace keeps.
const GAMMA_TRACE_POINTS: usize = 4096;

impl BatcherStats {
    /// Median packet size (kept events).
    pub fn size_p50(&self) -> u32 {
        let half = self.packets.div_ceil(2);
        let mut seen = 0;
        for (&size, &count) in &self.sizes {
            seen += count;
            if seen >= half {
                return size;
            }
        }
        0
    }

    /// Median packet span (event time of its input, µs).
    pub fn span_p50_us(&self) -> u64 {
        self.spans.quantile_us(0.5)
    }

    /// 99th-percentile packet span (event time of its input, µs).
    pub fn span_p99_us(&self) -> u64 {
        self.spans.quantile_us(0.99)
    }

    /// Largest packet.
    pub fn size_max(&self) -> u32 {
        self.sizes.keys().next_back().copied().unwrap_or(0)
    }

    pub(super) fn trace(&mut self, t: Timestamp, gamma: f64) {
        if self.gamma_interval.as_micros() <= 0 {
            self.gamma_interval = TimeDelta::from_millis(1);
        }
        let due = self
            .gamma
            .last()
            .is_none_or(|(last, _)| t - *last >= self.gamma_interval);
        if !due {
            return;
        }
        self.gamma.push((t, gamma));
        if self.gamma.len() >= GAMMA_TRACE_POINTS {
            let mut i = 0;
            self.gamma.retain(|_| {
                i += 1;
                i % 2 == 1
            });
            self.gamma_interval = self.gamma_interval * 2;
        }
    }
}
