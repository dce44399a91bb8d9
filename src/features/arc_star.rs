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
use super::sae::{DetectorMaps, Planes, PolaritySurfaces, Stamped};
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
    maps: DetectorMaps,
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
            maps: DetectorMaps::new(sensor, params.filter.as_micros()),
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

    /// The surfaces of active events, decoded into `i64` microseconds (a copy: the detector
    /// holds them more compactly, see [`sae`](super::sae)).
    pub fn surfaces(&self) -> PolaritySurfaces {
        self.maps.surfaces()
    }

    /// Whether the maps have switched from `u32` relative times to `i64` (an event earlier than
    /// the first, or more than 2³² µs after it).
    pub fn wide_maps(&self) -> bool {
        self.maps.is_wide()
    }

    /// Forgets all history and counts.
    pub fn reset(&mut self) {
        self.maps.reset();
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
        let border = x < WINDOW || x >= w - WINDOW || y < WINDOW || y >= h - WINDOW;
        let window = self.params.filter.as_micros();
        let circles = &self.circles;
        let outcome = match self.maps.stamp(e.t.0) {
            Stamped::Narrow(planes, t) => decide(planes, i, t, e.polarity, window, border, circles),
            Stamped::Wide(planes, t) => decide(planes, i, t, e.polarity, window, border, circles),
        };
        let c = &mut self.counts;
        match outcome {
            Outcome::Refractory => c.refractory += 1,
            Outcome::Border => c.border += 1,
            Outcome::NotCandidate => c.not_candidate += 1,
            Outcome::Corner => c.corners += 1,
        }
        outcome == Outcome::Corner
    }
}

/// What became of an event on the sensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Outcome {
    Refractory,
    Border,
    NotCandidate,
    Corner,
}

/// Steps 1–3 of the [module docs](self) on the maps in their storage width.
#[inline(always)]
fn decide<T: Copy + Ord + Default + Into<i64>>(
    planes: &mut Planes<T>,
    i: usize,
    t: T,
    polarity: bool,
    window: i64,
    border: bool,
    circles: &CircleOffsets,
) -> Outcome {
    if !planes.pass(i, t, polarity, window) {
        Outcome::Refractory
    } else if border {
        Outcome::Border
    } else if circles.is_candidate(planes.plane(polarity), i) {
        Outcome::Corner
    } else {
        Outcome::NotCandidate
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
