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
//!
//! # Identity persistence (`hold`)
//!
//! Algorithm 1 tracks the centroids of the clusters it takes for intruders (line 8, "the
//! bounding boxes and centroids of the resulting clusters μ_c are extracted and tracked", §IV),
//! but the decision as published is taken afresh at every report: a tracked intruder whose
//! corners stop firing for one window is dropped, although its cluster — the same events, the
//! same centroid track — is still there. Corners stop firing for reasons that say nothing about
//! the object: FA-Harris ignores a band of [`WINDOW`](super::fa_harris::WINDOW) = 4 px along
//! the sensor's borders by specification, a silhouette cut by the border has few corners, and a
//! feature track must be confirmed by Algorithm 2 (and, with `track_travel`, move) before it
//! counts. With [`CentroidParams::hold`] `> 0`, a centroid track that passed the full decision
//! (`λ` events **and** corner support) at a report is *confirmed* at that report time
//! ([`CentroidTracker::confirm`]); at later reports it stays an intruder without corner
//! support while
//!
//! - it is bound to a live cluster with at least `λ` events (the event evidence is required as
//!   before: a held intruder whose cluster shrinks below `λ` or dies is not reported), and
//! - its last confirmation is at most `hold` old (the bound: how long an identity is believed
//!   without corners; each report with corner support renews it).
//!
//! The confirmation belongs to the centroid track, so it follows the track when the track
//! takes over a new cluster within `gate` (the identity that "outlives a cluster", above).
//! Hold never removes an intruder: a report with it is a superset of the report without it
//! (tested). It does not help an intruder that has not yet been confirmed — one entering the
//! image at the border, where no corner can fire, is still missed until its corners are
//! tracked. This is this implementation's addition; its default 0 keeps the paper's
//! decision. On the zone experiment's training episodes (`examples/im_errors`, seeds 1–8 of
//! five zones, `track_travel = 3`), a hold of 100–300 ms turns 2 of 21 misses into detections
//! and adds 1 false alarm just after an intruder left (1 s holds add static false alarms: a
//! held track that takes over a background cluster).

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
    /// How long a centroid track confirmed as an intruder stays one without corner support
    /// (see the [module docs](self), "Identity persistence"). Spec name `hold_us`; default 0:
    /// off, every report asks for corners (the paper's decision as published). Must be ≥ 0.
    pub hold: TimeDelta,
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
            hold: TimeDelta::ZERO,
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
        if self.hold.as_micros() < 0 {
            return Err(ParamError::new(
                "intrusion",
                "hold_us",
                self.hold.as_micros(),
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
    /// The last report time at which it passed the full decision (`λ` events and corner
    /// support, [`CentroidTracker::confirm`]); `None` if it never did.
    pub confirmed: Option<Timestamp>,
}

/// The intruder that track `tr` reports for its cluster `c`: the cluster's centroid and
/// bounding box (inclusive pixel extents, so a one-pixel cluster is 1 × 1).
fn intruder_of(tr: &CentroidTrack, c: &super::cluster::Cluster) -> Intruder {
    let (bx0, by0, bx1, by1) = c.bbox();
    let (cx, cy) = c.centroid();
    Intruder {
        track_id: tr.id,
        cx,
        cy,
        w: f64::from(bx1 - bx0) + 1.0,
        h: f64::from(by1 - by0) + 1.0,
    }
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
    /// For each cluster slot, the index in `tracks` of the track bound to it (`NO_TRACK`:
    /// none). At most one track is bound to a slot: a track binds only to a cluster no track
    /// holds, and the tracks of a cluster that died are unbound before its slot can be looked
    /// up again. Rebuilt whenever tracks are unbound or removed (on cluster deaths and
    /// expiries), kept up to date on binding.
    by_slot: Vec<usize>,
}

/// No track in [`CentroidTracker::by_slot`].
const NO_TRACK: usize = usize::MAX;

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
            by_slot: Vec::new(),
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
            self.rebuild_slot_index();
        }
        let Some(c) = clusters.get(slot) else {
            return;
        };
        let (cx, cy) = c.centroid();
        let key = (slot, c.id());
        // The track bound to this cluster, if any (at most one: see `by_slot`).
        let bound = self.by_slot.get(slot).copied().unwrap_or(NO_TRACK);
        if let Some(tr) = self.tracks.get_mut(bound)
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
            .enumerate()
            .filter(|(_, tr)| tr.cluster.is_none())
            .map(|(k, tr)| {
                let d2 = (tr.cx - cx) * (tr.cx - cx) + (tr.cy - cy) * (tr.cy - cy);
                (d2, k, tr)
            })
            .filter(|(d2, _, _)| *d2 <= gate2)
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.2.id.cmp(&b.2.id)));
        let bound_to = match nearest {
            Some((_, k, tr)) => {
                (tr.cluster, tr.cx, tr.cy, tr.t) = (Some(key), cx, cy, t);
                k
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
                    confirmed: None,
                });
                self.tracks.len() - 1
            }
        };
        if self.by_slot.len() <= slot {
            self.by_slot.resize(slot + 1, NO_TRACK);
        }
        self.by_slot[slot] = bound_to;
    }

    /// Recomputes [`by_slot`](Self::by_slot) from the tracks' bindings.
    fn rebuild_slot_index(&mut self) {
        self.by_slot.fill(NO_TRACK);
        for (k, tr) in self.tracks.iter().enumerate() {
            if let Some((slot, _)) = tr.cluster {
                if self.by_slot.len() <= slot {
                    self.by_slot.resize(slot + 1, NO_TRACK);
                }
                self.by_slot[slot] = k;
            }
        }
    }

    /// The live cluster `tr` is bound to, if it has at least `λ` events.
    fn big_cluster<'c>(
        &self,
        tr: &CentroidTrack,
        clusters: &'c Clusterer,
    ) -> Option<&'c super::cluster::Cluster> {
        let (slot, id) = tr.cluster?;
        clusters
            .get(slot)
            .filter(|c| c.id() == id && c.len() >= self.params.min_events)
    }

    /// Corner support of a cluster: at least `min_tracks` of `features` (with `track_travel`)
    /// inside its box grown by `margin`.
    fn supported(&self, c: &super::cluster::Cluster, features: &[Track]) -> bool {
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
        inside >= self.params.min_tracks
    }

    /// `true` if `tr`, confirmed at some report, is still within `hold` of it at `now`.
    fn held(&self, tr: &CentroidTrack, now: Timestamp) -> bool {
        self.params.hold.as_micros() > 0
            && tr
                .confirmed
                .is_some_and(|c| now.saturating_since(c) <= self.params.hold)
    }

    /// The intruders at `now`: every bound track whose cluster has at least `λ` events and
    /// either at least `min_tracks` of `features` inside its grown box, or (with `hold` > 0) was
    /// confirmed at a report at most `hold` before `now` ("Identity persistence" in the
    /// [module docs](self)); in track-id order.
    pub fn intruders(
        &self,
        clusters: &Clusterer,
        features: &[Track],
        now: Timestamp,
        out: &mut Vec<Intruder>,
    ) {
        let before = out.len();
        for tr in &self.tracks {
            if let Some((intruder, _)) = self.decision(tr, clusters, features, now) {
                out.push(intruder);
            }
        }
        out[before..].sort_by_key(|i| i.track_id);
    }

    /// The decision for one track at `now`: its intruder if its cluster has at least `λ`
    /// events and it is corner-supported or held, with whether it was corner-supported (the
    /// hold is read as it stands, before any confirmation at `now`; a supported track is an
    /// intruder either way).
    fn decision(
        &self,
        tr: &CentroidTrack,
        clusters: &Clusterer,
        features: &[Track],
        now: Timestamp,
    ) -> Option<(Intruder, bool)> {
        let c = self.big_cluster(tr, clusters)?;
        let supported = self.supported(c, features);
        (supported || self.held(tr, now)).then(|| (intruder_of(tr, c), supported))
    }

    /// One report at `now`: pushes the [`intruders`](Self::intruders) at `now` to `out` and
    /// marks the tracks that pass the full decision as confirmed at `now`, as
    /// [`confirm`](Self::confirm) does — in one pass, each track's corner support evaluated
    /// once (a scan of `features`). The monitor's 100 ms reports call it.
    pub fn report(
        &mut self,
        clusters: &Clusterer,
        features: &[Track],
        now: Timestamp,
        out: &mut Vec<Intruder>,
    ) {
        let before = out.len();
        let hold = self.params.hold.as_micros() > 0;
        for k in 0..self.tracks.len() {
            let Some((intruder, supported)) =
                self.decision(&self.tracks[k], clusters, features, now)
            else {
                continue;
            };
            out.push(intruder);
            if supported && hold {
                self.tracks[k].confirmed = Some(now);
            }
        }
        out[before..].sort_by_key(|i| i.track_id);
    }

    /// Marks, at the report time `now`, every track that passes the full decision (`λ` events
    /// and corner support, not the hold) as confirmed at `now`; it changes nothing unless
    /// `hold` > 0. [`intruders`](Self::intruders) then `confirm` at the same `now` is what
    /// [`report`](Self::report) does in one pass.
    pub fn confirm(&mut self, clusters: &Clusterer, features: &[Track], now: Timestamp) {
        if self.params.hold.as_micros() <= 0 {
            return;
        }
        for k in 0..self.tracks.len() {
            let tr = &self.tracks[k];
            let ok = self
                .big_cluster(tr, clusters)
                .is_some_and(|c| self.supported(c, features));
            if ok {
                self.tracks[k].confirmed = Some(now);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Event;
    use crate::features::cluster::ClusterParams;

    /// One 20-event cluster around (51.5, 42), its centroid tracked with `params`.
    fn one_cluster(params: CentroidParams) -> (Clusterer, CentroidTracker) {
        let mut clusters = Clusterer::new(ClusterParams {
            buffer: 200,
            ..ClusterParams::default()
        })
        .unwrap();
        let mut ct = CentroidTracker::new(params).unwrap();
        for k in 0..20i64 {
            let e = Event::new(Timestamp(k), 50 + (k % 4) as u16, 40 + (k % 5) as u16, true);
            let slot = clusters.add(&e);
            ct.update(&clusters, slot, e.t);
        }
        (clusters, ct)
    }

    /// A feature track at (51, 42) in that cluster, last seen at 19, started at `(x0, 42)`.
    fn feature_track(x0: f64) -> Track {
        Track {
            id: 0,
            born: Timestamp(0),
            t: Timestamp(19),
            x: 51.0,
            y: 42.0,
            x0,
            y0: 42.0,
        }
    }

    #[test]
    fn a_big_cluster_with_a_track_inside_is_an_intruder_and_keeps_its_id() {
        let (clusters, ct) = one_cluster(CentroidParams {
            min_events: 10,
            ..CentroidParams::default()
        });
        let mut out = Vec::new();
        // No feature track inside: not an intruder.
        ct.intruders(&clusters, &[], Timestamp(19), &mut out);
        assert!(out.is_empty());
        let feature = feature_track(51.0);
        ct.intruders(&clusters, &[feature], Timestamp(19), &mut out);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].track_id, 0);
        assert_eq!((out[0].w, out[0].h), (4.0, 5.0));
        assert_eq!(ct.tracks().len(), 1);
    }

    #[test]
    fn with_track_travel_only_feature_tracks_that_moved_count() {
        // One 20-event cluster, its centroid tracked with the given parameters.
        let run = |travel: f64| {
            one_cluster(CentroidParams {
                min_events: 10,
                track_travel: travel,
                ..CentroidParams::default()
            })
        };
        let (clusters, ct) = run(3.0);
        let mut out = Vec::new();
        // Started 2 px away (a static corner seen through the vibration): not enough.
        ct.intruders(&clusters, &[feature_track(49.0)], Timestamp(19), &mut out);
        assert!(out.is_empty());
        // Started 3 px away: it moved far enough.
        ct.intruders(&clusters, &[feature_track(48.0)], Timestamp(19), &mut out);
        assert_eq!(out.len(), 1);
        // The default (0) counts the static one too, as the paper's decision does.
        let (clusters, ct) = run(CentroidParams::default().track_travel);
        out.clear();
        ct.intruders(&clusters, &[feature_track(51.0)], Timestamp(19), &mut out);
        assert_eq!(out.len(), 1);
    }

    #[test]
    fn a_confirmed_track_is_held_without_corners_for_hold_and_no_longer() {
        // One 20-event cluster (λ = 10) with a moving feature track in it at the first report,
        // none afterwards (the corners stopped, as at the sensor border).
        let run = |hold: i64| {
            one_cluster(CentroidParams {
                min_events: 10,
                hold: TimeDelta(hold),
                ..CentroidParams::default()
            })
        };
        let feature = feature_track(45.0);
        let mut out = Vec::new();
        let (clusters, mut ct) = run(300);
        // Not yet confirmed: no corners, no intruder.
        ct.intruders(&clusters, &[], Timestamp(100), &mut out);
        assert!(out.is_empty());
        // Reported with corner support at 100, then confirmed.
        ct.intruders(&clusters, &[feature], Timestamp(100), &mut out);
        assert_eq!(out.len(), 1);
        ct.confirm(&clusters, &[feature], Timestamp(100));
        assert_eq!(ct.tracks()[0].confirmed, Some(Timestamp(100)));
        // Without corners: held up to 100 + hold, dropped after.
        for (now, held) in [(200, true), (400, true), (401, false)] {
            out.clear();
            ct.intruders(&clusters, &[], Timestamp(now), &mut out);
            assert_eq!(out.len(), usize::from(held), "at {now}");
            if held {
                assert_eq!(out[0].track_id, ct.tracks()[0].id);
            }
        }
        // A report without support does not renew the confirmation; one with support does.
        ct.confirm(&clusters, &[], Timestamp(400));
        assert_eq!(ct.tracks()[0].confirmed, Some(Timestamp(100)));
        ct.confirm(&clusters, &[feature], Timestamp(500));
        out.clear();
        ct.intruders(&clusters, &[], Timestamp(800), &mut out);
        assert_eq!(out.len(), 1);
        // hold = 0 (the default, the paper's decision): never held, and confirm records nothing.
        let (clusters, mut ct) = run(0);
        ct.confirm(&clusters, &[feature], Timestamp(100));
        assert_eq!(ct.tracks()[0].confirmed, None);
        out.clear();
        ct.intruders(&clusters, &[], Timestamp(100), &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn report_is_intruders_then_confirm() {
        // Reports with and without corner support, across the hold's end, for hold = 0 and
        // hold > 0: the one-pass report gives the same intruders and confirmations as the
        // two calls.
        let supported = [feature_track(45.0)];
        let schedule: [(i64, &[Track]); 6] = [
            (100, &[]),
            (200, &supported),
            (300, &[]),
            (450, &[]),
            (451, &[]),
            (600, &supported),
        ];
        for hold in [0, 250] {
            let (clusters, mut one_pass) = one_cluster(CentroidParams {
                min_events: 10,
                hold: TimeDelta(hold),
                ..CentroidParams::default()
            });
            let mut two_calls = one_pass.clone();
            let mut reported = 0;
            for (now, features) in schedule {
                let (mut a, mut b) = (Vec::new(), Vec::new());
                one_pass.report(&clusters, features, Timestamp(now), &mut a);
                two_calls.intruders(&clusters, features, Timestamp(now), &mut b);
                two_calls.confirm(&clusters, features, Timestamp(now));
                assert_eq!(a, b, "hold {hold}, report at {now}");
                let confirmed = |ct: &CentroidTracker| ct.tracks()[0].confirmed;
                assert_eq!(confirmed(&one_pass), confirmed(&two_calls), "at {now}");
                reported += a.len();
            }
            // Supported at 200 and 600; held at 300 and 450 (≤ 200 + 250) with the hold.
            assert_eq!(reported, if hold == 0 { 2 } else { 4 }, "hold {hold}");
        }
    }

    #[test]
    fn a_held_track_still_needs_lambda_events() {
        // λ = 30: the 20-event cluster is too small, so neither corners nor a hold report it.
        let (clusters, mut ct) = one_cluster(CentroidParams {
            min_events: 10,
            hold: TimeDelta(1_000),
            ..CentroidParams::default()
        });
        let feature = feature_track(51.0);
        ct.confirm(&clusters, &[feature], Timestamp(100));
        ct.params.min_events = 30;
        let mut out = Vec::new();
        ct.intruders(&clusters, &[], Timestamp(200), &mut out);
        assert!(out.is_empty());
        ct.params.min_events = 10;
        ct.intruders(&clusters, &[], Timestamp(200), &mut out);
        assert_eq!(out.len(), 1);
    }

    #[test]
    fn a_negative_hold_is_an_error() {
        let p = CentroidParams {
            hold: TimeDelta(-1),
            ..CentroidParams::default()
        };
        assert!(CentroidTracker::new(p).is_err());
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

    #[test]
    fn the_slot_index_finds_exactly_the_track_a_linear_scan_finds() {
        // A small buffer over a wandering stream: clusters die, their slots are reused, tracks
        // are unbound, rebound and expire. After every event the slot index must name the
        // one track bound to each live cluster, as a scan of all tracks does.
        let mut clusters = Clusterer::new(ClusterParams {
            buffer: 40,
            ..ClusterParams::default()
        })
        .unwrap();
        let mut ct = CentroidTracker::new(CentroidParams {
            min_events: 3,
            max_age: crate::event::TimeDelta(300),
            ..CentroidParams::default()
        })
        .unwrap();
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let (mut deaths_seen, mut rebinds) = (0, 0);
        for k in 0..5_000i64 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let blob = (state % 6) as u16;
            // The scene jumps every 100 events, so the clusters left behind die.
            let shift = ((k / 100) * 37 % 150) as u16;
            let x = 10 + 30 * blob + (state >> 8) as u16 % 5;
            let y = 10 + shift + (state >> 16) as u16 % 5;
            let e = Event::new(Timestamp(10 * k), x, y, true);
            let slot = clusters.add(&e);
            let before = ct.tracks().iter().filter(|tr| tr.cluster.is_some()).count();
            ct.update(&clusters, slot, e.t);
            if ct.tracks().iter().filter(|tr| tr.cluster.is_some()).count() > before {
                rebinds += 1;
            }
            for (k, tr) in ct.tracks().iter().enumerate() {
                let Some((s, id)) = tr.cluster else { continue };
                let scanned: Vec<usize> = ct
                    .tracks()
                    .iter()
                    .enumerate()
                    .filter(|(_, t)| t.cluster == Some((s, id)))
                    .map(|(j, _)| j)
                    .collect();
                assert_eq!(scanned, [k], "one track per cluster");
                if clusters.get(s).is_some_and(|c| c.id() == id) {
                    assert_eq!(ct.by_slot[s], k, "event {k}: slot {s}");
                }
            }
            deaths_seen = clusters.deaths();
        }
        // The stream exercised what the index must survive.
        assert!(deaths_seen > 50, "{deaths_seen} deaths");
        assert!(rebinds > 20, "{rebinds} bindings");
    }
}
