//! Cluster-centroid tracking and the intruder decision (paper 002 §IV: "only the clusters with
//! sufficient number of events and corners are considered to be caused by an intruder … the
//! bounding boxes and centroids of the resulting clusters μ_c are extracted and tracked";
//! Algorithm 1, line 8).
//!
//! An **intruder candidate** is a live cluster with at least `λ` events ([`CentroidParams::
//! min_events`], Table 2) and at least `min_tracks` live feature tracks (Algorithm 2) inside its
//! bounding box grown by `margin` pixels — "enough corners": corners with consistent motion, as
//! the tracker keeps them. Centroid tracking gives candidates identities that outlive a cluster:
//! each time an event joins a cluster ([`CentroidTracker::update`]), a cluster already bound to
//! an intruder track moves that track to its centroid; an unbound cluster that has reached `λ`
//! events takes over the nearest unbound track within `gate` pixels of its centroid that was
//! seen within `max_age`, or else starts a new track. Tracks not seen for `max_age` are dropped.
//!
//! The paper gives no numbers for these: the defaults here (`λ = 30` within Table 2's [0, 100],
//! one track, 3 px margin, 25 px gate, 300 ms) are this implementation's, to be tuned (issue 9).
//!
//! # Moving corners (`track_travel`)
//!
//! The paper motivates the corner condition by motion: "intruders create groups of events close
//! to corners with globally consistent motion", "the corners with consistent motion are …
//! tracked" (§IV), but its decision as published only asks for "sufficient number of … corners".
//! On a hovering camera the residual vibration also makes static texture corners fire and be
//! tracked (Algorithm 2 keeps any feature with more than `ν` neighbours), so a vibrating
//! background cluster with a corner inside passes that test. With [`CentroidParams::
//! track_travel`] `> 0`, a feature track counts towards `min_tracks` only if it has moved at
//! least that many pixels from the feature that started it ([`Track::travel`]): a corner of a
//! walking intruder is followed across the image (each new feature within `d` of the track),
//! a static corner seen through the vibration stays within the vibration's peak-to-peak
//! amplitude. This test is this implementation's addition, not the paper's; its default 0
//! (every live track counts) keeps the paper's decision and the default `intrusion` detections
//! unchanged.

use alloc::vec::Vec;

use super::cluster::Clusterer;
use super::tracker::Track;
use crate::event::{TimeDelta, Timestamp};
pub use crate::metrics::detection::Intruder;
use crate::params::ParamError;

/// Parameters of [`CentroidTracker`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CentroidParams {
    /// `λ`: events a cluster needs to be an intruder. Spec name `lambda`; default 30;
    /// Table 2 [0, 100].
    pub min_events: usize,
    /// Live feature tracks a cluster's box must hold. Spec name `min_tracks`; default 1.
    pub min_tracks: usize,
    /// Pixels added around the box when counting tracks. Spec name `margin`; default 3.
    pub margin: f64,
    /// Largest centroid jump for a cluster to take over a track, pixels. Spec name `gate`;
    /// default 25. Must be ≥ 0.
    pub gate: f64,
    /// How long an unseen track is kept. Spec name `max_age_us`; default 300 000 µs. Must be
    /// ≥ 0.
    pub max_age: TimeDelta,
    /// Distance, pixels, a feature track must have moved from where it started to count
    /// towards `min_tracks` (see the [module docs](self), "Moving corners"). Spec name
    /// `track_travel`; default 0: every live track counts (the paper's decision as published).
    /// Must be ≥ 0.
    pub track_travel: f64,
}

impl Default for CentroidParams {
    fn default() -> Self {
        CentroidParams {
            min_events: 30,
            min_tracks: 1,
            margin: 3.0,
            gate: 25.0,
            max_age: TimeDelta::from_millis(300),
            track_travel: 0.0,
        }
    }
}

impl CentroidParams {
    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(self.gate >= 0.0 && self.gate.is_finite()) {
            return Err(ParamError::new("intrusion", "gate", self.gate, ">= 0"));
        }
        if !(self.margin >= 0.0 && self.margin.is_finite()) {
            return Err(ParamError::new("intrusion", "margin", self.margin, ">= 0"));
        }
        if !(self.track_travel >= 0.0 && self.track_travel.is_finite()) {
            return Err(ParamError::new(
                "intrusion",
                "track_travel",
                self.track_travel,
                ">= 0",
            ));
        }
        if self.max_age.as_micros() < 0 {
            return Err(ParamError::new(
                "intrusion",
                "max_age_us",
                self.max_age.as_micros(),
                ">= 0",
            ));
        }
        Ok(())
    }
}

/// A tracked intruder centroid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CentroidTrack {
    /// Its identity (the `track_id` of the detections).
    pub id: u32,
    /// The cluster slot it follows, with that cluster's id (`None` when its cluster is gone).
    pub cluster: Option<(usize, u32)>,
    /// Last centroid, pixels.
    pub cx: f64,
    /// Last centroid, pixels.
    pub cy: f64,
    /// Last time it was seen.
    pub t: Timestamp,
}

/// Centroid tracking and the intruder decision. See the [module docs](self).
#[derive(Clone, Debug)]
pub struct CentroidTracker {
    params: CentroidParams,
    tracks: Vec<CentroidTrack>,
    next_id: u32,
    /// [`Clusterer::deaths`] at the last unbinding pass (`None` before the first).
    seen_deaths: Option<u64>,
    /// Earliest time after which an unbound track expires (`None`: no unbound track).
    next_expiry: Option<Timestamp>,
    /// Index of the track last updated (a hint for the lookup by cluster).
    hint: usize,
}

impl CentroidTracker {
    /// A tracker; fails if `params` are out of range.
    pub fn new(params: CentroidParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(CentroidTracker {
            params,
            tracks: Vec::new(),
            next_id: 0,
            seen_deaths: None,
            next_expiry: None,
            hint: 0,
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> CentroidParams {
        self.params
    }

    /// The centroid tracks.
    pub fn tracks(&self) -> &[CentroidTrack] {
        &self.tracks
    }

    /// Algorithm 1, line 8: the cluster in `slot` of `clusters` has just taken an event at `t`.
    /// `clusters` must be the same clusterer on every call.
    pub fn update(&mut self, clusters: &Clusterer, slot: usize, t: Timestamp) {
        // Unbind tracks whose cluster died or was reused for another cluster — which can only
        // have happened if a cluster was removed since the last pass.
        let mut unbound = false;
        if self.seen_deaths != Some(clusters.deaths()) {
            self.seen_deaths = Some(clusters.deaths());
            for tr in &mut self.tracks {
                if let Some((s, id)) = tr.cluster
                    && clusters.get(s).is_none_or(|c| c.id() != id)
                {
                    tr.cluster = None;
                    unbound = true;
                }
            }
        }
        // Drop unbound tracks not seen for `max_age`. An unbound track's time does not change,
        // so unless one was just unbound, nothing expires before `next_expiry`.
        let max_age = self.params.max_age;
        if unbound || self.next_expiry.is_some_and(|e| t > e) {
            self.tracks
                .retain(|tr| tr.cluster.is_some() || t.saturating_since(tr.t) <= max_age);
            self.next_expiry = self
                .tracks
                .iter()
                .filter(|tr| tr.cluster.is_none())
                .map(|tr| tr.t.saturating_add(max_age))
                .min();
        }
        let Some(c) = clusters.get(slot) else {
            return;
        };
        let (cx, cy) = c.centroid();
        let key = (slot, c.id());
        // At most one track is bound to a cluster (a track only binds to a cluster no track
        // holds), so the last one updated, if still bound to it, is the one `find` would return.
        let hinted = self
            .tracks
            .get(self.hint)
            .is_some_and(|tr| tr.cluster == Some(key));
        if !hinted && let Some(k) = self.tracks.iter().position(|tr| tr.cluster == Some(key)) {
            self.hint = k;
        }
        if let Some(tr) = self.tracks.get_mut(self.hint)
            && tr.cluster == Some(key)
        {
            (tr.cx, tr.cy, tr.t) = (cx, cy, t);
            return;
        }
        if c.len() < self.params.min_events {
            return;
        }
        let gate2 = self.params.gate * self.params.gate;
        let nearest = self
            .tracks
            .iter_mut()
            .filter(|tr| tr.cluster.is_none())
            .map(|tr| {
                let d2 = (tr.cx - cx) * (tr.cx - cx) + (tr.cy - cy) * (tr.cy - cy);
                (d2, tr)
            })
            .filter(|(d2, _)| *d2 <= gate2)
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.id.cmp(&b.1.id)));
        match nearest {
            Some((_, tr)) => {
                (tr.cluster, tr.cx, tr.cy, tr.t) = (Some(key), cx, cy, t);
            }
            None => {
                let id = self.next_id;
                self.next_id = self.next_id.wrapping_add(1);
                self.tracks.push(CentroidTrack {
                    id,
                    cluster: Some(key),
                    cx,
                    cy,
                    t,
                });
            }
        }
    }

    /// The intruders now: every bound track whose cluster has at least `λ` events and at least
    /// `min_tracks` of `features` inside its grown box, in track-id order.
    pub fn intruders(&self, clusters: &Clusterer, features: &[Track], out: &mut Vec<Intruder>) {
        let before = out.len();
        for tr in &self.tracks {
            let Some((slot, id)) = tr.cluster else {
                continue;
            };
            let Some(c) = clusters.get(slot).filter(|c| c.id() == id) else {
                continue;
            };
            if c.len() < self.params.min_events {
                continue;
            }
            let (x0, y0, x1, y1) = c.bbox();
            let m = self.params.margin;
            let (x0, y0, x1, y1) = (
                f64::from(x0) - m,
                f64::from(y0) - m,
                f64::from(x1) + m,
                f64::from(y1) + m,
            );
            let travel = self.params.track_travel;
            let inside = features
                .iter()
                .filter(|f| f.x >= x0 && f.x <= x1 && f.y >= y0 && f.y <= y1)
                .filter(|f| f.travel() >= travel)
                .take(self.params.min_tracks)
                .count();
            if inside < self.params.min_tracks {
                continue;
            }
            let (bx0, by0, bx1, by1) = c.bbox();
            let (cx, cy) = c.centroid();
            out.push(Intruder {
                track_id: tr.id,
                cx,
                cy,
                w: f64::from(bx1 - bx0) + 1.0,
                h: f64::from(by1 - by0) + 1.0,
            });
        }
        out[before..].sort_by_key(|i| i.track_id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Event;
    use crate::features::cluster::ClusterParams;

    #[test]
    fn a_big_cluster_with_a_track_inside_is_an_intruder_and_keeps_its_id() {
        let mut clusters = Clusterer::new(ClusterParams {
            buffer: 200,
            ..ClusterParams::default()
        })
        .unwrap();
        let mut ct = CentroidTracker::new(CentroidParams {
            min_events: 10,
            ..CentroidParams::default()
        })
        .unwrap();
        let mut out = Vec::new();
        for k in 0..20i64 {
            let e = Event::new(Timestamp(k), 50 + (k % 4) as u16, 40 + (k % 5) as u16, true);
            let slot = clusters.add(&e);
            ct.update(&clusters, slot, e.t);
        }
        // No feature track inside: not an intruder.
        ct.intruders(&clusters, &[], &mut out);
        assert!(out.is_empty());
        let feature = Track {
            id: 0,
            born: Timestamp(0),
            t: Timestamp(19),
            x: 51.0,
            y: 42.0,
            x0: 51.0,
            y0: 42.0,
        };
        ct.intruders(&clusters, &[feature], &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].track_id, 0);
        assert_eq!((out[0].w, out[0].h), (4.0, 5.0));
        assert_eq!(ct.tracks().len(), 1);
    }

    #[test]
    fn with_track_travel_only_feature_tracks_that_moved_count() {
        // One 20-event cluster, its centroid tracked with the given parameters.
        let run = |travel: f64| {
            let mut clusters = Clusterer::new(ClusterParams {
                buffer: 200,
                ..ClusterParams::default()
            })
            .unwrap();
            let mut ct = CentroidTracker::new(CentroidParams {
                min_events: 10,
                track_travel: travel,
                ..CentroidParams::default()
            })
            .unwrap();
            for k in 0..20i64 {
                let e = Event::new(Timestamp(k), 50 + (k % 4) as u16, 40 + (k % 5) as u16, true);
                let slot = clusters.add(&e);
                ct.update(&clusters, slot, e.t);
            }
            (clusters, ct)
        };
        let feature = |x0: f64| Track {
            id: 0,
            born: Timestamp(0),
            t: Timestamp(19),
            x: 51.0,
            y: 42.0,
            x0,
            y0: 42.0,
        };
        let (clusters, ct) = run(3.0);
        let mut out = Vec::new();
        // Started 2 px away (a static corner seen through the vibration): not enough.
        ct.intruders(&clusters, &[feature(49.0)], &mut out);
        assert!(out.is_empty());
        // Started 3 px away: it moved far enough.
        ct.intruders(&clusters, &[feature(48.0)], &mut out);
        assert_eq!(out.len(), 1);
        // The default (0) counts the static one too, as the paper's decision does.
        let (clusters, ct) = run(CentroidParams::default().track_travel);
        out.clear();
        ct.intruders(&clusters, &[feature(51.0)], &mut out);
        assert_eq!(out.len(), 1);
    }

    #[test]
    fn a_negative_or_nan_track_travel_is_an_error() {
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let p = CentroidParams {
                track_travel: bad,
                ..CentroidParams::default()
            };
            assert!(CentroidTracker::new(p).is_err());
        }
    }
}
