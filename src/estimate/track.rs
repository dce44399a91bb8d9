//! The inputs of the visual-inertial estimators: feature-track updates and IMU samples, merged
//! by time into one stream of [`VioInput`].
//!
//! # `TrackUpdate` is a stand-in
//!
//! The feature tracker (`features::tracker`, developed on another branch) emits exactly
//! `pub struct TrackUpdate { pub id: u32, pub t: Timestamp, pub x: f64, pub y: f64 }` (pixel
//! coordinates, `Timed`). Until it lands, this module defines a type with exactly those fields
//! so that the estimators, the simulator and the CLI compile against the final shape.
//! **When `features::tracker` is merged, replace the struct and its `Timed` impl below by
//! `pub use crate::features::tracker::TrackUpdate;`** — nothing else changes.

use crate::event::{ImuSample, Timed, Timestamp};

// ---- stand-in for crate::features::tracker::TrackUpdate (swap on merge) -------------------
/// One update of one feature track: where track `id` is at time `t`, in pixels (distorted image
/// coordinates, as the tracker sees them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackUpdate {
    /// Track identity; a re-detected corner gets a new id.
    pub id: u32,
    /// Time of the update.
    pub t: Timestamp,
    /// Column, pixels.
    pub x: f64,
    /// Row, pixels.
    pub y: f64,
}

impl Timed for TrackUpdate {
    #[inline]
    fn time(&self) -> Timestamp {
        self.t
    }
}
// ---- end of stand-in ------------------------------------------------------------------------

/// One item of the time-merged estimator input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VioInput {
    /// An IMU sample.
    Imu(ImuSample),
    /// A feature-track update.
    Track(TrackUpdate),
}

impl Timed for VioInput {
    #[inline]
    fn time(&self) -> Timestamp {
        match self {
            VioInput::Imu(s) => s.t,
            VioInput::Track(u) => u.t,
        }
    }
}

impl From<ImuSample> for VioInput {
    fn from(s: ImuSample) -> Self {
        VioInput::Imu(s)
    }
}

impl From<TrackUpdate> for VioInput {
    fn from(u: TrackUpdate) -> Self {
        VioInput::Track(u)
    }
}

/// Merges time-sorted IMU samples and track updates into the estimator input. Ties go to the IMU
/// (stream 0 of [`MergeByTime`](crate::stage::MergeByTime)), so that the state has been
/// integrated up to `t` before the features at `t` are used.
pub fn merge_inputs(imu: &[ImuSample], tracks: &[TrackUpdate]) -> alloc::vec::Vec<VioInput> {
    crate::stage::merge_by_time([
        imu.iter()
            .map(|s| VioInput::Imu(*s))
            .collect::<alloc::vec::Vec<_>>()
            .into_iter(),
        tracks
            .iter()
            .map(|u| VioInput::Track(*u))
            .collect::<alloc::vec::Vec<_>>()
            .into_iter(),
    ])
    .collect()
}
