//! The event front end of the visual-inertial estimators: events → FA-Harris corners
//! ([`crate::features::fa_harris`], paper 002 §III) → feature tracker
//! ([`crate::features::tracker`], paper 002 §IV-A, Algorithm 2) → [`TrackUpdate`]s, which are
//! merged by time with the IMU samples ([`merge_inputs`](super::track::merge_inputs)) and fed
//! to a [`VioStage`](super::vio::VioStage) (the PF of paper 000 §3 or the EKF baseline). This
//! is the whole chain event → corner → track → pose of paper 000. `no_std`.
//!
//! ```
//! use evstream::estimate::events::{EventTrackerParams, tracks_from_events};
//! use evstream::event::{Event, SensorSize, Timestamp};
//! let events = [Event::new(Timestamp(1), 10, 10, true)];
//! let tracks = tracks_from_events(&events, SensorSize::DAVIS240, &EventTrackerParams::default())
//!     .unwrap();
//! assert!(tracks.is_empty()); // one event is no corner
//! ```
//!
//! # Coordinates
//!
//! Track updates are the pixel positions of the corner events, as the sensor sees them
//! (integer pixels of the distorted image). The front end undistorts each one with its
//! [`PinholeCamera`](super::camera::PinholeCamera) model
//! ([`normalize`](super::camera::PinholeCamera::normalize)) on arrival, so the estimators see
//! normalised, undistorted coordinates whatever the lens.
//!
//! # How tracker ids become landmarks
//!
//! The tracker knows nothing of the map: an id names a chain of nearby corner events (each
//! within `d` px of the track's last position) and is never reused; a corner lost and found
//! again gets a new id. The front end binds ids to landmarks of the shared
//! [`LandmarkMap`](super::map::LandmarkMap) with
//! [`LandmarkMap::bind`](super::map::LandmarkMap::bind) when a frame closes:
//!
//! 1. an id already bound keeps its landmark (every later update of that track observes it);
//! 2. a new id is first **re-identified**: projected with the current pose, the nearest mature
//!    landmark that no live track holds within `association_gate_px` (default 4 px) wins,
//!    provided the second nearest is `ambiguity_ratio` (default 2) times farther; in
//!    localisation mode (`insert_known`) this is how every track finds its known landmark.
//!    With the map of [`MapParams::for_event_tracks`](super::map::MapParams::for_event_tracks)
//!    (in [`EventTrackPresets`], what the CLI's `vio(tracks=events)` and `vio_eval
//!    --from-events` use) the immature
//!    landmarks seen within the last 50 ms are ranked too, and a landmark whose track has not
//!    updated for 1 ms is handed over (**track stitching**): this tracker forgets a corner
//!    within tens of milliseconds and finds it again under a new id, so without it every
//!    landmark saw a median of 3 updates, too few clone frames for the MSCKF;
//! 3. otherwise the id **starts a new landmark** from this first observation, in anchored
//!    inverse depth with the depth prior `initial_depth` (SLAM); it is used by the estimators
//!    once mature.
//!
//! A track not updated for `track_timeout` (100 ms) releases its landmark, and a landmark
//! whose updates are mostly rejected by the innovation gate is deleted (a track that slid off
//! its corner, or two corners merged by the tracker). Nothing here uses ground truth.

use alloc::vec::Vec;

use super::ekf::msckf::MsckfParams;
use super::map::MapParams;
use super::pf::slam::SlamParams;
use super::track::TrackUpdate;
use super::vio::VioParams;
use crate::event::{Event, SensorSize};
use crate::features::fa_harris::{FaHarris, FaHarrisParams};
use crate::features::tracker::{FeatureTracker, TrackerParams};
use crate::params::ParamError;
use crate::stage::{Stage, Then};

/// Parameters of the event front end: the corner detector's and the tracker's. Defaults: those
/// of FA-Harris and of the tracker (paper 002), except the tracker's buffer `n^T = 200`, the
/// top of paper 002's Table 2 range [50, 200], instead of the intrusion monitor's 100: on the
/// simulated tuning flights (seeds 1001–1002, 5 s, `cargo run --release --example vio_eval --
/// --from-events --seeds 1001-1002 --duration 5 --only 64,ekf --tracker-n 100|200|500|1000`) `n^T = 100` forgets a corner's track before its next corner
/// event (median track: one update) and the estimators get almost no mature landmarks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EventTrackerParams {
    /// FA-Harris (filter window, score threshold).
    pub corners: FaHarrisParams,
    /// The tracker of Algorithm 2 (`n^T`, `ν`, radius, `d`).
    pub tracker: TrackerParams,
}

impl Default for EventTrackerParams {
    fn default() -> Self {
        EventTrackerParams {
            corners: FaHarrisParams::default(),
            tracker: TrackerParams {
                buffer: 200,
                ..TrackerParams::default()
            },
        }
    }
}

impl EventTrackerParams {
    /// Checks both parameter sets.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.corners.validate()?;
        self.tracker.validate()
    }
}

/// What the estimators use for tracks from this front end instead of their defaults (which
/// are chosen on the simulator's feature-level tracks), in one place for every caller: the
/// CLI's `vio(tracks=events)` and `vio_eval --from-events` take them from here.
///
/// Both were chosen on the tuning flights 1001–1010 (the figures are in the two functions'
/// doc comments): this tracker loses a corner within tens of milliseconds and its corners sit
/// on the pixel grid, so the map stitches tracks and the MSCKF weighs a corner as 1 px noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EventTrackPresets {
    /// The landmark map with track stitching: [`MapParams::for_event_tracks`].
    pub map: MapParams,
    /// The MSCKF, standalone or as the PF's shared part, with 1 px pixel noise:
    /// [`MsckfParams::for_event_tracks`].
    pub msckf: MsckfParams,
}

impl Default for EventTrackPresets {
    fn default() -> Self {
        EventTrackPresets {
            map: MapParams::for_event_tracks(),
            msckf: MsckfParams::for_event_tracks(),
        }
    }
}

impl EventTrackPresets {
    /// Sets the presets in the parameters of a VIO front end and of a PF's maps: the map in
    /// `vio`, the MSCKF as `slam`'s shared part ([`SlamParams::msckf_base`]).
    pub fn apply(&self, vio: &mut VioParams, slam: &mut SlamParams) {
        vio.map = self.map;
        slam.msckf_base = self.msckf;
    }
}

/// The stage `fa_harris -> tracker`: events in, track updates out.
pub type EventTracker = Then<FaHarris, FeatureTracker>;

/// The event front end for `sensor`; fails if `params` are out of range.
pub fn event_tracker(
    sensor: SensorSize,
    params: &EventTrackerParams,
) -> Result<EventTracker, ParamError> {
    params.validate()?;
    Ok(FaHarris::new(sensor, params.corners)?.then(FeatureTracker::new(sensor, params.tracker)?))
}

/// The track updates of a time-sorted event slice (the front end run over it and flushed),
/// sorted by time.
pub fn tracks_from_events(
    events: &[Event],
    sensor: SensorSize,
    params: &EventTrackerParams,
) -> Result<Vec<TrackUpdate>, ParamError> {
    let mut stage = event_tracker(sensor, params)?;
    let mut out = Vec::new();
    stage.process(events, &mut out);
    stage.flush(&mut out);
    Ok(out)
}
