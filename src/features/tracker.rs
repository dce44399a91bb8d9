//! Asynchronous event-based feature tracking (paper 002 §IV-A, Algorithm 2).
//!
//! Features (corner events) are accumulated in a Surface of Active event Features (SAeF) `S`:
//! a per-pixel count of the last `n^T` features, buffered in `B^T`. Per feature `f`:
//!
//! 1. `UpdateSurfaceOfActiveFeatures`: `f` enters `B^T` and `S`; when `B^T` holds more than
//!    `n^T` features the oldest leaves both. `τ^T` is the timestamp of the oldest feature in
//!    `B^T` (a forgetting horizon that adapts to the scene and camera motion).
//! 2. `isCandidate`: `f` is a candidate if the number of *other* features in `S` within the
//!    `(2·radius + 1)²` window around it is greater than `ν`.
//! 3. `SearchMatch`: the tracks within distance `d` (Euclidean, strictly less) of `f` form
//!    `L_f^T`. Empty → a new track starts at `f`. Otherwise `f` updates the **oldest** track of
//!    `L_f^T` (earliest created; the lower id on ties) and the other tracks of `L_f^T` are
//!    removed as redundant.
//! 4. `CleanTracker`: tracks whose last update is older than `τ^T` are removed.
//!
//! Every created or updated track is reported as a [`TrackUpdate`] — the input of the particle
//! filter and of the intruder decision. Defaults: `d = 5` px (the paper's value in all its
//! experiments); `n^T = 100` (Table 2 search space [50, 200]); `ν = 2` and a 5×5 neighbourhood,
//! which the paper does not give numerically (it calls ν fixed and not scene-dependent).

use alloc::collections::VecDeque;
use alloc::vec;
use alloc::vec::Vec;

use crate::event::{Event, SensorSize, Timed, Timestamp};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// A feature track's new position: what the tracker emits and the particle filter consumes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackUpdate {
    /// The track's identity (unique within a tracker, never reused).
    pub id: u32,
    /// Time of the feature that updated it.
    pub t: Timestamp,
    /// Column of the feature, pixels.
    pub x: f64,
    /// Row of the feature, pixels.
    pub y: f64,
}

impl Timed for TrackUpdate {
    #[inline]
    fn time(&self) -> Timestamp {
        self.t
    }
}

/// Parameters of [`FeatureTracker`] (paper 002 §IV-A).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackerParams {
    /// `n^T`: features in the SAeF buffer. Spec name `n`; default 100; Table 2 [50, 200].
    /// Must be ≥ 1.
    pub buffer: usize,
    /// `ν`: a feature is a candidate if it has more than `ν` neighbours in the SAeF. Spec name
    /// `nu`; default 2.
    pub nu: u32,
    /// Half-size of the neighbourhood counted for `ν` (pixels). Spec name `radius`; default 2.
    /// Must be ≤ 64.
    pub radius: u16,
    /// `d`: largest feature–track distance for an association (pixels, strict). Spec name `d`;
    /// default 5 (the paper's). Must be > 0.
    pub max_distance: f64,
}

impl Default for TrackerParams {
    fn default() -> Self {
        TrackerParams {
            buffer: 100,
            nu: 2,
            radius: 2,
            max_distance: 5.0,
        }
    }
}

impl TrackerParams {
    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.buffer == 0 {
            return Err(ParamError::new("tracker", "n", self.buffer, ">= 1"));
        }
        if self.radius > 64 {
            return Err(ParamError::new("tracker", "radius", self.radius, "<= 64"));
        }
        if !(self.max_distance > 0.0 && self.max_distance.is_finite()) {
            return Err(ParamError::new("tracker", "d", self.max_distance, "> 0"));
        }
        Ok(())
    }
}

/// A live feature track.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Track {
    /// Its identity.
    pub id: u32,
    /// When it was created.
    pub born: Timestamp,
    /// Its last update.
    pub t: Timestamp,
    /// Last position, pixels.
    pub x: f64,
    /// Last position, pixels.
    pub y: f64,
    /// Position of the feature that started it, pixels.
    pub x0: f64,
    /// Position of the feature that started it, pixels.
    pub y0: f64,
}

impl Track {
    /// Distance from where the track started to its last position, pixels.
    pub fn travel(&self) -> f64 {
        libm::hypot(self.x - self.x0, self.y - self.y0)
    }
}

/// The feature tracker of Algorithm 2 (spec name `tracker`). As a [`Stage`] it takes corner
/// events and emits [`TrackUpdate`]s; `filtered` counts features that updated no track.
#[derive(Clone, Debug)]
pub struct FeatureTracker {
    params: TrackerParams,
    sensor: SensorSize,
    saef: Vec<u16>,
    buffer: VecDeque<(u16, u16, Timestamp)>,
    tracks: Vec<Track>,
    matches: Vec<usize>,
    next_id: u32,
    stats: StageStats,
}

impl FeatureTracker {
    /// A tracker for features on `sensor`; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: TrackerParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(FeatureTracker {
            params,
            sensor,
            saef: vec![0; sensor.pixel_count()],
            buffer: VecDeque::with_capacity(params.buffer + 1),
            tracks: Vec::new(),
            matches: Vec::new(),
            next_id: 0,
            stats: StageStats::default(),
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> TrackerParams {
        self.params
    }

    /// The live tracks (`Θ^T`), oldest first.
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// `τ^T`: the timestamp of the oldest feature in the buffer.
    pub fn horizon(&self) -> Option<Timestamp> {
        self.buffer.front().map(|f| f.2)
    }

    fn neighbours(&self, x: u16, y: u16) -> u32 {
        let r = i32::from(self.params.radius);
        let (w, h) = (
            i32::from(self.sensor.width()),
            i32::from(self.sensor.height()),
        );
        let (u, v) = (i32::from(x), i32::from(y));
        let mut n = 0u32;
        for j in (v - r).max(0)..=(v + r).min(h - 1) {
            let row = j as usize * w as usize;
            for i in (u - r).max(0)..=(u + r).min(w - 1) {
                n += u32::from(self.saef[row + i as usize]);
            }
        }
        n - 1 // the feature itself
    }

    /// Processes one feature (Algorithm 2); returns the track it created or updated, if any.
    /// Features off the sensor are ignored.
    pub fn track(&mut self, f: &Event) -> Option<TrackUpdate> {
        if !self.sensor.contains(f.x, f.y) {
            return None;
        }
        // 1. UpdateSurfaceOfActiveFeatures.
        let i = self.sensor.index(f.x, f.y);
        self.saef[i] = self.saef[i].saturating_add(1);
        self.buffer.push_back((f.x, f.y, f.t));
        if self.buffer.len() > self.params.buffer
            && let Some((ox, oy, _)) = self.buffer.pop_front()
        {
            let o = self.sensor.index(ox, oy);
            self.saef[o] -= 1;
        }
        let horizon = self.buffer.front().map_or(f.t, |b| b.2);
        // 2. isCandidate.
        let mut update = None;
        if self.neighbours(f.x, f.y) > self.params.nu {
            // 3. SearchMatch.
            let (fx, fy) = (f64::from(f.x), f64::from(f.y));
            let d2 = self.params.max_distance * self.params.max_distance;
            self.matches.clear();
            for (k, tr) in self.tracks.iter().enumerate() {
                let (dx, dy) = (tr.x - fx, tr.y - fy);
                if dx * dx + dy * dy < d2 {
                    self.matches.push(k);
                }
            }
            let id = match self.matches.iter().copied().min_by_key(|&k| {
                let tr = &self.tracks[k];
                (tr.born, tr.id)
            }) {
                None => {
                    let id = self.next_id;
                    self.next_id = self.next_id.wrapping_add(1);
                    self.tracks.push(Track {
                        id,
                        born: f.t,
                        t: f.t,
                        x: fx,
                        y: fy,
                        x0: fx,
                        y0: fy,
                    });
                    id
                }
                Some(oldest) => {
                    let tr = &mut self.tracks[oldest];
                    tr.t = f.t;
                    tr.x = fx;
                    tr.y = fy;
                    let id = tr.id;
                    // The other matches are redundant.
                    let mut k = 0;
                    let matches = &self.matches;
                    self.tracks.retain(|_| {
                        let keep = k == oldest || !matches.contains(&k);
                        k += 1;
                        keep
                    });
                    id
                }
            };
            update = Some(TrackUpdate {
                id,
                t: f.t,
                x: fx,
                y: fy,
            });
        }
        // 4. CleanTracker.
        self.tracks.retain(|tr| tr.t >= horizon);
        update
    }
}

impl Stage for FeatureTracker {
    type In = Event;
    type Out = TrackUpdate;

    fn process(&mut self, input: &[Event], out: &mut Vec<TrackUpdate>) {
        let before = out.len();
        for f in input {
            if let Some(u) = self.track(f) {
                out.push(u);
            }
        }
        self.stats.count_filter(input.len(), out.len() - before);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "tracker"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(t: i64, x: u16, y: u16) -> Event {
        Event::new(Timestamp(t), x, y, true)
    }

    fn tracker(n: usize, nu: u32) -> FeatureTracker {
        FeatureTracker::new(
            SensorSize::new(100, 100).unwrap(),
            TrackerParams {
                buffer: n,
                nu,
                ..TrackerParams::default()
            },
        )
        .unwrap()
    }

    #[test]
    fn isolated_features_are_not_candidates_and_repeated_ones_start_a_track() {
        let mut tr = tracker(100, 2);
        assert_eq!(tr.track(&f(1, 50, 50)), None); // 0 neighbours
        assert_eq!(tr.track(&f(2, 51, 50)), None); // 1
        assert_eq!(tr.track(&f(3, 50, 51)), None); // 2, not > 2
        let u = tr.track(&f(4, 51, 51)).unwrap(); // 3 > 2: new track
        assert_eq!((u.id, u.x, u.y), (0, 51.0, 51.0));
        // A feature 1.4 px away updates it.
        let u = tr.track(&f(5, 52, 52)).unwrap();
        assert_eq!((u.id, u.x, u.y), (0, 52.0, 52.0));
        assert_eq!(tr.tracks().len(), 1);
        // The track remembers where it started.
        let t = tr.tracks()[0];
        assert_eq!((t.x0, t.y0), (51.0, 51.0));
        assert_eq!(t.travel(), core::f64::consts::SQRT_2);
    }

    #[test]
    fn a_track_following_a_moving_corner_accumulates_travel() {
        let mut tr = tracker(100, 0);
        tr.track(&f(1, 10, 30));
        tr.track(&f(2, 10, 31)).unwrap();
        // A corner moving right 2 px per feature: each feature is within d = 5 px of the track.
        for k in 0..10u16 {
            tr.track(&f(3 + i64::from(k), 12 + 2 * k, 31));
        }
        let moving: Vec<_> = tr.tracks().iter().filter(|t| t.travel() > 0.0).collect();
        assert_eq!(moving.len(), 1);
        assert_eq!((moving[0].x0, moving[0].y0), (10.0, 31.0));
        assert_eq!(moving[0].travel(), 20.0);
    }

    #[test]
    fn the_oldest_match_wins_and_redundant_tracks_are_removed() {
        let mut tr = tracker(100, 0);
        // Two neighbours prime the SAeF, then two tracks 6 px apart (beyond d = 5).
        tr.track(&f(1, 20, 20));
        let a = tr.track(&f(2, 20, 21)).unwrap();
        tr.track(&f(3, 26, 21));
        let b = tr.track(&f(4, 26, 20)).unwrap();
        assert_ne!(a.id, b.id);
        assert_eq!(tr.tracks().len(), 2);
        // A feature between them (within 5 px of both) updates the older, removes the other.
        tr.track(&f(5, 23, 21));
        let u = tr.track(&f(6, 23, 20)).unwrap();
        assert_eq!(u.id, a.id);
        assert_eq!(tr.tracks().len(), 1);
    }

    #[test]
    fn tracks_older_than_the_buffer_horizon_are_forgotten() {
        let mut tr = tracker(4, 0);
        tr.track(&f(1, 10, 10));
        let a = tr.track(&f(2, 10, 11)).unwrap();
        // Four features elsewhere push the horizon past track a's last update.
        for (k, t) in (3..7).enumerate() {
            tr.track(&f(t, 80, 80 + k as u16 % 2));
        }
        assert!(tr.tracks().iter().all(|t| t.id != a.id));
        assert!(tr.horizon().unwrap() > Timestamp(2));
    }
}

/// Feature tracking as a filter stage (spec name `tracker`): keeps the features (corner events)
/// that created or updated a track. Put it after a corner detector: `fa_harris -> tracker`.
#[derive(Clone, Debug)]
pub struct TrackerFilter {
    tracker: FeatureTracker,
    stats: StageStats,
}

impl TrackerFilter {
    /// The filter for features on `sensor`.
    pub fn new(sensor: SensorSize, params: TrackerParams) -> Result<Self, ParamError> {
        Ok(TrackerFilter {
            tracker: FeatureTracker::new(sensor, params)?,
            stats: StageStats::default(),
        })
    }

    /// The tracker inside.
    pub fn tracker(&self) -> &FeatureTracker {
        &self.tracker
    }
}

impl Stage for TrackerFilter {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        let before = out.len();
        for f in input {
            if self.tracker.track(f).is_some() {
                out.push(*f);
            }
        }
        self.stats.count_filter(input.len(), out.len() - before);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "tracker"
    }
}
