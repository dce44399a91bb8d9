//! Arc*: asynchronous corners from the arcs of the SAE (Alzugaray & Chli, "Asynchronous Corner
//! Detection and Tracking for Event Cameras in Real Time", RA-L 2018), exactly as its public
//! reference (`arc_star_detector.cc`, github ialzugaray/arc_star_ros) computes it — the fast
//! alternative to [`fa_harris`](super::fa_harris): no Harris score.
//!
//! For each event, in this order (note the difference from FA-Harris: the filter comes first and
//! border events do update the maps):
//!
//! 1. the 50 ms same-polarity [filter](super::sae::RefractoryFilter) and SAE update;
//! 2. the 4-pixel border check (`x < 4`, `x ≥ W − 4`, `y < 4`, `y ≥ H − 4` → not a corner);
//! 3. the two circle tests of [`arc`](super::arc) (r = 3: `[3, 6] ∪ [10, 13]`; r = 4:
//!    `[4, 8] ∪ [12, 16]`), both must pass.
//!
//! The sensor size comes from the configuration (the reference hard-codes 240×180).

use alloc::vec::Vec;

use super::arc::CircleOffsets;
use super::fa_harris::{CornerCounts, WINDOW};
use super::sae::{PolaritySurfaces, RefractoryFilter};
use crate::event::{Event, SensorSize, TimeDelta};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// Parameters of [`ArcStar`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArcStarParams {
    /// Window of the same-polarity filter. Spec name `filter_us`; default 50 000 µs (the
    /// reference's `filter_threshold_ = 0.050` s). Must be ≥ 0.
    pub filter: TimeDelta,
}

impl Default for ArcStarParams {
    fn default() -> Self {
        ArcStarParams {
            filter: TimeDelta::from_millis(50),
        }
    }
}

impl ArcStarParams {
    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.filter.as_micros() < 0 {
            return Err(ParamError::new(
                "arc_star",
                "filter_us",
                self.filter.as_micros(),
                ">= 0",
            ));
        }
        Ok(())
    }
}

/// The Arc* corner detector (spec name `arc_star`); as a stage, a filter that keeps the events
/// it flags as corners. See the [module docs](self).
#[derive(Clone, Debug)]
pub struct ArcStar {
    params: ArcStarParams,
    sensor: SensorSize,
    sae: PolaritySurfaces,
    filter: RefractoryFilter,
    circles: CircleOffsets,
    counts: CornerCounts,
    stats: StageStats,
}

impl ArcStar {
    /// A detector for events from `sensor`; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: ArcStarParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(ArcStar {
            params,
            sensor,
            sae: PolaritySurfaces::new(sensor),
            filter: RefractoryFilter::new(sensor, params.filter.as_micros()),
            circles: CircleOffsets::new(usize::from(sensor.width())),
            counts: CornerCounts::default(),
            stats: StageStats::default(),
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> ArcStarParams {
        self.params
    }

    /// What became of the events so far (`refined_out` stays 0).
    pub fn counts(&self) -> CornerCounts {
        self.counts
    }

    /// The surfaces of active events.
    pub fn surfaces(&self) -> &PolaritySurfaces {
        &self.sae
    }

    /// Forgets all history and counts.
    pub fn reset(&mut self) {
        self.sae.reset();
        self.filter.reset();
        self.counts = CornerCounts::default();
        self.stats = StageStats::default();
    }

    /// Processes one event: `true` if it is a corner.
    #[inline]
    pub fn is_corner(&mut self, e: &Event) -> bool {
        let (w, h) = (
            i32::from(self.sensor.width()),
            i32::from(self.sensor.height()),
        );
        let (x, y) = (i32::from(e.x), i32::from(e.y));
        if x >= w || y >= h {
            self.counts.outside_sensor += 1;
            return false;
        }
        let i = self.sensor.index(e.x, e.y);
        if !self.filter.pass(i, e.t.0, e.polarity, &mut self.sae) {
            self.counts.refractory += 1;
            return false;
        }
        if x < WINDOW || x >= w - WINDOW || y < WINDOW || y >= h - WINDOW {
            self.counts.border += 1;
            return false;
        }
        if self.circles.is_candidate(self.sae.plane(e.polarity), i) {
            self.counts.corners += 1;
            true
        } else {
            self.counts.not_candidate += 1;
            false
        }
    }
}

impl Stage for ArcStar {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        let before = out.len();
        for e in input {
            if self.is_corner(e) {
                out.push(*e);
            }
        }
        self.stats.count_filter(input.len(), out.len() - before);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "arc_star"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;

    #[test]
    fn border_events_update_the_maps_but_are_not_corners() {
        let sensor = SensorSize::new(20, 20).unwrap();
        let mut d = ArcStar::new(sensor, ArcStarParams::default()).unwrap();
        assert!(!d.is_corner(&Event::new(Timestamp(60_000), 2, 2, true)));
        assert_eq!(d.surfaces().get(true, 2, 2), Some(Timestamp(60_000)));
        assert_eq!(d.counts().border, 1);
        // Before 50 ms at a fresh pixel: blocked by the filter (maps start at 0).
        assert!(!d.is_corner(&Event::new(Timestamp(50_000), 10, 10, true)));
        assert_eq!(d.counts().refractory, 1);
        assert_eq!(d.surfaces().get(true, 10, 10), Some(Timestamp(0)));
    }
}
