//! dv-processing's `KNoiseFilter`: Khodamoradi & Kastner's O(N)-memory spatiotemporal filter
//! ("O(N)-Space Spatiotemporal Filter for Reducing Noise in Neuromorphic Vision Sensors", IEEE
//! Transactions on Emerging Topics in Computing, 2021), with exactly the semantics of
//! `dv::noise::KNoiseFilter` (dv-processing 2.0.4), so that its output is the same event for
//! event.
//!
//! Instead of a timestamp per pixel ([`baf`](super::baf), [`stcf`](super::stcf)), it keeps one
//! memory cell per **column** (the column's last event: time, row, polarity) and one per **row**
//! (time, column, polarity): `W + H` cells instead of `W · H`. An event `(t, x, y, p)` passes if
//! any of these six cells holds a supporting event:
//!
//! - columns `x − 1`, `x`, `x + 1` whose last event has a row within ±1 of `y`;
//! - rows `y − 1`, `y`, `y + 1` whose last event has a column within ±1 of `x`;
//!
//! where supporting also means `t − ts ≤ window` (inclusive, unlike BAF's strict `<`) and the
//! same polarity. The own pixel is included (column `x` with row `y`). After the test the event
//! is written into its column and its row cell, whether it passed or not. All cells start as
//! time 0, coordinate 0, polarity OFF — so, like dv, an OFF event within `window` of time 0 in
//! rows 0–1 or columns 0–1 finds "support" in the untouched memory. Cells beyond the sensor edge
//! never support.
//!
//! This is what `dv.noise.KNoiseFilter` does in every case that was probed (run
//! `scripts/check_knoise_against_dv.py`): the support shape, the inclusive window, the polarity
//! test, the write-after-test and the initial memory were each established by running dv's
//! filter on constructed inputs, then confirmed event for event on real recordings and random
//! streams. dv's constructor takes only the window (default 1 ms), so this stage has only that.
//!
//! Because a column remembers only its latest event, an event can miss support that a per-pixel
//! map would have given (the column was overwritten by an event elsewhere in it): the price of
//! the small memory. Events outside the sensor touch no state and are filtered;
//! [`KNoise::outside_sensor`] counts them.

use alloc::vec;
use alloc::vec::Vec;

use super::keep::keep_where;
use crate::event::{Event, SensorSize, TimeDelta};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// Parameters of [`KNoise`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KNoiseParams {
    /// How recently a supporting event must have happened (`t − ts ≤ window`). Spec name
    /// `window_us`; default 1000 µs (dv-processing's default `timeDelta`). Must be positive.
    pub window: TimeDelta,
}

impl Default for KNoiseParams {
    fn default() -> Self {
        KNoiseParams {
            window: TimeDelta::from_micros(1_000),
        }
    }
}

impl KNoiseParams {
    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.window.is_positive() {
            Ok(())
        } else {
            Err(ParamError::new(
                "knoise",
                "window_us",
                self.window.as_micros(),
                "> 0",
            ))
        }
    }
}

/// The last event of one column (or row): its time, its other coordinate, its polarity.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Cell {
    t: i64,
    /// Row of a column's last event, column of a row's last event.
    other: i32,
    polarity: bool,
}

/// dv's initial memory: time 0, coordinate 0, OFF.
const START: Cell = Cell {
    t: 0,
    other: 0,
    polarity: false,
};

/// Beyond the sensor edge: a coordinate no pixel is within ±1 of.
const BEYOND: Cell = Cell {
    t: i64::MIN,
    other: -(1 << 20),
    polarity: false,
};

/// The KNoise filter stage (spec name `knoise`). See the [module docs](self).
#[derive(Clone, Debug)]
pub struct KNoise {
    params: KNoiseParams,
    sensor: SensorSize,
    /// `width + 2` cells, column `x` at `x + 1`, [`BEYOND`] at both ends.
    columns: Vec<Cell>,
    /// `height + 2` cells, row `y` at `y + 1`, [`BEYOND`] at both ends.
    rows: Vec<Cell>,
    stats: StageStats,
    outside_sensor: u64,
}

fn bordered(n: u16) -> Vec<Cell> {
    let mut v = vec![START; usize::from(n) + 2];
    refill(&mut v);
    v
}

fn refill(cells: &mut [Cell]) {
    cells.fill(START);
    if let [first, .., last] = cells {
        *first = BEYOND;
        *last = BEYOND;
    }
}

impl KNoise {
    /// A filter for events from `sensor`; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: KNoiseParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(KNoise {
            params,
            sensor,
            columns: bordered(sensor.width()),
            rows: bordered(sensor.height()),
            stats: StageStats::default(),
            outside_sensor: 0,
        })
    }

    /// Returns the memory to dv's initial state and zeroes the counts.
    pub fn reset(&mut self) {
        refill(&mut self.columns);
        refill(&mut self.rows);
        self.stats = StageStats::default();
        self.outside_sensor = 0;
    }

    /// The parameters in use.
    pub fn params(&self) -> KNoiseParams {
        self.params
    }

    /// The sensor the filter was built for.
    pub fn sensor(&self) -> SensorSize {
        self.sensor
    }

    /// Events seen outside the sensor (filtered without touching the memory).
    pub fn outside_sensor(&self) -> u64 {
        self.outside_sensor
    }

    #[inline(always)]
    fn supported(&mut self, e: &Event) -> bool {
        if !self.sensor.contains(e.x, e.y) {
            self.outside_sensor += 1;
            return false;
        }
        // t − ts ≤ window  ⇔  ts ≥ t − window (exact with saturation; see the BAF docs).
        let lo = e.t.0.saturating_sub(self.params.window.as_micros());
        let (x, y) = (usize::from(e.x), usize::from(e.y));
        let (xi, yi) = (i32::from(e.x), i32::from(e.y));
        // Non-short-circuit `&` and `|`: six cells tested without a data-dependent branch.
        let supports = |c: &Cell, coordinate: i32| {
            (c.t >= lo) & (c.polarity == e.polarity) & ((c.other - coordinate).unsigned_abs() <= 1)
        };
        // Bordered indices: column x is at x + 1, so x − 1 ..= x + 1 is x ..= x + 2.
        let [c0, c1, c2]: &[Cell; 3] = self.columns[x..x + 3].try_into().unwrap();
        let [r0, r1, r2]: &[Cell; 3] = self.rows[y..y + 3].try_into().unwrap();
        let support = supports(c0, yi)
            | supports(c1, yi)
            | supports(c2, yi)
            | supports(r0, xi)
            | supports(r1, xi)
            | supports(r2, xi);
        self.columns[x + 1] = Cell {
            t: e.t.0,
            other: yi,
            polarity: e.polarity,
        };
        self.rows[y + 1] = Cell {
            t: e.t.0,
            other: xi,
            polarity: e.polarity,
        };
        support
    }
}

impl Stage for KNoise {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        let kept = keep_where(input, out, |e| self.supported(e));
        self.stats.count_filter(input.len(), kept);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "knoise"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;
    use crate::stage::run_to_end;

    const B: i64 = 1_000_000;

    fn ev(t: i64, x: u16, y: u16, p: bool) -> Event {
        Event::new(Timestamp(t), x, y, p)
    }

    fn knoise() -> KNoise {
        KNoise::new(SensorSize::new(20, 20).unwrap(), KNoiseParams::default()).unwrap()
    }

    fn passes(events: &[Event]) -> bool {
        run_to_end(&mut knoise(), events).last() == events.last()
    }

    #[test]
    fn support_is_the_3x3_block_own_pixel_included() {
        // Established against dv: every offset within ±1 supports, ±2 does not.
        for dx in -2i32..=2 {
            for dy in -2i32..=2 {
                let n = ev(B, (5 + dx) as u16, (5 + dy) as u16, true);
                let got = passes(&[n, ev(B + 10, 5, 5, true)]);
                assert_eq!(got, dx.abs() <= 1 && dy.abs() <= 1, "({dx}, {dy})");
            }
        }
    }

    #[test]
    fn window_is_inclusive_and_polarity_must_match() {
        assert!(passes(&[ev(B, 4, 5, true), ev(B + 1000, 5, 5, true)]));
        assert!(!passes(&[ev(B, 4, 5, true), ev(B + 1001, 5, 5, true)]));
        assert!(!passes(&[ev(B, 4, 5, true), ev(B + 10, 5, 5, false)]));
    }

    #[test]
    fn a_column_or_a_row_remembers_only_its_last_event() {
        // (4,5) is remembered by column 4 and by row 5; overwrite one, the other still supports.
        assert!(passes(&[
            ev(B, 4, 5, true),
            ev(B + 1, 4, 12, true),
            ev(B + 10, 5, 5, true)
        ]));
        assert!(passes(&[
            ev(B, 4, 5, true),
            ev(B + 1, 11, 5, true),
            ev(B + 10, 5, 5, true)
        ]));
        assert!(!passes(&[
            ev(B, 4, 5, true),
            ev(B + 1, 11, 5, true),
            ev(B + 2, 4, 12, true),
            ev(B + 10, 5, 5, true)
        ]));
    }

    #[test]
    fn initial_memory_is_time_zero_coordinate_zero_off() {
        // Established against dv: early OFF events in row 0 or column 0 find support.
        for (x, y, p, t, expect) in [
            (5, 0, false, 1000, true),
            (0, 5, false, 500, true),
            (5, 0, false, 1001, false),
            (5, 0, true, 500, false),
            (2, 2, false, 500, false),
        ] {
            assert_eq!(passes(&[ev(t, x, y, p)]), expect, "({x},{y}) {p} {t}");
        }
    }

    #[test]
    fn beyond_the_edge_never_supports_and_off_sensor_is_counted() {
        let mut f = knoise();
        let events = [
            ev(i64::MIN, 0, 0, true),
            ev(i64::MIN, 19, 19, true),
            ev(5, 20, 3, true),
            ev(i64::MAX, 19, 0, true),
        ];
        let out = run_to_end(&mut f, &events);
        assert!(out.is_empty(), "{out:?}");
        assert_eq!(f.outside_sensor(), 1);
        assert_eq!(f.stats(), StageStats::new(4, 0, 4));
        assert!(
            KNoise::new(
                SensorSize::DAVIS240,
                KNoiseParams {
                    window: TimeDelta(0)
                }
            )
            .is_err()
        );
    }
}
