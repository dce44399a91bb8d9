//! The IM parameters that paper 002 tunes (§V, Table 2), as a vector for [`anneal`](super::anneal),
//! and the cost `J(v) = 1 − A(v)` (Eq. 2) over labelled episodes.
//!
//! | index | parameter | module | field | search space |
//! |---|---|---|---|---|
//! | 0 | `n^T` | feature tracking | [`TrackerParams::buffer`] (spec `tracker_n`) | [50, 200] |
//! | 1 | `ω` | APM | [`ApmParams::omega`] (spec `apm_omega`) | [0, 1] |
//! | 2 | `l` | APM | [`ApmParams::l`] (spec `apm_l`) | [5, 40] |
//! | 3 | `n^A` | APM | [`ApmParams::n_a`] (spec `apm_n`) | [50, 500] |
//! | 4 | `r` | clustering | [`ClusterParams::radius`] (spec `cluster_r`) | [1, 50] |
//! | 5 | `n^C` | clustering | [`ClusterParams::buffer`] (spec `cluster_n`) | [20, 200] |
//! | 6 | `λ` | clustering | [`CentroidParams::min_events`] (spec `lambda`) | [0, 100] |
//!
//! `ω` is continuous, the others integers. The parameters the paper keeps fixed (`κ`, `ν`, `d`,
//! `α`, and this implementation's own centroid-tracking settings, among them `track_travel`, the
//! moving-corners test of [`centroid`](crate::features::centroid)) come from a base
//! [`IntrusionParams`] (default: the defaults).
//!
//! The cost runs Algorithm 1 ([`IntrusionMonitor`]) over each episode's events and compares its
//! 100 ms reports with the episode's labels by the §V-B rules ([`evaluate`]); the confusion
//! counts are summed over the episodes, and `J = 1 − (TP + TN) / (TP + FP + TN + FN)`.
//!
//! FA-Harris (line 2 of Algorithm 1) has no Table 2 parameter: its decisions depend on the
//! events and the base's fixed corner parameters only, so they are the same for every candidate
//! of an episode. [`LabelledEpisode::corner_flags`] computes them once and
//! [`LabelledEpisode::reports_with`] replays them (the same reports, without re-running the
//! detector) — what [`ImCost`](super::episodes::ImCost) does for every candidate and epoch.
//!
//! [`TrackerParams::buffer`]: crate::features::tracker::TrackerParams::buffer
//! [`ApmParams::omega`]: crate::filter::apm::ApmParams::omega
//! [`ApmParams::l`]: crate::filter::apm::ApmParams::l
//! [`ApmParams::n_a`]: crate::filter::apm::ApmParams::n_a
//! [`ClusterParams::radius`]: crate::features::cluster::ClusterParams::radius
//! [`ClusterParams::buffer`]: crate::features::cluster::ClusterParams::buffer
//! [`CentroidParams::min_events`]: crate::features::centroid::CentroidParams::min_events

use alloc::string::String;
use alloc::vec::Vec;
use core::fmt::Write;

use super::anneal::Param;
use crate::event::{Event, SensorSize};
use crate::features::fa_harris::FaHarrisParams;
use crate::features::intrusion::{CornerFlags, IntrusionMonitor, IntrusionParams};
use crate::features::intrusion_values;
use crate::metrics::detection::{Confusion, Detection, evaluate};
use crate::stage::Stage;

/// Number of Table 2 parameters.
pub const TABLE2_LEN: usize = 7;

/// Spec names of the Table 2 parameters, in vector order.
pub const TABLE2_SPEC_NAMES: [&str; TABLE2_LEN] = [
    "tracker_n",
    "apm_omega",
    "apm_l",
    "apm_n",
    "cluster_r",
    "cluster_n",
    "lambda",
];

/// Default centroid-distance threshold of a true positive, pixels (the `intrusion_accuracy`
/// example's).
pub const DEFAULT_DISTANCE: f64 = 30.0;

/// The Table 2 search space, in the order of the [module table](self).
pub fn table2_space() -> Vec<Param> {
    alloc::vec![
        Param::integer("n^T", 50, 200),
        Param::real("omega", 0.0, 1.0),
        Param::integer("l", 5, 40),
        Param::integer("n^A", 50, 500),
        Param::integer("r", 1, 50),
        Param::integer("n^C", 20, 200),
        Param::integer("lambda", 0, 100),
    ]
}

/// Maps Table 2 vectors to and from the IM pipeline's parameters.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImTunable {
    /// The parameters that are not tuned.
    pub base: IntrusionParams,
}

impl ImTunable {
    /// `base` with the Table 2 parameters of `v` (projected onto the space). Panics if
    /// `v.len() != 7`.
    pub fn params(&self, v: &[f64]) -> IntrusionParams {
        assert_eq!(v.len(), TABLE2_LEN, "a Table 2 vector has 7 values");
        let space = table2_space();
        let x: Vec<f64> = v.iter().zip(&space).map(|(v, p)| p.project(*v)).collect();
        let mut p = self.base;
        p.tracker.buffer = x[0] as usize;
        p.apm.omega = x[1];
        p.apm.l = x[2] as u16;
        p.apm.n_a = x[3] as u32;
        p.cluster.radius = x[4] as u32;
        p.cluster.buffer = x[5] as usize;
        p.centroid.min_events = x[6] as usize;
        p
    }

    /// The Table 2 vector of `p` (values outside the search space are kept as they are).
    pub fn vector(p: &IntrusionParams) -> Vec<f64> {
        alloc::vec![
            p.tracker.buffer as f64,
            p.apm.omega,
            f64::from(p.apm.l),
            f64::from(p.apm.n_a),
            f64::from(p.cluster.radius),
            p.cluster.buffer as f64,
            p.centroid.min_events as f64,
        ]
    }

    /// The `intrusion` pipeline spec of `v`: `intrusion(tracker_n=…, apm_omega=…, …)` with the
    /// seven Table 2 parameters (ω printed exactly: Rust's shortest round-trip form), then every
    /// other parameter of the base that differs from the default (in the order of
    /// [`intrusion_docs`](crate::features::intrusion_docs); with the default base nothing, with
    /// only a `track_travel`, `, track_travel=…`). It builds [`params`](Self::params)`(v)`
    /// (with the report period the default 0 stands for, 100 ms).
    pub fn spec(&self, v: &[f64]) -> String {
        let p = self.params(v);
        let values = Self::vector(&p);
        let mut s = String::from("intrusion(");
        for (i, (name, value)) in TABLE2_SPEC_NAMES.iter().zip(values).enumerate() {
            if i > 0 {
                s.push_str(", ");
            }
            // Integers print without a fraction, ω in its shortest exact form.
            let _ = write!(s, "{name}={value}");
        }
        let defaults = intrusion_values(&IntrusionParams::default());
        for ((name, value), (_, default)) in intrusion_values(&p).into_iter().zip(defaults) {
            if value != default && !TABLE2_SPEC_NAMES.contains(&name) {
                let _ = write!(s, ", {name}={value}");
            }
        }
        s.push(')');
        s
    }
}

/// A labelled episode in memory: events, their sensor, ground-truth reports.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelledEpisode {
    /// A name (the folder's, for loaded episodes).
    pub name: String,
    /// The sensor the pipeline is built for.
    pub sensor: SensorSize,
    /// Events in time order.
    pub events: Vec<Event>,
    /// Ground truth in the `--detections` line format.
    pub labels: Vec<Detection>,
}

impl LabelledEpisode {
    /// An episode from the simulator (`sim::scene`).
    pub fn from_scene(name: &str, e: crate::sim::Episode) -> Self {
        LabelledEpisode {
            name: String::from(name),
            sensor: e.sensor,
            events: e.events,
            labels: e.labels,
        }
    }

    /// The IM pipeline's reports on this episode with `params`, or `None` if `params` are
    /// invalid.
    pub fn reports(&self, params: IntrusionParams) -> Option<Vec<Detection>> {
        let mut im = IntrusionMonitor::new(self.sensor, params).ok()?;
        let mut out = Vec::new();
        im.process(&self.events, &mut out);
        im.flush(&mut out);
        Some(out)
    }

    /// The §V-B confusion counts of `params` on this episode (`None` for invalid `params`).
    pub fn confusion(&self, params: IntrusionParams, distance: f64) -> Option<Confusion> {
        self.reports(params)
            .map(|r| evaluate(&self.labels, &r, distance))
    }

    /// The FA-Harris decisions on this episode's events with `corners` (`None` for invalid
    /// parameters): computed once, they serve every candidate with these corner parameters
    /// ([`reports_with`](Self::reports_with)).
    pub fn corner_flags(&self, corners: FaHarrisParams) -> Option<CornerFlags> {
        CornerFlags::compute(self.sensor, corners, &self.events).ok()
    }

    /// [`reports`](Self::reports) with the corner decisions taken from `flags` when they were
    /// computed on this episode with `params.corners` (then FA-Harris is not run again; the
    /// reports are the same, [`IntrusionMonitor::process_with_corners`]); with `None` or flags
    /// that do not fit, the whole pipeline runs.
    pub fn reports_with(
        &self,
        params: IntrusionParams,
        flags: Option<&CornerFlags>,
    ) -> Option<Vec<Detection>> {
        let mut im = IntrusionMonitor::new(self.sensor, params).ok()?;
        let mut out = Vec::new();
        let replayed =
            flags.is_some_and(|f| im.process_with_corners(&self.events, f, &mut out).is_ok());
        if !replayed {
            im.process(&self.events, &mut out);
        }
        im.flush(&mut out);
        Some(out)
    }

    /// [`confusion`](Self::confusion) through [`reports_with`](Self::reports_with).
    pub fn confusion_with(
        &self,
        params: IntrusionParams,
        flags: Option<&CornerFlags>,
        distance: f64,
    ) -> Option<Confusion> {
        self.reports_with(params, flags)
            .map(|r| evaluate(&self.labels, &r, distance))
    }
}

/// `J = 1 − A` (Eq. 2) of a confusion sum; 1 when nothing was counted.
pub fn cost_of(c: &Confusion) -> f64 {
    1.0 - c.accuracy().unwrap_or(0.0)
}

/// The summed confusion of `params` over `episodes` (sequential; `None` for invalid `params`).
pub fn confusion_over(
    episodes: &[LabelledEpisode],
    params: IntrusionParams,
    distance: f64,
) -> Option<Confusion> {
    let mut total = Confusion::default();
    for e in episodes {
        total += e.confusion(params, distance)?;
    }
    Some(total)
}

/// The mean of Table 2 vectors (the paper's "parameter set averaging", §VI-B), projected onto
/// the space (integers rounded). Panics on an empty list or vectors of the wrong length.
pub fn average(sets: &[Vec<f64>]) -> Vec<f64> {
    assert!(!sets.is_empty(), "nothing to average");
    let space = table2_space();
    (0..TABLE2_LEN)
        .map(|k| {
            let mean = sets.iter().map(|v| v[k]).sum::<f64>() / sets.len() as f64;
            space[k].project(mean)
        })
        .collect()
}
