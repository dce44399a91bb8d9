//! Background-activity filter: an event passes only if a neighbouring pixel fired shortly before.
//!
//! Real events from a moving edge come in spatiotemporal clusters; background-activity noise
//! (thermal and junction-leakage events) is isolated. This is the classic nearest-neighbour filter
//! (Delbruck 2008), with exactly the semantics of iniVation dv-processing's
//! `dv::noise::BackgroundActivityNoiseFilter`, so that its output is the same event for event:
//!
//! - the support region is the 8 neighbours of the event's pixel; the pixel itself is excluded;
//! - the event passes if some neighbour's last timestamp `ts` satisfies `t − ts < window`
//!   (strictly), evaluated as `ts > t − window`, which is the same for timestamps within ±2⁶² µs;
//! - the per-pixel timestamp map starts at 0 (so on a clock starting near 0, early events find
//!   "support" in the untouched map, exactly as dv does);
//! - the event's own timestamp is written after the test, whether it passed or not;
//! - polarity is ignored.
//!
//! Neighbours beyond the sensor edge never support. The map has a one-pixel border holding
//! `i64::MIN` so that the inner loop needs no edge tests: one event costs eight loads, a
//! maximum, one compare and one store, and nothing is allocated per event.
//!
//! Events outside the sensor (which validated input does not contain) touch no state and are
//! filtered; [`BackgroundActivity::outside_sensor`] counts them.

use alloc::vec;
use alloc::vec::Vec;

use crate::event::{Event, SensorSize, TimeDelta};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// Parameters of [`BackgroundActivity`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BafParams {
    /// How recently a neighbour must have fired to support an event. Spec name `window_us`;
    /// default 2000 µs (dv-processing's default). Must be positive.
    pub window: TimeDelta,
}

impl Default for BafParams {
    fn default() -> Self {
        BafParams {
            window: TimeDelta::from_micros(2_000),
        }
    }
}

impl BafParams {
    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.window.is_positive() {
            Ok(())
        } else {
            Err(ParamError::new(
                "baf",
                "window_us",
                self.window.as_micros(),
                "> 0",
            ))
        }
    }
}

/// The background-activity filter stage (spec name `baf`). See the [module docs](self).
#[derive(Clone, Debug)]
pub struct BackgroundActivity {
    params: BafParams,
    sensor: SensorSize,
    /// Row length of `surface`: sensor width plus the two border columns.
    stride: usize,
    /// Last timestamp per pixel, `(width + 2) × (height + 2)` with an `i64::MIN` border.
    surface: Vec<i64>,
    stats: StageStats,
    outside_sensor: u64,
}

impl BackgroundActivity {
    /// A filter for events from `sensor`; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: BafParams) -> Result<Self, ParamError> {
        params.validate()?;
        let stride = usize::from(sensor.width()) + 2;
        let rows = usize::from(sensor.height()) + 2;
        let mut filter = BackgroundActivity {
            params,
            sensor,
            stride,
            surface: vec![0; stride * rows],
            stats: StageStats::default(),
            outside_sensor: 0,
        };
        filter.reset();
        Ok(filter)
    }

    /// Forgets all pixel history (the map returns to 0) and the counts.
    pub fn reset(&mut self) {
        let stride = self.stride;
        let rows = self.surface.len() / stride;
        for (r, row) in self.surface.chunks_exact_mut(stride).enumerate() {
            if r == 0 || r + 1 == rows {
                row.fill(i64::MIN);
            } else {
                row.fill(0);
                row[0] = i64::MIN;
                row[stride - 1] = i64::MIN;
            }
        }
        self.stats = StageStats::default();
        self.outside_sensor = 0;
    }

    /// The parameters in use.
    pub fn params(&self) -> BafParams {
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

    /// Tests one event against its neighbours and records its timestamp.
    #[inline(always)]
    fn supported(&mut self, e: &Event, window: i64) -> bool {
        if e.x >= self.sensor.width() || e.y >= self.sensor.height() {
            self.outside_sensor += 1;
            return false;
        }
        let stride = self.stride;
        let centre = (usize::from(e.y) + 1) * stride + usize::from(e.x) + 1;
        // The 3×3 block around `centre` spans `centre − stride − 1 ..= centre + stride + 1`.
        debug_assert!(centre + stride + 1 < self.surface.len());
        // SAFETY: x < width and y < height, so the centre (x + 1, y + 1) of the bordered map,
        // whose rows are `stride = width + 2` long and which has `height + 2` rows, has all eight
        // neighbours inside the map: the lowest index is centre − stride − 1 = y·stride + x ≥ 0
        // and the highest is centre + stride + 1 = (y + 2)·stride + x + 2 < (height + 2)·stride.
        // `surface` is never resized after construction. Checked by the edge and corner tests.
        let newest = unsafe {
            let s = self.surface.as_mut_ptr().add(centre);
            let above = (*s.sub(stride + 1))
                .max(*s.sub(stride))
                .max(*s.sub(stride - 1));
            let own = (*s.sub(1)).max(*s.add(1));
            let below = (*s.add(stride - 1))
                .max(*s.add(stride))
                .max(*s.add(stride + 1));
            *s = e.t.0;
            above.max(own).max(below)
        };
        newest > e.t.0.saturating_sub(window)
    }
}

impl Stage for BackgroundActivity {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        let window = self.params.window.as_micros();
        out.reserve(input.len());
        let start = out.len();
        // Write every event into the next free slot and advance by the test's result: no
        // unpredictable branch in the loop, and no copy of the packet beforehand.
        let slots = &mut out.spare_capacity_mut()[..input.len()];
        let mut kept = 0usize;
        for e in input {
            let keep = self.supported(e, window);
            slots[kept].write(*e);
            kept += usize::from(keep);
        }
        // SAFETY: `kept ≤ input.len() ≤` the spare capacity reserved above, and slots
        // `0..kept` are initialised: slot j was written when the j-th kept event was processed,
        // and every later write went to a slot ≥ j + 1.
        unsafe { out.set_len(start + kept) };
        self.stats.count_filter(input.len(), kept);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "baf"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;
    use crate::stage::run_to_end;

    fn ev(t: i64, x: u16, y: u16) -> Event {
        Event::new(Timestamp(t), x, y, t % 2 == 0)
    }

    fn filter(w: u16, h: u16, window: i64) -> BackgroundActivity {
        BackgroundActivity::new(
            SensorSize::new(w, h).unwrap(),
            BafParams {
                window: TimeDelta(window),
            },
        )
        .unwrap()
    }

    #[test]
    fn the_map_starts_at_zero_like_dv() {
        // At t = 1500 < window, every untouched neighbour "fired" at 0, 1500 µs ago: kept.
        let mut f = filter(10, 10, 2000);
        assert_eq!(run_to_end(&mut f, &[ev(1500, 5, 5)]), vec![ev(1500, 5, 5)]);
        // At t = 2000 the untouched map is exactly `window` old: not strictly less, filtered.
        let mut f = filter(10, 10, 2000);
        assert!(run_to_end(&mut f, &[ev(2000, 5, 5)]).is_empty());
    }

    #[test]
    fn support_is_strictly_within_the_window_from_a_neighbour() {
        let base = 1_000_000;
        for (dx, dy) in [
            (-1i32, -1i32),
            (0, -1),
            (1, -1),
            (-1, 0),
            (1, 0),
            (-1, 1),
            (0, 1),
            (1, 1),
        ] {
            let nx = (5 + dx) as u16;
            let ny = (5 + dy) as u16;
            let mut f = filter(10, 10, 2000);
            let out = run_to_end(&mut f, &[ev(base, nx, ny), ev(base + 1999, 5, 5)]);
            assert_eq!(out, vec![ev(base + 1999, 5, 5)], "neighbour ({dx}, {dy})");
            let mut f = filter(10, 10, 2000);
            let out = run_to_end(&mut f, &[ev(base, nx, ny), ev(base + 2000, 5, 5)]);
            assert!(
                out.is_empty(),
                "neighbour ({dx}, {dy}) exactly one window ago"
            );
        }
    }

    #[test]
    fn own_pixel_and_farther_pixels_do_not_support() {
        let base = 1_000_000;
        let mut f = filter(10, 10, 2000);
        let out = run_to_end(
            &mut f,
            &[
                ev(base, 5, 5),
                ev(base + 1, 5, 5),
                ev(base + 2, 7, 5),
                ev(base + 3, 5, 3),
            ],
        );
        assert!(out.is_empty());
        assert_eq!(f.stats(), StageStats::new(4, 0, 4));
    }

    #[test]
    fn timestamp_is_written_even_when_filtered_and_polarity_is_ignored() {
        let base = 1_000_000;
        let mut f = filter(10, 10, 2000);
        let a = Event::new(Timestamp(base), 2, 2, true);
        let b = Event::new(Timestamp(base + 10), 3, 3, false);
        let c = Event::new(Timestamp(base + 20), 4, 4, true);
        // a is filtered (no support) but its time is recorded, so b passes; b supports c.
        assert_eq!(run_to_end(&mut f, &[a, b, c]), vec![b, c]);
    }

    #[test]
    fn edges_and_corners_work_and_never_see_beyond_the_sensor() {
        let base = 1_000_000;
        let mut f = filter(4, 3, 2000);
        let events = [
            ev(base, 0, 0),
            ev(base + 1, 1, 1),
            ev(base + 2, 3, 2),
            ev(base + 3, 2, 1),
        ];
        assert_eq!(
            run_to_end(&mut f, &events),
            vec![ev(base + 1, 1, 1), ev(base + 3, 2, 1)]
        );
    }

    #[test]
    fn degenerate_sensors_keep_every_access_inside_the_map() {
        // The smallest maps exercise the bounds argument of the unchecked neighbour reads.
        for (w, h) in [(1, 1), (1, 5), (7, 1), (2, 2)] {
            let mut f = filter(w, h, 2000);
            let mut events = Vec::new();
            for t in 0..3 {
                for y in 0..h {
                    for x in 0..w {
                        events.push(ev(1_000_000 + t * 10 + i64::from(x + y), x, y));
                    }
                }
            }
            let out = run_to_end(&mut f, &events);
            // A 1×1 sensor has no neighbours: nothing is ever supported.
            if (w, h) == (1, 1) {
                assert!(out.is_empty());
            } else {
                assert!(!out.is_empty(), "{w}x{h}");
            }
            assert_eq!(f.stats().items_in, events.len() as u64);
        }
    }

    #[test]
    fn events_outside_the_sensor_are_filtered_and_counted() {
        let base = 1_000_000;
        let mut f = filter(4, 3, 2000);
        let out = run_to_end(
            &mut f,
            &[ev(base, 4, 0), ev(base, 0, 3), ev(base + 1, 3, 2)],
        );
        assert!(out.is_empty());
        assert_eq!(f.outside_sensor(), 2);
        assert_eq!(f.stats(), StageStats::new(3, 0, 3));
    }

    #[test]
    fn extreme_timestamps_do_not_overflow() {
        let mut f = filter(4, 3, 2000);
        // Before the map's 0, every untouched neighbour looks recent (dv's `t − 0 < window`).
        let out = run_to_end(
            &mut f,
            &[
                ev(i64::MIN, 1, 1),
                ev(i64::MIN + 1, 2, 1),
                ev(i64::MAX, 1, 1),
            ],
        );
        assert_eq!(out, vec![ev(i64::MIN, 1, 1), ev(i64::MIN + 1, 2, 1)]);
    }

    #[test]
    fn rejects_a_non_positive_window() {
        let err = BackgroundActivity::new(
            SensorSize::DAVIS240,
            BafParams {
                window: TimeDelta(0),
            },
        )
        .unwrap_err();
        assert_eq!(err.param, "window_us");
    }

    #[test]
    fn reset_forgets_history() {
        let base = 1_000_000;
        let mut f = filter(10, 10, 2000);
        run_to_end(&mut f, &[ev(base, 4, 4)]);
        f.reset();
        assert!(run_to_end(&mut f, &[ev(base + 1, 5, 5)]).is_empty());
        assert_eq!(f.stats(), StageStats::new(1, 0, 1));
    }
}
