//! The inputs of the visual-inertial estimators: feature-track updates and IMU samples, merged
//! by time into one stream of [`VioInput`].
//!
//! [`TrackUpdate`] is the feature tracker's output type (`features::tracker`, paper 002
//! Algorithm 2), re-exported here: pixel coordinates as the sensor sees them (distorted); the
//! [`vio`](super::vio) front end undistorts them with its camera model. The event → corner →
//! track front end that produces them from events is [`events`](super::events).

use crate::event::{ImuSample, Timed, Timestamp};

pub use crate::features::tracker::TrackUpdate;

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
