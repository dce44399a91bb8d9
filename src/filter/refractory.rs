//! Refractory filter: a pixel that fired is silent for a refractory period.
//!
//! A DVS pixel answering one contrast step often emits a burst of events within microseconds,
//! and a leaky or hot pixel fires far faster than any scene can make it. Imposing a refractory
//! period thins both out. The semantics are those of iniVation's DVS noise filter (libcaer
//! `dvs_noise.c`, the DV `DVSNoiseFilter` module), whose default period is also used here:
//!
//! - an event is filtered if the same pixel's previous event was less than `period` before it
//!   (`t − last < period`, evaluated as `last > t − period` with saturation);
//! - the pixel's last time is written for every event, passed or filtered — so a pixel firing
//!   continuously faster than once per period stays silent until it pauses (jAER's
//!   `RefractoryFilter` does the same);
//! - polarity is ignored; neighbours play no part;
//! - a pixel that never fired passes. (libcaer's map starts at time 0 instead, which differs
//!   only for events in the first `period` after time 0.) Timestamps within one period of
//!   `i64::MIN` saturate and read as "never fired".
//!
//! On background-activity noise — isolated events, a few per pixel per second — a refractory
//! filter does almost nothing; it is the tool against bursts and hot pixels, and the denoising
//! evaluation (`examples/denoise_eval.rs`) shows exactly that.
//!
//! One load, one compare and one store per event; nothing allocated. Events outside the sensor
//! touch no state and are filtered; [`Refractory::outside_sensor`] counts them.

use alloc::vec;
use alloc::vec::Vec;

use super::keep::keep_where;
use crate::event::{Event, SensorSize, TimeDelta};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// "Never fired".
const NEVER: i64 = i64::MIN;

/// Parameters of [`Refractory`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RefractoryParams {
    /// The refractory period. Spec name `period_us`; default 100 µs (libcaer / DV
    /// `refractoryPeriodTime`). Must be positive.
    pub period: TimeDelta,
}

impl Default for RefractoryParams {
    fn default() -> Self {
        RefractoryParams {
            period: TimeDelta::from_micros(100),
        }
    }
}

impl RefractoryParams {
    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.period.is_positive() {
            Ok(())
        } else {
            Err(ParamError::new(
                "refractory",
                "period_us",
                self.period.as_micros(),
                "> 0",
            ))
        }
    }
}

/// The refractory filter stage (spec name `refractory`). See the [module docs](self).
#[derive(Clone, Debug)]
pub struct Refractory {
    params: RefractoryParams,
    sensor: SensorSize,
    /// Last time per pixel, row-major.
    last: Vec<i64>,
    stats: StageStats,
    outside_sensor: u64,
}

impl Refractory {
    /// A filter for events from `sensor`; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: RefractoryParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Refractory {
            params,
            sensor,
            last: vec![NEVER; sensor.pixel_count()],
            stats: StageStats::default(),
            outside_sensor: 0,
        })
    }

    /// Forgets all pixel history and the counts.
    pub fn reset(&mut self) {
        self.last.fill(NEVER);
        self.stats = StageStats::default();
        self.outside_sensor = 0;
    }

    /// The parameters in use.
    pub fn params(&self) -> RefractoryParams {
        self.params
    }

    /// The sensor the filter was built for.
    pub fn sensor(&self) -> SensorSize {
        self.sensor
    }

    /// Events seen outside the sensor (filtered without touching the map).
    pub fn outside_sensor(&self) -> u64 {
        self.outside_sensor
    }
}

impl Stage for Refractory {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        let period = self.params.period.as_micros();
        let (sensor, last, outside) = (self.sensor, &mut self.last, &mut self.outside_sensor);
        let kept = keep_where(input, out, |e| {
            if !sensor.contains(e.x, e.y) {
                *outside += 1;
                return false;
            }
            let last = &mut last[sensor.index(e.x, e.y)];
            let refractory = *last > e.t.0.saturating_sub(period);
            *last = e.t.0;
            !refractory
        });
        self.stats.count_filter(input.len(), kept);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "refractory"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;
    use crate::stage::run_to_end;

    fn ev(t: i64, x: u16, y: u16) -> Event {
        Event::new(Timestamp(t), x, y, t % 3 == 0)
    }

    fn refractory(period: i64) -> Refractory {
        Refractory::new(
            SensorSize::new(8, 6).unwrap(),
            RefractoryParams {
                period: TimeDelta(period),
            },
        )
        .unwrap()
    }

    #[test]
    fn a_pixel_is_silent_for_the_period_after_any_event() {
        let events = [
            ev(1000, 2, 2),
            ev(1099, 2, 2), // 99 µs later: refractory
            ev(1150, 2, 3), // another pixel: passes
            ev(1198, 2, 2), // 99 µs after the filtered one: still refractory
            ev(1298, 2, 2), // exactly 100 µs after the last: passes
        ];
        let mut f = refractory(100);
        assert_eq!(
            run_to_end(&mut f, &events),
            [events[0], events[2], events[4]]
        );
        assert_eq!(f.stats(), StageStats::new(5, 3, 2));
    }

    #[test]
    fn first_events_pass_even_at_extreme_times_and_off_sensor_is_counted() {
        let mut f = refractory(100);
        let events = [
            ev(i64::MIN, 0, 0),
            ev(i64::MIN, 0, 0),
            ev(0, 8, 0),
            ev(i64::MAX, 7, 5),
            ev(i64::MAX, 0, 0),
        ];
        // Within one period of i64::MIN, `t − period` saturates: such a pixel reads as never
        // fired, so the second event at i64::MIN passes too (no panic, no overflow).
        assert_eq!(
            run_to_end(&mut f, &events),
            [events[0], events[1], events[3], events[4]]
        );
        assert_eq!(f.outside_sensor(), 1);
        assert!(f.stats().is_conserved());
        f.reset();
        assert_eq!(run_to_end(&mut f, &events[..1]), [events[0]]);
        assert!(
            Refractory::new(
                SensorSize::DAVIS240,
                RefractoryParams {
                    period: TimeDelta(0)
                }
            )
            .is_err()
        );
    }
}
