//! Spatiotemporal correlation filter (STCF): an event passes only if at least `k` pixels of its
//! neighbourhood fired shortly before it.
//!
//! The background-activity filter ([`baf`](super::baf)) asks for one supporting neighbour; a
//! noise event next to another noise event passes it. STCF (Guo & Delbruck, "Low Cost and
//! Latency Event Camera Background Activity Denoising", IEEE TPAMI 45(1), 2023,
//! doi:10.1109/TPAMI.2022.3152999) asks for `k` of them, which removes such pairs at little cost
//! to real edges, whose events come in fronts several pixels wide. The semantics here are those
//! of its reference implementation, jAER's `SpatioTemporalCorrelationFilter`, with its defaults:
//!
//! - the support region is the 8 neighbours; with [`own_pixel`](StcfParams::own_pixel) the pixel
//!   itself counts too (jAER's `filterHotPixels = false`; the default excludes it, so a pixel
//!   firing on its own — a hot pixel — never supports itself);
//! - a neighbour supports if its *last* event satisfies `t − ts < window` (strictly), evaluated
//!   as `ts > t − window` with saturation, so no timestamp overflows;
//! - with [`polarity`](StcfParams::polarity) (the default) that last event must also have the
//!   event's polarity — a neighbour whose last event had the other polarity does not support,
//!   even if it fired with this polarity earlier;
//! - the event passes if at least [`k`](StcfParams::k) pixels support it;
//! - the event's own time (and polarity) is recorded after the test, whether it passed or not;
//! - a pixel that never fired never supports.
//!
//! One deviation from jAER, on purpose: jAER lets the first event of every pixel through
//! (`letFirstEventThrough`), which on a fresh filter passes one event per pixel whatever it is;
//! here the first event of a pixel is judged like any other.
//!
//! dv-processing has no STCF; its `KNoiseFilter` is a different, memory-saving relative (one cell
//! per row and column instead of per pixel, support from any one cell) with its own semantics,
//! offered exactly as [`knoise`](super::knoise) so that it can be compared with dv event for
//! event.
//!
//! With `k = 1`, `polarity = false` and `own_pixel = false` this is the background-activity
//! filter except for the start of the map (dv-processing's map starts at time 0, this one at
//! "never"): on a stream whose events all come at least `window` after time 0 the two agree
//! event for event (tested).
//!
//! **Cost**: one word per pixel, as in BAF: the last event's time, or with polarity matching
//! time and polarity packed as `2·(t + 2⁶²) + polarity`, so that the whole test of a neighbour
//! is one XOR, one rotation and one compare; eight such tests and one store per event. Nothing is
//! allocated per event. With polarity matching, timestamps must lie within ±2⁶² µs (146 000
//! years) for the packing to be exact; beyond, nothing panics but the verdicts are meaningless.
//! Events outside the sensor touch no state and are filtered; [`Stcf::outside_sensor`] counts
//! them.

use alloc::vec::Vec;

use super::grid::Bordered;
use super::keep::keep_where;
use crate::event::{Event, SensorSize, TimeDelta};
use crate::params::ParamError;
use crate::stage::{Stage, StageStats};

/// "Never fired": no `t − window` (saturated) is below it, so it never supports.
const NEVER: i64 = i64::MIN;

/// Parameters of [`Stcf`]. Defaults are jAER's for `SpatioTemporalCorrelationFilter`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StcfParams {
    /// Correlation window τ: how recently a pixel must have fired to support. Spec name
    /// `window_us`; default 25 000 µs (jAER's `correlationTimeS = 25 ms`). Must be positive.
    pub window: TimeDelta,
    /// Supporting pixels needed. Spec name `k`; default 2 (jAER's `numMustBeCorrelated`).
    /// `1 ≤ k ≤ 8`, or `≤ 9` with `own_pixel`.
    pub k: u8,
    /// A neighbour supports only if its last event had the same polarity. Spec name `polarity`;
    /// default `true` (jAER's `polaritiesMustMatch`).
    pub polarity: bool,
    /// The event's own pixel counts as a possible supporter. Spec name `own_pixel`; default
    /// `false` (jAER's `filterHotPixels = true`).
    pub own_pixel: bool,
}

impl Default for StcfParams {
    fn default() -> Self {
        StcfParams {
            window: TimeDelta::from_micros(25_000),
            k: 2,
            polarity: true,
            own_pixel: false,
        }
    }
}

impl StcfParams {
    /// Checks the ranges documented on each field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !self.window.is_positive() {
            return Err(ParamError::new(
                "stcf",
                "window_us",
                self.window.as_micros(),
                "> 0",
            ));
        }
        let (max, expected) = if self.own_pixel {
            (9, "1 ..= 9 (with own_pixel)")
        } else {
            (8, "1 ..= 8")
        };
        if self.k == 0 || self.k > max {
            return Err(ParamError::new("stcf", "k", self.k, expected));
        }
        Ok(())
    }
}

/// The spatiotemporal correlation filter stage (spec name `stcf`). See the
/// [module docs](self).
#[derive(Clone, Debug)]
pub struct Stcf {
    params: StcfParams,
    sensor: SensorSize,
    map: Map,
    stats: StageStats,
    outside_sensor: u64,
}

/// The per-pixel memory of the last event.
#[derive(Clone, Debug)]
enum Map {
    /// Without polarity matching: the last event's time `ts`, [`NEVER`] if none.
    Plain(Bordered<i64>),
    /// With polarity matching: time and polarity packed by [`pack`], [`PACKED_NEVER`] if none.
    Packed(Bordered<u64>),
}

/// Offset making every time in the exact range `[−2⁶², 2⁶²)` non-negative below 2⁶³.
const OFFSET: i64 = 1 << 62;

/// Last time and polarity in one word: `(ts + 2⁶²) · 2 + polarity`. The test
/// [`recent_same_polarity`] then costs one XOR, one rotation and one compare. Exact for
/// `|ts| < 2⁶²` µs (146 000 years); beyond, the arithmetic wraps (no panic) and the test is
/// meaningless.
#[inline(always)]
fn pack(t: i64, polarity: bool) -> u64 {
    ((t.wrapping_add(OFFSET) as u64) << 1) | u64::from(polarity)
}

/// "Never fired" in the packed map: it reads as time −2⁶² with either polarity, never recent.
const PACKED_NEVER: u64 = 1;

/// `true` iff the packed last event `v` has polarity `p` and a time above `lo`, given
/// `bound = lo + 2⁶²`: XOR-ing the polarity makes the low bit 0 exactly on a match, and rotating
/// it to the top turns a mismatch into a negative number, below any `bound ≥ 0`; on a match
/// the rotated word is `ts + 2⁶²`, which exceeds `bound` iff `ts > lo`.
#[inline(always)]
fn recent_same_polarity(v: u64, p: u64, bound: i64) -> bool {
    ((v ^ p).rotate_right(1) as i64) > bound
}

impl Stcf {
    /// A filter for events from `sensor`; fails if `params` are out of range.
    pub fn new(sensor: SensorSize, params: StcfParams) -> Result<Self, ParamError> {
        params.validate()?;
        let map = if params.polarity {
            Map::Packed(Bordered::new(sensor, PACKED_NEVER, PACKED_NEVER))
        } else {
            Map::Plain(Bordered::new(sensor, NEVER, NEVER))
        };
        Ok(Stcf {
            params,
            sensor,
            map,
            stats: StageStats::default(),
            outside_sensor: 0,
        })
    }

    /// Forgets all pixel history and the counts.
    pub fn reset(&mut self) {
        match &mut self.map {
            Map::Plain(m) => m.fill(NEVER, NEVER),
            Map::Packed(m) => m.fill(PACKED_NEVER, PACKED_NEVER),
        }
        self.stats = StageStats::default();
        self.outside_sensor = 0;
    }

    /// The parameters in use.
    pub fn params(&self) -> StcfParams {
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

/// The number of pixels of a 3×3 block of last times above `lo` (the centre only if `own`).
#[inline(always)]
fn count_recent(block: [[i64; 3]; 3], lo: i64, own: bool) -> u32 {
    let [above, row, below] = block;
    let fired = |v: i64| u32::from(v > lo);
    fired(above[0])
        + fired(above[1])
        + fired(above[2])
        + fired(row[0])
        + fired(row[2])
        + fired(below[0])
        + fired(below[1])
        + fired(below[2])
        + (u32::from(own) & fired(row[1]))
}

impl Stage for Stcf {
    type In = Event;
    type Out = Event;

    fn process(&mut self, input: &[Event], out: &mut Vec<Event>) {
        let window = self.params.window.as_micros();
        let (k, own) = (u32::from(self.params.k), self.params.own_pixel);
        let outside = &mut self.outside_sensor;
        let kept = match &mut self.map {
            Map::Plain(map) => keep_where(input, out, |e| {
                let Some(c) = map.index(e.x, e.y) else {
                    *outside += 1;
                    return false;
                };
                let lo = e.t.0.saturating_sub(window);
                let [a, b, d] = map.block(c);
                let count = count_recent([a, b, d], lo, own);
                *map.get_mut(c) = e.t.0;
                count >= k
            }),
            Map::Packed(map) => keep_where(input, out, |e| {
                let Some(c) = map.index(e.x, e.y) else {
                    *outside += 1;
                    return false;
                };
                let bound = e.t.0.saturating_sub(window).saturating_add(OFFSET);
                let p = u64::from(e.polarity);
                let [a, b, d] = map.block(c);
                let f = |v: u64| u32::from(recent_same_polarity(v, p, bound));
                let count = f(a[0])
                    + f(a[1])
                    + f(a[2])
                    + f(b[0])
                    + f(b[2])
                    + f(d[0])
                    + f(d[1])
                    + f(d[2])
                    + (u32::from(own) & f(b[1]));
                *map.get_mut(c) = pack(e.t.0, e.polarity);
                count >= k
            }),
        };
        self.stats.count_filter(input.len(), kept);
    }

    fn stats(&self) -> StageStats {
        self.stats
    }

    fn name(&self) -> &str {
        "stcf"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::Timestamp;
    use crate::stage::run_to_end;

    const BASE: i64 = 1_000_000;

    fn ev(t: i64, x: u16, y: u16, p: bool) -> Event {
        Event::new(Timestamp(BASE + t), x, y, p)
    }

    fn stcf(k: u8, polarity: bool, own_pixel: bool) -> Stcf {
        Stcf::new(
            SensorSize::new(10, 10).unwrap(),
            StcfParams {
                window: TimeDelta(1000),
                k,
                polarity,
                own_pixel,
            },
        )
        .unwrap()
    }

    #[test]
    fn needs_k_supporters_strictly_within_the_window() {
        let target = ev(999, 5, 5, true);
        let one = [ev(0, 4, 4, true), target];
        let two = [ev(0, 4, 4, true), ev(0, 6, 6, true), target];
        assert_eq!(run_to_end(&mut stcf(1, true, false), &one), [target]);
        assert!(run_to_end(&mut stcf(2, true, false), &one).is_empty());
        assert_eq!(run_to_end(&mut stcf(2, true, false), &two), [target]);
        // Exactly one window ago does not support.
        let late = [ev(0, 4, 4, true), ev(1000, 5, 5, true)];
        assert!(run_to_end(&mut stcf(1, true, false), &late).is_empty());
    }

    #[test]
    fn polarity_of_the_last_event_must_match_when_asked() {
        let target = ev(500, 5, 5, true);
        // The neighbour fired ON, then OFF: its last event is OFF.
        let events = [ev(0, 4, 5, true), ev(10, 4, 5, false), target];
        assert!(run_to_end(&mut stcf(1, true, false), &events).is_empty());
        assert_eq!(run_to_end(&mut stcf(1, false, false), &events), [target]);
    }

    #[test]
    fn own_pixel_counts_only_when_asked() {
        let events = [ev(0, 5, 5, true), ev(10, 5, 5, true)];
        assert!(run_to_end(&mut stcf(1, true, false), &events).is_empty());
        assert_eq!(run_to_end(&mut stcf(1, true, true), &events), [events[1]]);
        let mut f = stcf(1, false, true);
        assert_eq!(run_to_end(&mut f, &events), [events[1]]);
        assert_eq!(f.stats(), StageStats::new(2, 1, 1));
    }

    #[test]
    fn time_is_recorded_even_when_filtered() {
        let a = ev(0, 2, 2, true);
        let b = ev(10, 3, 3, true);
        let c = ev(20, 4, 4, true);
        assert_eq!(run_to_end(&mut stcf(1, true, false), &[a, b, c]), [b, c]);
    }

    #[test]
    fn corners_edges_off_sensor_and_extreme_times() {
        let mut f = stcf(1, false, false);
        let events = [
            Event::new(Timestamp(i64::MIN), 0, 0, true),
            Event::new(Timestamp(i64::MIN), 1, 1, true),
            Event::new(Timestamp(0), 10, 0, true),
            Event::new(Timestamp(0), 0, 10, true),
            Event::new(Timestamp(i64::MAX), 9, 9, false),
            Event::new(Timestamp(i64::MAX), 8, 9, false),
        ];
        let out = run_to_end(&mut f, &events);
        // At i64::MIN, t − window saturates: an event at exactly i64::MIN never supports.
        assert_eq!(out, [events[5]]);
        assert_eq!(f.outside_sensor(), 2);
        assert!(f.stats().is_conserved());
    }

    #[test]
    fn the_packed_test_is_exact_over_its_range() {
        let edge = (1i64 << 62) - 1;
        let times = [
            -edge,
            -edge + 1,
            -1_000_000,
            -1,
            0,
            1,
            999,
            1000,
            1001,
            edge - 1,
            edge,
        ];
        for &ts in &times {
            for &t in &times {
                for window in [1, 1000, 1 << 40] {
                    let lo = t.saturating_sub(window);
                    if lo < -edge {
                        continue; // outside the exact range
                    }
                    let bound = lo + OFFSET;
                    for (pol, p) in [(false, false), (false, true), (true, false), (true, true)] {
                        let got = recent_same_polarity(pack(ts, pol), u64::from(p), bound);
                        assert_eq!(got, ts > lo && pol == p, "{ts} {t} {window} {pol} {p}");
                        assert!(!recent_same_polarity(PACKED_NEVER, u64::from(p), bound));
                    }
                }
            }
        }
    }

    #[test]
    fn parameters_are_validated() {
        let s = SensorSize::DAVIS240;
        let bad = |p: StcfParams| Stcf::new(s, p).unwrap_err().param;
        let d = StcfParams::default();
        assert_eq!(bad(StcfParams { k: 0, ..d }), "k");
        assert_eq!(bad(StcfParams { k: 9, ..d }), "k");
        assert!(
            Stcf::new(
                s,
                StcfParams {
                    k: 9,
                    own_pixel: true,
                    ..d
                }
            )
            .is_ok()
        );
        assert_eq!(
            bad(StcfParams {
                window: TimeDelta(0),
                ..d
            }),
            "window_us"
        );
    }

    #[test]
    fn reset_forgets_history() {
        let mut f = stcf(1, true, false);
        run_to_end(&mut f, &[ev(0, 4, 4, true)]);
        f.reset();
        assert!(run_to_end(&mut f, &[ev(1, 5, 5, true)]).is_empty());
        assert_eq!(f.stats(), StageStats::new(1, 0, 1));
    }
}
