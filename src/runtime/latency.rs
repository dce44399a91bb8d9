//! [`LatencyHistogram`]: event-to-output latency, recorded per packet and weighted by its items,
//! in log-linear buckets (≤ 1/16 relative error) so that p50, p99 and max cost nothing to keep.

use std::time::Duration;

const SUB_BUCKETS: u64 = 16;
const BUCKETS: usize = 64 * SUB_BUCKETS as usize;

/// A histogram of latencies in microseconds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LatencyHistogram {
    counts: Vec<u64>,
    total: u64,
    max_us: u64,
}

/// Percentiles of a [`LatencyHistogram`], microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LatencySummary {
    /// Median (upper bound of its bucket).
    pub p50_us: f64,
    /// 99th percentile (upper bound of its bucket).
    pub p99_us: f64,
    /// Largest latency seen (exact).
    pub max_us: f64,
    /// Items the figures are over.
    pub items: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

/// Bucket of `v`: exact below 16 µs, then 16 sub-buckets per power of two.
fn bucket(v: u64) -> usize {
    if v < SUB_BUCKETS {
        return v as usize;
    }
    let magnitude = 63 - u64::from(v.leading_zeros()); // ≥ 4
    let shift = magnitude - 4;
    let sub = (v >> shift) - SUB_BUCKETS; // 0..16
    ((magnitude - 3) * SUB_BUCKETS + sub) as usize
}

/// Largest value that falls in bucket `b`.
fn bucket_upper(b: usize) -> u64 {
    let b = b as u64;
    if b < SUB_BUCKETS {
        return b;
    }
    let magnitude = b / SUB_BUCKETS + 3;
    let sub = b % SUB_BUCKETS;
    let shift = magnitude - 4;
    ((SUB_BUCKETS + sub + 1) << shift) - 1
}

impl LatencyHistogram {
    /// An empty histogram.
    pub fn new() -> Self {
        LatencyHistogram {
            counts: vec![0; BUCKETS],
            total: 0,
            max_us: 0,
        }
    }

    /// Records `items` items that all waited `latency`.
    pub fn record(&mut self, latency: Duration, items: u64) {
        if items == 0 {
            return;
        }
        let us = u64::try_from(latency.as_micros()).unwrap_or(u64::MAX);
        self.counts[bucket(us).min(BUCKETS - 1)] += items;
        self.total += items;
        self.max_us = self.max_us.max(us);
    }

    /// Adds another histogram's records.
    pub fn merge(&mut self, other: &LatencyHistogram) {
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        self.total += other.total;
        self.max_us = self.max_us.max(other.max_us);
    }

    /// The latency at quantile `q` in `[0, 1]` (upper bound of its bucket, at most the max).
    pub fn quantile_us(&self, q: f64) -> u64 {
        if self.total == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return bucket_upper(b).min(self.max_us);
            }
        }
        self.max_us
    }

    /// The lower bound of the bucket holding quantile `q` (`quantile_us` is its upper bound):
    /// the true quantile lies between the two — what a ratio *over* a quantile (latency per
    /// packet span, say) must divide by to stay an upper bound.
    pub fn quantile_lower_us(&self, q: f64) -> u64 {
        let upper = self.quantile_us(q);
        match bucket(upper) {
            0 => 0,
            b => bucket_upper(b - 1) + 1,
        }
    }

    /// p50, p99 and max.
    pub fn summary(&self) -> LatencySummary {
        LatencySummary {
            p50_us: self.quantile_us(0.5) as f64,
            p99_us: self.quantile_us(0.99) as f64,
            max_us: self.max_us as f64,
            items: self.total,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_are_contiguous_and_tight() {
        let mut prev_upper = None;
        for b in 0..BUCKETS - 1 {
            let upper = bucket_upper(b);
            if let Some(p) = prev_upper {
                assert_eq!(bucket(p + 1), b, "bucket {b} starts right after {p}");
            }
            assert_eq!(bucket(upper), b);
            prev_upper = Some(upper);
            if upper > 1 << 40 {
                break;
            }
        }
        for v in [17u64, 100, 1_000, 12_345, 1 << 30] {
            let upper = bucket_upper(bucket(v));
            assert!(
                upper >= v && (upper - v) as f64 <= v as f64 / 16.0 + 1.0,
                "{v} -> {upper}"
            );
        }
    }

    #[test]
    fn a_quantile_lies_between_its_lower_and_upper_bound() {
        for v in [
            0u64, 1, 15, 16, 17, 100, 1_000, 1_829, 4_095, 4_096, 123_456,
        ] {
            let mut h = LatencyHistogram::new();
            h.record(Duration::from_micros(v), 1);
            // A second, larger record so that the upper bound is not cut to the max.
            h.record(Duration::from_micros(10 * v + 1_000_000), 1);
            let (lo, hi) = (h.quantile_lower_us(0.5), h.quantile_us(0.5));
            assert!(lo <= v && v <= hi, "{lo} ≤ {v} ≤ {hi}");
            assert_eq!(bucket(lo), bucket(hi), "one bucket: {lo}..{hi}");
        }
    }

    #[test]
    fn quantiles_weight_by_items() {
        let mut h = LatencyHistogram::new();
        h.record(Duration::from_micros(10), 98);
        h.record(Duration::from_micros(1000), 1);
        h.record(Duration::from_micros(5000), 1);
        let s = h.summary();
        assert_eq!(s.p50_us, 10.0);
        assert!(
            (992.0..=1000.0).contains(&s.p99_us) || s.p99_us == 1023.0,
            "{}",
            s.p99_us
        );
        assert_eq!(s.max_us, 5000.0);
        assert_eq!(s.items, 100);
        assert_eq!(LatencyHistogram::new().summary(), LatencySummary::default());
    }
}
