//! Hot-pixel filter: learns which pixels fire abnormally often over a calibration window, then
//! masks them.
//!
//! A hot pixel fires on its own, hundreds to thousands of times a second, whatever the scene
//! does. Neighbourhood filters only partly remove it (its neighbours are often active too), and
//! it pollutes every downstream map. The semantics and defaults are those of iniVation's DVS
//! noise filter (libcaer `dvs_noise.c`, the DV `DVSNoiseFilter` module, `hotPixelTime` and
//! `hotPixelCount`):
//!
//! - **calibration** starts at the first event on the sensor, at time `t₀`, and ends with the
//!   first event later than `t₀ + calibration`; every event up to and including that one is
//!   counted per pixel;
//! - at its end, every pixel with at least `min_count` counted events is **hot**; from then on
//!   (the event that ended calibration included) events of hot pixels are filtered;
//! - **during calibration** events pass unchanged (libcaer's behaviour, and the default:
//!   `pass_during_calibration = true`) — calibration then costs no data but lets hot pixels
//!   through for its duration. With `pass_during_calibration = false` they are filtered instead
//!   (counted by [`HotPixel::calibration_filtered`]), for a consumer that prefers nothing to
//!   unmasked data. Holding them back until the mask is known is not offered: it would buffer a
//!   whole calibration window of events;
//! - [`recalibrate`](HotPixel::recalibrate) starts a new calibration; the previous mask keeps
//!   filtering until the new one replaces it (as libcaer does);
//! - a known mask can be given instead ([`HotPixel::with_mask`]); then nothing is calibrated.
//!
//! The default threshold (10 000 events in 1 s, i.e. ≥ 10 kHz) marks only truly broken pixels;
//! lower it for sensors whose hot pixels are slower. If the stream ends before calibration does,
//! nothing is ever masked (and nothing is held back either). Timestamps are assumed
//! non-decreasing; an earlier one simply does not end calibration.
//!
//! Per event: one bounds test, one counter increment while calibrating, one mask load after.
//! Everything is allocated at construction. Events outside the sensor touch no state, never
//! start or end calibration, and are filtered; [`HotPixel::outside_sensor`] counts them.

use alloc::vec;
use alloc::vec::Vec;

use super::keep::keep_where;
use crate::event::{Event, SensorSize, TimeDelta};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// Parameters of [`HotPixel`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HotPixelParams {
    /// Length of the calibration window. Spec name `calibration_us`; default 1 000 000 µs
    /// (libcaer `hotPixelTime`). Must be positive.
    pub calibration: TimeDelta,
    /// Events a pixel must emit during calibration to be hot. Spec name `min_count`; default
    /// 10 000 (libcaer `hotPixelCount`). Must be at least 1.
    pub min_count: u32,
    /// Pass events during calibration (`true`, default) or filter them (`false`). Spec name
    /// `pass_during_calibration`.
    pub pass_during_calibration: bool,
}

impl Default for HotPixelParams {
    fn default() -> Self {
        HotPixelParams {
            calibration: TimeDelta::from_micros(1_000_000),
            min_count: 10_000,
            pass_during_calibration: true,
        }
    }
}

impl HotPixelParams {
    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !self.calibration.is_positive() {
            return Err(ParamError::new(
                "hot_pixel",
                "calibration_us",
                self.calibration.as_micros(),
                "> 0",
            ));
        }
        if self.min_count == 0 {
            return Err(ParamError::new("hot_pixel", "min_count", 0, ">= 1"));
        }
        Ok(())
    }
}

/// Where the filter is in its life.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// Calibration starts with the next event on the sensor.
    Waiting,
    /// Calibrating until the first event later than `end`.
    Calibrating { end: i64 },
    /// Masking with the learned (or given) mask.
    Masking,
}

/// The hot-pixel filter stage (spec name `hot_pixel`). See the [module docs](self).
#[derive(Clone, Debug)]
pub struct HotPixel {
    params: HotPixelParams,
    sensor: SensorSize,
    phase: Phase,
    /// Events per pixel in the current calibration.
    counts: Vec<u32>,
    /// `true` for a hot pixel, row-major.
    mask: Vec<bool>,
    hot: usize,
    stats: StageStats,
    outside_sensor: u64,
    masked: u64,
    calibration_filtered: u64,
}

impl HotPixel {
    /// A filter for events from `sensor` that calibrates on the first `params.calibration` of
    /// the stream; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: HotPixelParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(HotPixel {
            params,
            sensor,
            phase: Phase::Waiting,
            counts: vec![0; sensor.pixel_count()],
            mask: vec![false; sensor.pixel_count()],
            hot: 0,
            stats: StageStats::default(),
            outside_sensor: 0,
            masked: 0,
            calibration_filtered: 0,
        })
    }

    /// A filter that masks the given pixels from the start and does not calibrate (until
    /// [`recalibrate`](Self::recalibrate)). Pixels off the sensor are ignored.
    pub fn with_mask(
        sensor: SensorSize,
        params: HotPixelParams,
        hot: &[(u16, u16)],
    ) -> Result<Self, ParamError> {
        let mut f = HotPixel::new(sensor, params)?;
        for &(x, y) in hot {
            if sensor.contains(x, y) {
                f.mask[sensor.index(x, y)] = true;
            }
        }
        f.hot = f.mask.iter().filter(|&&m| m).count();
        f.phase = Phase::Masking;
        Ok(f)
    }

    /// Starts a new calibration with the next event on the sensor; the current mask keeps
    /// filtering until the new one is learned.
    pub fn recalibrate(&mut self) {
        self.counts.fill(0);
        self.phase = Phase::Waiting;
    }

    /// `true` once a mask has been learned or given (and no recalibration is under way).
    pub fn is_calibrated(&self) -> bool {
        self.phase == Phase::Masking
    }

    /// The hot pixels of the current mask, row by row.
    pub fn hot_pixels(&self) -> impl Iterator<Item = (u16, u16)> + '_ {
        let w = usize::from(self.sensor.width());
        self.mask
            .iter()
            .enumerate()
            .filter(|(_, m)| **m)
            .map(move |(i, _)| ((i % w) as u16, (i / w) as u16))
    }

    /// Number of hot pixels in the current mask.
    pub fn hot_count(&self) -> usize {
        self.hot
    }

    /// The parameters in use.
    pub fn params(&self) -> HotPixelParams {
        self.params
    }

    /// The sensor the filter was built for.
    pub fn sensor(&self) -> SensorSize {
        self.sensor
    }

    /// Events seen outside the sensor (filtered without touching any state).
    pub fn outside_sensor(&self) -> u64 {
        self.outside_sensor
    }

    /// Events filtered because their pixel is hot.
    pub fn masked(&self) -> u64 {
        self.masked
    }

    /// Events filtered because they came during calibration with
    /// `pass_during_calibration = false`.
    pub fn calibration_filtered(&self) -> u64 {
        self.calibration_filtered
    }

    fn finish_calibration(&mut self) {
        let min = self.params.min_count;
        for (m, &c) in self.mask.iter_mut().zip(&self.counts) {
            *m = c >= min;
        }
        self.hot = self.mask.iter().filter(|&&m| m).count();
        self.phase = Phase::Masking;
    }

    /// Whether `e` (on the sensor, pixel index `i`) passes, updating calibration.
    #[inline(always)]
    fn passes(&mut self, e: &Event, i: usize) -> bool {
        let t = e.t.0;
        if self.phase == Phase::Waiting {
            self.phase = Phase::Calibrating {
                end: t.saturating_add(self.params.calibration.as_micros()),
            };
        }
        let mut calibrating = false;
        if let Phase::Calibrating { end } = self.phase {
            self.counts[i] = self.counts[i].saturating_add(1);
            if t > end {
                self.finish_calibration();
            } else {
                calibrating = true;
            }
        }
        if self.mask[i] {
            self.masked += 1;
            false
        } else if calibrating && !self.params.pass_during_calibration {
            self.calibration_filtered += 1;
            false
        } else {
            true
        }
    }
}

impl Stage for HotPixel {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        let kept = keep_where(input, out, |e| {
            if self.sensor.contains(e.x, e.y) {
                self.passes(e, self.sensor.index(e.x, e.y))
            } else {
                self.outside_sensor += 1;
                false
            }
        });
        self.stats.count_filter(input.len(), kept);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "hot_pixel"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;
    use crate::stage::run_to_end;

    fn ev(t: i64, x: u16, y: u16) -> Event {
        Event::new(Timestamp(t), x, y, true)
    }

    fn params(pass: bool) -> HotPixelParams {
        HotPixelParams {
            calibration: TimeDelta(1000),
            min_count: 3,
            pass_during_calibration: pass,
        }
    }

    fn filter(pass: bool) -> HotPixel {
        HotPixel::new(SensorSize::new(4, 4).unwrap(), params(pass)).unwrap()
    }

    /// Pixel (1, 1) fires 3 times during calibration (hot); (2, 2) twice, the event ending
    /// calibration included (not hot).
    fn stream() -> Vec<Event> {
        vec![
            ev(100, 1, 1),
            ev(200, 2, 2),
            ev(300, 1, 1),
            ev(1100, 1, 1), // exactly t₀ + calibration: still calibrating (count 3)
            ev(1101, 2, 2), // first event later than t₀ + calibration: ends calibration
            ev(1200, 1, 1),
            ev(1300, 2, 2),
        ]
    }

    #[test]
    fn learns_then_masks_and_passes_during_calibration_by_default() {
        let mut f = filter(true);
        let out = run_to_end(&mut f, &stream());
        let s = stream();
        assert_eq!(out, [s[0], s[1], s[2], s[3], s[4], s[6]]);
        assert!(f.is_calibrated());
        assert_eq!(f.hot_pixels().collect::<Vec<_>>(), [(1, 1)]);
        assert_eq!(f.hot_count(), 1);
        assert_eq!(f.masked(), 1);
        assert_eq!(f.stats(), StageStats::new(7, 6, 1));
    }

    #[test]
    fn can_filter_during_calibration_instead() {
        let mut f = filter(false);
        let s = stream();
        assert_eq!(run_to_end(&mut f, &s), [s[4], s[6]]);
        assert_eq!(f.calibration_filtered(), 4);
        assert_eq!(f.masked(), 1);
    }

    #[test]
    fn the_event_ending_calibration_is_counted_and_masked() {
        let mut f = filter(true);
        let s = [ev(0, 1, 1), ev(10, 1, 1), ev(2000, 1, 1), ev(2001, 1, 1)];
        assert_eq!(run_to_end(&mut f, &s), [s[0], s[1]]);
        assert_eq!(f.masked(), 2);
    }

    #[test]
    fn recalibration_keeps_the_old_mask_until_the_new_one_is_learned() {
        let mut f = filter(true);
        run_to_end(&mut f, &stream());
        f.recalibrate();
        assert!(!f.is_calibrated());
        // (1, 1) stays masked during the new calibration, then is not hot any more; (3, 3)
        // becomes hot.
        let s = [
            ev(5000, 1, 1),
            ev(5001, 3, 3),
            ev(5002, 3, 3),
            ev(5003, 3, 3),
            ev(7000, 1, 1),
            ev(7001, 3, 3),
        ];
        let out = run_to_end(&mut f, &s);
        assert_eq!(out, [s[1], s[2], s[3], s[4]]);
        assert_eq!(f.hot_pixels().collect::<Vec<_>>(), [(3, 3)]);
    }

    #[test]
    fn a_given_mask_applies_at_once_and_off_sensor_is_counted() {
        let sensor = SensorSize::new(4, 4).unwrap();
        let mut f = HotPixel::with_mask(sensor, params(true), &[(0, 0), (9, 9)]).unwrap();
        assert!(f.is_calibrated());
        let s = [
            ev(i64::MIN, 0, 0),
            ev(0, 1, 0),
            ev(0, 4, 0),
            ev(i64::MAX, 0, 0),
        ];
        assert_eq!(run_to_end(&mut f, &s), [s[1]]);
        assert_eq!(f.outside_sensor(), 1);
        assert_eq!(f.masked(), 2);
        assert!(f.stats().is_conserved());
    }

    #[test]
    fn extreme_times_and_a_stream_shorter_than_calibration() {
        let mut f = filter(true);
        let s = [ev(i64::MAX - 5, 1, 1), ev(i64::MAX, 1, 1)];
        assert_eq!(run_to_end(&mut f, &s), s);
        assert!(!f.is_calibrated());
        assert_eq!(f.hot_count(), 0);
        let d = HotPixelParams::default();
        let s = SensorSize::DAVIS240;
        assert!(HotPixel::new(s, HotPixelParams { min_count: 0, ..d }).is_err());
        assert!(
            HotPixel::new(
                s,
                HotPixelParams {
                    calibration: TimeDelta(0),
                    ..d
                }
            )
            .is_err()
        );
    }
}
