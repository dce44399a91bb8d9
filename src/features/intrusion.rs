//! Asynchronous event-based intrusion monitoring (IM): paper 002 §IV, Algorithm 1, wired event
//! by event:
//!
//! ```text
//! isCorner ← CornerDetection(e)            FA-Harris
//! if isCorner: FeatureTracking(e)          Algorithm 2 → TrackUpdate
//! if not APMFiltered(e):                   APM, Eq. (1)
//!     μ_c ← Clustering(e)                  Algorithm 3
//!     CentroidTracking(μ_c)                centroid tracks, intruder decision
//! ```
//!
//! (Line 10, the feedback to ASAP, is the runtime's batcher reading the stage's timing.)
//!
//! Every `period` of event time (100 ms by default) the monitor reports the intruders present at
//! the end of the window — clusters with at least `λ` events and enough tracked corners, see
//! [`centroid`](super::centroid) — as [`Detection`]s: one per intruder, or one "none". Windows are
//! aligned to multiples of the period (`[k·P, (k+1)·P)`, reported at `(k+1)·P`); a window's report
//! is emitted when the first event at or after its end arrives, or at `flush`; windows without
//! events are reported too (as what the state says at their end).
//!
//! [`IntrusionMonitor`] is the stage from events to detections. [`IntrusionFilter`] is the same
//! pipeline as an event filter (spec name `intrusion`): it keeps the events that joined a cluster
//! reported as an intruder at the last report, and collects the detections for its host
//! ([`IntrusionFilter::take_detections`]) — what `evstream run --pipeline intrusion --detections`
//! writes.

use alloc::vec::Vec;

use super::centroid::{CentroidParams, CentroidTracker};
use super::cluster::{ClusterParams, Clusterer};
use super::fa_harris::{FaHarris, FaHarrisParams};
use super::tracker::{FeatureTracker, TrackUpdate, TrackerParams};
use crate::event::{Event, SensorSize, TimeDelta, Timestamp};
use crate::filter::apm::{Apm, ApmParams};
use crate::metrics::detection::{Detection, Intruder};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// Parameters of the whole IM pipeline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntrusionParams {
    /// The corner detector.
    pub corners: FaHarrisParams,
    /// Feature tracking.
    pub tracker: TrackerParams,
    /// The attention priority map. The IM defaults are `l = 9`, `n^A = 300`, `ω = 0.35` (the
    /// paper publishes only Table 2's search spaces; these were set on `sim::scene` seeds 1–6),
    /// not the stand-alone stage's [`ApmParams::default`].
    pub apm: ApmParams,
    /// Clustering.
    pub cluster: ClusterParams,
    /// Centroid tracking and the intruder decision.
    pub centroid: CentroidParams,
    /// Report period (spec name `period_us`); default 100 ms (the CLI's `--detections` format).
    /// Zero means the default.
    pub period: TimeDelta,
}

impl Default for IntrusionParams {
    fn default() -> Self {
        IntrusionParams {
            corners: FaHarrisParams::default(),
            tracker: TrackerParams::default(),
            apm: ApmParams {
                l: 9,
                n_a: 300,
                omega: 0.35,
            },
            cluster: ClusterParams::default(),
            centroid: CentroidParams::default(),
            period: TimeDelta::ZERO,
        }
    }
}

/// What one event did in the pipeline.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Step {
    /// It is a corner.
    pub corner: bool,
    /// The track it created or updated.
    pub track: Option<TrackUpdate>,
    /// It passed the APM and joined the cluster in this slot.
    pub cluster: Option<usize>,
}

/// Counts of the pipeline's work.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IntrusionCounts {
    /// Events seen.
    pub events: u64,
    /// Corners.
    pub corners: u64,
    /// Track updates.
    pub track_updates: u64,
    /// Events that passed the APM (and were clustered).
    pub attended: u64,
    /// Report times.
    pub reports: u64,
    /// Intruders reported, summed over report times.
    pub detections: u64,
}

/// Algorithm 1 from events to [`Detection`]s. See the [module docs](self).
#[derive(Clone, Debug)]
pub struct IntrusionMonitor {
    params: IntrusionParams,
    corners: FaHarris,
    tracker: FeatureTracker,
    apm: Apm,
    clusters: Clusterer,
    centroids: CentroidTracker,
    period: i64,
    window_end: Option<i64>,
    intruders: Vec<Intruder>,
    reported_clusters: Vec<(usize, u32)>,
    counts: IntrusionCounts,
    stats: StageStats,
}

impl IntrusionMonitor {
    /// The pipeline for events from `sensor`; fails if any parameter is out of range.
    pub fn new(sensor: SensorSize, params: IntrusionParams) -> Result<Self, ParamError> {
        if params.period.as_micros() < 0 {
            return Err(ParamError::new(
                "intrusion",
                "period_us",
                params.period.as_micros(),
                ">= 0",
            ));
        }
        let period = if params.period.as_micros() == 0 {
            100_000
        } else {
            params.period.as_micros()
        };
        Ok(IntrusionMonitor {
            params,
            corners: FaHarris::new(sensor, params.corners)?,
            tracker: FeatureTracker::new(sensor, params.tracker)?,
            apm: Apm::new(sensor, params.apm)?,
            clusters: Clusterer::new(params.cluster)?,
            centroids: CentroidTracker::new(params.centroid)?,
            period,
            window_end: None,
            intruders: Vec::new(),
            reported_clusters: Vec::new(),
            counts: IntrusionCounts::default(),
            stats: StageStats::default(),
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> IntrusionParams {
        self.params
    }

    /// Counts so far.
    pub fn counts(&self) -> IntrusionCounts {
        self.counts
    }

    /// The corner detector.
    pub fn corner_detector(&self) -> &FaHarris {
        &self.corners
    }

    /// The feature tracker.
    pub fn tracker(&self) -> &FeatureTracker {
        &self.tracker
    }

    /// The clustering.
    pub fn clusters(&self) -> &Clusterer {
        &self.clusters
    }

    /// The centroid tracks.
    pub fn centroids(&self) -> &CentroidTracker {
        &self.centroids
    }

    /// The intruders now: what a report at the end of the window in progress would say if no
    /// further event came before it (the hold of [`CentroidParams::hold`] is measured to that
    /// end; before the first event, to time 0).
    pub fn intruders_now(&self, out: &mut Vec<Intruder>) {
        let now = Timestamp(self.window_end.unwrap_or(0));
        self.centroids
            .intruders(&self.clusters, self.tracker.tracks(), now, out);
    }

    fn report(&mut self, t: i64, out: &mut Vec<Detection>) {
        self.intruders.clear();
        self.centroids.report(
            &self.clusters,
            self.tracker.tracks(),
            Timestamp(t),
            &mut self.intruders,
        );
        self.reported_clusters.clear();
        for tr in self.centroids.tracks() {
            if let Some(key) = tr.cluster
                && self.intruders.iter().any(|i| i.track_id == tr.id)
            {
                self.reported_clusters.push(key);
            }
        }
        let t = Timestamp(t);
        if self.intruders.is_empty() {
            out.push(Detection { t, intruder: None });
        }
        for i in &self.intruders {
            out.push(Detection {
                t,
                intruder: Some(*i),
            });
        }
        self.counts.reports += 1;
        self.counts.detections += self.intruders.len() as u64;
    }

    /// Emits the reports of every window that ends at or before `t`.
    fn report_until(&mut self, t: i64, out: &mut Vec<Detection>) {
        let end = match self.window_end {
            Some(end) => end,
            None => {
                let end = (t.div_euclid(self.period) + 1).saturating_mul(self.period);
                self.window_end = Some(end);
                end
            }
        };
        let mut end = end;
        while t >= end {
            self.report(end, out);
            end = end.saturating_add(self.period);
        }
        self.window_end = Some(end);
    }

    /// Algorithm 1 for one event; reports of windows that closed before it go to `reports`.
    pub fn step(&mut self, e: &Event, reports: &mut Vec<Detection>) -> Step {
        let corner = self.corners.is_corner(e);
        self.step_with_corner(e, corner, reports)
    }

    /// Algorithm 1 for one event whose FA-Harris decision (line 2) is already known: `corner`
    /// replaces the monitor's own corner detector, which is not run (its state does not change).
    /// Lines 3–8 are exactly [`step`](Self::step)'s. FA-Harris depends only on the events and
    /// its own parameters (none of them is tuned, Table 2), so replaying the flags a detector
    /// with [`params`](Self::params)`().corners` gave on the same stream from its start
    /// ([`CornerFlags`]) produces the same steps and reports as `step` — see
    /// [`process_with_corners`](Self::process_with_corners), which checks that the flags fit.
    pub fn step_with_corner(
        &mut self,
        e: &Event,
        corner: bool,
        reports: &mut Vec<Detection>,
    ) -> Step {
        self.report_until(e.t.0, reports);
        self.counts.events += 1;
        let mut step = Step::default();
        if corner {
            step.corner = true;
            self.counts.corners += 1;
            step.track = self.tracker.track(e);
            self.counts.track_updates += u64::from(step.track.is_some());
        }
        if self.apm.attend(e) {
            let slot = self.clusters.add(e);
            self.centroids.update(&self.clusters, slot, e.t);
            self.counts.attended += 1;
            step.cluster = Some(slot);
        }
        step
    }

    /// [`Stage::process`] of a whole stream from its start with precomputed corner flags: on a
    /// fresh monitor, the same reports as `process(events)`, without running FA-Harris. Fails
    /// (touching nothing) unless `flags` were computed for this monitor's sensor and corner
    /// parameters over exactly `events.len()` events, or if this monitor has seen events
    /// already (the flags hold the detector's decisions from the stream's start).
    pub fn process_with_corners(
        &mut self,
        events: &[Event],
        flags: &CornerFlags,
        out: &mut Vec<Detection>,
    ) -> Result<(), FlagsMismatch> {
        if flags.sensor != self.corners.sensor()
            || flags.params != self.params.corners
            || flags.len != events.len()
            || self.counts.events != 0
        {
            return Err(FlagsMismatch);
        }
        let before = out.len();
        for (i, e) in events.iter().enumerate() {
            self.step_with_corner(e, flags.get(i), out);
        }
        self.stats.items_in += events.len() as u64;
        self.stats.items_out += (out.len() - before) as u64;
        Ok(())
    }

    /// `true` if the cluster in `slot` was reported as an intruder at the last report.
    pub fn was_reported(&self, slot: usize) -> bool {
        self.clusters
            .get(slot)
            .is_some_and(|c| self.reported_clusters.contains(&(slot, c.id())))
    }

    fn flush_reports(&mut self, out: &mut Vec<Detection>) {
        if let Some(end) = self.window_end {
            self.report(end, out);
            self.window_end = Some(end.saturating_add(self.period));
        }
    }
}

impl Stage for IntrusionMonitor {
    type In = Event;
    type Out = Detection;

    fn process(&mut self, input: &[Event], out: &mut Vec<Detection>) {
        let before = out.len();
        for e in input {
            self.step(e, out);
        }
        self.stats.items_in += input.len() as u64;
        self.stats.items_out += (out.len() - before) as u64;
    }

    /// Reports the window in progress.
    fn flush(&mut self, out: &mut Vec<Detection>) {
        let before = out.len();
        self.flush_reports(out);
        self.stats.items_out += (out.len() - before) as u64;
    }

    /// `items_out` counts detection lines; `filtered` stays 0 (events are not passed on).
    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "intrusion"
    }
}

/// FA-Harris decisions (Algorithm 1, line 2) over one event stream from its start, one bit per
/// event: what [`IntrusionMonitor::step`] would compute, kept so that many parameter sets can be
/// run over the same stream without running the detector again (the tuning of issue 9: none
/// of FA-Harris's parameters is in Table 2, so every candidate sees the same corners).
#[derive(Clone, Debug, PartialEq)]
pub struct CornerFlags {
    sensor: SensorSize,
    params: FaHarrisParams,
    len: usize,
    bits: Vec<u64>,
}

impl CornerFlags {
    /// Runs a fresh FA-Harris detector for `sensor` with `params` over `events`.
    pub fn compute(
        sensor: SensorSize,
        params: FaHarrisParams,
        events: &[Event],
    ) -> Result<Self, ParamError> {
        let mut detector = FaHarris::new(sensor, params)?;
        let mut bits = alloc::vec![0u64; events.len().div_ceil(64)];
        for (i, e) in events.iter().enumerate() {
            if detector.is_corner(e) {
                bits[i / 64] |= 1 << (i % 64);
            }
        }
        Ok(CornerFlags {
            sensor,
            params,
            len: events.len(),
            bits,
        })
    }

    /// The decision for event `i` (`false` past the end).
    pub fn get(&self, i: usize) -> bool {
        i < self.len && self.bits[i / 64] >> (i % 64) & 1 == 1
    }

    /// Number of events covered.
    pub fn len(&self) -> usize {
        self.len
    }

    /// `true` if no event is covered.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Number of corners.
    pub fn corners(&self) -> usize {
        self.bits.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// The detector parameters the flags were computed with.
    pub fn params(&self) -> FaHarrisParams {
        self.params
    }

    /// The sensor the flags were computed for.
    pub fn sensor(&self) -> SensorSize {
        self.sensor
    }
}

/// [`CornerFlags`] that do not belong to the stream or the monitor they were given with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FlagsMismatch;

impl core::fmt::Display for FlagsMismatch {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(
            "corner flags computed for another sensor, corner parameters or stream, or the monitor is not fresh",
        )
    }
}

/// Algorithm 1 as an event filter (spec name `intrusion`): keeps the events that joined a
/// cluster reported as an intruder at the last report, and collects the detections. See the
/// [module docs](self).
#[derive(Clone, Debug)]
pub struct IntrusionFilter {
    monitor: IntrusionMonitor,
    detections: Vec<Detection>,
    stats: StageStats,
}

impl IntrusionFilter {
    /// The filter for events from `sensor`.
    pub fn new(sensor: SensorSize, params: IntrusionParams) -> Result<Self, ParamError> {
        Ok(IntrusionFilter {
            monitor: IntrusionMonitor::new(sensor, params)?,
            detections: Vec::new(),
            stats: StageStats::default(),
        })
    }

    /// The pipeline inside.
    pub fn monitor(&self) -> &IntrusionMonitor {
        &self.monitor
    }

    /// Moves the detections reported so far to `out` (in time order).
    pub fn take_detections(&mut self, out: &mut Vec<Detection>) {
        out.append(&mut self.detections);
    }
}

impl Stage for IntrusionFilter {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        let before = out.len();
        for e in input {
            let step = self.monitor.step(e, &mut self.detections);
            if step.cluster.is_some_and(|s| self.monitor.was_reported(s)) {
                out.push(*e);
            }
        }
        self.stats.count_filter(input.len(), out.len() - before);
    }

    fn flush(&mut self, _out: &mut Vec<Event>) {
        self.monitor.flush_reports(&mut self.detections);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "intrusion"
    }
}
